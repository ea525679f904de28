#!/usr/bin/env bash
# results/wipe_contact (README.md), round 7: position-only and force-input-only seed 0 under
# the recipe (m = 0.1, closed-loop choice), and the recipe's generalisation. Resumable.
# Seeds 0 and 2 of models/ are whole at c0d31fee (git restore --source c0d31fee -- results/wipe_contact/models).
set -euo pipefail
cd "$(dirname "$0")/../../.."
export MUJOCO_GL=egl
RUNS=${RUNS:-runs/wipe_contact}
OUT=${OUT:-results/wipe_contact}
PY=${PY:-.venv/bin/python}
EVAL=(.venv/bin/bilateral-eval --task wipe --resume --no-progress --workers 2 --horizon-scale 1.5)
for s in position-s0 force-input-s0; do
  variants=()
  for e in 0012 0014 0016 0018 0020; do
    v=$RUNS/r7/$s/epoch_$e.pt
    [ -f $v ] || $PY tools/research/policy_variant.py --policy $RUNS/r3-$s/epoch_$e.pt \
      --ensemble-decay 0.1 --out $v
    variants+=($v)
  done
  if [ ! -f $OUT/eval7/$s/success.json ]; then
    chosen=$(.venv/bin/bilateral-select --task wipe --resume --no-progress --workers 2 \
      --horizon-scale 1.5 --trials 2 --out $OUT/val7/$s --policy "${variants[@]}" | tail -1)
    "${EVAL[@]}" --policy $chosen --out $OUT/eval7/$s --trials 5
  fi
done
for s in 0 1 2; do
  policy=$OUT/models/recipe-bilateral-s$s.pt g=$OUT/general7
  [ -f $g/heights/bilateral-s$s/success.json ] || "${EVAL[@]}" --policy $policy \
    --heights -1 5 --trials 5 --out $g/heights/bilateral-s$s
  for k in 500 2000; do
    [ -f $g/k$k/bilateral-s$s/success.json ] || "${EVAL[@]}" --policy $policy --stiffness $k \
      --trials 2 --out $g/k$k/bilateral-s$s
  done
done
