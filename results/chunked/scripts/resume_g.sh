#!/bin/bash
cd /work/main
export OMP_NUM_THREADS=2 MUJOCO_GL=egl
PY=.venv/bin; OUT=runs/chunked; name=table-ss-w-e40-s0
/usr/bin/time -f "$name train (resumed after epoch 4) wall %e s" $PY/bilateral-train --family chunked --data runs/h2h/data \
  --preset table --epochs 40 --encoder spatial-softmax --seed 0 --out "$OUT/models/$name" --no-progress --resume
for e in 0 1; do
  /usr/bin/time -f "$name eval e$e wall %e s" $PY/bilateral-eval --policy "$OUT/models/$name/last.pt" --trials 5 --seed $e --workers 2 --out "$OUT/eval/$name-e$e" --resume --no-progress
done
echo "G done"
