#!/usr/bin/env bash
# results/ss800_fresh (README.md): CNN+spatial softmax w/ fresh training seeds 5 and 6 from
# scratch to 800 epochs through the committed tool, two one-thread trainings at a time. Run
# again to resume: begun runs resume from last.pt. On a machine without runs/ss800_fresh the
# snapshot in results/ss800_fresh/resume/ (scripts/snapshot.sh) is restored first.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
R=runs/ss800_fresh/runs; K=results/ss800_fresh/resume
for s in 5 6; do
  if [ ! -f $R/ss-w-s$s/last.pt ] && [ -f $K/ss-w-s$s/last.pt ]; then
    mkdir -p $R/ss-w-s$s && cp $K/ss-w-s$s/* $R/ss-w-s$s/
    echo "[$(date -u +%T)] restored ss-w-s$s from $K"
  fi
done
echo "[$(date -u +%T)] start $(git rev-parse --short HEAD)"
python tools/research/reproduce_table1.py --out runs/ss800_fresh --data runs/table1_flow/data \
  --variants ss-w --seeds 5 6 --epochs 800 --train-minutes 0 0 \
  --config results/table1_select/configs/recon_fp32.toml --checkpoint average \
  --parallel 2 --threads 1 --stages train --no-progress
echo "[$(date -u +%T)] trained"
