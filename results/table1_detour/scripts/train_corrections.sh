#!/usr/bin/env bash
# results/table1_detour, recipe "corrections only" (README.md, deviation): CNN+MLP w/ s0 now,
# s1 once spatial softmax w/ s0 (the recipe as planned) has finished its lane.
# The data: the same 25 demonstrations recollected with the attribute detour_until_s
# (reproduce_table1.py --out runs/table1_detour_mask --flow-through approach
# --detour-probability 0.5 --stages collect; joints and frames identical to runs/table1_detour).
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
T="python tools/reproduce_table1.py --data runs/table1_detour_mask/data --flow-through approach \
  --detour-probability 0.5 --config results/table1_detour/configs/corrections.toml \
  --checkpoint average --train-minutes 0 0 --stages train --no-progress --variants mlp-w \
  --parallel 1"
$T --out runs/table1_detour_mask --seeds 0 &
while [ ! -f runs/table1_detour_a/runs/ss-w-s0/done.json ]; do sleep 15; done
$T --out runs/table1_detour_mask_b --seeds 1
wait
echo "[$(date -u +%T)] corrections-only trainings done"
