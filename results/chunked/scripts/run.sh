#!/usr/bin/env bash
# The chunked-transformer study (results/chunked/README.md, registered before any run).
# Resumable: a training with a last.pt of its final epoch and an evaluation with a
# success.json are skipped. Run from the repository root:
#   nohup results/chunked/scripts/run.sh > runs/chunked/run.log 2>&1 &
set -euo pipefail
PY=.venv/bin
OUT=${OUT:-runs/chunked}
DEMO_DATA=${DEMO_DATA:-runs/demo_data}   # make demo's 15 demonstrations (README)
TABLE_DATA=${TABLE_DATA:-runs/h2h/data}  # Table I's 20 + 5 (the recipe's flowing demos)
export OMP_NUM_THREADS=2 MUJOCO_GL=egl
mkdir -p "$OUT"

source results/chunked/scripts/steps.sh  # train, evaluate

# A. demo scale: the cpu preset on make demo's data, training seeds 0 1 2, 11 x 2.
for s in 0 1 2; do
  train "demo-mlp-w-s$s" "$DEMO_DATA" cpu mlp --each-layer-input "$s"
  evaluate "demo-mlp-w-s$s" 2 0
done
# B. Table I scale: the table preset, both encoders, seeds 0 1, 11 x 5 at evaluation seed 0.
for s in 0 1; do
  for enc in mlp ss; do
    name="table-$enc-w-s$s"; encoder=$([ $enc = mlp ] && echo mlp || echo spatial-softmax)
    train "$name" "$TABLE_DATA" table "$encoder" --each-layer-input "$s"
    evaluate "$name" 5 0
  done
done
# C. the image where it enters first (fused into the state token), CNN+MLP, seeds 0 1.
for s in 0 1; do
  train "table-mlp-wo-s$s" "$TABLE_DATA" table mlp --no-each-layer-input "$s"
  evaluate "table-mlp-wo-s$s" 5 0
done
# B'. the second evaluation seed of B's models.
for s in 0 1; do for enc in mlp ss; do evaluate "table-$enc-w-s$s" 5 1; done; done
# B''. a third training seed per encoder, both evaluation seeds.
for enc in mlp ss; do
  name="table-$enc-w-s2"; encoder=$([ $enc = mlp ] && echo mlp || echo spatial-softmax)
  train "$name" "$TABLE_DATA" table "$encoder" --each-layer-input 2
  evaluate "$name" 5 0
  evaluate "$name" 5 1
done
echo "study done"
