#!/usr/bin/env bash
# results/table1_long: resume CNN+MLP w/ seeds 4 and 5 of results/table1_select from their
# epoch-300 last.pt to 600 epochs (README.md). Copies of the run folders are resumed; two
# one-thread lanes, as the 300-epoch trainings ran.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
mkdir -p runs/table1_long/runs
for s in 4 5; do
  src=runs/table1_select/runs/mlp-w-s$s; dst=runs/table1_long/runs/mlp-w-s$s
  if [ ! -d $dst ]; then
    cp -a $src $dst && rm -f $dst/done.json $dst/average.pt
  fi
done
for s in 4 5; do
  python -m learning.train --data /work/main/runs/table1_flow/data --preset table1 \
    --encoder mlp --each-layer-input --seed $s --out runs/table1_long/runs/mlp-w-s$s \
    --no-progress --config results/table1_select/configs/recon_fp32.toml --resume --epochs 600 \
    > runs/table1_long/train_s$s.log 2>&1 &
done
wait
echo "[$(date -u +%T)] trained"
