#!/usr/bin/env bash
# results/mlp64_wo_fresh (README.md, pre-registered): CNN+MLP w/o under the recipe as committed
# (--recipe recon_800: 64-wide LSTM, 600 epochs), training seeds 16 and 17.
#   run.sh train | snapshot | average | eval | logs   (tools/research/results_folder.py --help)
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
exec python tools/research/results_folder.py "${1:?usage: run.sh train|snapshot|average|eval|logs}" \
  --folder results/mlp64_wo_fresh --variant mlp-wo --seeds 16 17 --epochs 600 "${@:2}"
