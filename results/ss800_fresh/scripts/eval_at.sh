#!/usr/bin/env bash
# results/ss800_fresh (README.md): scripts/eval_at.sh E (300, 600 or 800) waits until both runs
# keep epoch E, writes their tail averages (epochs E-40..E, the recipe's uniform mean of five
# kept weights) to models/ss-w-s{5,6}-eE.pt and evaluates them at Table I's 11 x 5, evaluation
# seed 0, into table1/ (one process beside the trainings; --resume reads back earlier rows),
# then the failure classes and reach error of every row evaluated so far. Used for no choice:
# the trainings go on to 800 epochs whatever it says.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
E=${1:?usage: eval_at.sh 300|600|800}
case $E in 300|600|800) ;; *) echo "eval_at.sh: E must be 300, 600 or 800, got $E" >&2; exit 2;; esac
R=runs/ss800_fresh/runs; L=results/ss800_fresh; mkdir -p $L/models
for s in 5 6; do
  f=$(printf %04d $E)
  until [ -f $L/models/ss-w-s$s-e$E.pt ] || [ -f $R/ss-w-s$s/epoch_$f.pt ]; do sleep 30; done
  [ -f $L/models/ss-w-s$s-e$E.pt ] || bilateral-average --policy \
    $(for e in $(seq $((E - 40)) 10 $E); do printf "$R/ss-w-s$s/epoch_%04d.pt " $e; done) \
    --out $L/models/ss-w-s$s-e$E.pt
done
echo "[$(date -u +%T)] both $E-epoch averages written"
names=(); policies=()
for e in 300 600 800; do
  for s in 5 6; do
    [ -f $L/models/ss-w-s$s-e$e.pt ] || continue
    names+=(ss-w-s$s-e$e); policies+=($L/models/ss-w-s$s-e$e.pt)
  done
done
W=1; [ $E = 800 ] && W=2
bilateral-eval --policy "${policies[@]}" --seed 0 --trials 5 --workers $W --resume \
  --no-progress --out $L/table1
echo "[$(date -u +%T)] $E evaluated"
N=$(mktemp -d)
for i in "${!names[@]}"; do cp -r "$L/table1/rollouts/model$i" "$N/${names[$i]}"; done
python tools/failure_classes.py $N/* --json $L/failure_classes.json
python tools/reach_error.py $N/* --out $L/reach_error/table1 --force
rm -r "$N"
echo "[$(date -u +%T)] analysed $E"
