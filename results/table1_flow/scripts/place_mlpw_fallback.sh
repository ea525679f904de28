#!/usr/bin/env bash
# Fallback of results/table1_flow/README.md: the two tail-average mlp-w models of
# results/tail_average (trained on results/flow/data, MuJoCo 4.0.1) as pruned runs.
set -euo pipefail
cd /work/main
for s in 0 1; do
  dst=runs/table1_flow/runs/mlp-w-s$s
  [ -e "$dst" ] && { echo "$dst exists"; exit 1; }
  mkdir -p "$dst"
  cp results/tail_average/training/flowing-s$s/{config.json,done.json,log.csv,loss.png} "$dst"/
  cp results/tail_average/eval/models/flowing-s$s-average.pt "$dst"/average.pt
  echo "results/tail_average (training/flowing-s$s, eval/models/flowing-s$s-average.pt): trained on results/flow/data under MuJoCo 4.0.1" > "$dst"/REUSED_FROM.txt
done
