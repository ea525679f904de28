#!/usr/bin/env bash
# results/wipe_contact (README.md), round 4: parked demonstrations at the 11 evaluated heights,
# the closed-loop choice of checkpoint for the bilateral policies. `run4.sh data` stops after
# the data. Resumable as run.sh. RUNS and OUT may point the
# scratch runs and the results elsewhere (a second checkout running this one's code).
set -euo pipefail
cd "$(dirname "$0")/../../.."
export MUJOCO_GL=egl
RUNS=${RUNS:-runs/wipe_contact}
OUT=${OUT:-results/wipe_contact}
DATA=$RUNS/data11p
# Run as registered with tools/wipe.py (validation in val4/*/eNNNN, the choice in chosen.json);
# tools/wipe.py is now bilateral-eval / bilateral-select --task wipe (the same rule on epochs
# given oldest first), which lay the validation out as val4/*/epoch_NNNN and selection.json.
EVAL=(.venv/bin/bilateral-eval --task wipe --resume --no-progress --workers 2 --horizon-scale 1.5)
if [ ! -f $DATA/done ]; then
  rm -rf $DATA
  .venv/bin/bilateral-collect --task wipe --out $DATA --heights -0.5 0 0.5 1 1.5 2 2.5 3 3.5 4 4.5 \
    --per-height 5 --val-per-height 1 --seed 0 --rest-s 3 --park-rise-cm 4 --no-progress
  touch $DATA/done
fi
[ "${1:-}" = data ] && exit 0
reading_a() {  # NAME: train, evaluate best.pt
  local s=$1; local signals=${s%-s*} seed=${s##*-s}; local run=$RUNS/r4-$s
  if [ ! -f $run/done ]; then
    local resume=(); [ -f $run/last.pt ] && resume=(--resume)
    [ -f $run/last.pt ] || rm -rf $run
    .venv/bin/bilateral-train --family chunked --encoder mlp --preset table \
      --config results/wipe_contact/configs/$signals.toml --data $DATA --out $run \
      --seed $seed --no-progress "${resume[@]}"
    touch $run/done
  fi
  [ -f $OUT/eval4/$s/success.json ] || "${EVAL[@]}" --policy $run/best.pt --out $OUT/eval4/$s \
    --trials 5
}
reading_b() {  # NAME: validate the kept epochs, choose, evaluate the choice
  local s=$1; local run=$RUNS/r4-$s
  [ -f $OUT/eval4c/$s/success.json ] && return 0
  local chosen
  chosen=$(.venv/bin/bilateral-select --task wipe --resume --no-progress --workers 2 \
    --horizon-scale 1.5 --trials 2 --out $OUT/val4/$s \
    --policy $run/epoch_{0012,0014,0016,0018,0020}.pt | tail -1)
  [ -f $OUT/eval4c/$s/success.json ] || "${EVAL[@]}" --policy $chosen --out $OUT/eval4c/$s \
    --trials 5
}
# Order (changed before any run of round 4, for the session's time): reading A of the three
# bilateral seeds and of the seed-0 contrast first, then reading B, then the other seeds.
for s in bilateral-s0 bilateral-s1 bilateral-s2 position-s0 force-input-s0; do reading_a $s; done
for s in bilateral-s0 bilateral-s1 bilateral-s2; do reading_b $s; done
for s in position-s1 force-input-s1 position-s2 force-input-s2; do reading_a $s; done
