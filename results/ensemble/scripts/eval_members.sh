#!/usr/bin/env bash
# results/ensemble (README.md): the five members whose stored Table I rollouts were run on
# another CPU, evaluated again on this machine at eval seed 0, for the paired comparison.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
echo "[$(date -u +%T)] start $(git rev-parse --short HEAD)"
bilateral-eval --policy results/table1_seeds/models/mlp-w-s2.pt \
  results/table1_seeds/models/mlp-w-s3.pt results/table1_recon/models/ss-w-s0.pt \
  results/table1_recon/models/ss-w-s1.pt results/table1_seeds/models/ss-w-s2.pt \
  --seed 0 --trials 5 --workers 2 --resume --no-progress --out results/ensemble/members_seed0
echo "[$(date -u +%T)] evaluated"
