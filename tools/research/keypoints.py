"""Where a CNN+spatial softmax policy's 16 keypoints sit, and what each of them follows.

For a trained spatial-softmax checkpoint and a set of demonstrations (a collection folder with
``episodes/``) this encodes every frame and reports, per keypoint k (features x_k, y_k in
[-1, 1], x to the image's right, y down):

- ``object_slope``: how far the keypoint's first-frame position moves per grid unit of object
  position, over all demonstrations (least-squares slope of x and of y against the position;
  the norm of the two). The first frame shows the arm at its start pose, so only the object
  differs between demonstrations there: a keypoint that reads the object has a slope, one that
  sits on the arm or the table has none.
- ``motion``: how far the keypoint travels within a demonstration (the std over time of its
  position, mean over demonstrations): a keypoint on the arm moves, one on the object moves
  only when the object is lifted.
- ``jump_p99``: the 99th percentile of its per-step jump (|dx| + |dy| between consecutive
  50 Hz frames; a keypoint whose map has two competing peaks flips across the image).

and draws ``--out``.png: one demonstration per position (rows) at a few times (columns), with
the keypoints on the frame. With ``--rollouts DIR`` (bilateral-eval's rollouts of the same
policy) the rows are those rollouts instead, and the table is computed on their frames too.

    python tools/research/keypoints.py --policy results/table1_flow/models/ss-w-s1.pt \
        --data runs/table1_flow/data --out keypoints_ss-w-s1
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

KEYPOINTS = 16


def encode_keypoints(policy, frames: np.ndarray) -> np.ndarray:
    """(T, 64, 64, 3) uint8 -> (T, 16, 2) keypoint coordinates (x, y) in [-1, 1]."""
    with torch.no_grad():
        z = policy.encode(torch.from_numpy(np.ascontiguousarray(frames)))
    z = z.numpy()
    return np.stack([z[:, :KEYPOINTS], z[:, KEYPOINTS:]], axis=-1)


def keypoint_table(tracks: list[np.ndarray], positions: list[float]) -> list[dict]:
    """Per keypoint: object slope (per grid unit), within-episode motion and p99 step jump,
    from the (T_i, 16, 2) tracks of episodes at object ``positions`` (grid units)."""
    if len(tracks) != len(positions) or not tracks:
        raise ValueError("one track per position, at least one")
    first = np.stack([t[0] for t in tracks])  # (E, 16, 2)
    pos = np.asarray(positions, dtype=float)
    spread = pos - pos.mean()
    denom = float(spread @ spread)
    if denom > 0:
        slopes = np.einsum("e,ekc->kc", spread, first - first.mean(0)) / denom  # (16, 2)
    else:
        slopes = np.zeros((KEYPOINTS, 2))
    motion = np.mean([np.sqrt(t.var(axis=0).sum(axis=-1)) for t in tracks], axis=0)  # (16,)
    jumps = np.concatenate([np.abs(np.diff(t, axis=0)).sum(axis=-1) for t in tracks])
    jump_p99 = np.percentile(jumps, 99, axis=0) if len(jumps) else np.zeros(KEYPOINTS)
    return [
        {
            "keypoint": k,
            "object_slope": float(np.hypot(*slopes[k])),
            "object_slope_xy": [float(slopes[k, 0]), float(slopes[k, 1])],
            "motion": float(motion[k]),
            "jump_p99": float(jump_p99[k]),
        }
        for k in range(KEYPOINTS)
    ]


def table_markdown(rows: list[dict], source: str) -> str:
    lines = [
        f"Keypoints of {source} (coordinates in [-1, 1]; object slope per grid unit of object "
        "position, first frames; motion: std over time within an episode; jump: p99 of "
        "|dx| + |dy| per 50 Hz step)",
        "",
        "| keypoint | object slope | slope (x, y) | motion | jump p99 |",
        "|---|---|---|---|---|",
    ]
    for r in sorted(rows, key=lambda r: -r["object_slope"]):
        sx, sy = r["object_slope_xy"]
        lines.append(
            f"| {r['keypoint']} | {r['object_slope']:.3f} | ({sx:+.3f}, {sy:+.3f}) | "
            f"{r['motion']:.3f} | {r['jump_p99']:.3f} |"
        )
    return "\n".join(lines) + "\n"


def plot_keypoints(
    rows: list[tuple[str, np.ndarray, np.ndarray]], path: Path, highlight: list[int]
) -> None:
    """rows: (label, frames (T, 64, 64, 3), tracks (T, 16, 2)); six times per row."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = 6
    fig, axes = plt.subplots(
        len(rows), columns, figsize=(1.6 * columns, 1.7 * len(rows)), squeeze=False
    )
    colors = plt.get_cmap("tab20")(np.arange(KEYPOINTS) % 20)
    for r, (label, frames, track) in enumerate(rows):
        times = np.linspace(0, len(frames) - 1, columns).round().astype(int)
        for c, t in enumerate(times):
            ax = axes[r, c]
            ax.imshow(frames[t], extent=(-1, 1, 1, -1))
            ax.scatter(track[t, :, 0], track[t, :, 1], c=colors, s=10, edgecolors="k", lw=0.3)
            for k in highlight:
                ax.annotate(
                    str(k),
                    track[t, k],
                    color="w",
                    fontsize=6,
                    xytext=(2, 2),
                    textcoords="offset points",
                )
            ax.set_xlim(-1, 1)
            ax.set_ylim(1, -1)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{t / 50:.1f} s", fontsize=7)
        axes[r, 0].set_ylabel(label, fontsize=7)
    fig.suptitle(
        "spatial-softmax keypoints (numbers: the keypoints that follow the object most)", fontsize=8
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def demonstrations(data: Path) -> list[tuple[str, float, np.ndarray]]:
    """(label, object position [grid units], frames) of each readable episode of ``data``."""
    from bilateral.storage import EpisodeError, list_episodes, read_episode

    files = list_episodes(data / "episodes") if (data / "episodes").is_dir() else []
    if not files:
        raise FileNotFoundError(f"{data}: no episodes/episode_*.h5")
    out = []
    for path in files:
        try:
            ep = read_episode(path)
        except EpisodeError:
            continue
        out.append((f"demo {path.stem[-3:]}", float(ep.attrs["object_position"]), ep.images))
    return out


def _rollouts(directory: Path) -> list[tuple[str, float, np.ndarray]]:
    files = sorted(directory.glob("*.npz"))
    if not files:
        raise FileNotFoundError(f"{directory}: no rollout .npz")
    out = []
    for path in files:
        meta = json.loads(path.with_suffix(".json").read_text())
        verdict = "lifted" if meta.get("lifted") else "failed"
        out.append((f"{path.stem} {verdict}", float(meta["position"]), np.load(path)["frames"]))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="keypoints", description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", type=Path, required=True, help="a spatial-softmax checkpoint")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--data", type=Path, help="a collection folder (with episodes/)")
    source.add_argument("--rollouts", type=Path, help="bilateral-eval rollouts of this policy")
    parser.add_argument(
        "--out", type=Path, required=True, help="output stem: OUT.png, OUT.md and OUT.json"
    )
    parser.add_argument(
        "--rows", type=int, default=5, help="episodes drawn, one per position first (default 5)"
    )
    parser.add_argument("--force", action="store_true", help="overwrite existing outputs")
    args = parser.parse_args(argv)
    from learning.checkpoint import CheckpointError
    from learning.runner import policy_from_checkpoint

    outputs = [args.out.with_suffix(s) for s in (".png", ".md", ".json")]
    existing = [str(p) for p in outputs if p.exists()]
    if existing and not args.force:
        parser.exit(2, f"keypoints: error: {', '.join(existing)} exist (--force to overwrite)\n")
    try:
        policy, _ = policy_from_checkpoint(args.policy)
        if policy.cfg.encoder != "spatial-softmax":
            raise CheckpointError(
                f"{args.policy}: encoder {policy.cfg.encoder!r}, expected 'spatial-softmax' "
                "(CNN+MLP features are not image coordinates)"
            )
        episodes = demonstrations(args.data) if args.data else _rollouts(args.rollouts)
    except (FileNotFoundError, CheckpointError, KeyError, ValueError) as exc:
        parser.exit(2, f"keypoints: error: {exc}\n")
    tracks = [encode_keypoints(policy, frames) for _, _, frames in episodes]
    rows = keypoint_table(tracks, [p for _, p, _ in episodes])
    source_name = str(args.data or args.rollouts)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    outputs[1].write_text(table_markdown(rows, f"{args.policy} on {source_name}"))
    outputs[2].write_text(
        json.dumps({"policy": str(args.policy), "source": source_name, "keypoints": rows}, indent=1)
        + "\n"
    )
    # One episode per distinct position first, then the rest, up to --rows.
    order, seen = [], set()
    for i, (_, p, _) in enumerate(episodes):
        if p not in seen:
            seen.add(p)
            order.append(i)
    order += [i for i in range(len(episodes)) if i not in order]
    drawn = [
        (f"{episodes[i][0]} (p {episodes[i][1]:g})", episodes[i][2], tracks[i])
        for i in order[: args.rows]
    ]
    highlight = [r["keypoint"] for r in sorted(rows, key=lambda r: -r["object_slope"])[:3]]
    plot_keypoints(drawn, outputs[0], highlight)
    best = max(rows, key=lambda r: r["object_slope"])
    print(
        f"wrote {', '.join(map(str, outputs))}; keypoint {best['keypoint']} follows the object "
        f"most ({best['object_slope']:.3f} per grid unit, motion {best['motion']:.3f})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
