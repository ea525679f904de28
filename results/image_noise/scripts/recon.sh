#!/usr/bin/env bash
# results/image_noise round 2 (changed): ss-w with the reconstruction loss, seeds 0 and 1.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
python tools/reproduce_table1.py --out runs/recon --data runs/table1_flow/data \
  --config results/image_noise/train_reconstruction.toml --checkpoint average --seeds 0 1 --parallel 2 \
  --train-minutes 0 70 --variants ss-w --stages train --no-progress
