#!/usr/bin/env bash
# results/ss800 (README.md): before a session ends with the trainings unfinished, copy each
# run's last.pt (weights and optimiser), log.csv, train.log and the kept weights of
# the averaging window into results/ss800/resume/, so that the next session resumes exactly on
# any machine (scripts/train.sh restores them).
set -euo pipefail
cd "$(dirname "$0")/../../.."
R=runs/ss800/runs; K=results/ss800/resume
for s in 3 4; do
  [ -f $R/ss-w-s$s/last.pt ] || continue
  mkdir -p $K/ss-w-s$s
  cp $R/ss-w-s$s/{last.pt,log.csv,train.log} $K/ss-w-s$s/
  for e in 0760 0770 0780 0790; do
    [ -f $R/ss-w-s$s/epoch_$e.pt ] && cp $R/ss-w-s$s/epoch_$e.pt $K/ss-w-s$s/
  done
  echo "ss-w-s$s: $(tail -1 $R/ss-w-s$s/log.csv | cut -d, -f1) epochs finished (0-based last)"
done
