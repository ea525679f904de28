#!/usr/bin/env bash
# Supplementary (after the pre-registered table): mlp-w retrained on this folder's data.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
set -e
for s in 0 1; do bilateral-average --run runs/table1_mlpw/runs/mlp-w-s$s --last 5 2>/dev/null || python -m learning.average --run runs/table1_mlpw/runs/mlp-w-s$s --last 5; done
python -m learning.evaluate --policy runs/table1_mlpw/runs/mlp-w-s0/average.pt runs/table1_mlpw/runs/mlp-w-s1/average.pt --trials 5 --seed 0 --workers 2 --resume --out results/table1_flow/supplementary_mlp_w_retrained --no-progress
