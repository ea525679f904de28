#!/usr/bin/env bash
# B'' and G (the amendment of 06:50 in results/chunked/README.md): after D, CNN+MLP seed 2 at
# the table preset, then spatial softmax at 40 epochs (G), then spatial softmax seed 2.
set -euo pipefail
PY=.venv/bin
OUT=${OUT:-runs/chunked}
TABLE_DATA=${TABLE_DATA:-runs/h2h/data}
export OMP_NUM_THREADS=2 MUJOCO_GL=egl
source results/chunked/scripts/steps.sh
while ! grep -q "lstm demo done" "$OUT/run_lstm.log" 2>/dev/null; do sleep 20; done
train table-mlp-w-s2 "$TABLE_DATA" table mlp --each-layer-input 2
evaluate table-mlp-w-s2 5 0
evaluate table-mlp-w-s2 5 1
name=table-ss-w-e40-s0
if [ ! -f "$OUT/models/$name/config.json" ]; then
  extra=(); [ -f "$OUT/models/$name/last.pt" ] && extra=(--resume)
  /usr/bin/time -f "$name train wall %e s" $PY/bilateral-train --family chunked --data "$TABLE_DATA" \
    --preset table --epochs 40 --encoder spatial-softmax --seed 0 --out "$OUT/models/$name" \
    --no-progress "${extra[@]}"
fi
evaluate "$name" 5 0
evaluate "$name" 5 1
train table-ss-w-s2 "$TABLE_DATA" table spatial-softmax --each-layer-input 2
evaluate table-ss-w-s2 5 0
evaluate table-ss-w-s2 5 1
echo "B'' and G done"
