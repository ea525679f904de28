#!/usr/bin/env bash
# results/table1_seeds: CNN+MLP w/ and spatial softmax w/ under results/table1_recon's recipe,
# training seeds 2 and 3 (README.md, pre-registered). Two one-thread trainings at a time.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
python tools/reproduce_table1.py --out runs/table1_seeds --data runs/table1_flow/data \
  --config results/image_noise/train_reconstruction.toml --checkpoint average --seeds 2 3 \
  --variants mlp-w ss-w --parallel 2 --train-minutes 0 0 --stages train --no-progress
