#!/usr/bin/env bash
# results/ensemble (README.md): every pre-registered ensemble at Table I's 11 x 5, evaluation
# seed 0 (the members' own rows used seed 0: paired trial by trial), in one bilateral-eval call.
# Resumable: run again and finished rollouts are read back.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
E=results/ensemble/ensembles
echo "[$(date -u +%T)] start $(git rev-parse --short HEAD)"
bilateral-eval --policy $E/mlp-w-e600-x4.toml \
  $E/mlp-w-e600-s4s5.toml $E/mlp-w-e600-s4s6.toml $E/mlp-w-e600-s4s7.toml \
  $E/mlp-w-e600-s5s6.toml $E/mlp-w-e600-s5s7.toml $E/mlp-w-e600-s6s7.toml \
  $E/mlp-w-e300-s0s1.toml $E/mlp-w-e300-s2s3.toml $E/mlp-w-e300-s4s5.toml $E/mlp-w-e300-s6s7.toml \
  $E/mlp-w-e300-x8.toml $E/ss-w-e300-x3.toml \
  --seed 0 --trials 5 --workers 2 --resume --no-progress --out results/ensemble/table1
echo "[$(date -u +%T)] evaluated"
