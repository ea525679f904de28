#!/usr/bin/env bash
# results/table1_select, question 5 (README.md): within each of CNN+MLP w/ seeds 4 and 5, the
# tail average and the kept checkpoints of epochs 210-300 validated at positions 0-4 x 5, seed
# 1000; the chosen one evaluated at Table I's 11 x 5, eval seed 0 (unless it is the average,
# whose row is already in ../success.json).
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
for s in 4 5; do
  R=results/table1_select/runs/mlp-w-s$s; O=results/table1_select/checkpoints/mlp-w-s$s
  mkdir -p $O
  bilateral-select --out $O --workers 2 --resume --no-progress --policy $R/average.pt \
    $R/epoch_0210.pt $R/epoch_0220.pt $R/epoch_0230.pt $R/epoch_0240.pt $R/epoch_0250.pt \
    $R/epoch_0260.pt $R/epoch_0270.pt $R/epoch_0280.pt $R/epoch_0290.pt $R/epoch_0300.pt \
    | tail -1 > $O/chosen.txt
  chosen=$(cat $O/chosen.txt)
  echo "[$(date -u +%T)] mlp-w-s$s: chose $chosen"
  if [ "$(basename $chosen)" != "average.pt" ]; then
    bilateral-eval --policy $chosen --seed 0 --trials 5 --workers 2 --resume --no-progress \
      --out $O/table1
  fi
done
echo "[$(date -u +%T)] done"
