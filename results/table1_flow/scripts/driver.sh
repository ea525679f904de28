#!/usr/bin/env bash
# Phases of the Table I rerun (results/table1_flow/README.md), one after another.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
T="python tools/reproduce_table1.py --flow-through approach --config results/tail_average/train.toml --checkpoint average --seeds 0 1 --parallel 2 --no-progress"
while pgrep -f "reproduce_table1.py --out runs/table1_flow " >/dev/null; do sleep 10; done
echo "[$(date +%T)] phase 2: ss-wo"
$T --out runs/table1_flow --variants ss-w ss-wo --stages train || exit 1
echo "[$(date +%T)] phase 3: mlp-wo"
$T --out runs/table1_flow --variants ss-w ss-wo mlp-wo --stages train || exit 1
echo "[$(date +%T)] phase 4: mlp-w in runs/table1_mlpw"
$T --out runs/table1_mlpw --data runs/table1_flow/data --variants mlp-w --stages train || exit 1
echo "[$(date +%T)] all trainings done"
