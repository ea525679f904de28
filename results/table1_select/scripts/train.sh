#!/usr/bin/env bash
# results/table1_select: two more training seeds (4, 5) of CNN+MLP w/ under results/table1_recon's
# recipe with the encoder in float32 (configs/recon_fp32.toml; README.md, deviations). Two
# one-thread lanes, no wall budget. (The spatial-softmax seeds 3 and 4 planned first were
# stopped at epoch 2: about 47 s per epoch on this CPU; README.md.)
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
python tools/reproduce_table1.py --data runs/table1_flow/data \
  --config results/table1_select/configs/recon_fp32.toml --checkpoint average \
  --train-minutes 0 0 --stages train --no-progress \
  --out runs/table1_select --seeds 4 5 --variants mlp-w --parallel 2
echo "[$(date -u +%T)] trained"
