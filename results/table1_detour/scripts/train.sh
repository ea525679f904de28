#!/usr/bin/env bash
# results/table1_detour: the each-layer models under results/table1_recon's recipe, trained on
# demonstrations half of which approach past a decoy first (README.md, pre-registered).
# Two one-thread lanes: spatial softmax w/ s0 | CNN+MLP w/ s0, then s1, then s2 (each lane
# after the first in its own --out, copied into runs/table1_detour before the evaluation).
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
D="--data runs/table1_detour/data --flow-through approach --detour-probability 0.5"
T="python tools/reproduce_table1.py $D \
  --config results/image_noise/train_reconstruction.toml --checkpoint average \
  --train-minutes 0 0 --stages train --no-progress"
$T --out runs/table1_detour_a --seeds 0 --variants mlp-w ss-w --parallel 2 &
while [ ! -f runs/table1_detour_a/runs/mlp-w-s0/done.json ]; do sleep 15; done
$T --out runs/table1_detour_b --seeds 1 --variants mlp-w --parallel 1
$T --out runs/table1_detour_c --seeds 2 --variants mlp-w --parallel 1
wait
echo "[$(date -u +%T)] all four trained"
