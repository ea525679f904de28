#!/usr/bin/env bash
# results/table1_long, addendum (README.md): resume CNN+MLP w/ seeds 4 and 5 from epoch 600 to
# 800, then average epochs 760-800, Table I's 11 x 5 at eval seed 0 and the validation.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
L=results/table1_long
for s in 4 5; do
  python -m learning.train --data /work/main/runs/table1_flow/data --preset table1 \
    --encoder mlp --each-layer-input --seed $s --out runs/table1_long/runs/mlp-w-s$s \
    --no-progress --config results/table1_select/configs/recon_fp32.toml --resume --epochs 800 \
    > runs/table1_long/train800_s$s.log 2>&1 &
done
wait
echo "[$(date -u +%T)] trained"
unset OMP_NUM_THREADS MKL_NUM_THREADS
for s in 4 5; do
  bilateral-average --run runs/table1_long/runs/mlp-w-s$s --last 5 --out $L/models/mlp-w-s$s-e800.pt
  cp runs/table1_long/runs/mlp-w-s$s/{config.json,log.csv,train.log,loss.png} $L/training/mlp-w-s$s/
done
bilateral-eval --policy $L/models/mlp-w-s4-e800.pt $L/models/mlp-w-s5-e800.pt \
  --seed 0 --trials 5 --workers 2 --resume --no-progress --out $L/table1_e800
for s in 4 5; do
  mkdir -p $L/validation_e800/mlp-w-s$s
  bilateral-select --out $L/validation_e800/mlp-w-s$s --workers 2 --resume --no-progress \
    --policy $L/models/mlp-w-s$s-e800.pt | tail -1 > $L/validation_e800/mlp-w-s$s/chosen.txt
done
echo "[$(date -u +%T)] done"
