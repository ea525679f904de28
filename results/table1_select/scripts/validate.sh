#!/usr/bin/env bash
# results/table1_select: the validation rollouts (README.md, "The rule"): every candidate at the
# training positions 0-4 x 5 trials, perturbation seed 1000, one folder per model.
# Usage: validate.sh [WORKERS]; CNN+MLP w/'s two new seeds join when trained (--resume keeps the rest).
cd /work/main && source .venv/bin/activate && export MUJOCO_GL=egl
W=${1:-1}; V=results/table1_select/validation; R=results/table1_recon/models; S=results/table1_seeds/models
M=results/table1_select/models  # written by eval.sh's report stage (weights only)
sel() { python -m learning.selection --out $V/$1 --workers $W --resume --no-progress --policy "${@:2}"; }
if [ -f $M/mlp-w-s4.pt ] && [ -f $M/mlp-w-s5.pt ]; then
  sel mlp-w $R/mlp-w-s0.pt $R/mlp-w-s1.pt $S/mlp-w-s2.pt $S/mlp-w-s3.pt $M/mlp-w-s4.pt $M/mlp-w-s5.pt
else
  sel mlp-w $R/mlp-w-s0.pt $R/mlp-w-s1.pt $S/mlp-w-s2.pt $S/mlp-w-s3.pt
fi
sel mlp-wo $R/mlp-wo-s0.pt $R/mlp-wo-s1.pt
sel ss-wo $R/ss-wo-s0.pt $R/ss-wo-s1.pt
sel ss-w $R/ss-w-s0.pt $R/ss-w-s1.pt $S/ss-w-s2.pt
echo "[$(date -u +%T)] validated"
