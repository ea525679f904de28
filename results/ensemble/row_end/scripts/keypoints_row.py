"""results/ensemble/row_end: the start frame at each of Table I's 11 positions (no perturbation,
arms at home), where the object is in it, and where the three spatial-softmax w/ members'
keypoints sit. Per member, the three keypoints whose start-frame position moves most per grid
unit over the demonstrated row 0-4 (least-squares slope), their x and y at all 11 positions and
how far each lies off the row's line, in grid units (so 4.5 shows whether a keypoint keeps
following the object one half unit past the demonstrations).

    python results/ensemble/row_end/scripts/keypoints_row.py
"""

import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[4]
sys.path[:0] = [str(ROOT), str(ROOT / "tools")]

from keypoints import encode_keypoints  # noqa: E402

from learning.checkpoint import policy_from_checkpoint  # noqa: E402
from sim import GRID_POSITIONS  # noqa: E402
from sim.render import Camera  # noqa: E402
from sim.scene import Scene  # noqa: E402

MEMBERS = [
    "results/table1_recon/models/ss-w-s0.pt",
    "results/table1_recon/models/ss-w-s1.pt",
    "results/table1_seeds/models/ss-w-s2.pt",
]


def main() -> None:
    torch.set_num_threads(1)
    scene = Scene()
    camera = Camera(scene.model)
    frames = []
    for p in GRID_POSITIONS:
        scene.reset(position=p)
        frames.append(camera.render(scene.data).copy())
    frames = np.stack(frames)
    pos = np.asarray(GRID_POSITIONS, float)
    # The object is what differs between the start frames (the arms start at one pose).
    median = np.median(frames.astype(float), axis=0)
    print("object in the 64 x 64 start frame (pixels that differ from the median frame):")
    for i, p in enumerate(pos):
        ys, xs = np.nonzero(np.abs(frames[i].astype(float) - median).sum(-1) > 60)
        print(f"  {p:+4.1f}: x {xs.min()}-{xs.max()}, y {ys.min()}-{ys.max()}")
    row = (pos >= 0) & (pos <= 4)
    design = np.stack([pos, np.ones_like(pos)], axis=1)
    for path in MEMBERS:
        policy, _ = policy_from_checkpoint(ROOT / path)
        policy.eval()
        kp = encode_keypoints(policy, frames)  # (11, 16, 2) in [-1, 1]
        fits = [np.linalg.lstsq(design[row], kp[row, k], rcond=None)[0] for k in range(16)]
        slopes = np.array([np.linalg.norm(f[0]) for f in fits])
        print(f"{path}")
        for k in np.argsort(slopes)[::-1][:3]:
            off = np.linalg.norm(kp[:, k] - design @ fits[k], axis=1) / slopes[k]
            print(f"  keypoint {k:2d}, {slopes[k]:.3f} per grid unit over 0-4; at -0.5 ... 4.5:")
            print("    x   " + " ".join(f"{v:+.2f}" for v in kp[:, k, 0]))
            print("    y   " + " ".join(f"{v:+.2f}" for v in kp[:, k, 1]))
            print("    off " + " ".join(f"{v:5.2f}" for v in off))


if __name__ == "__main__":
    main()
