#!/usr/bin/env bash
# results/wipe_contact (README.md), after bilateral seeds 0-2 of round 1: position-only and
# force-input-only seed 0, the generalisation cases, round 2 (40 epochs), the other seeds.
# Resumable as run.sh.
set -euo pipefail
cd "$(dirname "$0")/../../.."
export MUJOCO_GL=egl
DATA=runs/wipe_contact/data
train_eval() {  # NAME EPOCHS EVAL_DIR
  local s=$1 epochs=$2 evals=$3; local signals=${s%-s*} seed=${s##*-s}
  local run=runs/wipe_contact/$s; [ "$epochs" != 20 ] && run=runs/wipe_contact/e$epochs-$s
  if [ ! -f $run/done ]; then
    local resume=(); [ -f $run/last.pt ] && resume=(--resume)
    [ -f $run/last.pt ] || rm -rf $run  # a run stopped before its first checkpoint
    .venv/bin/bilateral-train --family chunked --encoder mlp --preset table --epochs $epochs \
      --config results/wipe/configs/$signals.toml --data $DATA --out $run --seed $seed \
      --no-progress "${resume[@]}"
    touch $run/done
  fi
  [ -f results/wipe_contact/$evals/$s/success.json ] && return 0
  .venv/bin/bilateral-eval --task wipe --resume --no-progress --policy $run/best.pt --horizon-scale 1.5 \
    --out results/wipe_contact/$evals/$s --trials 5 --workers 2
}
general() {  # NAME
  local s=$1 policy=runs/wipe_contact/$1/best.pt out=results/wipe_contact/general
  [ -f $out/heights/$s/success.json ] || .venv/bin/bilateral-eval --task wipe --resume --no-progress \
    --policy $policy --horizon-scale 1.5 --heights -1 5 --trials 5 --out $out/heights/$s
  for k in 500 2000; do
    [ -f $out/k$k/$s/success.json ] || .venv/bin/bilateral-eval --task wipe --resume --no-progress \
      --policy $policy --horizon-scale 1.5 --stiffness $k --trials 2 --out $out/k$k/$s
  done
}
train_eval position-s0 20 eval
train_eval force-input-s0 20 eval
for s in bilateral-s0 bilateral-s1 bilateral-s2; do general $s; done
for s in bilateral-s0 bilateral-s1 bilateral-s2; do train_eval $s 40 eval2; done
for s in position-s1 force-input-s1 position-s2 force-input-s2; do train_eval $s 20 eval; done
