#!/usr/bin/env bash
# results/ensemble_fresh (README.md): before a session ends, keep what the next session (on
# any machine) needs: each finished seed's tail average in models/ (the evaluated weights)
# and log.csv in logs/; each begun one's last.pt (weights and optimiser), log.csv, train.log
# and kept epochs 260-290 in resume/, which scripts/train.sh restores, so that it resumes
# exactly. Usage: snapshot.sh 12 13 14 15.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate
R=runs/ensemble_fresh/runs; F=results/ensemble_fresh; K=$F/resume
for s in "$@"; do
  run=$R/mlp-w-s$s
  [ -d $run ] || continue
  if [ -f $run/done.json ]; then
    [ -f $run/average.pt ] || bilateral-average --run $run > /dev/null
    cp -n $run/average.pt $F/models/mlp-w-s$s.pt
    cp $run/log.csv $F/logs/mlp-w-s$s.log.csv
    rm -rf $K/mlp-w-s$s
    echo "mlp-w-s$s: finished; models/mlp-w-s$s.pt"
  elif [ -f $run/last.pt ]; then
    mkdir -p $K/mlp-w-s$s
    cp $run/{last.pt,log.csv,train.log} $K/mlp-w-s$s/
    for e in 0260 0270 0280 0290; do [ -f $run/epoch_$e.pt ] && cp $run/epoch_$e.pt $K/mlp-w-s$s/; done
    echo "mlp-w-s$s: $(( $(wc -l < $run/log.csv) - 1 )) epochs kept in $K"
  fi
done
