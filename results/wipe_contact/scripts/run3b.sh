#!/usr/bin/env bash
# results/wipe_contact (README.md), after round 4 stopped: round 3's third bilateral seed
# (readings A and B) and its position-only and force-input-only seed 0 (reading A). Resumable.
set -euo pipefail
cd "$(dirname "$0")/../../.."
export MUJOCO_GL=egl
RUNS=${RUNS:-runs/wipe_contact}
OUT=${OUT:-results/wipe_contact}
DATA=$RUNS/data11
EVAL=(.venv/bin/bilateral-eval --task wipe --resume --no-progress --workers 2 --horizon-scale 1.5)
train() {  # NAME
  local s=$1; local signals=${s%-s*} seed=${s##*-s}; local run=$RUNS/r3-$s
  if [ ! -f $run/done ]; then
    local resume=(); [ -f $run/last.pt ] && resume=(--resume)
    [ -f $run/last.pt ] || rm -rf $run
    .venv/bin/bilateral-train --family chunked --encoder mlp --preset table \
      --config results/wipe_contact/configs/$signals.toml --data $DATA --out $run \
      --seed $seed --no-progress "${resume[@]}"
    touch $run/done
  fi
  [ -f $OUT/eval3/$s/success.json ] || "${EVAL[@]}" --policy $run/best.pt --out $OUT/eval3/$s \
    --trials 5
}
for s in bilateral-s2 position-s0 force-input-s0; do train $s; done
s=bilateral-s2
if [ ! -f $OUT/eval3c/$s/success.json ]; then
  chosen=$(.venv/bin/bilateral-select --task wipe --resume --no-progress --workers 2 \
    --horizon-scale 1.5 --trials 2 --out $OUT/val3/$s \
    --policy $RUNS/r3-$s/epoch_{0012,0014,0016,0018,0020}.pt | tail -1)
  "${EVAL[@]}" --policy $chosen --out $OUT/eval3c/$s --trials 5
fi
