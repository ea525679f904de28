#!/usr/bin/env bash
# results/ss800 (README.md): results/ss600's seeds 3 and 4 of CNN+spatial softmax w/ resumed
# from epoch 600 to 800 through the committed tool, two one-thread trainings at a time. Run
# again to resume. The runs are copied from runs/ss600 the first time; on a machine with
# neither, the snapshot in results/ss800/resume/ (scripts/snapshot.sh) is restored.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
R=runs/ss800/runs; K=results/ss800/resume
if [ ! -d runs/ss800 ] && [ -f runs/ss600/runs/ss-w-s3/done.json ] && [ -f runs/ss600/runs/ss-w-s4/done.json ]; then
  cp -r runs/ss600 runs/ss800
  echo "[$(date -u +%T)] copied runs/ss600 (600 epochs) to runs/ss800"
fi
for s in 3 4; do
  if [ ! -f $R/ss-w-s$s/last.pt ] && [ -f $K/ss-w-s$s/last.pt ]; then
    mkdir -p $R/ss-w-s$s && cp $K/ss-w-s$s/* $R/ss-w-s$s/
    echo "[$(date -u +%T)] restored ss-w-s$s from $K"
  fi
done
echo "[$(date -u +%T)] start $(git rev-parse --short HEAD)"
python tools/research/reproduce_table1.py --out runs/ss800 --data runs/table1_flow/data \
  --variants ss-w --seeds 3 4 --epochs 800 --train-minutes 0 0 \
  --config results/table1_select/configs/recon_fp32.toml --checkpoint average \
  --parallel 2 --threads 1 --stages train --no-progress
echo "[$(date -u +%T)] trained"
