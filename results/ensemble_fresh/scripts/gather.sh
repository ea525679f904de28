#!/usr/bin/env bash
# results/ensemble_fresh: bring finished seeds trained in another directory (train.sh with
# OUT=DIR) into runs/ensemble_fresh with the tool's --reuse (same data and configuration
# checked; nothing is retrained). Usage: gather.sh DIR 8 9 10 11.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
FROM=$1; shift
python tools/research/reproduce_table1.py --out runs/ensemble_fresh --data runs/table1_flow/data \
  --reuse "$FROM" --variants mlp-w --seeds "$@" --train-minutes 0 0 \
  --config results/table1_select/configs/recon_fp32.toml --checkpoint average \
  --stages train --no-progress
