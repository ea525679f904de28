#!/usr/bin/env bash
# results/table1_fresh600: once both trainings reach 600 epochs (scripts/train.sh), the
# 600-epoch tail averages (epochs 560-600), Table I's 11 x 5 at eval seed 0 for all four
# checkpoints in one table (the 300-epoch rollouts of scripts/eval300.sh are read back), then
# the validation at positions 0-4 x 5 (bilateral-select, seed 1000), failure classes and
# reach error, and copies of the training logs (README.md).
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
until grep -q trained runs/table1_fresh600_train.log 2>/dev/null; do sleep 30; done
until grep -q "300 evaluated" runs/table1_fresh600_eval300.log 2>/dev/null; do sleep 30; done
echo "[$(date -u +%T)] both trained"
R=runs/table1_fresh600/runs; L=results/table1_fresh600; mkdir -p $L/models $L/training
for s in 6 7; do
  bilateral-average --run $R/mlp-w-s$s --last 5 --out $L/models/mlp-w-s$s-e600.pt
  d=$L/training/mlp-w-s$s; mkdir -p $d
  cp $R/mlp-w-s$s/{config.json,log.csv,train.log,loss.png,done.json} $d/
done
bilateral-eval --policy $L/models/mlp-w-s6-e300.pt $L/models/mlp-w-s7-e300.pt \
  $L/models/mlp-w-s6-e600.pt $L/models/mlp-w-s7-e600.pt \
  --seed 0 --trials 5 --workers 2 --resume --no-progress --out $L/table1
echo "[$(date -u +%T)] Table I evaluated"
N=$(mktemp -d); names=(mlp-w-s6-e300 mlp-w-s7-e300 mlp-w-s6-e600 mlp-w-s7-e600)
for i in 0 1 2 3; do cp -r "$L/table1/rollouts/model$i" "$N/${names[$i]}"; done
python tools/failure_classes.py $N/* --json $L/failure_classes.json
python tools/reach_error.py $N/* --out $L/reach_error/table1
rm -r "$N"
echo "[$(date -u +%T)] diagnostics"
for s in 6 7; do
  mkdir -p $L/validation/mlp-w-s$s
  bilateral-select --out $L/validation/mlp-w-s$s --workers 2 --resume --no-progress \
    --policy $L/models/mlp-w-s$s-e300.pt $L/models/mlp-w-s$s-e600.pt \
    | tail -1 > $L/validation/mlp-w-s$s/chosen.txt
done
echo "[$(date -u +%T)] validated"
