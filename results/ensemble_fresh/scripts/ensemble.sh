#!/usr/bin/env bash
# results/ensemble_fresh (README.md): the ensemble of the finished seeds given, alone (the
# tool's ensemble stage; the members' own rows are not re-run), at Table I's 11 x 5 with
# evaluation seed 0; copied into results/ensemble_fresh/seeds-<first>-<last>/ensembles/ and
# its file into models/. For a session that cannot afford eval.sh's re-run of members already
# evaluated on this CPU kind (their rows come from their own seeds-* folder). Seeds restored
# with scripts/restore.sh count as finished. Usage: ensemble.sh 8 9 10 11 12 13 14 15.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
OUT=runs/ensemble_fresh
echo "[$(date -u +%T)] start $(git rev-parse --short HEAD) seeds $*"
python tools/research/reproduce_table1.py --out $OUT --data runs/table1_flow/data \
  --variants mlp-w --seeds "$@" --train-minutes 0 0 \
  --config results/table1_select/configs/recon_fp32.toml --checkpoint average \
  --workers 2 --stages ensemble --ensemble --no-progress
DST=results/ensemble_fresh/seeds-$1-${@: -1}
name=mlp-w-x$#-s$(IFS=-; echo "$*")
mkdir -p $DST/ensembles
cp $OUT/ensembles/success.* $OUT/ensembles/$name.toml $DST/ensembles/
cp $OUT/manifest.json $DST/
python - results/ensemble_fresh/models/$name.toml "$@" <<'PY'
import sys
from pathlib import Path
from learning.ensemble import ensemble_text
dst = Path(sys.argv[1])
members = [dst.parent / f"mlp-w-s{s}.pt" for s in sys.argv[2:]]
dst.write_text(ensemble_text(dst, members, f"{dst.name} of ensembles/, members from models/"))
PY
echo "[$(date -u +%T)] evaluated"
