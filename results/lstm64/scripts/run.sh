#!/usr/bin/env bash
# results/lstm64 (README.md, pre-registered): CNN+MLP w/, training seeds 6 and 7, 64-wide LSTM,
# 600 epochs: today's --recipe recon_800 (tests/test_reproduce_table1.py checks that the
# committed checkpoints' configurations are the recipe's). The stages of
# tools/research/results_folder.py; the script that ran them is at commit c9256489
# (git show c9256489:results/lstm64/scripts/run.sh).
#   run.sh train | snapshot | average | eval | validate | logs   [--epochs 300 for the e300 tables]
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
exec python tools/research/results_folder.py "${1:?usage: run.sh train|snapshot|average|eval|validate|logs}" \
  --folder results/lstm64 --variant mlp-w --seeds 6 7 --epochs 600 "${@:2}"
