"""Choosing among force-task policies by closed-loop validation (``bilateral-select --task
wipe``): each candidate (training seeds, the epochs a run kept) wipes the pad at the validation
seeds (``robot_model.seeds.wipe_trial_seed`` with seed 1, never an evaluation's), and the rule
ranks them.

The rule: most wipes that succeed; ties go to more ink erased (the mean over the rollouts),
then to the later epoch (a run that trained longer), then to the lower training seed, then to
the path's name, so the choice never depends on the order the candidates were given in. The
open-loop validation loss does not make this choice: on the force task it did not tell a seed
that wipes 38 % from one that wipes 91 % (results/wipe_contact: 0.154 against 0.156).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from bilateral.storage import write_json_atomic

#: The evaluation seed of the validation rollouts (``--seed``): 70,000 + 100 i + t.
WIPE_VALIDATION_SEED = 1
RULE = "most wipes, then most ink erased, then the later epoch, then the lower training seed"


def wipe_rule_key(successes: int, erased: float, epoch, seed, name: str) -> tuple:
    """The rule's sort key (smaller = better); a missing epoch or seed sorts last."""
    return (
        -successes,
        -round(float(erased), 6),
        math.inf if epoch is None else -int(epoch),
        math.inf if seed is None else int(seed),
        name,
    )


def rank_wipe_candidates(reports: dict[str, dict], states: dict[str, dict]) -> list[dict]:
    """``reports``: each candidate's path -> its validation ``success.json``; ``states``: its
    checkpoint (for the epoch and the training seed). Rows best first, with ``rank``."""
    from learning.checkpoint import training_seed

    rows = []
    for path, report in reports.items():
        rollouts = report["rollouts"]
        if not rollouts:
            raise ValueError(f"{path}: no validation rollouts")
        state = states.get(path, {})
        rows.append(
            {
                "path": str(path),
                "successes": sum(bool(r["success"]) for r in rollouts),
                "rollouts": len(rollouts),
                "erased_fraction": round(
                    float(np.mean([r["erased_fraction"] for r in rollouts])), 4
                ),
                "epoch": state.get("epoch"),
                "seed": training_seed(state),
            }
        )
    if len({r["rollouts"] for r in rows}) > 1:
        raise ValueError(
            f"candidates have different numbers of rollouts {[r['rollouts'] for r in rows]}"
        )
    rows.sort(key=lambda r: wipe_rule_key(r["successes"], r["erased_fraction"], r["epoch"],
                                          r["seed"], r["path"]))  # fmt: skip
    for rank, row in enumerate(rows, start=1):
        row["rank"] = rank
    return rows


def wipe_selection_markdown(rows: list[dict], heights_cm, trials: int, seed: int) -> str:
    where = ", ".join(f"{h:g}" for h in heights_cm)
    lines = [
        f"Validation: pad heights {where} cm, {trials} trials each, evaluation seed {seed}.",
        f"Rule: {RULE}.",
        "",
        "| rank | checkpoint | epoch | training seed | wipes | ink erased |",
        "|---|---|---|---|---|---|",
    ]
    for row in rows:
        mark = " **(selected)**" if row["rank"] == 1 else ""
        epoch = "-" if row["epoch"] is None else str(row["epoch"] + 1)
        seed_text = "-" if row["seed"] is None else str(row["seed"])
        lines.append(
            f"| {row['rank']} | `{Path(row['path']).as_posix()}`{mark} | {epoch} | {seed_text} "
            f"| {row['successes']}/{row['rollouts']} | {row['erased_fraction']:.2f} |"
        )
    return "\n".join(lines) + "\n"


def main_wipe(args, parser) -> int:
    """``bilateral-select --task wipe``: validate every candidate, rank, write selection.*."""
    import sys

    from bilateral.signals import graceful_stop
    from bilateral.tasks import TaskError, get_task
    from bilateral.tasks.wipe import check_wipe_options
    from learning.checkpoint import CheckpointError, load_checkpoint
    from learning.evaluate import Interrupted, rollout_names
    from learning.executors import ExecutorError
    from learning.wipe_eval import evaluate_wipe

    task = get_task("wipe")
    if args.positions is not None:
        parser.error(f"--positions: not for --task wipe (its grid is {task.grid_flag})")
    seed = args.seed
    if seed == 0:
        parser.error("--seed 0 is the evaluation's: a choice on it selects by the figure reported")
    heights = task.eval_grid if args.heights is None else tuple(args.heights)
    try:
        for h in heights:
            task.check_point(h)
    except TaskError as exc:
        parser.error(f"--heights: {exc}")
    check_wipe_options(parser, None, args.horizon_scale)
    try:
        states = {str(p): load_checkpoint(p) for p in args.policy}
    except CheckpointError as exc:
        print(f"bilateral-select: error: {exc}", file=sys.stderr)
        return 2
    reports = {}
    try:
        with graceful_stop() as stop:
            for path, name in zip(args.policy, rollout_names(args.policy), strict=True):
                reports[str(path)] = evaluate_wipe(
                    path, tuple(round(h / 100.0, 6) for h in heights), args.trials,
                    args.out / name, args.workers, seed, progress=not args.no_progress,
                    resume=args.resume, stop=stop, horizon_scale=args.horizon_scale,
                    executor=args.executor, address=args.address,
                )  # fmt: skip
    except Interrupted as exc:
        print(f"bilateral-select: stopped by {exc}; run again with --resume", file=sys.stderr)
        return 130
    except (ValueError, ExecutorError) as exc:
        print(f"bilateral-select: error: {exc}", file=sys.stderr)
        return 2
    rows = rank_wipe_candidates(reports, states)
    table = wipe_selection_markdown(rows, heights, args.trials, seed)
    summary = {"rule": RULE, "seed": seed, "heights_cm": list(heights), "trials": args.trials}
    write_json_atomic(args.out / "selection.json", {**summary, "ranking": rows})
    (args.out / "selection.md").write_text(table)
    print(table)
    print(rows[0]["path"])
    return 0
