#!/usr/bin/env bash
# results/ss800_fresh (README.md): before a session ends with the trainings unfinished, copy
# each run's last.pt (weights and optimiser: an exact resume), log.csv, train.log and the kept
# weights of the averaging windows not yet averaged (epochs 260-300, 560-600, 760-800) into
# resume/, so the next session resumes on any machine (scripts/train.sh restores them).
set -euo pipefail
cd "$(dirname "$0")/../../.."
R=runs/ss800_fresh/runs; K=results/ss800_fresh/resume; M=results/ss800_fresh/models
for s in 5 6; do
  [ -f $R/ss-w-s$s/last.pt ] || continue
  rm -rf $K/ss-w-s$s && mkdir -p $K/ss-w-s$s
  cp $R/ss-w-s$s/{last.pt,log.csv,train.log} $K/ss-w-s$s/
  for E in 300 600 800; do
    [ -f $M/ss-w-s$s-e$E.pt ] && continue
    for e in $(seq $((E - 40)) 10 $E); do
      f=$R/ss-w-s$s/epoch_$(printf %04d $e).pt
      [ -f $f ] && cp $f $K/ss-w-s$s/
    done
  done
  echo "ss-w-s$s: $(tail -1 $R/ss-w-s$s/log.csv | cut -d, -f1) epochs finished (0-based last)"
done
