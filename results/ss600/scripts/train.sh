#!/usr/bin/env bash
# results/ss600 (README.md): CNN+spatial softmax w/ seeds 3 and 4 from scratch to 600 epochs
# through the committed tool, two one-thread trainings at a time. Run again to resume: finished
# runs are kept, begun ones resume from last.pt. On a machine without runs/ss600 the snapshot
# in results/ss600/resume/ (scripts/snapshot.sh) is restored first.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
R=runs/ss600/runs; K=results/ss600/resume
for s in 3 4; do
  if [ ! -f $R/ss-w-s$s/last.pt ] && [ -f $K/ss-w-s$s/last.pt ]; then
    mkdir -p $R/ss-w-s$s && cp $K/ss-w-s$s/*.pt $K/ss-w-s$s/{log.csv,train.log} $R/ss-w-s$s/
    echo "[$(date -u +%T)] restored ss-w-s$s from $K"
  fi
done
echo "[$(date -u +%T)] start $(git rev-parse --short HEAD)"
python tools/reproduce_table1.py --out runs/ss600 --data runs/table1_flow/data \
  --variants ss-w --seeds 3 4 --epochs 600 --train-minutes 0 0 \
  --config results/table1_select/configs/recon_fp32.toml --checkpoint average \
  --parallel 2 --threads 1 --stages train --no-progress
echo "[$(date -u +%T)] trained"
