#!/usr/bin/env bash
# results/table1_long: failure classes and reach error of the Table I rollouts (eval seed 0),
# on copies named after the checkpoints (bilateral-eval names its folders model0..model3 in
# the order of --policy in scripts/eval.sh).
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
L=results/table1_long; N=$(mktemp -d)
names=(mlp-w-s4-e600 mlp-w-s5-e600 mlp-w-s4-e450 mlp-w-s5-e450)
for i in 0 1 2 3; do cp -r "$L/table1/rollouts/model$i" "$N/${names[$i]}"; done
rm -f $L/failure_classes.json
python tools/failure_classes.py $N/* --json $L/failure_classes.json
rm -rf $L/reach_error
python tools/reach_error.py $N/mlp-w-s4-e600 $N/mlp-w-s5-e600 $N/mlp-w-s4-e450 \
  $N/mlp-w-s5-e450 --out $L/reach_error/table1
rm -r "$N"
