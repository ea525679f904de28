#!/usr/bin/env bash
# results/table1_seeds: once the three trainings are done (README.md, deviations), evaluate them
# at Table I's seed 0 (with attribution and the report), then the failure classes and the reach
# error of the new seeds (results/table1_recon commits no rollout arrays).
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
for r in mlp-w-s2 mlp-w-s3 ss-w-s2; do
  while [ ! -f runs/table1_seeds/runs/$r/done.json ]; do sleep 20; done
done
echo "[$(date -u +%T)] all three trained"
T="python tools/reproduce_table1.py --out results/table1_seeds --data runs/table1_flow/data \
  --config results/image_noise/train_reconstruction.toml --checkpoint average \
  --train-minutes 0 0 --reuse runs/table1_seeds --eval-seed 0 --no-progress --workers 2"
# Copy the three finished runs (train stage with --reuse), never training ss-w-s3; then
# evaluate every finished run of the folder.
$T --seeds 2 3 --variants mlp-w --stages train
$T --seeds 2 --variants ss-w --stages train
$T --seeds 2 3 --variants mlp-w ss-w --stages eval attribution report
echo "[$(date -u +%T)] seed 0 evaluated"
R=results/table1_seeds; P=results/table1_recon
python tools/failure_classes.py $R/rollouts/* --json $R/failure_classes.json
python tools/reach_error.py $R/rollouts/mlp-w-s2 \
  $R/rollouts/mlp-w-s3 $R/rollouts/ss-w-s2 \
  --out $R/reach_error/new_seeds
mkdir -p $R/training
for r in mlp-w-s2 mlp-w-s3 ss-w-s2; do
  d=$R/training/$r; mkdir -p $d
  cp runs/table1_seeds/runs/$r/{config.json,done.json,log.csv,train.log,loss.png} $d/ 2>/dev/null
done
cp runs/table1_seeds/manifest.json $R/training/manifest_train.json
cp runs/table1_seeds_b/manifest.json $R/training/manifest_train_mlp-w-s3.json
echo "[$(date -u +%T)] done"
