#!/usr/bin/env bash
# results/ss600 (README.md): once both trainings reach 600 epochs, the 600-epoch tail averages
# (epochs 560-600), Table I's 11 x 5 at evaluation seed 0 for all four checkpoints in one table
# (the rollouts of scripts/eval300.sh are read back), the reach error, the ensemble of the two
# 600-epoch checkpoints (descriptive) and copies of the training logs.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
R=runs/ss600/runs; L=results/ss600; mkdir -p $L/models $L/training
for s in 3 4; do
  [ -f $R/ss-w-s$s/done.json ] || { echo "ss-w-s$s has not finished 600 epochs"; exit 2; }
  [ -f $L/models/ss-w-s$s-e600.pt ] || bilateral-average --run $R/ss-w-s$s --last 5 \
    --out $L/models/ss-w-s$s-e600.pt
  d=$L/training/ss-w-s$s; mkdir -p $d
  cp $R/ss-w-s$s/{config.json,log.csv,train.log,loss.png,done.json} $d/
done
bilateral-eval --policy $L/models/ss-w-s3-e300.pt $L/models/ss-w-s4-e300.pt \
  $L/models/ss-w-s3-e600.pt $L/models/ss-w-s4-e600.pt \
  --seed 0 --trials 5 --workers 2 --resume --no-progress --out $L/table1
echo "[$(date -u +%T)] Table I evaluated"
N=$(mktemp -d); names=(ss-w-s3-e300 ss-w-s4-e300 ss-w-s3-e600 ss-w-s4-e600)
for i in 0 1 2 3; do cp -r "$L/table1/rollouts/model$i" "$N/${names[$i]}"; done
python tools/failure_classes.py $N/* --json $L/failure_classes.json
python tools/reach_error.py $N/* --out $L/reach_error/table1 --force
rm -r "$N"
printf '# the two 600-epoch checkpoints of results/ss600\nmembers = [\n  "ss-w-s3-e600.pt",\n  "ss-w-s4-e600.pt",\n]\n' \
  > $L/models/ss-w-e600-x2.toml
bilateral-eval --policy $L/models/ss-w-e600-x2.toml --seed 0 --trials 5 --workers 2 --resume \
  --no-progress --out $L/ensemble
echo "[$(date -u +%T)] evaluated"
