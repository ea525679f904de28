#!/usr/bin/env bash
# results/table1_l1 (README.md): once both trainings finish, the tail averages (epochs 260-300),
# Table I's 11 x 5 at eval seed 0, the MSE recipe's seeds 0 and 1 re-run at the same seed (their
# rollout arrays are not on disk; they replay exactly, results/ensemble/members.json) for the
# failure counts, the validation at positions 0-4 x 5 (seed 1000), failure classes, logs.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
until grep -q trained runs/table1_l1_train.log 2>/dev/null; do sleep 30; done
echo "[$(date -u +%T)] trained $(git rev-parse --short HEAD)"
R=runs/table1_l1/runs; L=results/table1_l1; mkdir -p $L/models $L/training
for s in 0 1; do
  [ -f $L/models/mlp-w-l1-s$s.pt ] || bilateral-average --run $R/mlp-w-s$s --last 5 --out $L/models/mlp-w-l1-s$s.pt
  d=$L/training/mlp-w-l1-s$s; mkdir -p $d
  cp $R/mlp-w-s$s/{config.json,log.csv,train.log,loss.png,done.json} $d/ 2>/dev/null || cp $R/mlp-w-s$s/{log.csv,train.log,loss.png} $d/
done
bilateral-eval --policy $L/models/mlp-w-l1-s0.pt $L/models/mlp-w-l1-s1.pt \
  --seed 0 --trials 5 --workers 2 --resume --no-progress --out $L/table1
echo "[$(date -u +%T)] Table I evaluated"
bilateral-eval --policy results/table1_recon/models/mlp-w-s0.pt results/table1_recon/models/mlp-w-s1.pt \
  --seed 0 --trials 5 --workers 2 --resume --no-progress --out $L/mse_seed0
echo "[$(date -u +%T)] MSE seeds re-run"
N=$(mktemp -d)
cp -r $L/table1/rollouts/model0 $N/mlp-w-l1-s0; cp -r $L/table1/rollouts/model1 $N/mlp-w-l1-s1
cp -r $L/mse_seed0/rollouts/model0 $N/mlp-w-mse-s0; cp -r $L/mse_seed0/rollouts/model1 $N/mlp-w-mse-s1
rm -f $L/failure_classes.json
python tools/failure_classes.py $N/* --json $L/failure_classes.json
rm -r "$N"
mkdir -p $L/validation
bilateral-select --out $L/validation --workers 2 --resume --no-progress \
  --policy $L/models/mlp-w-l1-s0.pt $L/models/mlp-w-l1-s1.pt | tail -1 > $L/validation/chosen.txt
echo "[$(date -u +%T)] validated"
