#!/usr/bin/env bash
# results/table1_long, addendum: the validation as run (train800.sh's own call gave
# bilateral-select one candidate, which it refuses; README.md, deviations): the 600- and
# 800-epoch averages of each seed together, positions 0-4 x 5, seed 1000.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
L=results/table1_long
for s in 4 5; do
  rm -rf $L/validation_e800/mlp-w-s$s; mkdir -p $L/validation_e800/mlp-w-s$s
  bilateral-select --out $L/validation_e800/mlp-w-s$s --workers 2 --no-progress \
    --policy $L/models/mlp-w-s$s-e600.pt $L/models/mlp-w-s$s-e800.pt \
    | tail -1 > $L/validation_e800/mlp-w-s$s/chosen.txt
done
