"""Benchmark the controllers and the whole simulated bilateral loop.

    python tools/bench/bench_controllers.py --json FILE [--force] [--seconds 10]

``controller_us_per_tick``: the 4-channel bilateral update of both arms per 2 ms tick
(pseudo-derivative, DOB, RFOB with one Pinocchio RNEA per arm, the law, safety), fed with
recorded angles from a free-motion run. ``bilateral_realtime_factor``: simulated over wall time of
the whole loop (physics + both controllers + operator), no logging, no rendering. Best of 5
runs (the 2-core machine is noisy).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from bilateral.operator import JointImpedanceOperator  # noqa: E402
from bilateral.session import BilateralSession  # noqa: E402
from controllers.hybrid import FourChannelBilateral  # noqa: E402
from controllers.params import ControllerParams  # noqa: E402
from robot_model.kinematics import READY_POSE  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # run from a checkout
from tools.bench.bench_output import add_output_flags, check_output, print_result, write_result  # noqa: E402

AMPLITUDE = np.array([0.3, 0.25, 0.0, 0.3, 0.4, 0.3, 0.4, 0.3])
OMEGA = np.divide(0.5, AMPLITUDE, out=np.zeros(8), where=AMPLITUDE > 0)


def reference(t: float):
    return READY_POSE + AMPLITUDE * np.sin(OMEGA * t), AMPLITUDE * OMEGA * np.cos(OMEGA * t)


def bench(seconds: float, repeats: int = 5) -> dict:
    n = int(seconds / 0.002)
    operator = JointImpedanceOperator(reference)
    loop_wall = np.inf
    angles = np.empty((n, 2, 8))
    for _ in range(repeats):
        session = BilateralSession()
        session.reset(2.0, READY_POSE, READY_POSE)
        start = time.perf_counter()
        for _ in range(n):
            session.tick(operator)
        loop_wall = min(loop_wall, time.perf_counter() - start)
    # Replay measured angles of a run through a fresh controller: the controller alone.
    session = BilateralSession()
    session.reset(2.0, READY_POSE, READY_POSE)
    for k in range(n):
        angles[k] = session.scene.measured_angles()
        session.tick(operator)
    ctl_wall = np.inf
    for _ in range(repeats):
        bilateral = FourChannelBilateral(ControllerParams.preset("simulation"))
        bilateral.reset(angles[0])
        start = time.perf_counter()
        for k in range(n):
            bilateral.step(angles[k])
        ctl_wall = min(ctl_wall, time.perf_counter() - start)
    return {
        "controller_us_per_tick": ctl_wall / n * 1e6,
        "bilateral_realtime_factor": n * 0.002 / loop_wall,
        "bilateral_us_per_tick": loop_wall / n * 1e6,
        "simulated_s": seconds,
        "repeats": repeats,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Benchmark controllers and the bilateral loop.")
    add_output_flags(parser)
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per run")
    args = parser.parse_args(argv)
    check_output(parser, args.json, args.force)
    result = bench(args.seconds)
    write_result(args.json, result)
    print_result(result, 26)
    return 0


if __name__ == "__main__":
    sys.exit(main())
