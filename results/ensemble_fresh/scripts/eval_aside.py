"""results/ensemble_fresh (README.md): the finished seeds given, each alone, evaluated while the
tool trains others in runs/ensemble_fresh (which it locks). The tool's own eval call
(learning.evaluate.evaluate: Table I's 11 x 5, evaluation seed 0, two workers, the run's tail
average, rollouts named after the run) writes, through links from runs/ensemble_fresh_aside/,
into runs/ensemble_fresh/rollouts, so that scripts/eval.sh reads them back (same checkpoint
digest, seed and options) instead of running them again.

    python results/ensemble_fresh/scripts/eval_aside.py 12 13
"""

import sys
from pathlib import Path

from learning.average import run_average
from learning.evaluate import evaluate
from sim import GRID_POSITIONS


def main(seeds: list[str]) -> None:
    runs = [Path(f"runs/ensemble_fresh/runs/mlp-w-s{s}") for s in seeds]
    policies = [run_average(run, 5)[0] for run in runs]
    aside = Path("runs/ensemble_fresh_aside")
    (aside / "rollouts").mkdir(parents=True, exist_ok=True)
    for run in runs:
        target = Path("runs/ensemble_fresh/rollouts") / run.name
        target.mkdir(parents=True, exist_ok=True)
        link = aside / "rollouts" / run.name
        if not link.exists():
            link.symlink_to(target.resolve())
    evaluate(
        policies,
        list(GRID_POSITIONS),
        5,
        aside,
        2,
        0,
        progress=False,
        resume=True,
        rollout_names=[run.name for run in runs],
    )


if __name__ == "__main__":
    main(sys.argv[1:])
