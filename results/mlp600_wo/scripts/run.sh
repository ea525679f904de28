#!/usr/bin/env bash
# results/mlp600_wo (README.md, pre-registered): CNN+MLP w/o, seeds 6 and 7, from scratch to
# 600 epochs with results/table1_fresh600's recipe, through tools/reproduce_table1.py.
#   run.sh train      train (resume from runs/mlp600_wo, or restore resume/ first)
#   run.sh snapshot   copy what an exact resume needs into resume/ (before a session ends)
#   run.sh eval E     E = 300, 600: tail average of epochs E-40..E (bilateral-average),
#                     Table I's 11 x 5 at evaluation seed 0, reach error, failure classes
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
L=results/mlp600_wo; O=runs/mlp600_wo; R=$O/runs; K=$L/resume; M=$L/models
case ${1:-} in
train)
  for s in 6 7; do
    if [ ! -f $R/mlp-wo-s$s/last.pt ] && [ -f $K/mlp-wo-s$s/last.pt ]; then
      mkdir -p $R/mlp-wo-s$s && cp $K/mlp-wo-s$s/* $R/mlp-wo-s$s/
      echo "[$(date -u +%T)] restored mlp-wo-s$s from $K"
    fi
  done
  echo "[$(date -u +%T)] start $(git rev-parse --short HEAD)"
  python tools/reproduce_table1.py --out $O --data runs/table1_flow/data \
    --variants mlp-wo --seeds 6 7 --epochs 600 --train-minutes 0 0 \
    --config results/table1_select/configs/recon_fp32.toml --checkpoint average \
    --parallel 2 --threads 1 --stages train --no-progress
  echo "[$(date -u +%T)] trained";;
snapshot)
  for s in 6 7; do
    [ -f $R/mlp-wo-s$s/last.pt ] || continue
    rm -rf $K/mlp-wo-s$s && mkdir -p $K/mlp-wo-s$s
    cp $R/mlp-wo-s$s/{last.pt,log.csv,train.log} $K/mlp-wo-s$s/
    for E in 300 600; do
      [ -f $M/mlp-wo-s$s-e$E.pt ] && continue
      for e in $(seq $((E - 40)) 10 $E); do
        f=$R/mlp-wo-s$s/epoch_$(printf %04d $e).pt
        [ -f $f ] && cp $f $K/mlp-wo-s$s/
      done
    done
    echo "mlp-wo-s$s: $(tail -n 1 $R/mlp-wo-s$s/log.csv | cut -d, -f1) epochs finished (0-based last)"
  done;;
eval)
  E=${2:?usage: run.sh eval 300|600}
  case $E in 300|600) ;; *) echo "run.sh: E must be 300 or 600, got $E" >&2; exit 2;; esac
  mkdir -p $M; N=$(mktemp -d)
  for s in 6 7; do
    until [ -f $M/mlp-wo-s$s-e$E.pt ] || [ -f $R/mlp-wo-s$s/epoch_$(printf %04d $E).pt ]; do
      sleep 30; done
    [ -f $M/mlp-wo-s$s-e$E.pt ] || bilateral-average --policy $(for e in $(seq $((E - 40)) 10 $E);
      do printf "$R/mlp-wo-s$s/epoch_%04d.pt " $e; done) --out $M/mlp-wo-s$s-e$E.pt
  done
  [ -f $L/object_ratio/prediction_e$E.json ] || {
    echo "run.sh: commit object_ratio/prediction_e$E.json before the rollouts (README.md)" >&2
    exit 2; }
  bilateral-eval --policy $M/mlp-wo-s6-e$E.pt $M/mlp-wo-s7-e$E.pt --seed 0 --trials 5 \
    --workers ${WORKERS:-2} --resume --no-progress --out $L/table1_e$E
  for s in 6 7; do cp -r $L/table1_e$E/rollouts/model$((s - 6)) $N/mlp-wo-s$s-e$E; done
  rm -f $L/failure_classes_e$E.json
  python tools/failure_classes.py $N/* --json $L/failure_classes_e$E.json
  python tools/reach_error.py $N/* --out $L/reach_error/e$E --force
  rm -r "$N"
  echo "[$(date -u +%T)] evaluated $E";;
*) echo "usage: run.sh train | snapshot | eval 300|600" >&2; exit 2;;
esac
