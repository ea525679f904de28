#!/usr/bin/env bash
# results/ensemble (README.md, "Added after the seed-4 confirmation"): the two disjoint
# four-member ensembles of the 300-epoch seeds at Table I's 11 x 5, eval seed 0.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
echo "[$(date -u +%T)] start $(git rev-parse --short HEAD)"
bilateral-eval --policy results/ensemble/ensembles/mlp-w-e300-s0-3.toml \
  results/ensemble/ensembles/mlp-w-e300-s4-7.toml \
  --seed 0 --trials 5 --workers 2 --resume --no-progress --out results/ensemble/table1_quads
echo "[$(date -u +%T)] evaluated"
