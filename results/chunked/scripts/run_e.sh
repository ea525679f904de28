#!/usr/bin/env bash
# E. The fitted affine skip against the plain head (results/chunked/README.md): cpu preset,
# seed 0, A's data; closed-loop validation at the training positions 0-4 x 4, seed 1000.
set -euo pipefail
PY=.venv/bin
OUT=${OUT:-runs/chunked}
DEMO_DATA=${DEMO_DATA:-runs/demo_data}
export OMP_NUM_THREADS=2 MUJOCO_GL=egl
run="$OUT/models/demo-mlp-w-residual-s0"
if [ ! -f "$run/config.json" ]; then
  printf '[model]\nresidual = true\n' > "$OUT/residual.toml"
  /usr/bin/time -f "demo-mlp-w-residual-s0 train wall %e s" $PY/bilateral-train --family chunked \
    --data "$DEMO_DATA" --preset cpu --config "$OUT/residual.toml" --seed 0 --out "$run" --no-progress
fi
for m in demo-mlp-w-s0 demo-mlp-w-residual-s0; do
  out="$OUT/validation/$m"
  [ -f "$out/success.json" ] || $PY/bilateral-eval --policy "$OUT/models/$m/last.pt" \
    --positions 0 1 2 3 4 --trials 4 --seed 1000 --workers 2 --out "$out" --resume --no-progress
done
echo "E done"
