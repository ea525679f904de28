#!/usr/bin/env bash
# results/ensemble_fresh (README.md): fresh CNN+MLP w/ seeds of the recipe through the committed
# tool, two at a time. Usage: scripts/train.sh 8 9. Run again to resume: finished runs are kept,
# a killed one resumes from its last.pt. OUT=DIR trains in another directory (default
# runs/ensemble_fresh), so that seeds can train while that one is being evaluated; its runs
# are then reused there (scripts/gather.sh). A begun seed without a run here is restored
# first from results/ensemble_fresh/resume/ (scripts/snapshot.sh), so it resumes exactly.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
R=${OUT:-runs/ensemble_fresh}/runs; K=results/ensemble_fresh/resume
for s in "$@"; do
  if [ ! -e $R/mlp-w-s$s ] && [ -f $K/mlp-w-s$s/last.pt ]; then
    mkdir -p $R/mlp-w-s$s && cp $K/mlp-w-s$s/* $R/mlp-w-s$s/
    echo "[$(date -u +%T)] restored mlp-w-s$s from $K"
  fi
done
echo "[$(date -u +%T)] start $(git rev-parse --short HEAD) seeds $*"
python tools/research/reproduce_table1.py --out "${OUT:-runs/ensemble_fresh}" --data runs/table1_flow/data \
  --variants mlp-w --seeds "$@" --train-minutes 0 0 \
  --config results/table1_select/configs/recon_fp32.toml --checkpoint average \
  --parallel 2 --threads 1 --stages train --no-progress
echo "[$(date -u +%T)] trained"
