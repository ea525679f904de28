"""results/table1_seeds, question 5: the 150-epoch schedule of every reconstruction-recipe run.

The tail average of a run's kept checkpoints of epochs 110-150 (what a 150-epoch training
evaluates: the trainer has no schedule that depends on the total), evaluated at 11 x 5, eval
seed 0, into results/table1_seeds/epoch150/. Run from the repository root after scripts/eval.sh.
"""

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path.cwd()))

from learning.average import average_checkpoints  # noqa: E402
from learning.checkpoint import save_checkpoint_state  # noqa: E402
from learning.evaluate import evaluate  # noqa: E402
from sim import GRID_POSITIONS  # noqa: E402

OUT = Path("results/table1_seeds/epoch150")
RUNS = [
    Path("runs/table1_recon/runs") / f"{m}-s{s}"
    for m in ("mlp-wo", "mlp-w", "ss-wo", "ss-w")
    for s in (0, 1)
]
RUNS += [Path("runs/table1_seeds/runs") / f"{m}-s{s}" for m in ("mlp-w", "ss-w") for s in (2, 3)]
# CNN+MLP w/ seed 3 trained in its own lane (scripts/train.sh) before it is copied here.
RUNS = [
    Path("runs/table1_seeds_b/runs/mlp-w-s3") if r.name == "mlp-w-s3" and not r.is_dir() else r
    for r in RUNS
]


def main() -> None:
    """Average, then evaluate (spawned workers import this module: keep work in main)."""
    runs = RUNS
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--skip-missing-runs",
        action="store_true",
        help="evaluate only the runs whose directory exists (listed in OUT/runs_missing.json)",
    )
    args = parser.parse_args()
    if args.skip_missing_runs:
        missing_runs = [str(r) for r in RUNS if not r.is_dir()]
        runs = [r for r in RUNS if r.is_dir()]
        OUT.mkdir(parents=True, exist_ok=True)
        (OUT / "runs_missing.json").write_text(json.dumps(missing_runs, indent=1) + "\n")
        print(f"epoch150: {len(missing_runs)} runs missing, skipped: {missing_runs}")

    policies = []
    for run in runs:
        kept = [run / f"epoch_{e:04d}.pt" for e in (110, 120, 130, 140, 150)]
        missing = [str(p) for p in kept if not p.exists()]
        if missing:
            sys.exit(f"epoch150: missing kept checkpoints {missing}")
        target = OUT / "runs" / run.name / "average.pt"
        if not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            save_checkpoint_state(target, average_checkpoints(kept))
        policies.append(target)
    t0 = time.perf_counter()
    evaluate(
        policies,
        list(GRID_POSITIONS),
        5,
        OUT,
        workers=2,
        seed=0,
        progress=False,
        resume=True,
        rollout_names=[r.name for r in runs],
    )
    print(f"epoch150: {len(policies)} models evaluated in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
