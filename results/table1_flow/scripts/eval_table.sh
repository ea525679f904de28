#!/usr/bin/env bash
# Evaluation of results/table1_flow (README.md there): $1 = variants to reuse and evaluate,
# or "all" for every model plus attribution and report.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
T="python tools/reproduce_table1.py --out results/table1_flow --data runs/table1_flow/data --flow-through approach --config results/tail_average/train.toml --checkpoint average --seeds 0 1 --workers 2 --no-progress"
if [ "$1" = all ]; then
  $T --reuse "$2" --stages train eval attribution report
else
  $T --reuse runs/table1_flow --variants "$@" --stages train eval
fi
