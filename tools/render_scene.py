"""Render the follower camera's view with the object at grid position P.

python tools/render_scene.py --position 2 --out scene.png [--size 256] [--camera policy]
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo loads: headless rendering

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import sim  # noqa: F401  (sets MUJOCO_GL before MuJoCo loads)
from sim.render import Camera, RenderError  # noqa: E402
from sim.scene import PositionError, Scene  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--position",
        type=float,
        required=True,
        help="object grid position, -0.5 ... 4.5 (the paper's 11 positions)",
    )
    parser.add_argument("--out", type=Path, required=True, help="output PNG file")
    parser.add_argument("--size", type=int, default=64, help="image height and width [px]")
    parser.add_argument(
        "--camera",
        default="policy",
        choices=["policy", "side"],
        help="policy: the RealSense-like view; side: both arms",
    )
    parser.add_argument("--force", action="store_true", help="overwrite an existing file")
    args = parser.parse_args(argv)
    if args.size <= 0:
        parser.error(f"--size must be positive, got {args.size}")
    if args.out.exists() and not args.force:
        print(f"error: {args.out} exists; pass --force to overwrite", file=sys.stderr)
        return 2
    import imageio.v3 as iio

    try:
        scene = Scene()
        scene.reset(args.position)
        with Camera(scene.model, args.camera, args.size, show_leader=args.camera == "side") as cam:
            frame = cam.render(scene.data)
    except PositionError as exc:
        print(f"error: --position: {exc}", file=sys.stderr)
        return 2
    except RenderError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(args.out, frame)
    print(
        f"wrote {args.out} ({args.size}x{args.size}, camera {args.camera}, position "
        f"{args.position})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
