#!/usr/bin/env bash
# D. The demo's LSTM over the same three training seeds as A (results/chunked/README.md):
# the cpu preset, 150 epochs, the best-validation checkpoint, 11 x 2 at evaluation seed 0,
# exactly as make demo trains and evaluates it. Waits for scripts/run.sh to finish first.
set -euo pipefail
PY=.venv/bin
OUT=${OUT:-runs/chunked}
DEMO_DATA=${DEMO_DATA:-runs/demo_data}
export OMP_NUM_THREADS=2 MUJOCO_GL=egl
while ! grep -q "study done" "$OUT/run.log" 2>/dev/null; do sleep 30; done
for s in 0 1 2; do
  run="$OUT/models/demo-lstm-mlp-w-s$s"
  if [ ! -f "$run/config.json" ]; then
    extra=(); [ -f "$run/last.pt" ] && extra=(--resume)
    /usr/bin/time -f "demo-lstm-mlp-w-s$s train wall %e s" $PY/bilateral-train --data "$DEMO_DATA" \
      --preset cpu --epochs 150 --encoder mlp --each-layer-input --seed "$s" --out "$run" \
      --no-progress "${extra[@]}"
  fi
  out="$OUT/eval/demo-lstm-mlp-w-s$s-e0"
  if [ ! -f "$out/success.json" ]; then
    /usr/bin/time -f "demo-lstm-mlp-w-s$s eval e0 wall %e s" $PY/bilateral-eval \
      --policy "$run/best.pt" --trials 2 --seed 0 --workers 2 --out "$out" --resume --no-progress
  fi
done
echo "lstm demo done"
