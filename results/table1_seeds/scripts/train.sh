#!/usr/bin/env bash
# results/table1_seeds: CNN+MLP w/ (seeds 2, 3) and spatial softmax w/ (seed 2) under
# results/table1_recon's recipe (README.md, pre-registered; deviations recorded there).
# Two one-thread lanes: spatial softmax w/ s2 | CNN+MLP w/ s2 then s3 (its own --out, copied
# into runs/table1_seeds before eval.sh so that one directory holds the three).
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
T="python tools/reproduce_table1.py --data runs/table1_flow/data \
  --config results/image_noise/train_reconstruction.toml --checkpoint average \
  --train-minutes 0 0 --stages train --no-progress"
$T --out runs/table1_seeds --seeds 2 --variants mlp-w ss-w --parallel 2 &
while [ ! -f runs/table1_seeds/runs/mlp-w-s2/done.json ]; do sleep 15; done
$T --out runs/table1_seeds_b --seeds 3 --variants mlp-w --parallel 1
wait
[ -d runs/table1_seeds/runs/mlp-w-s3 ] || cp -r runs/table1_seeds_b/runs/mlp-w-s3 runs/table1_seeds/runs/
echo "[$(date -u +%T)] all three trained"
