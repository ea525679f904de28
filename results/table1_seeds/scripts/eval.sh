#!/usr/bin/env bash
# results/table1_seeds: once the four trainings are done, evaluate them at Table I's seed 0
# (with attribution and the report), then the reach error and failure classes of the w/ models
# of all four seeds (seeds 0 and 1 from results/table1_recon, unchanged).
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
for r in mlp-w ss-w; do for s in 2 3; do
  while [ ! -f runs/table1_seeds/runs/$r-s$s/done.json ]; do sleep 20; done
done; done
echo "[$(date -u +%T)] all four trained"
python tools/reproduce_table1.py --out results/table1_seeds --data runs/table1_flow/data \
  --config results/image_noise/train_reconstruction.toml --checkpoint average --seeds 2 3 \
  --variants mlp-w ss-w --train-minutes 0 0 --reuse runs/table1_seeds --eval-seed 0 \
  --stages train eval attribution report --no-progress --workers 2
echo "[$(date -u +%T)] seed 0 evaluated"
R=results/table1_seeds; P=results/table1_recon
python tools/failure_classes.py $R/rollouts/* --json $R/failure_classes.json
python tools/reach_error.py $P/rollouts/mlp-w-s0 $P/rollouts/mlp-w-s1 $R/rollouts/mlp-w-s2 \
  $R/rollouts/mlp-w-s3 $P/rollouts/ss-w-s0 $P/rollouts/ss-w-s1 $R/rollouts/ss-w-s2 \
  $R/rollouts/ss-w-s3 --out $R/reach_error/four_seeds
mkdir -p $R/training
for r in mlp-w ss-w; do for s in 2 3; do
  d=$R/training/$r-s$s; mkdir -p $d
  cp runs/table1_seeds/runs/$r-s$s/{config.json,done.json,log.csv,train.log,loss.png} $d/ 2>/dev/null
done; done
cp runs/table1_seeds/manifest.json $R/training/manifest_train.json
echo "[$(date -u +%T)] done"
