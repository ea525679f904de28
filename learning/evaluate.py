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
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

_POLICIES: dict = {}


def model_label(state: dict, path: Path) -> dict:
    """Table I's row header: the encoder and whether the image enters each layer."""
    from learning.config import ModelConfig

    model = state["config"]["model"]
    encoder = "CNN + MLP" if model["encoder"] == "mlp" else "CNN + spatial softmax"
    mask = ModelConfig(
        **{k: tuple(v) if isinstance(v, list) else v for k, v in model.items()}
    ).mask()
    if all(mask):
        each = "w/"
    elif not any(mask[1:]):
        each = "w/o"
    else:  # a partial mask: which layers (LSTM 1..L, then the output layer) get the image
        each = "layers " + "".join("1" if m else "0" for m in mask)
    return {"encoder": encoder, "each_layer_input": each, "path": str(path)}


def _rollout(job: tuple) -> dict:
    import torch

    from learning.autonomous import run_policy
    from learning.checkpoint import policy_from_checkpoint

    torch.set_num_threads(1)
    policy_path, position, trial, seed, rollout_dir, digest = job
    name = f"p{position:+.1f}_t{trial}.npz"
    cached = Path(rollout_dir) / f"{Path(name).stem}.json"
    if digest is not None and cached.exists() and (Path(rollout_dir) / name).exists():
        done = json.loads(cached.read_text())
        if done.get("seed") == seed and done.get("checkpoint_sha256") == digest:
            return done  # resumed evaluation: this rollout of this checkpoint finished before
    if policy_path not in _POLICIES:
        _POLICIES[policy_path] = policy_from_checkpoint(policy_path)
    policy, state = _POLICIES[policy_path]
    result = run_policy(policy, state, position, seed)
    np.savez_compressed(
        Path(rollout_dir) / name,
        features=result.features,
        frames=result.frames,
        predictions=result.predictions,
    )
    row = {**result.report, "trial": trial, "rollout": name, "checkpoint_sha256": digest}
    # Written last: its presence means the rollout (and its .npz) is complete.
    cached.write_text(json.dumps(row) + "\n")
    return row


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
) -> dict:
    """Every policy at every position x trial; writes success.{json,csv,md,png} into ``out``.

    With ``resume``, a rollout whose result is already in ``out/rollouts/`` (same checkpoint
    bytes, same seed) is read back instead of run again, so a killed evaluation continues.
    ``rollout_names`` names each policy's folder under ``out/rollouts/`` (default ``model<m>``)."""
    import hashlib

    from tqdm import tqdm

    from learning.checkpoint import load_checkpoint

    out.mkdir(parents=True, exist_ok=True)
    labels, jobs = {}, []
    for m, path in enumerate(policies):
        state = load_checkpoint(path)  # fail early on a bad checkpoint
        labels[str(path)] = model_label(state, path)
        digest = hashlib.sha256(Path(path).read_bytes()).hexdigest() if resume else None
        rollout_dir = out / "rollouts" / (rollout_names[m] if rollout_names else f"model{m}")
        rollout_dir.mkdir(parents=True, exist_ok=True)
        for p in positions:
            for t in range(trials):
                jobs.append(
                    (
                        str(path),
                        float(p),
                        t,
                        seed * 1_000_003 + 1000 * t + int(10 * p) + 77,
                        str(rollout_dir),
                        digest,
                    )
                )
    results: dict[str, list] = {str(p): [] for p in policies}
    if workers > 1:
        import multiprocessing as mp

        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as pool:
            for job, res in zip(
                jobs,
                tqdm(pool.map(_rollout, jobs), total=len(jobs), desc="eval", disable=not progress),
                strict=True,
            ):
                results[job[0]].append(res)
    else:
        for job in tqdm(jobs, desc="eval", disable=not progress):
            results[job[0]].append(_rollout(job))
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
    (out / "success.json").write_text(json.dumps(report, indent=1) + "\n")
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


def main(argv: list[str] | None = None) -> int:
    from learning.checkpoint import CheckpointError
    from sim import GRID_POSITIONS
    from sim.scene import PositionError, grid_to_xy

    parser = argparse.ArgumentParser(
        prog="bilateral-eval",
        description="Success rate of trained policies over object positions and trials.",
    )
    parser.add_argument(
        "--policy",
        type=Path,
        nargs="+",
        required=True,
        action="extend",
        help="checkpoint(s); each is one row of the table",
    )
    parser.add_argument(
        "--positions",
        type=float,
        nargs="+",
        default=list(GRID_POSITIONS),
        help="object positions (default: the paper's 11)",
    )
    parser.add_argument("--trials", type=int, default=5, help="trials per position (default 5)")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--workers", type=int, default=1, help="parallel processes")
    parser.add_argument("--seed", type=int, default=0, help="base seed of the perturbations")
    parser.add_argument(
        "--resume",
        action="store_true",
        help="reuse rollouts already in OUT/rollouts/ (same checkpoint and seed)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    try:
        for p in args.positions:
            grid_to_xy(p)
    except PositionError as exc:
        parser.error(f"--positions: {exc}")
    if args.trials < 1 or args.workers < 1:
        parser.error("--trials and --workers must be >= 1")
    try:
        report = evaluate(
            args.policy,
            args.positions,
            args.trials,
            args.out,
            args.workers,
            args.seed,
            progress=not args.no_progress,
            resume=args.resume,
        )
    except CheckpointError as exc:
        print(f"bilateral-eval: error: {exc}", file=sys.stderr)
        return 2
    print((args.out / "success.md").read_text())
    print(f"wrote {args.out}/success.json, success.csv, success.md, success.png, rollouts/")
    del report
    return 0


if __name__ == "__main__":
    sys.exit(main())
