"""What a policy's next-step loss asks of the image (diagnostic for results/*/analysis.md).

The validation demonstrations are predicted teacher-forced, as in training, under four image
conditions:

- ``true``: the demonstration's own frames;
- ``first``: its first frame at every step. The camera still shows where the object is, but
  no longer how the arm moves;
- ``first-other``: the first frame of the validation demonstration at another object position
  (0<->4, 1<->3, 2->4). Between ``first`` and ``first-other`` only the object's place differs,
  so their difference is what the object's position is worth to the training loss;
- ``copy``: no network. The leader's next angle is taken to be the follower's present one,
  the loss a predictor gets by continuing the joint inputs (theta_0 only).

Printed per time window: the training loss (MSE over the outputs the loss uses, raw units) and
the base yaw theta_0 alone, the joint that decides which way the arm turns.

Then one figure per policy, the **object ratio**: theta_0's squared error under
``first-other`` divided by that under ``first``, over 1-3 s (the approach). A network that
takes the object's place from the image mispredicts the yaw when the object moves (ratio
above 1); one that ignores the image gives 1. On the 27 committed checkpoints with a measured
closed-loop reach slope, those that follow the object (slope >= 0.5) gave 1.11-1.76 and those
that do not gave 0.93-1.05, one exception aside (results/object_ratio): a rollout-free check,
seconds of CPU, that a run has started to use the image. ``--run`` computes it for every kept
``epoch_NNNN.pt`` of a training run (also while it trains), ``--plot`` draws it over epochs.

    python tools/research/image_reliance.py --data results/table1/data \
        --policy results/table1/models/mlp-w-s0.pt results/table1/models/mlp-wo-s0.pt
    python tools/research/image_reliance.py --data runs/table1_flow/data \
        --run runs/ss800_fresh/runs/ss-w-s5 --plot s5_object_ratio.png
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from learning.average import KEPT_NAME, kept_checkpoints
from learning.checkpoint import CheckpointError
from learning.dataset import DatasetError, build_training_set
from learning.runner import policy_from_checkpoint
from learning.train import LOSS_FEATURES

STEP_S = 0.02  # one 50 Hz step
#: Time windows [s]: the onset, when only the image tells where the object is; the approach
#: and descent; the rest of the task.
WINDOWS_S = ((0.0, 1.0), (1.0, 3.0), (3.0, None))
#: The first frame of a validation demonstration at position p is replaced by that of SWAP[p].
SWAP = {0.0: 4.0, 1.0: 3.0, 2.0: 4.0, 3.0: 1.0, 4.0: 0.0}
#: Phase offsets used (of the 10): two suffice, the others show the same frames.
OFFSETS = (0, 5)
CONDITIONS = ("true", "first", "first-other")
#: The object ratio's window [s] (one of WINDOWS_S) and the ratio from which a policy is taken
#: to use the object's place: between the two groups of results/object_ratio (fixed there
#: after the fact, then tested ahead on results/ss800_fresh's runs).
OBJECT_RATIO_WINDOW_S = (1.0, 3.0)
OBJECT_RATIO_THRESHOLD = 1.08


def positions_of(data: Path) -> dict[str, float]:
    summary = json.loads((data / "summary.json").read_text())
    return {Path(e["file"]).name: float(e["position"]) for e in summary["episodes"]}


def reliance(policy_path: Path, data: Path, sets: dict | None = None) -> dict:
    """Per window: mean training loss and theta_0 squared error under each image condition.
    ``sets`` caches the built sequences by padded length across calls (policies trained on the
    same data share them; building reads every episode's frames)."""
    policy, state = policy_from_checkpoint(policy_path)
    sets = {} if sets is None else sets
    if state["seq_len"] not in sets:
        sets[state["seq_len"]] = build_training_set(data, seq_len=state["seq_len"])
    ts = sets[state["seq_len"]]
    position = positions_of(data)
    by_key = {
        (position[Path(ts.files[ts.episode[r]]).name], int(ts.offset[r])): r
        for r in ts.subset("val")
        if int(ts.offset[r]) in OFFSETS
    }
    pairs = [
        (r, by_key[(SWAP[p], o)])
        for (p, o), r in sorted(by_key.items())
        if (SWAP.get(p), o) in by_key
    ]
    if not pairs:
        raise DatasetError(f"{data}: no validation demonstrations at two of {sorted(SWAP)}")
    rows = np.array([r for r, _ in pairs])
    other = np.array([o for _, o in pairs])
    own_index = torch.as_tensor(ts.image_index[rows])
    index = {
        "true": own_index,
        "first": own_index[:, :1].expand_as(own_index),
        "first-other": torch.as_tensor(ts.image_index[other][:, :1]).expand_as(own_index),
    }
    frames = torch.as_tensor(ts.frames)
    x = torch.as_tensor(ts.inputs[rows])
    y = ts.targets[rows]
    with torch.no_grad():
        err = {
            c: (policy(x, frames=frames, image_index=index[c]).numpy() - y) ** 2 for c in CONDITIONS
        }
    copy_err = (ts.inputs[rows, :, 0] - y[..., 0]) ** 2
    length = np.minimum(ts.lengths[rows], ts.seq_len)
    loss_idx = list(LOSS_FEATURES)
    result = {"policy": str(policy_path), "sequences": len(rows), "windows": []}
    for start_s, end_s in WINDOWS_S:
        a = int(round(start_s / STEP_S))
        ends = [n if end_s is None else min(int(round(end_s / STEP_S)), n) for n in length]
        entry = {"from_s": start_s, "to_s": end_s, "steps": int(sum(b - a for b in ends))}
        for c in CONDITIONS:
            entry[f"loss_{c}"] = float(
                np.concatenate(
                    [err[c][k, a:b][:, loss_idx].mean(1) for k, b in enumerate(ends)]
                ).mean()
            )
            entry[f"theta0_{c}"] = float(
                np.concatenate([err[c][k, a:b, 0] for k, b in enumerate(ends)]).mean()
            )
        entry["theta0_copy"] = float(
            np.concatenate([copy_err[k, a:b] for k, b in enumerate(ends)]).mean()
        )
        result["windows"].append(entry)
    result["object_ratio"] = object_ratio(result)
    return result


def object_ratio(result: dict) -> float:
    """theta_0's squared error with another position's first frame held over that with the
    demonstration's own first frame held, in OBJECT_RATIO_WINDOW_S (1: the object's place is
    not used)."""
    start, end = OBJECT_RATIO_WINDOW_S
    (w,) = [w for w in result["windows"] if (w["from_s"], w["to_s"]) == (start, end)]
    return w["theta0_first-other"] / w["theta0_first"]


def label(policy: str) -> str:
    """A checkpoint's name in the tables: its stem, with the run directory for kept epochs."""
    path = Path(policy)
    return f"{path.parent.name}/{path.stem}" if KEPT_NAME.match(path.name) else path.stem


def ratio_table(results: list[dict]) -> str:
    lines = [
        f"| policy | object ratio ({OBJECT_RATIO_WINDOW_S[0]:g}-{OBJECT_RATIO_WINDOW_S[1]:g} s) "
        f"| uses the object's place (>= {OBJECT_RATIO_THRESHOLD:g}) |",
        "|---|---|---|",
    ]
    for r in results:
        ratio = r["object_ratio"]
        uses = "yes" if ratio >= OBJECT_RATIO_THRESHOLD else "no"
        lines.append(f"| {label(r['policy'])} | {ratio:.3f} | {uses} |")
    return "\n".join(lines)


def plot_ratios(results: list[dict], path: Path) -> None:
    """Object ratio against the kept epoch, one line per run directory."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs: dict[str, list[tuple[int, float]]] = {}
    for r in results:
        policy = Path(r["policy"])
        match = KEPT_NAME.match(policy.name)
        if match:
            runs.setdefault(str(policy.parent), []).append((int(match.group(1)), r["object_ratio"]))
    if not runs:
        raise ValueError("--plot needs kept epoch_NNNN.pt checkpoints (--run)")
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for run, points in runs.items():
        epochs, ratios = zip(*sorted(points), strict=True)
        ax.plot(epochs, ratios, marker=".", label=Path(run).name)
    ax.axhline(OBJECT_RATIO_THRESHOLD, color="k", lw=0.8, ls="--", label="threshold")
    ax.axhline(1.0, color="0.6", lw=0.8)
    ax.set_xlabel("epoch")
    ax.set_ylabel("object ratio (theta_0, 1-3 s)")
    ax.set_title("Does the policy take the object's place from the image? (validation)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def table(results: list[dict]) -> str:
    lines = [
        "| policy | window [s] | loss: true | first | first-other | "
        "theta_0 MSE [rad^2]: true | first | first-other | copy |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        for w in r["windows"]:
            end = "end" if w["to_s"] is None else f"{w['to_s']:g}"
            cells = [f"{w[f'loss_{c}']:.4g}" for c in CONDITIONS]
            cells += [f"{w[f'theta0_{c}']:.3g}" for c in (*CONDITIONS, "copy")]
            lines.append(
                f"| {label(r['policy'])} | {w['from_s']:g}-{end} | " + " | ".join(cells) + " |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="image_reliance", description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, required=True, help="dataset directory")
    parser.add_argument("--policy", type=Path, nargs="+", default=[], help="checkpoints")
    parser.add_argument(
        "--run",
        type=Path,
        nargs="+",
        default=[],
        help="training run directories: every kept epoch_NNNN.pt in each (train with "
        "[train] keep_every)",
    )
    parser.add_argument("--json", type=Path, help="also write the figures here (not overwritten)")
    parser.add_argument(
        "--plot", type=Path, help="with --run: the object ratio over epochs (not overwritten)"
    )
    args = parser.parse_args(argv)
    for out in (args.json, args.plot):
        if out is not None and out.exists():
            print(f"image_reliance: {out} exists; not overwritten", file=sys.stderr)
            return 2
    if args.plot is not None and not args.run:
        print("image_reliance: --plot needs --run", file=sys.stderr)
        return 2
    policies = list(args.policy)
    for run in args.run:
        kept = kept_checkpoints(run) if run.is_dir() else []
        if not kept:
            print(
                f"image_reliance: {run}: no kept epoch_NNNN.pt (a run directory trained with "
                "[train] keep_every was expected)",
                file=sys.stderr,
            )
            return 2
        policies += kept
    if not policies:
        print("image_reliance: give --policy or --run", file=sys.stderr)
        return 2
    try:
        sets: dict = {}
        results = []
        for k, p in enumerate(policies):
            results.append(reliance(p, args.data, sets))
            if len(policies) > 1:
                print(f"[{k + 1}/{len(policies)}] {p}", file=sys.stderr)
    except (CheckpointError, DatasetError, FileNotFoundError, KeyError) as exc:
        print(f"image_reliance: {exc}", file=sys.stderr)
        return 2
    print(table(results))
    print()
    print(ratio_table(results))
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1))
    if args.plot is not None:
        plot_ratios(results, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
