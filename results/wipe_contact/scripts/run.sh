#!/usr/bin/env bash
# results/wipe_contact (README.md): the registered runs after the operator and the data,
# bilateral seeds first. Resumable: a finished training or evaluation is not run again, a
# training cut short continues from its last.pt.
set -euo pipefail
cd "$(dirname "$0")/../../.."
export MUJOCO_GL=egl
DATA=runs/wipe_contact/data
for s in bilateral-s0 bilateral-s1 bilateral-s2 position-s0 force-input-s0 position-s1 \
         force-input-s1 position-s2 force-input-s2; do
  signals=${s%-s*}; seed=${s##*-s}; run=runs/wipe_contact/$s
  if [ ! -f $run/done ]; then
    resume=(); [ -f $run/last.pt ] && resume=(--resume)
    .venv/bin/bilateral-train --family chunked --encoder mlp --preset table \
      --config results/wipe/configs/$signals.toml --data $DATA --out $run --seed $seed \
      --no-progress "${resume[@]}"
    touch $run/done
  fi
  [ -f results/wipe_contact/eval/$s/success.json ] && continue
  .venv/bin/bilateral-eval --task wipe --resume --no-progress --policy $run/best.pt --horizon-scale 1.5 \
    --out results/wipe_contact/eval/$s --trials 5 --workers 2
done
