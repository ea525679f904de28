#!/usr/bin/env bash
# results/ss800_fresh (README.md, third question): after scripts/eval_at.sh 800, the two
# recipes that use all four float32 spatial-softmax w/ trainings of this CPU at 800 epochs
# (seeds 3, 4 from results/ss800; 5, 6 from this folder), each reported beside the single
# networks, neither changing a Table I cell:
#   select/   bilateral-select among the four: validation rollouts at the training positions
#             0-4 x 5 trials, perturbation seed 1000 (never a reported table's); the chosen
#             checkpoint's Table I row is the one already evaluated at 11 x 5, seed 0.
#   ensemble/ the prediction ensemble of the four (models/ss-w-e800-x4.toml) at Table I's
#             11 x 5, evaluation seed 0.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
L=results/ss800_fresh
P=(results/ss800/models/ss-w-s3-e800.pt results/ss800/models/ss-w-s4-e800.pt
   $L/models/ss-w-s5-e800.pt $L/models/ss-w-s6-e800.pt)
for p in "${P[@]}"; do [ -f "$p" ] || { echo "recipes_800.sh: $p missing (eval_at.sh 800 first)" >&2; exit 2; }; done
W=${WORKERS:-2}
bilateral-select --policy "${P[@]}" --trials 5 --seed 1000 --workers $W --resume \
  --no-progress --out $L/select
echo "[$(date -u +%T)] selected"
E=$L/models/ss-w-e800-x4.toml
[ -f $E ] || cat > $E <<TOML
# the four float32 800-epoch spatial-softmax w/ checkpoints of this CPU (results/ss800_fresh, third question)
members = [
  "../../ss800/models/ss-w-s3-e800.pt",
  "../../ss800/models/ss-w-s4-e800.pt",
  "ss-w-s5-e800.pt",
  "ss-w-s6-e800.pt",
]
TOML
bilateral-eval --policy $E --seed 0 --trials 5 --workers $W --resume --no-progress \
  --out $L/ensemble
echo "[$(date -u +%T)] ensemble evaluated"
