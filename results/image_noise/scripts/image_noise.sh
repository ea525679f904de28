#!/usr/bin/env bash
# results/image_noise round 1: ss-w with pixel noise, seeds 0 and 1, on the table's data.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
python tools/reproduce_table1.py --out runs/image_noise --data runs/table1_flow/data \
  --config results/image_noise/train.toml --checkpoint average --seeds 0 1 --parallel 2 \
  --train-minutes 0 70 --variants "$@" --stages train --no-progress
