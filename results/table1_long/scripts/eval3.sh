#!/usr/bin/env bash
# results/table1_long: the 300- and 600-epoch averages of CNN+MLP w/ seeds 4 and 5 at a second
# evaluation seed (3), 11 x 5 (README.md, deviations: added after the seed-0 rows were seen).
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
L=results/table1_long
bilateral-eval --policy results/table1_select/models/mlp-w-s4.pt \
  results/table1_select/models/mlp-w-s5.pt $L/models/mlp-w-s4-e600.pt $L/models/mlp-w-s5-e600.pt \
  --seed 3 --trials 5 --workers 2 --resume --no-progress --out $L/table1_eval3
echo "[$(date -u +%T)] done"
