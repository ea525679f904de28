#!/usr/bin/env bash
# results/ss800_wo (README.md, pre-registered): CNN+spatial softmax w/o, seeds 5 and 6, to
# 800 epochs through `tools/research/reproduce_table1.py --recipe recon_800`.
#   run.sh train      train (resume from runs/ss800_wo, or restore resume/ first)
#   run.sh snapshot   copy what an exact resume needs into resume/ (before a session ends)
#   run.sh eval E     E = 300, 600: tail average E-40..E by hand, 11 x 5 at seed 0;
#                     E = 800: the tool's own eval, attribution and report stages;
#                     E = 800s3: the 800-epoch averages again at evaluation seed 3
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
L=results/ss800_wo; O=runs/ss800_wo; R=$O/runs; K=$L/resume; M=$L/models
TOOL=(python tools/research/reproduce_table1.py --recipe recon_800 --out $O --data runs/table1_flow/data
      --variants ss-wo --seeds 5 6 --parallel 2 --threads 1 --workers 2 --no-progress)
case ${1:-} in
train)
  for s in 5 6; do
    if [ ! -f $R/ss-wo-s$s/last.pt ] && [ -f $K/ss-wo-s$s/last.pt ]; then
      mkdir -p $R/ss-wo-s$s && cp $K/ss-wo-s$s/* $R/ss-wo-s$s/
      echo "[$(date -u +%T)] restored ss-wo-s$s from $K"
    fi
  done
  echo "[$(date -u +%T)] start $(git rev-parse --short HEAD)"
  "${TOOL[@]}" --stages train
  echo "[$(date -u +%T)] trained";;
snapshot)
  for s in 5 6; do
    [ -f $R/ss-wo-s$s/last.pt ] || continue
    rm -rf $K/ss-wo-s$s && mkdir -p $K/ss-wo-s$s
    cp $R/ss-wo-s$s/{last.pt,log.csv,train.log} $K/ss-wo-s$s/
    for E in 300 600 800; do
      [ -f $M/ss-wo-s$s-e$E.pt ] && continue
      for e in $(seq $((E - 40)) 10 $E); do
        f=$R/ss-wo-s$s/epoch_$(printf %04d $e).pt
        [ -f $f ] && cp $f $K/ss-wo-s$s/
      done
    done
    echo "ss-wo-s$s: $(tail -1 $R/ss-wo-s$s/log.csv | cut -d, -f1) epochs finished (0-based last)"
  done;;
eval)
  E=${2:?usage: run.sh eval 300|600|800|800s3}
  names=(ss-wo-s5-e$E ss-wo-s6-e$E); N=$(mktemp -d)
  case $E in
  300|600)
    mkdir -p $M
    for s in 5 6; do
      until [ -f $M/ss-wo-s$s-e$E.pt ] || [ -f $R/ss-wo-s$s/epoch_$(printf %04d $E).pt ]; do
        sleep 30; done
      [ -f $M/ss-wo-s$s-e$E.pt ] || bilateral-average --policy $(for e in $(seq $((E - 40)) 10 $E);
        do printf "$R/ss-wo-s$s/epoch_%04d.pt " $e; done) --out $M/ss-wo-s$s-e$E.pt
    done
    bilateral-eval --policy $M/ss-wo-s5-e$E.pt $M/ss-wo-s6-e$E.pt --seed 0 --trials 5 \
      --workers ${WORKERS:-2} --resume --no-progress --out $L/table1_e$E
    for i in 0 1; do cp -r $L/table1_e$E/rollouts/model$i $N/${names[$i]}; done;;
  800)
    "${TOOL[@]}" --stages eval attribution report
    mkdir -p $L/table1_e800
    cp $O/success.* $O/report.md $O/manifest.json $O/loss.png $L/table1_e800/
    cp -r $O/attribution $O/rollouts $L/table1_e800/
    for s in 5 6; do cp -r $O/rollouts/ss-wo-s$s $N/ss-wo-s$s-e800; done;;
  800s3)  # the same 800-epoch averages at evaluation seed 3 (descriptive, README.md)
    bilateral-eval --policy $M/ss-wo-s5-e800.pt $M/ss-wo-s6-e800.pt --seed 3 --trials 5 \
      --workers ${WORKERS:-2} --resume --no-progress --out $L/table1_e800_eval3
    for i in 0 1; do cp -r $L/table1_e800_eval3/rollouts/model$i $N/${names[$i]}; done;;
  *) echo "run.sh: E must be 300, 600, 800 or 800s3, got $E" >&2; exit 2;;
  esac
  rm -f $L/failure_classes_e$E.json
  python tools/research/failure_classes.py $N/* --json $L/failure_classes_e$E.json
  python tools/research/reach_error.py $N/* --out $L/reach_error/e$E --force
  rm -r "$N"
  echo "[$(date -u +%T)] evaluated $E";;
*) echo "usage: run.sh train | snapshot | eval 300|600|800|800s3" >&2; exit 2;;
esac
