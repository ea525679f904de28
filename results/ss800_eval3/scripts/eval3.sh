#!/usr/bin/env bash
# results/ss800_eval3 (README.md, pre-registered): the four 800-epoch spatial-softmax w/ tail
# averages of this CPU (seeds 3-6) and their ensemble at a second evaluation seed, 3, 11 x 5.
# --resume continues a killed evaluation on the same machine.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
L=results/ss800_eval3
names=(ss-w-s3-e800 ss-w-s4-e800 ss-w-s5-e800 ss-w-s6-e800)
P=(results/ss800/models/ss-w-s3-e800.pt results/ss800/models/ss-w-s4-e800.pt
   results/ss800_fresh/models/ss-w-s5-e800.pt results/ss800_fresh/models/ss-w-s6-e800.pt)
W=${WORKERS:-2}
echo "[$(date -u +%T)] start"
bilateral-eval --policy "${P[@]}" --seed 3 --trials 5 --workers $W --resume --no-progress \
  --out $L/table1_eval3
echo "[$(date -u +%T)] four checkpoints evaluated"
bilateral-eval --policy results/ss800_fresh/models/ss-w-e800-x4.toml --seed 3 --trials 5 \
  --workers $W --resume --no-progress --out $L/ensemble_eval3
echo "[$(date -u +%T)] ensemble evaluated"
N=$(mktemp -d)
for i in "${!names[@]}"; do cp -r "$L/table1_eval3/rollouts/model$i" "$N/${names[$i]}"; done
rm -f $L/failure_classes.json  # rewritten (the tool writes only new files)
python tools/research/failure_classes.py $N/* --json $L/failure_classes.json
python tools/research/reach_error.py $N/* --out $L/reach_error/eval3 --force
rm -r "$N"
echo "[$(date -u +%T)] analysed"
