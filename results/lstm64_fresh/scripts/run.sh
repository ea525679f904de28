#!/usr/bin/env bash
# results/lstm64_fresh (README.md, pre-registered): CNN+MLP w/ of the recipe as committed, fresh training seeds 16 and 17
# (--recipe recon_800: 64-wide LSTM, 600 epochs). The stages of tools/research/results_folder.py;
# the script that ran them is at commit c9256489 (git show c9256489:results/lstm64_fresh/scripts/run.sh).
#   run.sh train | snapshot | average | eval | validate | logs
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
exec python tools/research/results_folder.py "${1:?usage: run.sh train|snapshot|average|eval|validate|logs}" \
  --folder results/lstm64_fresh --variant mlp-w --seeds 16 17 --epochs 600 "${@:2}"
