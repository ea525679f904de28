"""Choosing among trained policies by closed-loop validation rollouts (``bilateral-select``).

Validation MSE does not tell a policy that follows the object from one that repeats the mean motion
(the paper, Discussion; results/README.md: table1_seeds: the lowest validation loss belonged to a
41.8 % seed, against 85.5 %). A few rollouts at the positions the demonstrations were taken at do
(results/README.md: table1_select): they are the validation set a user has without touching the
positions an evaluation tests generalisation on. This module ranks the rows of a ``bilateral-eval``
report of such rollouts and summarises what the rule gives when the candidates are also evaluated
elsewhere.

The rule: most objects lifted; ties go to more rollouts "placed" (the object set down at its
place, a stricter criterion), then to the lower training seed, then to the path's name, so the
choice never depends on the order the candidates were given in.
"""

from __future__ import annotations

import math
from pathlib import Path

from bilateral.storage import write_json_atomic
from learning.checkpoint import training_seed
from learning.evaluate import rollout_names

#: The paper's training positions (Task design: demonstrations at 0-4, 4 + 1 per position).
TRAINING_POSITIONS = (0.0, 1.0, 2.0, 3.0, 4.0)
#: The perturbation seed of validation rollouts. No committed table is evaluated with it
#: (Table I's seed is 0; 1 and 3 served as checks), so validation and report never share a
#: rollout.
VALIDATION_SEED = 1000


RULE = "most lifted, then most placed, then the lower training seed"


def rule_key(lifted: int, placed: int, seed: int | None, name: str) -> tuple:
    """The rule's sort key (smaller = better); a missing seed sorts after any seed."""
    return (-lifted, -placed, math.inf if seed is None else seed, name)


def rank_candidates(report: dict, seeds: dict[str, int | None] | None = None) -> list[dict]:
    """Rows of a ``bilateral-eval`` report, best first, by the rule of this module.

    ``seeds`` maps a row's path to its training seed (missing or None sorts after any seed).
    Each row: path, lifted, placed, rollouts, success (lifted / rollouts), seed, rank (1 = the
    selected one)."""
    seeds = seeds or {}
    rows = []
    for path, model in report["models"].items():
        rollouts = model["rollouts"]
        if not rollouts:
            raise ValueError(f"{path}: no validation rollouts in the report")
        lifted = sum(bool(r["lifted"]) for r in rollouts)
        placed = sum(bool(r["placed"]) for r in rollouts)
        rows.append(
            {
                "path": str(path),
                "lifted": lifted,
                "placed": placed,
                "rollouts": len(rollouts),
                "success": lifted / len(rollouts),
                "seed": seeds.get(str(path)),
            }
        )
    counts = {r["rollouts"] for r in rows}
    if len(counts) > 1:
        raise ValueError(f"candidates have different numbers of rollouts {sorted(counts)}")

    rows.sort(key=lambda r: rule_key(r["lifted"], r["placed"], r["seed"], r["path"]))
    for rank, row in enumerate(rows, start=1):
        row["rank"] = rank
    return rows


def selection_markdown(rows: list[dict], positions: list[float], trials: int, seed: int) -> str:
    """The ranking as a Markdown table, selected row first."""
    where = ", ".join(f"{p:g}" for p in positions)
    lines = [
        f"Validation: positions {where}, {trials} trials each, perturbation seed {seed}.",
        "",
        "| rank | checkpoint | training seed | lifted | placed | success |",
        "|---|---|---|---|---|---|",
    ]
    for row in rows:
        name = Path(row["path"]).as_posix()
        seed_text = "-" if row["seed"] is None else str(row["seed"])
        mark = " **(selected)**" if row["rank"] == 1 else ""
        lines.append(
            f"| {row['rank']} | `{name}`{mark} | {seed_text} | {row['lifted']}/{row['rollouts']}"
            f" | {row['placed']}/{row['rollouts']} | {100 * row['success']:.1f} % |"
        )
    return "\n".join(lines) + "\n"


def write_selection(
    out: Path, rows: list[dict], positions: list[float], trials: int, seed: int, **extra
) -> dict:
    """``OUT/selection.json`` (the rule, the validation's settings, the chosen path, the ranking
    and ``extra``) and ``OUT/selection.md``; returns what was written to the JSON."""
    selection = {
        "rule": RULE,
        "positions": [float(p) for p in positions],
        "trials": trials,
        "seed": seed,
        "selected": rows[0]["path"],
        **extra,
        "ranking": rows,
    }
    write_json_atomic(out / "selection.json", selection)
    (out / "selection.md").write_text(selection_markdown(rows, positions, trials, seed))
    return selection


def main(argv: list[str] | None = None) -> int:
    import argparse
    import sys

    from learning.checkpoint import CheckpointError, load_checkpoint
    from learning.evaluate import (
        Interrupted,
        add_rollout_arguments,
        check_rollout_arguments,
        evaluate,
    )

    parser = argparse.ArgumentParser(
        prog="bilateral-select",
        description="Choose among trained policies (training seeds, checkpoints) by "
        "closed-loop validation rollouts at the training positions: most objects lifted, then "
        "most placed, then the lower training seed. Writes bilateral-eval's success table of "
        "the validation rollouts and selection.{json,md} into OUT.",
        epilog="Keep the validation seed apart from the seed of any table you report "
        "(Table I's is 0); the positions default to the paper's training positions, so the "
        "positions between them stay unseen by the choice.",
    )
    from bilateral.tasks import task_names

    parser.add_argument(
        "--task",
        choices=task_names(),
        default="pick-place",
        help="what the candidates do (bilateral.tasks; default pick-place)",
    )
    add_rollout_arguments(
        parser,
        policy_help="candidate checkpoints (at least 2)",
        positions=None,
        positions_help="validation positions (default: the training positions 0 1 2 3 4)",
        seed=None,
        seed_help=f"seed of the validation rollouts (default {VALIDATION_SEED}; --task wipe: 1, "
        "the validation seeds 70,000 + 100 i + t)",
    )
    wipe = parser.add_argument_group("--task wipe")
    wipe.add_argument(
        "--heights",
        type=float,
        nargs="+",
        metavar="CM",
        help="validation pad heights [cm] (default the 11 -0.5..4.5)",
    )
    wipe.add_argument(
        "--horizon-scale",
        type=float,
        default=1.0,
        help="rollout length as a multiple of the padded demonstration length (default 1)",
    )
    parser.add_argument("--force", action="store_true", help="overwrite an existing selection")
    from learning.executors import ExecutorError, add_executor_arguments, check_executor_arguments

    add_executor_arguments(parser)
    args = parser.parse_args(argv)
    check_executor_arguments(parser, args)
    resolved = [p.resolve() for p in args.policy]
    if len(set(resolved)) != len(resolved):
        parser.error("--policy: a checkpoint is given twice")
    if len(args.policy) < 2:
        parser.error("--policy: give at least two candidates to choose from")
    if args.task == "wipe":
        from learning.wipe_select import WIPE_VALIDATION_SEED, main_wipe

        args.seed = WIPE_VALIDATION_SEED if args.seed is None else args.seed
        args_positions, args.positions = args.positions, []
        check_rollout_arguments(parser, args, args.out / "selection.json")
        args.positions = args_positions
        return main_wipe(args, parser)
    if args.heights is not None or args.horizon_scale != 1.0:
        parser.error("--heights and --horizon-scale are for --task wipe")
    if args.positions is None:
        args.positions = list(TRAINING_POSITIONS)
    if args.seed is None:
        args.seed = VALIDATION_SEED
    check_rollout_arguments(parser, args, args.out / "selection.json")
    try:
        seeds = {str(p): training_seed(load_checkpoint(p)) for p in args.policy}
    except CheckpointError as exc:
        print(f"bilateral-select: error: {exc}", file=sys.stderr)
        return 2
    from bilateral.signals import graceful_stop

    try:
        with graceful_stop() as stop:
            report = evaluate(
                args.policy,
                args.positions,
                args.trials,
                args.out,
                args.workers,
                args.seed,
                progress=not args.no_progress,
                resume=args.resume,
                rollout_names=rollout_names(args.policy),
                stop=stop,
                executor=args.executor,
                address=args.address,
            )
    except ExecutorError as exc:
        print(f"bilateral-select: error: {exc}", file=sys.stderr)
        return 2
    except Interrupted as exc:
        print(
            f"bilateral-select: stopped by {exc}; finished rollouts are in {args.out}/rollouts/ "
            "(run again with --resume to continue)",
            file=sys.stderr,
        )
        return 130
    rows = rank_candidates(report, seeds)
    write_selection(args.out, rows, args.positions, args.trials, args.seed)
    table = (args.out / "selection.md").read_text()
    print(table)
    print(f"wrote {args.out}/selection.json, selection.md and the validation's success table")
    print(rows[0]["path"])
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
