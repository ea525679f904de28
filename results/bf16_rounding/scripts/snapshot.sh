#!/usr/bin/env bash
# results/bf16_rounding (README.md): before a session ends with the trainings unfinished, copy
# each run's last.pt (weights and optimiser), log.csv, train.log and the kept
# weights of the averaging window into resume/, so the next session resumes exactly on any
# machine (scripts/train.sh restores them).
set -euo pipefail
cd "$(dirname "$0")/../../.."
R=runs/bf16_rounding/runs; K=results/bf16_rounding/resume
for s in 3 4; do
  [ -f $R/ss-w-s$s/last.pt ] || continue
  mkdir -p $K/ss-w-s$s
  cp $R/ss-w-s$s/{last.pt,log.csv,train.log} $K/ss-w-s$s/
  for e in 0260 0270 0280 0290; do
    [ -f $R/ss-w-s$s/epoch_$e.pt ] && cp $R/ss-w-s$s/epoch_$e.pt $K/ss-w-s$s/
  done
  echo "ss-w-s$s: $(tail -1 $R/ss-w-s$s/log.csv | cut -d, -f1) epochs finished (0-based last)"
done
