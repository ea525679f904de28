#!/usr/bin/env bash
# results/bf16_rounding (README.md): once both runs reach 300 epochs, their tail averages
# (epochs 260-300) at Table I's 11 x 5, evaluation seed 0, the reach error and failure
# classes, and copies of the training logs.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
R=runs/bf16_rounding/runs; L=results/bf16_rounding; mkdir -p $L/models $L/training
for s in 3 4; do
  [ -f $R/ss-w-s$s/done.json ] || { echo "ss-w-s$s has not finished 300 epochs"; exit 2; }
  [ -f $L/models/ss-w-s$s-bf16r.pt ] || bilateral-average --run $R/ss-w-s$s --last 5 \
    --out $L/models/ss-w-s$s-bf16r.pt
  d=$L/training/ss-w-s$s; mkdir -p $d
  cp $R/ss-w-s$s/{config.json,log.csv,train.log,loss.png,done.json} $d/
done
bilateral-eval --policy $L/models/ss-w-s3-bf16r.pt $L/models/ss-w-s4-bf16r.pt \
  --seed 0 --trials 5 --workers 2 --resume --no-progress --out $L/table1
N=$(mktemp -d); names=(ss-w-s3-bf16r ss-w-s4-bf16r)
for i in 0 1; do cp -r "$L/table1/rollouts/model$i" "$N/${names[$i]}"; done
python tools/failure_classes.py $N/* --json $L/failure_classes.json
python tools/reach_error.py $N/* --out $L/reach_error/table1 --force
rm -r "$N"
echo "[$(date -u +%T)] evaluated"
