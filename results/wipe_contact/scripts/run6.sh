#!/usr/bin/env bash
# results/wipe_contact (README.md), round 6: the recipe's checkpoints with m = +0.1, chosen
# at the validation seeds, then evaluated. Resumable.
set -euo pipefail
cd "$(dirname "$0")/../../.."
export MUJOCO_GL=egl
RUNS=${RUNS:-runs/wipe_contact}
OUT=${OUT:-results/wipe_contact}
PY=${PY:-.venv/bin/python}
EVAL=(.venv/bin/bilateral-eval --task wipe --resume --no-progress --workers 2 --horizon-scale 1.5)
for s in 0 1 2; do
  for m in 0.1; do
    v=$RUNS/r6/bilateral-s$s-m$m.pt
    [ -f $v ] || $PY tools/research/policy_variant.py --policy $OUT/models/r3-bilateral-s$s.pt \
      --ensemble-decay $m --out $v
    [ -f $OUT/val6/bilateral-s$s/m$m/success.json ] || "${EVAL[@]}" --policy $v --seed 1 \
      --trials 2 --out $OUT/val6/bilateral-s$s/m$m
  done
done
$PY results/wipe_contact/scripts/choose6.py
m=$($PY -c "import json; print(json.load(open('$OUT/val6/choice.json'))['chosen_m'])")
if [ "$m" != "0.01" ]; then
  for s in 0 1 2; do
    [ -f $OUT/eval6/bilateral-s$s/success.json ] || "${EVAL[@]}" \
      --policy $RUNS/r6/bilateral-s$s-m$m.pt --trials 5 --out $OUT/eval6/bilateral-s$s
  done
fi
