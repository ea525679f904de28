#!/usr/bin/env bash
# results/table1_detour (README.md, amendment before any evaluation): once spatial softmax
# w/ s0 is done, CNN+MLP w/ s3 in the freed lane, so all four baseline seeds are paired.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
while [ ! -f runs/table1_detour_a/runs/ss-w-s0/done.json ]; do sleep 15; done
python tools/reproduce_table1.py --data runs/table1_detour/data --flow-through approach \
  --detour-probability 0.5 --config results/image_noise/train_reconstruction.toml \
  --checkpoint average --train-minutes 0 0 --stages train --no-progress \
  --out runs/table1_detour_d --seeds 3 --variants mlp-w --parallel 1
echo "[$(date -u +%T)] mlp-w-s3 trained"
