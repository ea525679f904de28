#!/usr/bin/env bash
# results/lstm64_fresh (README.md, pre-registered): CNN+MLP w/ of the recipe as committed
# (--recipe recon_800: 64-wide LSTM, 600 epochs), fresh training seeds 16 and 17.
#   run.sh train      train (restores resume/ first when a run has no last.pt)
#   run.sh snapshot   copy what an exact resume needs into resume/ (before a session ends)
#   run.sh eval       the recipe's tail average (epochs 560-600, bilateral-average), Table I's
#                     11 x 5 at evaluation seed 0, reach error, failure classes
#   run.sh validate   the averages at positions 0-4 x 5, perturbation seed 1000 (bilateral-select)
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
L=results/lstm64_fresh; O=runs/lstm64_fresh; R=$O/runs; K=$L/resume; M=$L/models; V=mlp-w
S1=16; S2=17; E=600
case ${1:-} in
train)
  for s in $S1 $S2; do
    if [ ! -f $R/$V-s$s/last.pt ] && [ -f $K/$V-s$s/last.pt ]; then
      mkdir -p $R/$V-s$s && cp $K/$V-s$s/* $R/$V-s$s/
      echo "[$(date -u +%T)] restored $V-s$s from $K"
    fi
  done
  echo "[$(date -u +%T)] start $(git rev-parse --short HEAD)"
  python tools/research/reproduce_table1.py --out $O --data runs/table1_flow/data --recipe recon_800 \
    --variants $V --seeds $S1 $S2 --parallel 2 --threads 1 --stages train --no-progress
  echo "[$(date -u +%T)] trained";;
snapshot)
  for s in $S1 $S2; do
    [ -f $R/$V-s$s/last.pt ] || continue
    rm -rf $K/$V-s$s && mkdir -p $K/$V-s$s
    cp $R/$V-s$s/{last.pt,log.csv,train.log} $K/$V-s$s/
    for e in $(seq $((E - 40)) 10 $E); do
      f=$R/$V-s$s/epoch_$(printf %04d $e).pt
      [ -f $f ] && cp $f $K/$V-s$s/
    done
    echo "$V-s$s: $(tail -n 1 $R/$V-s$s/log.csv | cut -d, -f1) epochs finished (0-based last)"
  done;;
average)
  mkdir -p $M
  for s in $S1 $S2; do
    [ -f $M/$V-s$s-e$E.pt ] && continue
    bilateral-average --policy $(for e in $(seq $((E - 40)) 10 $E);
      do printf "$R/$V-s$s/epoch_%04d.pt " $e; done) --out $M/$V-s$s-e$E.pt
  done
  mkdir -p $L/object_ratio
  [ -f $L/object_ratio/prediction_e$E.json ] || python tools/research/image_reliance.py \
    --data runs/table1_flow/data --policy $M/$V-s$S1-e$E.pt $M/$V-s$S2-e$E.pt \
    --json $L/object_ratio/prediction_e$E.json
  echo "[$(date -u +%T)] averaged; commit models/ and object_ratio/ before run.sh eval";;
eval)
  for s in $S1 $S2; do
    [ -f $M/$V-s$s-e$E.pt ] || { echo "run.sh: $M/$V-s$s-e$E.pt missing (run.sh average)" >&2; exit 2; }
  done
  git ls-files --error-unmatch $L/object_ratio/prediction_e$E.json > /dev/null 2>&1 || {
    echo "run.sh: commit object_ratio/prediction_e$E.json before the rollouts (README.md)" >&2
    exit 2; }
  N=$(mktemp -d)
  bilateral-eval --policy $M/$V-s$S1-e$E.pt $M/$V-s$S2-e$E.pt --seed 0 --trials 5 \
    --workers ${WORKERS:-2} --resume --no-progress --out $L/table1_e$E
  cp -r $L/table1_e$E/rollouts/model0 $N/$V-s$S1-e$E
  cp -r $L/table1_e$E/rollouts/model1 $N/$V-s$S2-e$E
  rm -f $L/failure_classes_e$E.json
  python tools/research/failure_classes.py $N/* --json $L/failure_classes_e$E.json
  python tools/research/reach_error.py $N/* --out $L/reach_error/e$E --force
  rm -r "$N"
  echo "[$(date -u +%T)] evaluated $E";;
validate)
  for s in $S1 $S2; do
    [ -f $M/$V-s$s-e$E.pt ] || { echo "run.sh: $M/$V-s$s-e$E.pt missing (run.sh average)" >&2; exit 2; }
  done
  mkdir -p $L/validation
  bilateral-select --out $L/validation --workers ${WORKERS:-2} --resume --no-progress \
    --policy $M/$V-s$S1-e$E.pt $M/$V-s$S2-e$E.pt | tail -1 > $L/validation/chosen.txt
  echo "[$(date -u +%T)] validated";;
*) echo "usage: run.sh train | snapshot | average | eval | validate" >&2; exit 2;;
esac
