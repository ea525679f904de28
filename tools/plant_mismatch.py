"""Teleoperation against a plant that differs from the controller's model (README: plant
mismatch): 2 demonstrations at each of the 11 positions per plant, and the hands-off
stiff-contact release.

    python tools/plant_mismatch.py [--plants exact stated mass friction-0.5]
"""

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

import numpy as np  # noqa: E402

from bilateral.collect import run_demonstration  # noqa: E402
from bilateral.operator import JointImpedanceOperator  # noqa: E402
from bilateral.recorder import EpisodeRecorder  # noqa: E402
from bilateral.session import BilateralSession  # noqa: E402
from bilateral.task import START_POSE  # noqa: E402
from sim import GRID_POSITIONS  # noqa: E402
from sim.scene import STATED_MISMATCH, PlantMismatch, Scene, SceneConfig  # noqa: E402

PLANTS = {
    "exact": PlantMismatch(),
    "stated": STATED_MISMATCH,
    "mass": PlantMismatch(mass_spread=0.2, seed=1),
    "friction-0.5": PlantMismatch(friction_scale=0.5),
}


def teleoperation(mismatch: PlantMismatch) -> str:
    session = BilateralSession(scene=Scene(SceneConfig(mismatch=mismatch)))
    recorder, rows = EpisodeRecorder(20 * 500), []
    for p in GRID_POSITIONS:
        for seed in (1, 2):
            rows.append(run_demonstration(session, None, recorder, p, 1000 + seed).metrics)
    force = [m["rms_force_sum_Nm"] for m in rows]
    return (
        f"lifted {sum(m['success_lifted'] for m in rows)}/{len(rows)}, RMS position error "
        f"{np.mean([m['rms_position_error_rad'] for m in rows]):.4f} rad, RMS force sum "
        f"{np.mean(force):.3f} / {np.max(force):.3f} Nm (mean / max)"
    )


def release(mismatch: PlantMismatch) -> str:
    obstacle = ((0.25, 0.0, 0.10), (0.06, 0.06, 0.025))
    session = BilateralSession(Scene(SceneConfig(obstacle=obstacle, mismatch=mismatch)))
    session.reset(2.0, START_POSE, START_POSE)
    push = session.dynamics[0].tcp_jacobian(START_POSE).T @ np.array([0, 0, -8.0, 0, 0, 0])
    hold = JointImpedanceOperator(
        lambda t: (START_POSE, np.zeros(8)),
        stiffness=np.array([3.0, 0, 0, 0, 1.0, 0, 1.0, 1.0]),
        damping=np.array([0.3, 0.5, 0, 0.3, 0.1, 0.1, 0.1, 0.1]),
    )

    class PushThenLetGo:
        def torque(self, t, q, v):
            return hold.torque(t, q, v) + push * min(1.0, t / 0.5) if t < 2.0 else np.zeros(8)

    speed = []
    for k in range(3500):
        session.tick(PushThenLetGo())
        if k >= 1000:
            speed.append(np.abs(session.scene.true_velocities()[:, :7]).max())
    return (
        f"released: peak {max(speed):.2f} rad/s, last 2 s {max(speed[-1000:]):.2f} rad/s, "
        f"trips {len(session.controller.safety.events)}"
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="plant_mismatch", description=__doc__.split("\n\n")[0])
    parser.add_argument("--plants", nargs="+", choices=list(PLANTS), default=list(PLANTS))
    args = parser.parse_args(argv)
    for name in args.plants:
        print(f"{name}: {teleoperation(PLANTS[name])}; {release(PLANTS[name])}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
