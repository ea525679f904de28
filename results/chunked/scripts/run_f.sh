#!/usr/bin/env bash
# F. Input noise after normalisation, plain head and skip (results/chunked/README.md); the
# same validation as E (0-4 x 4, seed 1000). Waits for E.
set -euo pipefail
PY=.venv/bin
OUT=${OUT:-runs/chunked}
DEMO_DATA=${DEMO_DATA:-runs/demo_data}
export OMP_NUM_THREADS=2 MUJOCO_GL=egl
while ! grep -q "E done" "$OUT/run_e.log" 2>/dev/null; do sleep 10; done
printf '[train]\ninput_noise_space = "normalised"\n' > "$OUT/noise.toml"
printf '[model]\nresidual = true\n[train]\ninput_noise_space = "normalised"\n' > "$OUT/noise_residual.toml"
for arm in noise noise_residual; do
  m="demo-mlp-w-$arm-s0"; run="$OUT/models/$m"
  [ -f "$run/config.json" ] || /usr/bin/time -f "$m train wall %e s" $PY/bilateral-train \
    --family chunked --data "$DEMO_DATA" --preset cpu --config "$OUT/$arm.toml" --seed 0 \
    --out "$run" --no-progress
  out="$OUT/validation/$m"
  [ -f "$out/success.json" ] || $PY/bilateral-eval --policy "$run/last.pt" \
    --positions 0 1 2 3 4 --trials 4 --seed 1000 --workers 2 --out "$out" --resume --no-progress
done
echo "F done"
