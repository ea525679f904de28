#!/usr/bin/env bash
# results/table1_60min (README.md, pre-registered): the recipe held to 60 minutes wall.
# SEEDS="0 1" scripts/run.sh adds seed 1 to a finished seed 0.
# Resumable: started again, the tool keeps what is finished (a resumed training counts the
# minutes it already trained against its budget).
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
echo "[$(date -u +%FT%TZ)] start, commit $(git rev-parse HEAD)"
SEEDS=${SEEDS:-0}
time python tools/research/reproduce_table1.py --out results/table1_60min --recipe recon_800 --seeds $SEEDS \
  --train-minutes 24 24 --parallel 2 --threads 1 --workers 2 --no-progress \
  --average-last 4  # added after the first invocation, before any rollout (README)
echo "[$(date -u +%FT%TZ)] end"
