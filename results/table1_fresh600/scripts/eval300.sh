#!/usr/bin/env bash
# results/table1_fresh600: as soon as both runs have kept epoch 300, the 300-epoch tail
# averages (epochs 260-300) at Table I's 11 x 5, eval seed 0, on one process beside the
# trainings. scripts/eval.sh later calls bilateral-eval with all four checkpoints on the same
# --out with --resume, which reads these rollouts back (same checkpoint bytes, same seeds).
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
R=runs/table1_fresh600/runs; L=results/table1_fresh600; mkdir -p $L/models
until [ -f $R/mlp-w-s6/epoch_0300.pt ] && [ -f $R/mlp-w-s7/epoch_0300.pt ]; do sleep 30; done
sleep 20  # the kept file is written whole before the next epoch begins; a margin
echo "[$(date -u +%T)] both at 300"
for s in 6 7; do
  bilateral-average --policy $R/mlp-w-s$s/epoch_0{260,270,280,290,300}.pt \
    --out $L/models/mlp-w-s$s-e300.pt
done
bilateral-eval --policy $L/models/mlp-w-s6-e300.pt $L/models/mlp-w-s7-e300.pt \
  --seed 0 --trials 5 --workers 1 --resume --no-progress --out $L/table1
echo "[$(date -u +%T)] 300 evaluated"
