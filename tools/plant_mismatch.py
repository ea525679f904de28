"""Teleoperation against a plant that differs from the controller's model (docs/control.md,
plant mismatch): 2 demonstrations at each of the 11 positions per plant, and the hands-off
stiff-contact release.

    python tools/plant_mismatch.py [--plants exact stated mass friction-0.5 friction-1.5]
        [--friction-compensation C] [--delay-ticks N] [--seeds 1 2] [--json FILE]

``--friction-compensation C``: the share of the modelled friction (Coulomb and viscous) that
the reaction-force observer subtracts (1.0: all, the simulation preset; the ``hardware``
preset's value is in controllers.params). ``--delay-ticks N`` adds N ticks of actuation delay
to every plant (1: the bus of the real arms, read at the tick's start and written at its end).
"""

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from bilateral.collect import run_demonstration
from bilateral.operator import JointImpedanceOperator
from bilateral.recorder import EpisodeRecorder
from bilateral.session import BilateralSession
from bilateral.task import START_POSE
from controllers.params import ControllerParams
from sim import GRID_POSITIONS
from sim.scene import STATED_MISMATCH, PlantMismatch, Scene, SceneConfig

PLANTS = {
    "exact": PlantMismatch(),
    "stated": STATED_MISMATCH,
    "mass": PlantMismatch(mass_spread=0.2, seed=1),
    "friction-0.5": PlantMismatch(friction_scale=0.5),
    "friction-1.5": PlantMismatch(friction_scale=1.5),
}


def controller(compensation: float) -> ControllerParams:
    """The simulation preset with ``compensation`` times the modelled friction."""
    base = ControllerParams.preset("simulation")
    return replace(base, coulomb=base.coulomb * compensation, D=base.D * compensation)


def teleoperation(mismatch: PlantMismatch, params: ControllerParams, seeds=(1, 2)) -> dict:
    session = BilateralSession(scene=Scene(SceneConfig(mismatch=mismatch)), params=params)
    recorder, rows = EpisodeRecorder(20 * 500), []
    for p in GRID_POSITIONS:
        for seed in seeds:
            rows.append(run_demonstration(session, None, recorder, p, 1000 + seed).metrics)
    force = [m["rms_force_sum_Nm"] for m in rows]
    return {
        "lifted": int(sum(m["success_lifted"] for m in rows)),
        "demonstrations": len(rows),
        "rms_position_error_rad": round(
            float(np.mean([m["rms_position_error_rad"] for m in rows])), 5
        ),
        "rms_force_sum_Nm_mean": round(float(np.mean(force)), 4),
        "rms_force_sum_Nm_max": round(float(np.max(force)), 4),
    }


def release(mismatch: PlantMismatch, params: ControllerParams) -> dict:
    obstacle = ((0.25, 0.0, 0.10), (0.06, 0.06, 0.025))
    session = BilateralSession(
        Scene(SceneConfig(obstacle=obstacle, mismatch=mismatch)), params=params
    )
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
    return {
        "release_peak_rad_s": round(float(max(speed)), 3),
        "release_last_2s_rad_s": round(float(max(speed[-1000:])), 3),
        "release_trips": len(session.controller.safety.events),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="plant_mismatch", description=__doc__.split("\n\n")[0])
    parser.add_argument("--plants", nargs="+", choices=list(PLANTS), default=list(PLANTS))
    parser.add_argument(
        "--friction-compensation",
        type=float,
        default=1.0,
        metavar="C",
        help="share of the modelled friction the observer subtracts (default 1)",
    )
    parser.add_argument(
        "--delay-ticks",
        type=int,
        default=0,
        metavar="N",
        help="ticks of actuation delay added to every plant (default 0)",
    )
    parser.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=[1, 2],
        help="demonstration seeds per position (default 1 2)",
    )
    parser.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args(argv)
    if not 0.0 <= args.friction_compensation <= 1.0:
        parser.error("--friction-compensation must lie in 0..1")
    if not 0 <= args.delay_ticks <= 10:
        parser.error("--delay-ticks must lie in 0..10")
    params = controller(args.friction_compensation)
    out = {}
    for name in args.plants:
        plant = replace(
            PLANTS[name],
            actuation_delay_ticks=PLANTS[name].actuation_delay_ticks + args.delay_ticks,
        )
        row = {**teleoperation(plant, params, tuple(args.seeds)), **release(plant, params)}
        out[name] = row
        print(f"{name}: {row}", flush=True)
    if args.json:
        from bilateral.storage import write_json_atomic

        write_json_atomic(
            args.json,
            {
                "friction_compensation": args.friction_compensation,
                "delay_ticks": args.delay_ticks,
                "seeds": args.seeds,
                "plants": out,
            },
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
