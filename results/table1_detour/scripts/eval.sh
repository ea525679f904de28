#!/usr/bin/env bash
# results/table1_detour: evaluate every finished training at Table I's seed 0, 11 x 5, with
# attribution and the report (README.md); then failure classes and reach error.
# Usage: eval.sh RUN...   (e.g. mlp-w-s0 ss-w-s0), the runs to copy in and evaluate.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
mkdir -p runs/table1_detour/runs
for r in "$@"; do
  for lane in a b c d; do
    src=runs/table1_detour_$lane/runs/$r
    [ -f $src/done.json ] && [ ! -d runs/table1_detour/runs/$r ] && cp -r $src runs/table1_detour/runs/
  done
done
D="--data runs/table1_detour/data --flow-through approach --detour-probability 0.5"
T="python tools/reproduce_table1.py --out results/table1_detour $D \
  --config results/image_noise/train_reconstruction.toml --checkpoint average \
  --train-minutes 0 0 --reuse runs/table1_detour --eval-seed 0 --no-progress --workers 2"
mlp=$(for r in "$@"; do case $r in mlp-w-s*) echo ${r#mlp-w-s};; esac; done)
ss=$(for r in "$@"; do case $r in ss-w-s*) echo ${r#ss-w-s};; esac; done)
[ -n "$mlp" ] && $T --seeds $mlp --variants mlp-w --stages train
[ -n "$ss" ] && $T --seeds $ss --variants ss-w --stages train
seeds=$(echo $mlp $ss | tr ' ' '\n' | sort -u | tr '\n' ' ')
variants=""; [ -n "$mlp" ] && variants="mlp-w"; [ -n "$ss" ] && variants="$variants ss-w"
$T --seeds $seeds --variants $variants --stages eval attribution report
R=results/table1_detour
rm -f $R/failure_classes.json  # rewritten over every evaluated run
python tools/failure_classes.py $R/rollouts/* --json $R/failure_classes.json
python tools/reach_error.py $R/rollouts/* --out $R/reach_error/all --force
mkdir -p $R/training
for r in "$@"; do
  d=$R/training/$r; mkdir -p $d
  cp runs/table1_detour/runs/$r/{config.json,done.json,log.csv,train.log,loss.png} $d/ 2>/dev/null
done
for lane in a b c d; do
  [ -f runs/table1_detour_$lane/manifest.json ] && cp runs/table1_detour_$lane/manifest.json $R/training/manifest_train_$lane.json
done
echo "[$(date -u +%T)] evaluated: $*"
