#!/usr/bin/env bash
# results/table1_long: once both resumed trainings reach 600 epochs (scripts/train.sh), the
# tail averages of epochs 560-600 (the rule) and 410-450 (the trend), Table I's 11 x 5 at
# eval seed 0, the validation at positions 0-4 x 5 with seed 1000 beside the 300-epoch
# average, then failure classes and reach error (README.md).
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
until grep -q trained runs/table1_long_train.log 2>/dev/null; do sleep 30; done
echo "[$(date -u +%T)] both trained"
L=results/table1_long; mkdir -p $L/models $L/training
for s in 4 5; do
  R=runs/table1_long/runs/mlp-w-s$s
  bilateral-average --run $R --last 5 --out $L/models/mlp-w-s$s-e600.pt
  bilateral-average --policy $R/epoch_0410.pt $R/epoch_0420.pt $R/epoch_0430.pt \
    $R/epoch_0440.pt $R/epoch_0450.pt --out $L/models/mlp-w-s$s-e450.pt
  d=$L/training/mlp-w-s$s; mkdir -p $d
  cp $R/{config.json,log.csv,train.log,loss.png} $d/
done
bilateral-eval --policy $L/models/mlp-w-s4-e600.pt $L/models/mlp-w-s5-e600.pt \
  $L/models/mlp-w-s4-e450.pt $L/models/mlp-w-s5-e450.pt \
  --seed 0 --trials 5 --workers 2 --resume --no-progress --out $L/table1
echo "[$(date -u +%T)] Table I evaluated"
for s in 4 5; do
  mkdir -p $L/validation/mlp-w-s$s
  bilateral-select --out $L/validation/mlp-w-s$s --workers 2 --resume --no-progress \
    --policy results/table1_select/models/mlp-w-s$s.pt $L/models/mlp-w-s$s-e450.pt \
    $L/models/mlp-w-s$s-e600.pt | tail -1 > $L/validation/mlp-w-s$s/chosen.txt
done
echo "[$(date -u +%T)] validated"
python tools/failure_classes.py $L/table1/rollouts/* --json $L/failure_classes.json
python tools/reach_error.py $L/table1/rollouts/mlp-w-s4-e600 $L/table1/rollouts/mlp-w-s5-e600 \
  --out $L/reach_error/e600
echo "[$(date -u +%T)] done"
