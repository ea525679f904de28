#!/usr/bin/env bash
# results/ss800_wo (README.md, pre-registered): CNN+spatial softmax w/o, training seeds 5 and 6,
# --recipe recon_800 (800 epochs). The stages of tools/research/results_folder.py; the script
# that ran them is at commit c9256489 (git show c9256489:results/ss800_wo/scripts/run.sh); its
# 800-epoch evaluation also ran reproduce_table1's attribution and report stages
# (table1_e800/attribution), which this tool does not.
#   run.sh train | snapshot | average | eval | logs   [--epochs 300 | 600] [--eval-seed 3]
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
exec python tools/research/results_folder.py "${1:?usage: run.sh train|snapshot|average|eval|logs}" \
  --folder results/ss800_wo --variant ss-wo --seeds 5 6 --epochs 800 "${@:2}"
