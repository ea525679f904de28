#!/usr/bin/env bash
# results/ss800_fresh (README.md): scripts/eval_at.sh E (300, 600 or 800) waits until both runs
# keep epoch E, writes their tail averages (epochs E-40..E, the recipe's uniform mean of five
# kept weights) to models/ss-w-s{5,6}-eE.pt and evaluates them at Table I's 11 x 5, evaluation
# seed 0, into table1_eE/ (table1/ for 300; one process beside the trainings, two at 800;
# --resume continues a killed evaluation), then their failure classes and reach error. Used for no choice:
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
# Each length alone, in its own table (since session 28): --resume reads a rollout back only
# where its trajectory (.npz, not committed) is on disk, so one table over all lengths would
# re-run, on another machine, rows already evaluated and reported, and float rounding differs
# between machines (rerun_e300_s28/). 300: table1/, failure_classes.json, reach_error/table1
# (session 27); 600, 800: table1_eE/, failure_classes_eE.json, reach_error/eE.
T=table1; F=failure_classes; X=table1
[ $E = 300 ] || { T=table1_e$E; F=failure_classes_e$E; X=e$E; }
names=(ss-w-s5-e$E ss-w-s6-e$E); policies=($L/models/ss-w-s5-e$E.pt $L/models/ss-w-s6-e$E.pt)
W=1; [ $E = 800 ] && W=2
bilateral-eval --policy "${policies[@]}" --seed 0 --trials 5 --workers $W --resume \
  --no-progress --out $L/$T
echo "[$(date -u +%T)] $E evaluated"
N=$(mktemp -d)
for i in "${!names[@]}"; do cp -r "$L/$T/rollouts/model$i" "$N/${names[$i]}"; done
rm -f $L/$F.json  # rewritten (the tool writes only new files)
python tools/research/failure_classes.py $N/* --json $L/$F.json
python tools/research/reach_error.py $N/* --out $L/reach_error/$X --force
rm -r "$N"
echo "[$(date -u +%T)] analysed $E"
