"""Benchmark demonstration collection: simulated seconds per wall-clock second.

    python tools/bench/bench_collect.py --json FILE [--force] [--episodes 6]

Runs ``bilateral.collect.collect`` (teleoperated demonstrations with the 500 Hz logger, the
50 Hz 64x64 camera and HDF5 writing) into a temporary directory, and, in the same run, the same
demonstrations without camera and files (the bare bilateral loop) as a baseline.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from bilateral.collect import collect, run_demonstration  # noqa: E402
from bilateral.recorder import EpisodeRecorder  # noqa: E402
from bilateral.session import BilateralSession  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # run from a checkout
from tools.bench.bench_output import add_output_flags, check_output, print_result, write_result  # noqa: E402

POSITIONS = [0.0, 2.0, 4.0]


def bench(episodes: int, repeats: int = 3) -> dict:
    per = max(1, episodes // len(POSITIONS))
    wall = np.inf
    for _ in range(repeats):  # best of several: the 2-core machine is noisy
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            summary = collect(Path(tmp), POSITIONS, per, 0, seed=5, progress=False)
            wall = min(wall, time.perf_counter() - start)
    simulated = sum(r["duration_s"] for r in summary["episodes"])
    session = BilateralSession()
    recorder = EpisodeRecorder(20 * 500)
    start = time.perf_counter()
    bare_sim = 0.0
    for i, p in enumerate(POSITIONS * per):
        bare_sim += run_demonstration(session, None, recorder, p, 5_000_015 + i).metrics[
            "duration_s"
        ]
    bare_wall = time.perf_counter() - start
    return {
        "collect_realtime_factor": simulated / wall,
        "collect_wall_s": wall,
        "simulated_s": simulated,
        "episodes": len(summary["episodes"]),
        "baseline_loop_only_realtime_factor": bare_sim / bare_wall,
        "repeats": repeats,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Benchmark bilateral-collect.")
    add_output_flags(parser)
    parser.add_argument("--episodes", type=int, default=6, help="demonstrations to collect")
    args = parser.parse_args(argv)
    check_output(parser, args.json, args.force)
    result = bench(args.episodes)
    write_result(args.json, result)
    print_result(result, 36)
    return 0


if __name__ == "__main__":
    sys.exit(main())
