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

    python tools/image_reliance.py --data results/table1/data \
        --policy results/table1/models/mlp-w-s0.pt results/table1/models/mlp-wo-s0.pt
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from learning.checkpoint import CheckpointError, policy_from_checkpoint
from learning.dataset import DatasetError, build_training_set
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
    return result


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
                f"| {Path(r['policy']).stem} | {w['from_s']:g}-{end} | " + " | ".join(cells) + " |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="image_reliance", description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, required=True, help="dataset directory")
    parser.add_argument("--policy", type=Path, nargs="+", required=True, help="checkpoints")
    parser.add_argument("--json", type=Path, help="also write the figures here (not overwritten)")
    args = parser.parse_args(argv)
    if args.json is not None and args.json.exists():
        print(f"image_reliance: {args.json} exists; not overwritten", file=sys.stderr)
        return 2
    try:
        sets: dict = {}
        results = [reliance(p, args.data, sets) for p in args.policy]
    except (CheckpointError, DatasetError, FileNotFoundError, KeyError) as exc:
        print(f"image_reliance: {exc}", file=sys.stderr)
        return 2
    print(table(results))
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
