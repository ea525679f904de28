#!/usr/bin/env bash
# results/table1_select: two more training seeds (3, 4) of spatial softmax w/ under
# results/table1_recon's recipe, unchanged (README.md). Two one-thread lanes, no wall budget.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
python tools/reproduce_table1.py --data runs/table1_flow/data \
  --config results/table1_select/configs/recon_fp32.toml --checkpoint average \
  --train-minutes 0 0 --stages train --no-progress \
  --out runs/table1_select --seeds 3 4 --variants ss-w --parallel 2
echo "[$(date -u +%T)] trained"
