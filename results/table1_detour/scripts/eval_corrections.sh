#!/usr/bin/env bash
# results/table1_detour, recipe "corrections only": evaluate the finished CNN+MLP w/ runs at
# Table I's seed 0, 11 x 5, with attribution and report, into corrections/; then failure
# classes and reach error. Usage: eval_corrections.sh SEED...
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
src=runs/table1_detour_mask_b/runs/mlp-w-s1
[ -f $src/done.json ] && [ ! -d runs/table1_detour_mask/runs/mlp-w-s1 ] && cp -r $src runs/table1_detour_mask/runs/
R=results/table1_detour/corrections
python tools/reproduce_table1.py --out $R --data runs/table1_detour_mask/data \
  --flow-through approach --detour-probability 0.5 \
  --config results/table1_detour/configs/corrections.toml --checkpoint average \
  --train-minutes 0 0 --reuse runs/table1_detour_mask --eval-seed 0 --no-progress --workers 2 \
  --seeds "$@" --variants mlp-w --stages train eval attribution report
rm -f $R/failure_classes.json  # rewritten over every evaluated run
python tools/failure_classes.py $R/rollouts/* --json $R/failure_classes.json
python tools/reach_error.py $R/rollouts/* --out $R/reach_error/all --force
mkdir -p $R/training
for s in "$@"; do
  d=$R/training/mlp-w-s$s; mkdir -p $d
  cp runs/table1_detour_mask/runs/mlp-w-s$s/{config.json,done.json,log.csv,train.log,loss.png} $d/ 2>/dev/null
done
for m in runs/table1_detour_mask/manifest.json runs/table1_detour_mask_b/manifest.json; do
  [ -f $m ] && cp $m $R/training/manifest_train_$(basename $(dirname $m)).json
done
echo "[$(date -u +%T)] corrections evaluated: seeds $*"
