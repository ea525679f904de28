#!/usr/bin/env bash
# Table I rerun with the recipe of results/tail_average (flowing demonstrations, clip 0.1,
# keep_every 10, tail average). Stage 1: the spatial-softmax w/ models, both seeds.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
python tools/reproduce_table1.py --out runs/table1_flow --flow-through approach \
  --config results/tail_average/train.toml --checkpoint average --seeds 0 1 --parallel 2 \
  --variants "$@" --stages train --no-progress
