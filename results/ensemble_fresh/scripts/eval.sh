#!/usr/bin/env bash
# results/ensemble_fresh (README.md): the finished fresh seeds given, each alone, and the
# ensemble of all of them (the tool's ensemble stage), at Table I's 11 x 5 with evaluation
# seed 0, then the tool's report; copied into results/ensemble_fresh/seeds-<first>-<last>/
# (rollout JSONs, success tables, ensembles, report, manifest) and the members' weights into
# results/ensemble_fresh/models/ (for the ensembles of later sessions). Usage: eval.sh 8 9.
# Resumable: finished rollouts are read back.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
OUT=runs/ensemble_fresh
echo "[$(date -u +%T)] start $(git rev-parse --short HEAD) seeds $*"
python tools/research/reproduce_table1.py --out $OUT --data runs/table1_flow/data \
  --variants mlp-w --seeds "$@" --train-minutes 0 0 \
  --config results/table1_select/configs/recon_fp32.toml --checkpoint average \
  --workers 2 --stages eval ensemble report --ensemble --no-progress
DST=results/ensemble_fresh/seeds-$1-${@: -1}
mkdir -p $DST results/ensemble_fresh/models
cp $OUT/report.md $OUT/manifest.json $OUT/success.* $DST/
(cd $OUT && find rollouts ensembles -type f ! -name '*.npz') | while read -r f; do
  mkdir -p "$DST/$(dirname "$f")" && cp "$OUT/$f" "$DST/$f"
done
for s in "$@"; do cp -n $OUT/models/mlp-w-s$s.pt results/ensemble_fresh/models/; done
cp $OUT/models/*.toml results/ensemble_fresh/models/  # the ensembles, members from models/
echo "[$(date -u +%T)] evaluated"
