#!/usr/bin/env bash
# results/table1_select: once CNN+MLP w/ seeds 4 and 5 are trained, evaluate them at
# Table I's 11 x 5, eval seed 0 (attribution and report too), as results/table1_seeds did, then
# their failure classes and reach error, then the validation rollouts of all candidates.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
for r in mlp-w-s4 mlp-w-s5; do
  while [ ! -f runs/table1_select/runs/$r/done.json ]; do sleep 20; done
done
echo "[$(date -u +%T)] both trained"
R=results/table1_select
T="python tools/reproduce_table1.py --out $R --data runs/table1_flow/data \
  --config results/table1_select/configs/recon_fp32.toml --checkpoint average \
  --train-minutes 0 0 --reuse runs/table1_select --eval-seed 0 --no-progress --workers 2"
$T --seeds 4 5 --variants mlp-w --stages train
$T --seeds 4 5 --variants mlp-w --stages eval attribution report
echo "[$(date -u +%T)] seed 0 evaluated"
python tools/failure_classes.py $R/rollouts/* --json $R/failure_classes.json
python tools/reach_error.py $R/rollouts/mlp-w-s4 $R/rollouts/mlp-w-s5 --out $R/reach_error/new_seeds
mkdir -p $R/training
for r in mlp-w-s4 mlp-w-s5; do
  d=$R/training/$r; mkdir -p $d
  cp runs/table1_select/runs/$r/{config.json,done.json,log.csv,train.log,loss.png} $d/ 2>/dev/null
done
cp runs/table1_select/manifest.json $R/training/manifest_train.json
results/table1_select/scripts/validate.sh 2
echo "[$(date -u +%T)] done"
