#!/usr/bin/env bash
# results/mlp64_eval3 (README.md, pre-registered): the recipe's four 64-wide 600-epoch CNN+MLP
# w/ tail averages (seeds 6, 7, 16, 17) and their ensemble at a second evaluation seed, 3, 11 x 5.
# --resume continues a killed evaluation on the same machine.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
L=results/mlp64_eval3
names=(mlp-w-s6-e600 mlp-w-s7-e600 mlp-w-s16-e600 mlp-w-s17-e600)
P=(results/lstm64/models/mlp-w-s6-e600.pt results/lstm64/models/mlp-w-s7-e600.pt
   results/lstm64_fresh/models/mlp-w-s16-e600.pt results/lstm64_fresh/models/mlp-w-s17-e600.pt)
W=${WORKERS:-2}
echo "[$(date -u +%T)] start"
bilateral-eval --policy "${P[@]}" --seed 3 --trials 5 --workers $W --resume --no-progress \
  --out $L/table1_eval3
echo "[$(date -u +%T)] four checkpoints evaluated"
bilateral-eval --policy results/lstm64_fresh/ensemble/mlp-w-e600-w64-x4.toml --seed 3 --trials 5 \
  --workers $W --resume --no-progress --out $L/ensemble_eval3
echo "[$(date -u +%T)] ensemble evaluated"
N=$(mktemp -d)
for i in "${!names[@]}"; do cp -r "$L/table1_eval3/rollouts/model$i" "$N/${names[$i]}"; done
rm -f $L/failure_classes.json  # rewritten (the tool writes only new files)
python tools/research/failure_classes.py $N/* --json $L/failure_classes.json
python tools/research/reach_error.py $N/* --out $L/reach_error/eval3 --force
rm -r "$N"
echo "[$(date -u +%T)] analysed"
