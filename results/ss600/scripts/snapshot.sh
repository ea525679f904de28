#!/usr/bin/env bash
# results/ss600 (README.md): before a session ends, copy each run's last.pt (weights and
# optimiser), log.csv and train.log into results/ss600/resume/ so that the next session, on
# any machine, resumes exactly (scripts/train.sh restores them). Also writes the 300-epoch
# tail average into models/ once epoch 300 is kept.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate
R=runs/ss600/runs; K=results/ss600/resume; M=results/ss600/models
for s in 3 4; do
  [ -f $R/ss-w-s$s/last.pt ] || continue
  mkdir -p $K/ss-w-s$s $M
  cp $R/ss-w-s$s/{last.pt,log.csv,train.log} $K/ss-w-s$s/
  # Kept weights inside an averaging window that a session boundary splits (a fresh machine
  # would lose the earlier ones); not needed once the window's average is written.
  for e in 0260 0270 0280 0290 0560 0570 0580 0590; do
    f=$R/ss-w-s$s/epoch_$e.pt
    if [ -f $f ] && { [ $e -ge 0560 ] || [ ! -f $M/ss-w-s$s-e300.pt ]; }; then cp $f $K/ss-w-s$s/; fi
  done
  if [ -f $R/ss-w-s$s/epoch_0300.pt ] && [ ! -f $M/ss-w-s$s-e300.pt ]; then
    bilateral-average --policy $R/ss-w-s$s/epoch_0{260,270,280,290,300}.pt \
      --out $M/ss-w-s$s-e300.pt
  fi
  echo "ss-w-s$s: $(tail -1 $R/ss-w-s$s/log.csv | cut -d, -f1) epochs finished (0-based last)"
done
