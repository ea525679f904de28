#!/usr/bin/env bash
# results/table1_fresh600: CNN+MLP w/ seeds 6 and 7 from scratch to 600 epochs through the
# committed tool (README.md). Run again to resume: finished runs are kept, begun ones resume.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
python tools/reproduce_table1.py --out runs/table1_fresh600 --data runs/table1_flow/data \
  --variants mlp-w --seeds 6 7 --epochs 600 --train-minutes 0 0 \
  --config results/table1_select/configs/recon_fp32.toml --checkpoint average \
  --parallel 2 --threads 1 --stages train --no-progress
echo "[$(date -u +%T)] trained"
