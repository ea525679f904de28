#!/usr/bin/env bash
# results/table1_recon: the four Table I models under the reconstruction loss, seeds 0 and 1.
# ss-w is reused from runs/recon (results/image_noise round 2); the other six are trained here.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
python tools/reproduce_table1.py --out runs/table1_recon --data runs/table1_flow/data \
  --config results/image_noise/train_reconstruction.toml --checkpoint average --seeds 0 1 --parallel 2 \
  --train-minutes 0 70 --reuse runs/recon --stages train --no-progress
