#!/usr/bin/env bash
# results/wipe, horizon check (README.md): the 12 checkpoints at 1.5 x the padded length,
# bilateral first. Resumable: a finished rollout is not run again.
set -euo pipefail
cd "$(dirname "$0")/../../.."
export MUJOCO_GL=egl
for s in bilateral-s0 bilateral-s1 reactive-bilateral-s0 reactive-bilateral-s1 \
         position-s0 position-s1 reactive-position-s0 reactive-position-s1 \
         force-input-s0 force-input-s1 reactive-force-input-s0 reactive-force-input-s1; do
  [ -f results/wipe/eval_long/$s/success.json ] && continue
  .venv/bin/bilateral-eval --task wipe --resume --no-progress --policy runs/wipe/$s/best.pt --horizon-scale 1.5 \
    --out results/wipe/eval_long/$s --trials 5 --workers 2
done
