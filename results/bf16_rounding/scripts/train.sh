#!/usr/bin/env bash
# results/bf16_rounding (README.md): CNN+spatial softmax w/ seeds 3 and 4 from scratch to 300
# epochs with bfloat16's rounding in float32, through the committed tool, two one-thread
# trainings at a time. Run again to resume; on a machine without runs/bf16_rounding the
# snapshot in results/bf16_rounding/resume/ (scripts/snapshot.sh) is restored first.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
R=runs/bf16_rounding/runs; K=results/bf16_rounding/resume
for s in 3 4; do
  if [ ! -f $R/ss-w-s$s/last.pt ] && [ -f $K/ss-w-s$s/last.pt ]; then
    mkdir -p $R/ss-w-s$s && cp $K/ss-w-s$s/* $R/ss-w-s$s/
    echo "[$(date -u +%T)] restored ss-w-s$s from $K"
  fi
done
echo "[$(date -u +%T)] start $(git rev-parse --short HEAD)"
python tools/reproduce_table1.py --out runs/bf16_rounding --data runs/table1_flow/data \
  --variants ss-w --seeds 3 4 --epochs 300 --train-minutes 0 0 \
  --config results/bf16_rounding/configs/recon_bf16_rounded.toml --checkpoint average \
  --parallel 2 --threads 1 --stages train --no-progress
echo "[$(date -u +%T)] trained"
