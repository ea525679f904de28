#!/usr/bin/env bash
# results/ensemble (README.md, "Added while the evaluation ran"): the four-member 600-epoch
# ensemble and its four members alone at evaluation seed 4, in one bilateral-eval call; then
# (added after the seed-0 table) the two ensembles that met 90 % there, at seed 4 (run first).
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
echo "[$(date -u +%T)] start $(git rev-parse --short HEAD)"
bilateral-eval --policy results/ensemble/ensembles/mlp-w-e300-x8.toml \
  results/ensemble/ensembles/ss-w-e300-x3.toml \
  --seed 4 --trials 5 --workers 2 --resume --no-progress --out results/ensemble/table1_seed4_confirm
echo "[$(date -u +%T)] confirmed"
bilateral-eval --policy results/ensemble/ensembles/mlp-w-e600-x4.toml \
  results/table1_long/models/mlp-w-s4-e600.pt results/table1_long/models/mlp-w-s5-e600.pt \
  results/table1_fresh600/models/mlp-w-s6-e600.pt results/table1_fresh600/models/mlp-w-s7-e600.pt \
  --seed 4 --trials 5 --workers 2 --resume --no-progress --out results/ensemble/table1_seed4
echo "[$(date -u +%T)] evaluated"
