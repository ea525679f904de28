#!/usr/bin/env bash
# results/lstm64 (README.md, pre-registered): CNN+MLP w/, seeds 6 and 7, from scratch to 600
# epochs with results/table1_fresh600's recipe and the six LSTM layers 64 wide (not 96).
#   run.sh train      train (resume from runs/noise_x2, or restore resume/ first)
#   run.sh snapshot   copy what an exact resume needs into resume/ (before a session ends)
#   run.sh eval E     E = 300, 600: tail average of epochs E-40..E (bilateral-average),
#                     Table I's 11 x 5 at evaluation seed 0, reach error, failure classes
#   run.sh validate   the 600-epoch averages at positions 0-4 x 5, perturbation seed 1000
#                     (bilateral-select; the adoption rule reads this, not Table I)
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
L=results/lstm64; O=runs/lstm64; R=$O/runs; K=$L/resume; M=$L/models; V=mlp-w
case ${1:-} in
train)
  for s in 6 7; do
    if [ ! -f $R/$V-s$s/last.pt ] && [ -f $K/$V-s$s/last.pt ]; then
      mkdir -p $R/$V-s$s && cp $K/$V-s$s/* $R/$V-s$s/
      echo "[$(date -u +%T)] restored $V-s$s from $K"
    fi
  done
  echo "[$(date -u +%T)] start $(git rev-parse --short HEAD)"
  python tools/research/reproduce_table1.py --out $O --data runs/table1_flow/data \
    --variants $V --seeds 6 7 --epochs 600 --train-minutes 0 0 \
    --config $L/configs/lstm64.toml --checkpoint average \
    --parallel 2 --threads 1 --stages train --no-progress
  echo "[$(date -u +%T)] trained";;
snapshot)
  for s in 6 7; do
    [ -f $R/$V-s$s/last.pt ] || continue
    rm -rf $K/$V-s$s && mkdir -p $K/$V-s$s
    cp $R/$V-s$s/{last.pt,log.csv,train.log} $K/$V-s$s/
    for E in 300 600; do
      [ -f $M/$V-s$s-e$E.pt ] && continue
      for e in $(seq $((E - 40)) 10 $E); do
        f=$R/$V-s$s/epoch_$(printf %04d $e).pt
        [ -f $f ] && cp $f $K/$V-s$s/
      done
    done
    echo "$V-s$s: $(tail -n 1 $R/$V-s$s/log.csv | cut -d, -f1) epochs finished (0-based last)"
  done;;
eval)
  E=${2:?usage: run.sh eval 300|600}
  case $E in 300|600) ;; *) echo "run.sh: E must be 300 or 600, got $E" >&2; exit 2;; esac
  mkdir -p $M; N=$(mktemp -d)
  for s in 6 7; do
    until [ -f $M/$V-s$s-e$E.pt ] || [ -f $R/$V-s$s/epoch_$(printf %04d $E).pt ]; do
      sleep 30; done
    [ -f $M/$V-s$s-e$E.pt ] || bilateral-average --policy $(for e in $(seq $((E - 40)) 10 $E);
      do printf "$R/$V-s$s/epoch_%04d.pt " $e; done) --out $M/$V-s$s-e$E.pt
  done
  [ -f $L/object_ratio/prediction_e$E.json ] || {
    echo "run.sh: commit object_ratio/prediction_e$E.json before the rollouts (README.md)" >&2
    exit 2; }
  bilateral-eval --policy $M/$V-s6-e$E.pt $M/$V-s7-e$E.pt --seed 0 --trials 5 \
    --workers ${WORKERS:-2} --resume --no-progress --out $L/table1_e$E
  for s in 6 7; do cp -r $L/table1_e$E/rollouts/model$((s - 6)) $N/$V-s$s-e$E; done
  rm -f $L/failure_classes_e$E.json
  python tools/research/failure_classes.py $N/* --json $L/failure_classes_e$E.json
  python tools/research/reach_error.py $N/* --out $L/reach_error/e$E --force
  rm -r "$N"
  echo "[$(date -u +%T)] evaluated $E";;
validate)
  for s in 6 7; do
    [ -f $M/$V-s$s-e600.pt ] || { echo "run.sh: $M/$V-s$s-e600.pt missing (run.sh eval 600)" >&2; exit 2; }
  done
  mkdir -p $L/validation
  bilateral-select --out $L/validation --workers ${WORKERS:-2} --resume --no-progress \
    --policy $M/$V-s6-e600.pt $M/$V-s7-e600.pt | tail -1 > $L/validation/chosen.txt
  echo "[$(date -u +%T)] validated";;
*) echo "usage: run.sh train | snapshot | eval 300|600 | validate" >&2; exit 2;;
esac
