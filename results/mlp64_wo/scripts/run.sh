#!/usr/bin/env bash
# results/mlp64_wo (README.md, pre-registered): CNN+MLP w/o of the recipe as committed, training seeds 6 and 7
# (--recipe recon_800: 64-wide LSTM, 600 epochs). The stages of tools/research/results_folder.py;
# the script that ran them is at commit c9256489 (git show c9256489:results/mlp64_wo/scripts/run.sh).
#   run.sh train | snapshot | average | eval | validate | logs
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
exec python tools/research/results_folder.py "${1:?usage: run.sh train|snapshot|average|eval|validate|logs}" \
  --folder results/mlp64_wo --variant mlp-wo --seeds 6 7 --epochs 600 "${@:2}"
