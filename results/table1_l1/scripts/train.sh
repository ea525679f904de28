#!/usr/bin/env bash
# results/table1_l1: CNN+MLP w/ seeds 0 and 1, 300 epochs, the recipe with an L1 command loss,
# through the committed tool (README.md). Run again to resume.
cd "$(dirname "$0")/../../.." && source .venv/bin/activate && export MUJOCO_GL=egl
echo "[$(date -u +%T)] start $(git rev-parse --short HEAD)"
python tools/reproduce_table1.py --out runs/table1_l1 --data runs/table1_flow/data \
  --variants mlp-w --seeds 0 1 --epochs 300 --train-minutes 0 0 \
  --config results/table1_l1/configs/recon_fp32_l1.toml --checkpoint average \
  --parallel 2 --threads 1 --stages train --no-progress
echo "[$(date -u +%T)] trained"
