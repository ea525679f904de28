#!/usr/bin/env bash
# results/ss600 (README.md): as soon as both runs keep epoch 300, their 300-epoch tail
# averages (epochs 260-300) at Table I's 11 x 5, evaluation seed 0 (one process, beside the
# trainings; a kept file is written whole, then renamed). scripts/eval.sh later evaluates all
# four checkpoints on the same --out with --resume, which reads these rollouts back (same
# checkpoint bytes, same seeds).
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
R=runs/ss600/runs; L=results/ss600; mkdir -p $L/models
for s in 3 4; do
  until [ -f $L/models/ss-w-s$s-e300.pt ] || [ -f $R/ss-w-s$s/epoch_0300.pt ]; do sleep 30; done
  [ -f $L/models/ss-w-s$s-e300.pt ] || bilateral-average \
    --policy $R/ss-w-s$s/epoch_0{260,270,280,290,300}.pt --out $L/models/ss-w-s$s-e300.pt
done
echo "[$(date -u +%T)] both 300-epoch averages written"
bilateral-eval --policy $L/models/ss-w-s3-e300.pt $L/models/ss-w-s4-e300.pt \
  --seed 0 --trials 5 --workers 1 --resume --no-progress --out $L/table1
echo "[$(date -u +%T)] 300 evaluated"
