#!/usr/bin/env bash
# Phases 3-4 of the Table I rerun (results/table1_flow/README.md). Phase 4 (mlp-w retrained on
# this data) runs only if it can end by the pre-registered 15:15 UTC, judged by phase 3's time.
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
T="python tools/reproduce_table1.py --flow-through approach --config results/tail_average/train.toml --checkpoint average --seeds 0 1 --parallel 2 --no-progress"
while pgrep -f "variants ss-w ss-wo --stages train" >/dev/null; do sleep 10; done
echo "[$(date +%T)] phase 3: mlp-wo"
t0=$(date +%s)
$T --out runs/table1_flow --variants ss-w ss-wo mlp-wo --stages train || exit 1
t1=$(date +%s)
cutoff=$(date -d "15:15" +%s)
if [ $((t1 + (t1 - t0))) -le "$cutoff" ]; then
  echo "[$(date +%T)] phase 4: mlp-w in runs/table1_mlpw (phase 3 took $(((t1 - t0) / 60)) min)"
  $T --out runs/table1_mlpw --data runs/table1_flow/data --variants mlp-w --stages train || exit 1
else
  echo "[$(date +%T)] phase 4 not started: phase 3 took $(((t1 - t0) / 60)) min, past 15:15"
fi
echo "[$(date +%T)] trainings done"
