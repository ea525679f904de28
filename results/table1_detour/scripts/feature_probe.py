"""Is the object's place in a policy's image features? A linear probe per checkpoint.

For each checkpoint: encode the first five frames (0.1 s; the arm at its start pose, so only
the object differs between demonstrations) of every demonstration of ``--data``, average them,
fit a least-squares map (with bias, ridge 1e-3) from the 32 features to the object position in
grid units on the training demonstrations, and report its RMS error on the validation ones;
beside it the largest |correlation| of one feature with the position, and the ratio of the
features' spread across demonstrations at the start to their spread within a demonstration
(how large the object's signal is against the arm's motion).

    python results/table1_detour/scripts/feature_probe.py --data runs/table1_flow/data \
        --out results/table1_detour/feature_probe.md results/table1_recon/models/*.pt \
        results/table1_seeds/models/*.pt
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from bilateral.storage import list_episodes, read_episode
from learning.checkpoint import policy_from_checkpoint

START_FRAMES = 5


def probe(policy, episodes) -> dict:
    positions = np.array([e.attrs["object_position"] for e in episodes], float)
    train = np.array([e.attrs["split"] == "train" for e in episodes])
    with torch.no_grad():
        feats = [
            policy.encode(torch.from_numpy(np.ascontiguousarray(e.images))).numpy()
            for e in episodes
        ]
    start = np.stack([f[:START_FRAMES].mean(0) for f in feats])
    design = np.c_[start, np.ones(len(start))]
    a = design[train]
    weights = np.linalg.solve(a.T @ a + 1e-3 * np.eye(a.shape[1]), a.T @ positions[train])
    rmse = float(np.sqrt(np.mean((design[~train] @ weights - positions[~train]) ** 2)))
    moving = start.std(0) > 1e-6
    corr = [abs(np.corrcoef(start[:, k], positions)[0, 1]) for k in np.flatnonzero(moving)]
    between = np.linalg.norm(start.std(0))
    within = np.linalg.norm(np.mean([f.std(0) for f in feats], 0))
    return {
        "val_rmse_grid": rmse,
        "max_abs_corr": float(max(corr)),
        "between_within": float(between / within),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", type=Path)
    parser.add_argument("--data", type=Path, required=True, help="collection folder (episodes/)")
    parser.add_argument("--out", type=Path, required=True, help="markdown table to write")
    args = parser.parse_args(argv)
    episodes = [read_episode(f) for f in list_episodes(args.data / "episodes")]
    lines = [
        "Linear probe of the object position from the image features of the first "
        f"{START_FRAMES} frames (fit on the training demonstrations of {args.data}, RMS on "
        "the validation ones)",
        "",
        "| checkpoint | validation RMS [grid units] | max abs corr of one feature "
        "| start spread / motion spread |",
        "|---|---|---|---|",
    ]
    for path in args.checkpoints:
        policy, _ = policy_from_checkpoint(path)
        policy.eval()
        r = probe(policy, episodes)
        lines.append(
            f"| {path} | {r['val_rmse_grid']:.3f} | {r['max_abs_corr']:.3f} "
            f"| {r['between_within']:.3f} |"
        )
        print(lines[-1], flush=True)
    args.out.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
