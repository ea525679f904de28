#!/usr/bin/env bash
# results/table1_seeds, question 6: the whole one-seed CPU table end to end at 150 epochs
# (collection, four trainings two at a time, evaluation 11 x 5, attribution, report), timed.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
start=$(date +%s)
python tools/reproduce_table1.py --out runs/table1_fast --flow-through approach \
  --config results/image_noise/train_reconstruction.toml --checkpoint average --seeds 0 \
  --epochs 150 --parallel 2 --workers 2 --train-minutes 0 70 --eval-seed 0 --no-progress
echo "fast_table: wall $(( $(date +%s) - start )) s"
R=results/table1_seeds/fast_table; mkdir -p $R
cp runs/table1_fast/{manifest.json,report.md,success.json,success.csv,success.md,success.png} $R/
cp -r runs/table1_fast/attribution $R/
