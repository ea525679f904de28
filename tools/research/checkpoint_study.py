"""Which checkpoint? Several checkpoints of several runs, evaluated in one table.

For each run (a ``bilateral-train`` directory trained with ``[train] keep_every``) this
evaluates its newest ``--last`` kept checkpoints (``epoch_NNNN.pt``), their weight average
(``bilateral-average``, made when missing) and its best-validation checkpoint, all at the same
positions, trials and seeded perturbations, then writes:

- ``OUT/success.{json,csv,md,png}``: the ``bilateral-eval`` table, one row per checkpoint;
- ``OUT/checkpoints.md``: success per checkpoint (rows) and run (columns), with the mean of
  each group of runs (the name before ``-s<seed>``) and the spread over the kept checkpoints;
- ``OUT/checkpoints.png``: success against the kept epoch, the average and best as markers;
- ``OUT/models/<run>-average.pt``: the averaged weights, when at most 5 MB;
- ``OUT/manifest.json``: commit, command, runs, checkpoints, seeds and wall time.

Finished rollouts are reused when run again (``--out`` is resumable).

    python tools/research/checkpoint_study.py --out results/tail_average/eval --eval-seed 2 \\
        --run flowing-s0=runs/tail_flow/runs/mlp-w-s0 default-s0=runs/tail_default/runs/mlp-w-s0
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo loads: headless rendering

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

MAX_COMMITTED_MB = 5.0
RUN_ARG = re.compile(r"^([A-Za-z0-9_.+-]+)=(.+)$")


def parse_run(text: str) -> tuple[str, Path]:
    """``NAME=DIR`` (or a bare DIR, named after its folder)."""
    match = RUN_ARG.match(text)
    if match:
        return match.group(1), Path(match.group(2))
    return Path(text).name, Path(text)


def group_of(name: str) -> str:
    """Runs named ``<group>-s<seed>`` form one group; other names are their own group."""
    return re.sub(r"-s\d+$", "", name)


KINDS = ("kept", "average", "best")


def checkpoints_of(run: Path, last: int, kinds=KINDS) -> list[tuple[str, Path]]:
    """(kind, path) for a run: the newest ``last`` kept checkpoints, their average (made when
    missing) and the best-validation checkpoint, those of ``kinds``."""
    from learning.average import run_average, tail_checkpoints

    average, _ = run_average(run, last)
    found = [(p.stem, p) for p in tail_checkpoints(run, last)] if "kept" in kinds else []
    if "average" in kinds:
        found.append(("average", average))
    if "best" in kinds and (run / "best.pt").exists():
        found.append(("best", run / "best.pt"))
    return found


def write_tables(out: Path, report: dict, rows: list[dict]) -> str:
    """checkpoints.md and checkpoints.png from the evaluation; returns the markdown."""
    totals = {(r["run"], r["kind"]): 100 * report["models"][str(r["path"])]["total"] for r in rows}
    runs = list(dict.fromkeys(r["run"] for r in rows))
    kinds = list(dict.fromkeys(r["kind"] for r in rows))
    groups = list(dict.fromkeys(group_of(n) for n in runs))
    multi = [g for g in groups if sum(group_of(n) == g for n in runs) > 1]
    head = ["checkpoint", *runs, *(f"{g} mean" for g in multi)]
    lines = [
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for kind in kinds:
        cells = [f"{totals[(n, kind)]:.1f}" if (n, kind) in totals else "-" for n in runs]
        for g in multi:
            values = [totals[(n, kind)] for n in runs if group_of(n) == g and (n, kind) in totals]
            cells.append(f"{np.mean(values):.1f}" if values else "-")
        label = f"**{kind}**" if kind == "average" else kind
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    kept = [k for k in kinds if k.startswith("epoch_")]
    spread = []
    for n in runs:
        values = [totals[(n, k)] for k in kept if (n, k) in totals]
        if values:
            spread.append(
                f"{n}: kept checkpoints {min(values):.1f}-{max(values):.1f} "
                f"(mean {np.mean(values):.1f}, std {np.std(values):.1f})"
            )
    positions = [f"{p:g}" for p in report["positions"]]
    per_position = [
        "| run | " + " | ".join(positions) + " | total |",
        "|" + "---|" * (len(positions) + 2),
    ]
    for r in rows:
        if r["kind"] != "average":
            continue
        model = report["models"][str(r["path"])]
        rates = [f"{100 * model['positions'][p]['success_rate']:.0f}" for p in positions]
        per_position.append(
            f"| {r['run']} | " + " | ".join(rates) + f" | {100 * model['total']:.1f} |"
        )
    text = "\n".join(
        [
            "# Success per checkpoint [%]",
            "",
            f"{len(report['positions'])} positions x {report['trials']} trials, the same seeded "
            "perturbations for every row.",
            "",
            *lines,
            "",
            *(f"- {s}" for s in spread),
            "",
            "## The average, per position [%]",
            "",
            *per_position,
            "",
            "![success against the kept epoch](checkpoints.png)",
            "",
        ]
    )
    (out / "checkpoints.md").write_text(text)
    _plot(out / "checkpoints.png", rows, totals, runs)
    return text


def _plot(path: Path, rows: list[dict], totals: dict, runs: list[str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for i, name in enumerate(runs):
        color = f"C{i}"
        kept = [r for r in rows if r["run"] == name and r["kind"].startswith("epoch_")]
        epochs = [int(r["kind"].split("_")[1]) for r in kept]
        ax.plot(epochs, [totals[(name, r["kind"])] for r in kept], "o-", color=color, label=name)
        if (name, "average") in totals and epochs:
            ax.plot(max(epochs) + 5, totals[(name, "average")], "*", ms=12, color=color)
        if (name, "best") in totals and epochs:
            ax.plot(min(epochs) - 5, totals[(name, "best")], "s", ms=7, color=color, mfc="none")
    ax.set_xlabel("kept epoch (star: their average, right; square: best validation, left)")
    ax.set_ylabel("success [%]")
    ax.set_ylim(-5, 105)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _copy_averages(out: Path, rows: list[dict]) -> None:
    import torch

    from learning.checkpoint import load_checkpoint

    models = out / "models"
    models.mkdir(exist_ok=True)
    for r in rows:
        if r["kind"] != "average":
            continue
        state = load_checkpoint(r["path"])
        tmp = models / f".{r['run']}-average.pt.tmp"
        torch.save(state, tmp)
        if tmp.stat().st_size > MAX_COMMITTED_MB * 1e6:
            tmp.unlink()
        else:
            tmp.replace(models / f"{r['run']}-average.pt")


def main(argv: list[str] | None = None) -> int:
    from sim import GRID_POSITIONS
    from sim.scene import PositionError, grid_to_xy

    parser = argparse.ArgumentParser(
        prog="checkpoint_study",
        description="Evaluate each run's newest kept checkpoints, their weight average and its "
        "best-validation checkpoint in one table (resumable).",
    )
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument(
        "--run",
        nargs="+",
        required=True,
        metavar="[NAME=]DIR",
        help="training runs (trained with [train] keep_every); NAME labels the column "
        "(default the folder's name); NAME-s<seed> runs are averaged per NAME",
    )
    parser.add_argument(
        "--last", type=int, default=5, help="newest kept checkpoints per run (default 5)"
    )
    parser.add_argument(
        "--kinds",
        nargs="+",
        choices=KINDS,
        default=list(KINDS),
        help="which checkpoints (default all): kept (each of the newest --last), average "
        "(their weight average), best (best.pt); e.g. --kinds average first, the rest later "
        "into the same --out (finished rollouts are reused)",
    )
    parser.add_argument(
        "--positions",
        type=float,
        nargs="+",
        default=list(GRID_POSITIONS),
        help="object positions (default the paper's 11)",
    )
    parser.add_argument("--trials", type=int, default=5, help="trials per position (default 5)")
    parser.add_argument("--eval-seed", type=int, default=0, help="base seed of the perturbations")
    parser.add_argument("--workers", type=int, default=2, help="evaluation processes")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if args.last < 1 or args.trials < 1 or args.workers < 1:
        parser.error("--last, --trials and --workers must be >= 1")
    try:
        for p in args.positions:
            grid_to_xy(p)
    except PositionError as exc:
        parser.error(f"--positions: {exc}")
    runs = [parse_run(text) for text in args.run]
    names = [n for n, _ in runs]
    if len(set(names)) != len(names):
        parser.error(f"--run: names repeat ({' '.join(names)})")
    from learning.checkpoint import CheckpointError
    from learning.evaluate import Interrupted, evaluate
    from tools.research.experiment.provenance import git_commit

    rows = []
    try:
        for name, run in runs:
            if not run.is_dir():
                raise CheckpointError(f"{run}: no such run directory")
            for kind, path in checkpoints_of(run, args.last, args.kinds):
                rows.append({"run": name, "kind": kind, "path": path})
    except CheckpointError as exc:
        parser.exit(2, f"checkpoint_study: error: {exc}\n")
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    from bilateral.signals import graceful_stop

    try:
        with graceful_stop() as stop:
            report = evaluate(
                [r["path"] for r in rows],
                args.positions,
                args.trials,
                args.out,
                args.workers,
                args.eval_seed,
                progress=not args.no_progress,
                resume=True,
                rollout_names=[f"{r['run']}-{r['kind']}" for r in rows],
                stop=stop,
            )
    except Interrupted as exc:
        print(f"checkpoint_study: stopped by {exc}; run again to continue", file=sys.stderr)
        return 130
    seconds = time.perf_counter() - t0
    text = write_tables(args.out, report, rows)
    _copy_averages(args.out, rows)
    manifest = {
        "commit": git_commit(),
        "argv": [sys.argv[0], *(argv if argv is not None else sys.argv[1:])],
        "runs": {n: str(p) for n, p in runs},
        "checkpoints": [{**r, "path": str(r["path"])} for r in rows],
        "eval_seed": args.eval_seed,
        "positions": args.positions,
        "trials": args.trials,
        "eval_seconds": seconds,
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
    }
    (args.out / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
