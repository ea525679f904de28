"""Evaluation (``bilateral-eval``): success over object positions x trials, in parallel.

Each rollout is :func:`learning.autonomous.run_policy` with its own seed, so trials differ by
the object's placement (a few mm) and the follower's initial pose (+-0.01 rad); success is the
paper's criterion, the object lifted off the table (Task design). Several ``--policy`` give
several rows of one table laid out like the paper's Table I. Every rollout's policy inputs are
saved under ``DIR/rollouts/`` for ``bilateral-attribution``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
from pathlib import Path

import numpy as np

from bilateral.storage import write_json_atomic
from learning.executors import run_local, run_ray
from robot_model import seeds

#: The paper's Table I: success [%] at the 11 evaluation positions (-0.5, 0, ..., 4.5; 5 trials
#: each), then the total, per (encoder, each-layer input). The one copy the tools compare with.
#: The totals are the paper's as printed. Three of them are the mean of their row; the CNN+MLP
#: w/o row's rates average to 27.3 % (15 of 55), not the printed 29.1 % (16 of 55), so one of
#: its printed cells or its total is off by one trial (tests/test_seed_spread.py checks this).
PAPER_TABLE1: dict[tuple[str, bool], tuple[float, ...]] = {
    ("mlp", False): (20, 80, 100, 80, 20, 0, 0, 0, 0, 0, 0, 29.1),
    ("mlp", True): (100, 60, 100, 100, 100, 80, 100, 100, 80, 60, 0, 80.0),
    ("spatial-softmax", False): (80, 40, 60, 0, 60, 0, 20, 0, 0, 0, 0, 23.6),
    ("spatial-softmax", True): (100, 100, 100, 100, 100, 80, 100, 100, 80, 80, 100, 94.5),
}
#: The positions of PAPER_TABLE1's columns (sim.GRID_POSITIONS, the paper's grid).
PAPER_TABLE1_POSITIONS: tuple[float, ...] = (-0.5, 0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5)

_POLICIES: dict = {}
#: Run options of a rollout: held commands, the in-process link (what bilateral-run does by
#: default). Rollouts cached without options were run with these.
_DEFAULT_OPTIONS = {"interpolate": False, "link": None, "image_lowpass_hz": 0.0}


class Interrupted(RuntimeError):
    """SIGINT/SIGTERM stopped the evaluation; finished rollouts are kept for ``--resume``."""


#: The most evaluation processes (each holds a scene, a renderer and a policy).
MAX_WORKERS = 64


def rollout_names(paths: list[Path]) -> list[str]:
    """A distinct folder name under ``OUT/rollouts/`` per checkpoint: its stem, or
    ``<parent>_<stem>`` where stems repeat (``runs/*/average.pt``), or an index prefix."""
    stems = [p.stem for p in paths]
    if len(set(stems)) == len(stems):
        return stems
    named = [f"{p.parent.name}_{p.stem}" for p in paths]
    if len(set(named)) == len(named):
        return named
    return [f"{i}_{n}" for i, n in enumerate(named)]


def model_label(state: dict, path: Path) -> dict:
    """Table I's row header: the encoder and whether the image enters each layer, as the
    policy's family words them (learning.families), and the family."""
    from learning.families import get_family
    from learning.runner import checkpoint_config

    config = checkpoint_config(state, path)
    label = dict(get_family(config.family).label(config.model))
    if state.get("ensemble"):  # learning.ensemble: the mean of several trained policies
        label["encoder"] = f"{label['encoder']} (ensemble of {len(state['ensemble'])})"
    return {**label, "family": config.family, "path": str(path)}


def _cached_row(job: tuple) -> dict | None:
    """The rollout's row from an earlier run in ``OUT/rollouts/`` (``--resume``: same seed,
    checkpoint bytes and run options, its .npz present), else None."""
    policy_path, position, trial, seed, rollout_dir, digest, options = job
    name = f"p{position:+.1f}_t{trial}.npz"
    cached = Path(rollout_dir) / f"{Path(name).stem}.json"
    if digest is None or not cached.exists() or not (Path(rollout_dir) / name).exists():
        return None
    try:
        done = json.loads(cached.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):  # torn by a crash: run it again
        return None
    same_options = {**_DEFAULT_OPTIONS, **done.get("options", {})} == options
    if done.get("seed") == seed and done.get("checkpoint_sha256") == digest and same_options:
        return done
    return None


def _run_rollout(job: tuple, loaded: tuple) -> tuple[dict, dict]:
    """One rollout of the loaded ``(policy, state)``: its row and its arrays (not written)."""
    import torch

    from learning.autonomous import run_policy

    torch.set_num_threads(1)
    policy_path, position, trial, seed, rollout_dir, digest, options = job
    policy, state = loaded
    link, watchdog = None, None
    if options["link"] is not None:
        from bilateral.link_cli import link_from_spec

        link, watchdog = link_from_spec(options["link"])
    try:
        result = run_policy(
            policy,
            state,
            position,
            seed,
            interpolate=options["interpolate"],
            link=link,
            watchdog=watchdog,
            image_lowpass_hz=options["image_lowpass_hz"],
        )
    finally:
        if link is not None:
            link.close()
    arrays = {"features": result.features, "frames": result.frames,
              "predictions": result.predictions}  # fmt: skip
    row = {
        **result.report,
        "trial": trial,
        "rollout": f"p{position:+.1f}_t{trial}.npz",
        "checkpoint_sha256": digest,
        "options": options,
    }
    return row, arrays


def _store(job: tuple, row: dict, arrays: dict) -> dict:
    rollout_dir = Path(job[4])
    np.savez_compressed(rollout_dir / row["rollout"], **arrays)
    # Written last: its presence means the rollout (and its .npz) is complete.
    write_json_atomic(rollout_dir / f"{Path(row['rollout']).stem}.json", row, indent=None)
    return row


def _rollout(job: tuple) -> dict:
    """A local worker's rollout: read back (``--resume``) or run and written here."""
    from learning.runner import load_policy

    done = _cached_row(job)
    if done is not None:
        return done  # resumed evaluation: this rollout of this checkpoint finished before
    policy_path = job[0]
    if policy_path not in _POLICIES:
        _POLICIES[policy_path] = load_policy(policy_path)
    return _store(job, *_run_rollout(job, _POLICIES[policy_path]))


def _remote_rollout(job: tuple, checkpoints: dict) -> tuple[dict, dict]:
    """A Ray task's rollout: the policy from the bytes the driver put in the object store
    (``checkpoints``: path -> bytes; an ensemble file is read from its path), its row and
    arrays returned for the driver to write."""
    from learning.runner import load_policy

    path = worker_copy(job[0], checkpoints.get(job[0]))
    if str(path) not in _POLICIES:
        _POLICIES[str(path)] = load_policy(path)
    return _run_rollout(job, _POLICIES[str(path)])


def worker_copy(policy_path: str, data: bytes | None) -> Path:
    """Where a worker reads a checkpoint: its own copy of ``data`` (the bytes from the object
    store), named by their SHA-256 in the temporary directory, or ``policy_path`` itself (an
    ensemble file, read from its shared path)."""
    import hashlib
    import tempfile

    if data is None:
        return Path(policy_path)
    digest = hashlib.sha256(data).hexdigest()
    path = Path(tempfile.gettempdir()) / f"bilateral-policy-{digest[:16]}{Path(policy_path).suffix}"
    if not path.exists() or hashlib.sha256(path.read_bytes()).hexdigest() != digest:
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_bytes(data)
        os.replace(tmp, path)
    return path


def _run_on_ray(jobs, workers, bar, stop, interrupted, address) -> list:
    """The rollouts not already in OUT/rollouts/ as Ray tasks, each checkpoint shipped once;
    the driver writes each finished rollout's files, as a local worker does."""
    rows: list = [_cached_row(job) for job in jobs]
    todo = [i for i, row in enumerate(rows) if row is None]
    bar.update(len(jobs) - len(todo))
    if not todo:
        return rows
    paths = {jobs[i][0] for i in todo}
    checkpoints = {p: Path(p).read_bytes() for p in sorted(paths) if Path(p).suffix == ".pt"}

    def store(k: int, result: tuple) -> dict:  # written as it arrives: --resume continues
        rows[todo[k]] = _store(jobs[todo[k]], *result)
        return rows[todo[k]]

    run_ray(_remote_rollout, [jobs[i] for i in todo], workers, bar, stop, interrupted, address,
            shared=checkpoints, on_result=store)  # fmt: skip
    return rows


def evaluate(
    policies: list[Path],
    positions: list[float],
    trials: int,
    out: Path,
    workers: int = 1,
    seed: int = 0,
    progress: bool = True,
    resume: bool = False,
    rollout_names: list[str] | None = None,
    interpolate: bool = False,
    link: dict | None = None,
    stop=None,
    image_lowpass_hz: float = 0.0,
    executor: str = "local",
    address: str | None = None,
) -> dict:
    """Every policy at every position x trial; writes success.{json,csv,md,png} into ``out``.
    ``executor`` ``"ray"`` runs the rollouts as tasks on a Ray cluster at ``address``
    (learning.executors; the same table, byte for byte).

    With ``resume``, a rollout whose result is already in ``out/rollouts/`` (same checkpoint
    bytes, same seed) is read back instead of run again, so a killed evaluation continues.
    ``rollout_names`` names each policy's folder under ``out/rollouts/`` (default ``model<m>``).
    ``interpolate`` and ``link`` (:func:`bilateral.link_cli.link_spec`) are bilateral-run's run
    options, ``image_lowpass_hz`` its run-time image-feature filter (0 = off). ``stop()`` true
    ends it early with :class:`Interrupted`."""
    from tqdm import tqdm

    from learning.ensemble import policy_digest, policy_state

    out.mkdir(parents=True, exist_ok=True)
    labels, jobs = {}, []
    for m, path in enumerate(policies):
        state = policy_state(path)  # fail early on a bad checkpoint or ensemble file
        labels[str(path)] = model_label(state, path)
        digest = policy_digest(path) if resume else None
        rollout_dir = out / "rollouts" / (rollout_names[m] if rollout_names else f"model{m}")
        rollout_dir.mkdir(parents=True, exist_ok=True)
        for p in positions:
            for t in range(trials):
                jobs.append(
                    (
                        str(path),
                        float(p),
                        t,
                        seeds.rollout_seed(seed, t, p),
                        str(rollout_dir),
                        digest,
                        {
                            "interpolate": bool(interpolate),
                            "link": link,
                            "image_lowpass_hz": float(image_lowpass_hz),
                        },
                    )
                )
    bar = tqdm(total=len(jobs), desc="eval", disable=not progress)

    def interrupted() -> Interrupted:
        return Interrupted(getattr(stop, "signal_name", "stop"))

    try:
        if executor == "ray":
            rows = _run_on_ray(jobs, workers, bar, stop, interrupted, address)
        else:
            rows = run_local(_rollout, jobs, workers, bar, stop, interrupted)
    finally:
        bar.close()
    results: dict[str, list] = {str(p): [] for p in policies}
    for job, row in zip(jobs, rows, strict=True):  # the table in job order
        results[job[0]].append(row)
    table = {}
    for path, rows in results.items():
        per_position = {}
        for p in positions:
            runs = [r for r in rows if r["position"] == float(p)]
            per_position[f"{p:g}"] = {
                "trials": [bool(r["lifted"]) for r in runs],
                "success_rate": float(np.mean([r["lifted"] for r in runs])),
                "placed_rate": float(np.mean([r["placed"] for r in runs])),
            }
        total = float(np.mean([r["lifted"] for r in rows]))
        table[path] = {
            "label": labels[path],
            "positions": per_position,
            "total": total,
            "rollouts": rows,
        }
    report = {"positions": [float(p) for p in positions], "trials": trials, "models": table}
    write_json_atomic(out / "success.json", report)
    _write_csv(out / "success.csv", report)
    _write_markdown(out / "success.md", report)
    _plot(out / "success.png", report)
    return report


def _write_csv(path: Path, report: dict) -> None:
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["model", "position", "trial", "lifted", "placed", "guard_events"])
        for model in report["models"].values():
            for r in model["rollouts"]:
                writer.writerow(
                    [
                        model["label"]["path"],
                        r["position"],
                        r["trial"],
                        int(r["lifted"]),
                        int(r["placed"]),
                        json.dumps(r["guard_events"]),
                    ]
                )


def _write_markdown(path: Path, report: dict) -> None:
    positions = report["positions"]
    head = "| model | each layer input | " + " | ".join(f"{p:g}" for p in positions) + " | total |"
    lines = [
        f"Success rate [%] over {report['trials']} trials per position (object lifted)",
        "",
        head,
        "|" + "---|" * (len(positions) + 3),
    ]
    for model in report["models"].values():
        label = model["label"]
        cells = [f"{100 * model['positions'][f'{p:g}']['success_rate']:.0f}" for p in positions]
        lines.append(
            f"| {label['encoder']} | {label['each_layer_input']} | "
            + " | ".join(cells)
            + f" | {100 * model['total']:.1f} |"
        )
    lines += [
        "",
        "Checkpoints: " + "; ".join(m["label"]["path"] for m in report["models"].values()),
    ]
    path.write_text("\n".join(lines) + "\n")


def _plot(path: Path, report: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    positions = report["positions"]
    models = list(report["models"].values())
    width = 0.8 / max(1, len(models))
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for k, model in enumerate(models):
        rates = [100 * model["positions"][f"{p:g}"]["success_rate"] for p in positions]
        xs = np.arange(len(positions)) + (k - (len(models) - 1) / 2) * width
        label = model["label"]
        ax.bar(xs, rates, width, label=f"{label['encoder']} {label['each_layer_input']}")
    ax.set_xticks(np.arange(len(positions)), [f"{p:g}" for p in positions])
    ax.set_xlabel("object position")
    ax.set_ylabel("success [%]")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def add_rollout_arguments(
    parser: argparse.ArgumentParser,
    policy_help: str,
    positions: list[float],
    positions_help: str,
    seed: int,
    seed_help: str,
) -> None:
    """The flags bilateral-eval and bilateral-select share: --policy, --positions, --trials,
    --out, --workers, --seed, --resume, --no-progress (see :func:`check_rollout_arguments`)."""
    parser.add_argument(
        "--policy", type=Path, nargs="+", required=True, action="extend", help=policy_help
    )
    parser.add_argument(
        "--positions", type=float, nargs="+", default=positions, help=positions_help
    )
    parser.add_argument("--trials", type=int, default=5, help="trials per position (default 5)")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--workers", type=int, default=1, help="parallel processes")
    parser.add_argument("--seed", type=int, default=seed, help=seed_help)
    parser.add_argument(
        "--resume",
        action="store_true",
        help="reuse rollouts already in OUT/rollouts/ (same checkpoint and seed)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def check_rollout_arguments(parser: argparse.ArgumentParser, args, table: Path) -> None:
    """Exit 2 on a position off the grid, a count below 1, or an existing ``table`` without
    --force or --resume (nothing on disk is overwritten)."""
    from sim.scene import PositionError, grid_to_xy

    try:
        for p in args.positions:
            grid_to_xy(p)
    except PositionError as exc:
        parser.error(f"--positions: {exc}")
    if args.trials < 1 or not 1 <= args.workers <= MAX_WORKERS:
        parser.error(f"--trials must be >= 1 and --workers between 1 and {MAX_WORKERS}")
    if args.seed < 0:
        parser.error(f"--seed {args.seed}: expected >= 0")
    if table.exists() and not (args.force or args.resume):
        parser.exit(
            2,
            f"{parser.prog}: error: {table} exists; pass --resume to continue it or --force to "
            "overwrite\n",
        )


def main(argv: list[str] | None = None) -> int:
    from bilateral.tasks import task_names
    from learning.checkpoint import CheckpointError
    from sim import GRID_POSITIONS

    parser = argparse.ArgumentParser(
        prog="bilateral-eval",
        description="Success rate of trained policies over a task's grid (object positions, "
        "pad heights) and trials.",
    )
    parser.add_argument(
        "--task",
        choices=task_names(),
        default="pick-place",
        help="what the policy does (bilateral.tasks; default pick-place, Table I's layout)",
    )
    add_rollout_arguments(
        parser,
        policy_help="checkpoint(s) or ensemble file(s) (*.toml, learning/ensemble.py); each is "
        "one row of the table (--task wipe: one)",
        positions=None,
        positions_help="object positions (default: the paper's 11)",
        seed=0,
        seed_help="base seed of the perturbations (--task wipe: 0 the evaluation of results/, 1 "
        "the closed-loop validation)",
    )
    wipe = parser.add_argument_group("--task wipe")
    wipe.add_argument(
        "--heights",
        type=float,
        nargs="+",
        metavar="CM",
        help="pad heights [cm] (default: the 11 evaluation heights -0.5..4.5; each -1..5, their "
        "seeds on the same 0.5 cm grid)",
    )
    wipe.add_argument(
        "--stiffness",
        type=float,
        metavar="N_PER_M",
        help="the pad's stiffness [N/m] (default 1000, the demonstrations'; 100..10000)",
    )
    wipe.add_argument(
        "--horizon-scale",
        type=float,
        default=1.0,
        help="rollout length as a multiple of the checkpoint's padded demonstration length, "
        "rounded up to a 50 Hz step (default 1, as Table I's evaluation; 0.1..10)",
    )
    from bilateral.tasks.cli import add_points_argument

    add_points_argument(parser)
    parser.add_argument("--force", action="store_true", help="overwrite an existing OUT table")
    parser.add_argument(
        "--interpolate",
        action="store_true",
        help="ramp theta between policy steps instead of holding it (as bilateral-run)",
    )
    parser.add_argument(
        "--image-lowpass-hz",
        type=float,
        default=0.0,
        help="low-pass the image features at run time at this cutoff [Hz], 1st order at 50 Hz "
        "(default 0 = off, as in training; a diagnostic for flickering keypoints)",
    )
    from bilateral.link_cli import add_link_arguments, link_spec

    add_link_arguments(parser)
    from learning.executors import ExecutorError, add_executor_arguments, check_executor_arguments

    add_executor_arguments(parser)
    args = parser.parse_args(argv)
    check_executor_arguments(parser, args)
    if args.task != "pick-place":
        return _main_task(args, parser)
    if args.heights is not None or args.stiffness is not None or args.horizon_scale != 1.0:
        parser.error("--heights, --stiffness and --horizon-scale are for --task wipe")
    if args.points is not None:
        parser.error("--points: not for --task pick-place (its grid is --positions)")
    if args.positions is None:
        args.positions = list(GRID_POSITIONS)
    check_rollout_arguments(parser, args, args.out / "success.json")
    from learning.runner import check_image_lowpass_hz

    try:
        check_image_lowpass_hz(args.image_lowpass_hz)
    except ValueError as exc:
        parser.error(f"--image-lowpass-hz: {exc}")
    link = link_spec(args, parser)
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
                interpolate=args.interpolate,
                link=link,
                stop=stop,
                image_lowpass_hz=args.image_lowpass_hz,
                executor=args.executor,
                address=args.address,
            )
    except (CheckpointError, ExecutorError) as exc:
        print(f"bilateral-eval: error: {exc}", file=sys.stderr)
        return 2
    except Interrupted as exc:
        print(
            f"bilateral-eval: stopped by {exc}; finished rollouts are in {args.out}/rollouts/ "
            "(run again with --resume to continue)",
            file=sys.stderr,
        )
        return 130
    print((args.out / "success.md").read_text())
    print(f"wrote {args.out}/success.json, success.csv, success.md, success.png, rollouts/")
    del report
    return 0


def _main_task(args, parser: argparse.ArgumentParser) -> int:
    """``bilateral-eval --task NAME`` for a task other than pick-and-place (bilateral.tasks):
    one policy over the task's grid, its own evaluation function."""

    from bilateral.signals import graceful_stop
    from bilateral.tasks import get_task
    from bilateral.tasks.cli import task_points_and_options
    from learning.checkpoint import CheckpointError
    from learning.executors import ExecutorError

    task = get_task(args.task)
    if len(args.policy) != 1:
        parser.error(f"--task {task.name}: one --policy per --out")
    points, options = task_points_and_options(
        parser, args, task, "eval",
        refused=(("--interpolate", args.interpolate),
                 ("--image-lowpass-hz", args.image_lowpass_hz != 0.0),
                 ("--link", args.link != "local")),
    )  # fmt: skip
    args.positions = []
    check_rollout_arguments(parser, args, args.out / "success.json")
    evaluate_task = task.resolve("evaluate")
    if args.executor != "local":
        import inspect

        params = inspect.signature(evaluate_task).parameters.values()
        if not any(p.name == "executor" or p.kind is p.VAR_KEYWORD for p in params):
            parser.error(f"--executor {args.executor}: task {task.name}'s evaluation runs locally")
        options = {**options, "executor": args.executor, "address": args.address}
    try:
        with graceful_stop() as stop:
            report = evaluate_task(
                args.policy[0],
                points,
                args.trials,
                args.out,
                args.workers,
                args.seed,
                progress=not args.no_progress,
                resume=args.resume,
                stop=stop,
                **options,
            )
    except (CheckpointError, ExecutorError, OSError, ValueError) as exc:
        print(f"bilateral-eval: error: {exc}", file=sys.stderr)
        return 2
    except Interrupted as exc:
        print(
            f"bilateral-eval: stopped by {exc}; finished rollouts are in {args.out}/rollouts/ "
            "(run again with --resume to continue)",
            file=sys.stderr,
        )
        return 130
    print((args.out / "success.md").read_text(), end="")
    print(f"{args.policy[0]}: {report['success_rate']:.1%}; wrote {args.out}/success.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
