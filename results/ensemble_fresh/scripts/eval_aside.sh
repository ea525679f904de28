#!/usr/bin/env bash
# results/ensemble_fresh (README.md): the finished seeds given, each alone, evaluated while
# the tool trains others in runs/ensemble_fresh (which it locks): the tool's own eval call
# (learning.evaluate.evaluate, Table I's 11 x 5, evaluation seed 0, two workers, the run's
# tail average, rollouts named after the run) into runs/ensemble_fresh/rollouts directly, so
# that scripts/eval.sh reads them back (same checkpoint digest, seed and options) instead of
# running them again. Usage: eval_aside.sh 12 13.
set -euo pipefail
cd "$(dirname "$0")/../../.."
source .venv/bin/activate && export MUJOCO_GL=egl
echo "[$(date -u +%T)] start $(git rev-parse --short HEAD) seeds $*"
python - "$@" <<'PY'
import sys
from pathlib import Path
from learning.average import run_average
from learning.evaluate import evaluate
from sim import GRID_POSITIONS

runs = [Path(f"runs/ensemble_fresh/runs/mlp-w-s{s}") for s in sys.argv[1:]]
policies = [run_average(run, 5)[0] for run in runs]
aside = Path("runs/ensemble_fresh_aside")
aside.mkdir(parents=True, exist_ok=True)
(aside / "rollouts").mkdir(exist_ok=True)
for run in runs:  # write where eval.sh looks, through a link (the tool's own folder is locked)
    target = Path("runs/ensemble_fresh/rollouts") / run.name
    target.mkdir(parents=True, exist_ok=True)
    link = aside / "rollouts" / run.name
    if not link.exists():
        link.symlink_to(target.resolve())
evaluate(policies, list(GRID_POSITIONS), 5, aside, 2, 0, progress=False, resume=True,
         rollout_names=[run.name for run in runs])
PY
echo "[$(date -u +%T)] evaluated"
