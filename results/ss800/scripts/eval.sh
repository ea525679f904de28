#!/usr/bin/env bash
# results/ss800 (README.md): once both runs reach 800 epochs, the tail averages of epochs
# 760-800, Table I's 11 x 5 at evaluation seed 0, the reach error and failure classes, the
# ensemble of the two (descriptive) and copies of the training logs.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
R=runs/ss800/runs; L=results/ss800; mkdir -p $L/models $L/training
for s in 3 4; do
  [ -f $R/ss-w-s$s/done.json ] && grep -q '"epochs": 800' $R/ss-w-s$s/done.json \
    || { echo "ss-w-s$s has not finished 800 epochs"; exit 2; }
  [ -f $L/models/ss-w-s$s-e800.pt ] || bilateral-average --run $R/ss-w-s$s --last 5 \
    --out $L/models/ss-w-s$s-e800.pt
  d=$L/training/ss-w-s$s; mkdir -p $d
  cp $R/ss-w-s$s/{config.json,log.csv,train.log,loss.png,done.json} $d/
done
bilateral-eval --policy $L/models/ss-w-s3-e800.pt $L/models/ss-w-s4-e800.pt \
  --seed 0 --trials 5 --workers 2 --resume --no-progress --out $L/table1
echo "[$(date -u +%T)] Table I evaluated"
N=$(mktemp -d); names=(ss-w-s3-e800 ss-w-s4-e800)
for i in 0 1; do cp -r "$L/table1/rollouts/model$i" "$N/${names[$i]}"; done
python tools/research/failure_classes.py $N/* --json $L/failure_classes.json
python tools/research/reach_error.py $N/* --out $L/reach_error/table1 --force
rm -r "$N"
printf '# the two 800-epoch checkpoints of results/ss800\nmembers = [\n  "ss-w-s3-e800.pt",\n  "ss-w-s4-e800.pt",\n]\n' \
  > $L/models/ss-w-e800-x2.toml
bilateral-eval --policy $L/models/ss-w-e800-x2.toml --seed 0 --trials 5 --workers 2 --resume \
  --no-progress --out $L/ensemble
echo "[$(date -u +%T)] evaluated"
