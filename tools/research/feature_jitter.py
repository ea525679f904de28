"""How much a trained policy's image feature and command jump between consecutive 50 Hz steps of
its own evaluation rollouts (diagnostic for failures with many command-guard interventions).

A spatial-softmax keypoint whose map has two competing peaks flips between them from one frame
to the next: its (x, y) jumps by up to the image's width (features lie in [-1, 1]), and with the
image fed to every LSTM layer the command jumps with it, so the command guard rate-limits it and
the grasp fails (results/table1_flow/analysis.md). For each run this re-encodes the frames of the
rollouts under ``RESULTS/rollouts/<run>/`` with ``RESULTS/runs/<run>/<checkpoint>`` (or
``RESULTS/models/<run>.pt``) and reports the largest per-step change of the image feature and of
the predicted joint angles (joints 0-7): median and 99th percentile over steps.

    python tools/research/feature_jitter.py results/table1_flow --runs ss-w-s0 ss-w-s1 \\
        --json jitter.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

ANGLE_COLUMNS = slice(0, 8)  # predicted theta of joints 0-7 [rad] in the policy's output


def step_jumps(policy, frames: np.ndarray) -> np.ndarray:
    """Per step, the largest absolute change of any image feature between consecutive frames
    ((T, 64, 64, 3) uint8 -> (T - 1,))."""
    with torch.no_grad():
        z = policy.encode(torch.from_numpy(np.ascontiguousarray(frames))[None])[0].numpy()
    return np.abs(np.diff(z, axis=0)).max(axis=1)


def run_jitter(policy, rollouts: list[Path]) -> dict[str, float]:
    """Median and 99th percentile of the feature and predicted-angle step jumps over rollouts."""
    feature, angle = [], []
    for path in rollouts:
        data = np.load(path)
        feature.append(step_jumps(policy, data["frames"]))
        angle.append(np.abs(np.diff(data["predictions"][:, ANGLE_COLUMNS], axis=0)).max(axis=1))
    f, a = np.concatenate(feature), np.concatenate(angle)
    return {
        "rollouts": len(rollouts),
        "feature_jump_median": float(np.median(f)),
        "feature_jump_p99": float(np.percentile(f, 99)),
        "angle_jump_median_rad": float(np.median(a)),
        "angle_jump_p99_rad": float(np.percentile(a, 99)),
    }


def _checkpoint(results: Path, run: str, name: str) -> Path:
    for path in (results / "runs" / run / f"{name}.pt", results / "models" / f"{run}.pt"):
        if path.exists():
            return path
    raise FileNotFoundError(f"{results}: no runs/{run}/{name}.pt nor models/{run}.pt")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="feature_jitter", description=__doc__.split("\n\n")[0])
    parser.add_argument("results", type=Path, help="a reproduce_table1 output folder")
    parser.add_argument("--runs", nargs="+", required=True, help="run names (e.g. ss-w-s1)")
    parser.add_argument(
        "--checkpoint", default="average", help="RUN/<name>.pt to load (default average)"
    )
    parser.add_argument(
        "--max-rollouts", type=int, default=11, help="per run, in name order (default 11)"
    )
    parser.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args(argv)
    from learning.checkpoint import CheckpointError
    from learning.runner import policy_from_checkpoint

    report = {}
    for run in args.runs:
        rollouts = sorted((args.results / "rollouts" / run).glob("*.npz"))[: args.max_rollouts]
        try:
            if not rollouts:
                raise FileNotFoundError(f"{args.results / 'rollouts' / run}: no rollout .npz")
            policy, _ = policy_from_checkpoint(_checkpoint(args.results, run, args.checkpoint))
        except (FileNotFoundError, CheckpointError) as exc:
            parser.exit(2, f"feature_jitter: error: {exc}\n")
        report[run] = row = run_jitter(policy, rollouts)
        print(
            f"{run}: image feature step jump median {row['feature_jump_median']:.3f}, "
            f"p99 {row['feature_jump_p99']:.3f}; predicted angle step jump median "
            f"{row['angle_jump_median_rad']:.4f} rad, p99 {row['angle_jump_p99_rad']:.4f} rad "
            f"({row['rollouts']} rollouts)"
        )
    if args.json:
        args.json.write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
