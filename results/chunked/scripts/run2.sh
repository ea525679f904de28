#!/usr/bin/env bash
# After E and F (results/chunked/README.md): A' and B, C, B' with the noise after
# normalisation (the chunked default since), then "study done" (which starts D), then B''.
set -euo pipefail
PY=.venv/bin
OUT=${OUT:-runs/chunked}
DEMO_DATA=${DEMO_DATA:-runs/demo_data}
TABLE_DATA=${TABLE_DATA:-runs/h2h/data}
export OMP_NUM_THREADS=2 MUJOCO_GL=egl
source results/chunked/scripts/steps.sh
for s in 0 1 2; do
  train "demo-norm-mlp-w-s$s" "$DEMO_DATA" cpu mlp --each-layer-input "$s"
  evaluate "demo-norm-mlp-w-s$s" 2 0
done
for s in 0 1; do
  for enc in mlp ss; do
    name="table-$enc-w-s$s"; encoder=$([ $enc = mlp ] && echo mlp || echo spatial-softmax)
    train "$name" "$TABLE_DATA" table "$encoder" --each-layer-input "$s"
    evaluate "$name" 5 0
  done
done
for s in 0 1; do
  train "table-mlp-wo-s$s" "$TABLE_DATA" table mlp --no-each-layer-input "$s"
  evaluate "table-mlp-wo-s$s" 5 0
done
for s in 0 1; do for enc in mlp ss; do evaluate "table-$enc-w-s$s" 5 1; done; done
echo "study done"
while ! grep -q "lstm demo done" "$OUT/run_lstm.log" 2>/dev/null; do sleep 30; done
for enc in mlp ss; do
  name="table-$enc-w-s2"; encoder=$([ $enc = mlp ] && echo mlp || echo spatial-softmax)
  train "$name" "$TABLE_DATA" table "$encoder" --each-layer-input 2
  evaluate "$name" 5 0
  evaluate "$name" 5 1
done
echo "B'' done"
