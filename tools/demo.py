"""``make demo``: the project's main job.

Currently: builds the two-arm scene from the CRANE-X7 model, prints a model summary and renders
the follower camera at three object positions plus a side view of both arms into ``--out``.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo loads: headless rendering

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import imageio.v3 as iio  # noqa: E402
import numpy as np  # noqa: E402

from robot_model import spec  # noqa: E402
from robot_model.dynamics import ArmDynamics  # noqa: E402
from sim.render import Camera, RenderError  # noqa: E402
from sim.scene import GRID_POSITIONS, Scene, grid_to_xy  # noqa: E402


def model_summary() -> str:
    dyn = ArmDynamics()
    inertia = np.diag(dyn.mass(spec.HOME_POSE))
    lines = [
        "CRANE-X7 model (robot_model.spec -> MuJoCo + Pinocchio)",
        f"  {'idx':>3} {'joint':<12} {'range [rad]':>17} {'clip [Nm]':>9} "
        f"{'armature':>9} {'M_ii(home)':>10}",
    ]
    for k, joint in enumerate(spec.ARM_JOINTS):
        mark = " (locked)" if k == spec.LOCKED_JOINT else ""
        lines.append(
            f"  {k:>3} {spec.JOINT_LABELS[k]:<12} {joint.lower:>8.3f}..{joint.upper:<7.3f}"
            f" {joint.torque_clip:>9.2f} {joint.armature:>9.4f} {inertia[k]:>10.4f}{mark}"
        )
    mass = sum(link.mass for link in spec.LINKS)
    lines.append(f"  total mass {mass:.3f} kg; encoder {spec.ENCODER_RESOLUTION:.2e} rad/count")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Render the scene and summarise the model.")
    parser.add_argument("--out", type=Path, default=Path("runs/demo"), help="output directory")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    print(model_summary())
    scene = Scene()
    try:
        policy = Camera(scene.model, "policy", 256)
        side = Camera(scene.model, "side", 480, width=640, show_leader=True)
    except RenderError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for p in (GRID_POSITIONS[0], 2.0, GRID_POSITIONS[-1]):
        scene.reset(p)
        path = args.out / f"camera_p{p:+.1f}.png"
        iio.imwrite(path, policy.render(scene.data))
        x, y = grid_to_xy(p)
        print(f"object at grid {p:+.1f} -> ({x:.3f}, {y:+.3f}) m: {path}")
    iio.imwrite(args.out / "side.png", side.render(scene.data))
    print(f"side view of both arms: {args.out / 'side.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
