"""Benchmark the simulation: physics of both arms per 500 Hz tick, and the 64x64 camera.

    python tools/bench/bench_sim.py --json FILE [--force] [--seconds 10]

Physics: both arms held by Pinocchio gravity-compensation torques, the object resting on the
table. ``physics_realtime_factor`` is simulated time over wall time for the MuJoCo step alone;
``ticks_per_s`` is the full tick including reading the encoders and the two gravity torques.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo loads: headless rendering

import argparse  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import sim  # noqa: F401
from robot_model.dynamics import ArmDynamics  # noqa: E402
from sim.render import Camera  # noqa: E402
from sim.scene import CONTROL_PERIOD, Scene  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # run from a checkout
from tools.bench.bench_output import add_output_flags, check_output, print_result, write_result  # noqa: E402


def bench(seconds: float = 10.0, frames: int = 500, repeats: int = 5) -> dict:
    scene = Scene()
    dyn = ArmDynamics()
    scene.reset(2.0)
    torque = np.zeros((2, 8))
    q = scene.measured_angles()
    torque[0], torque[1] = dyn.gravity(q[0]), dyn.gravity(q[1])
    n = int(seconds / CONTROL_PERIOD)

    physics_wall = np.inf
    for _ in range(repeats):  # best of several runs: the 2-core machine is noisy
        start = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(scene.model, scene.data)
        physics_wall = min(physics_wall, time.perf_counter() - start)

    tick_wall = np.inf
    for _ in range(repeats):
        scene.reset(2.0)
        start = time.perf_counter()
        for _ in range(n):
            q = scene.measured_angles()
            torque[0] = dyn.gravity(q[0])
            torque[1] = dyn.gravity(q[1])
            scene.step(torque)
        tick_wall = min(tick_wall, time.perf_counter() - start)

    camera = Camera(scene.model, "policy", 64)
    buf = np.empty((64, 64, 3), np.uint8)
    for _ in range(20):
        camera.render(scene.data, out=buf)
    times = []
    for _ in range(frames):
        t0 = time.perf_counter()
        camera.render(scene.data, out=buf)
        times.append(time.perf_counter() - t0)
    camera.close()
    return {
        "physics_realtime_factor": n * CONTROL_PERIOD / physics_wall,
        "physics_us_per_tick": physics_wall / n * 1e6,
        "ticks_per_s": n / tick_wall,
        "tick_realtime_factor": n * CONTROL_PERIOD / tick_wall,
        "render_ms_64": float(np.median(times) * 1e3),
        "render_ms_64_p95": float(np.percentile(times, 95) * 1e3),
        "simulated_s": seconds,
        "repeats": repeats,
        "machine": f"{platform.machine()} python {platform.python_version()} "
        f"mujoco {mujoco.__version__}",
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Benchmark physics and rendering.")
    add_output_flags(parser)
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per run")
    args = parser.parse_args(argv)
    check_output(parser, args.json, args.force)
    result = bench(args.seconds)
    write_result(args.json, result)
    print_result(result, 26, ".3f")
    return 0


if __name__ == "__main__":
    sys.exit(main())
