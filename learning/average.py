"""Weight averaging of checkpoints of one training run (``bilateral-average``).

The uniform average of the weights kept at the end of a run (``[train] keep_every``) is a
checkpoint rule that can be fixed before any evaluation: it smooths the epoch-to-epoch
variation of closed-loop success that no validation loss predicts (results/README.md: flow:
9-31 points between a run's best and last checkpoints), and a one-off loss spike weighs 1/N.
The policy has no batch-norm statistics, so the averaged weights are the whole model.

    bilateral-average --run runs/mlp-w-s0 --last 5          # -> runs/mlp-w-s0/average.pt
    bilateral-average --policy a.pt b.pt --out ab.pt
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import torch

from learning.checkpoint import CheckpointError, load_checkpoint, save_checkpoint_state

KEPT_NAME = re.compile(r"^epoch_(\d{4,})\.pt$")


def kept_checkpoints(run: Path) -> list[Path]:
    """The weights a run kept every ``keep_every`` epochs (``epoch_NNNN.pt``), oldest first."""
    found = [(int(m.group(1)), p) for p in run.glob("epoch_*.pt") if (m := KEPT_NAME.match(p.name))]
    return [p for _, p in sorted(found)]


def tail_checkpoints(run: Path, last: int) -> list[Path]:
    """The ``last`` newest kept checkpoints of ``run``; a CheckpointError if it has fewer, or if
    the newest is not the run's final epoch (a run still training, or stopped early)."""
    if last < 1:
        raise CheckpointError(f"--last must be >= 1, got {last}")
    kept = kept_checkpoints(run)
    if len(kept) < last:
        fix = (
            f"average fewer (at most {len(kept)}) or train longer"
            if kept
            else "train with [train] keep_every > 0"
        )
        raise CheckpointError(
            f"{run}: {len(kept)} kept checkpoint(s) (epoch_NNNN.pt), {last} needed; {fix}"
        )
    final = run / "last.pt"
    if final.exists():
        newest = load_checkpoint(kept[-1])["epoch"]
        if newest != load_checkpoint(final)["epoch"]:
            raise CheckpointError(
                f"{run}: the newest kept checkpoint ({kept[-1].name}) is not the run's last epoch "
                "(a run still training or stopped between kept epochs)"
            )
    return kept[-last:]


def average_checkpoints(paths: list[Path]) -> dict:
    """The checkpoint whose weights are the uniform mean of ``paths``' weights (summed in
    float64). Every checkpoint must have the same model configuration, normalisation and
    training data; the result keeps the newest one's metadata, no optimiser state, and lists
    its sources under ``averaged_from``."""
    if not paths:
        raise CheckpointError("no checkpoints to average")
    states = [load_checkpoint(p) for p in paths]
    first = states[0]
    for path, state in zip(paths[1:], states[1:], strict=True):
        for key in ("config", "normalisation", "dataset", "seq_len"):
            if key == "config":
                same = state["config"]["model"] == first["config"]["model"]
            else:
                same = state.get(key) == first.get(key)
            if not same:
                raise CheckpointError(
                    f"{path}: its {key} differs from {paths[0]}'s; only checkpoints of one "
                    "run can be averaged"
                )
    weights = first["model"]
    for path, state in zip(paths, states, strict=True):
        if state["model"].keys() != weights.keys() or any(
            state["model"][k].shape != v.shape for k, v in weights.items()
        ):
            raise CheckpointError(f"{path}: its weights do not match {paths[0]}'s")
    averaged = {}
    for key, value in weights.items():
        if value.is_floating_point():
            total = sum(s["model"][key].to(torch.float64) for s in states)
            averaged[key] = (total / len(states)).to(value.dtype)
        else:  # counters and the like: they must agree
            if any(not torch.equal(s["model"][key], value) for s in states):
                raise CheckpointError(f"{key}: a non-float tensor differs between checkpoints")
            averaged[key] = value.clone()
    newest = max(states, key=lambda s: s["epoch"])
    result = {k: v for k, v in newest.items() if k not in ("model", "optimizer")}
    result["model"] = averaged
    result["optimizer"] = None
    result["averaged_from"] = [
        {"path": str(p), "epoch": int(s["epoch"])} for p, s in zip(paths, states, strict=True)
    ]
    return result


def final_logged_epoch(run: Path) -> int | None:
    """The last epoch (0-based) in ``RUN/log.csv``, None without a log."""
    import csv

    path = run / "log.csv"
    if not path.exists():
        return None
    with path.open() as f:
        rows = list(csv.DictReader(f))
    return int(float(rows[-1]["epoch"])) if rows else None


def pruned_run_average(run: Path, last: int) -> Path:
    """``RUN/average.pt`` of a run whose kept checkpoints were removed after averaging (a
    results folder keeps the averaged model, its log and config, not 5 x the weights). It is
    accepted when it records ``last`` sources and the newest is the final epoch of
    ``RUN/log.csv``; anything else is a CheckpointError."""
    path = run / "average.pt"
    sources = load_checkpoint(path).get("averaged_from") or []
    final = final_logged_epoch(run)
    if len(sources) != last:
        raise CheckpointError(
            f"{path}: averages {len(sources)} checkpoint(s), {last} asked for, and the run has "
            "no kept epoch_NNNN.pt to average again"
        )
    if final is None or max(int(s["epoch"]) for s in sources) != final:
        raise CheckpointError(
            f"{path}: its newest source is not the final epoch of {run / 'log.csv'} "
            f"({final}); the kept checkpoints are gone, so it cannot be checked or remade"
        )
    return path


def run_average(run: Path, last: int) -> tuple[Path, bool]:
    """``RUN/average.pt``, the mean of the run's newest ``last`` kept checkpoints, made when
    missing or when it was made from others; returns (path, whether it was made now). A run
    with no kept checkpoints left but an ``average.pt`` is checked by ``pruned_run_average``."""
    path = run / "average.pt"
    if path.exists() and not kept_checkpoints(run):
        return pruned_run_average(run, last), False
    sources = tail_checkpoints(run, last)
    if path.exists():
        made = [Path(a["path"]).name for a in load_checkpoint(path).get("averaged_from", [])]
        if made == [p.name for p in sources]:
            return path, False
    save_checkpoint_state(path, average_checkpoints(sources))
    return path, True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="bilateral-average",
        description="Average the weights of checkpoints of one run (e.g. the last few kept with "
        "[train] keep_every) into one checkpoint that bilateral-eval / bilateral-run load.",
    )
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--run", type=Path, help="run directory: average its newest kept epoch_NNNN.pt"
    )
    source.add_argument("--policy", type=Path, nargs="+", help="checkpoints to average")
    parser.add_argument(
        "--last", type=int, default=5, help="with --run: how many kept checkpoints (default 5)"
    )
    parser.add_argument("--out", type=Path, help="output checkpoint (default RUN/average.pt)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --out")
    args = parser.parse_args(argv)
    out = args.out
    if out is None:
        if args.run is None:
            parser.error("--out is required with --policy")
        out = args.run / "average.pt"
    if out.exists() and not args.force:
        parser.exit(2, f"bilateral-average: error: {out} exists; pass --force to overwrite\n")
    try:
        paths = tail_checkpoints(args.run, args.last) if args.run else list(args.policy)
        state = average_checkpoints(paths)
    except CheckpointError as exc:
        parser.exit(2, f"bilateral-average: error: {exc}\n")
    save_checkpoint_state(out, state)
    epochs = ", ".join(str(s["epoch"] + 1) for s in state["averaged_from"])
    print(f"wrote {out}: the mean of {len(paths)} checkpoints (epochs {epochs})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
