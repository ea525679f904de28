"""Benchmark where the rollouts run: the local process pool against a local Ray cluster, with
1 and 2 workers, on the same rollouts in one run (learning.executors).

    python -m tools.bench.bench_executors --json FILE [--force] [--rollouts 8]

Each setting evaluates the committed chunked checkpoint (tests/data) at grid position 4.5,
``--rollouts`` trials at evaluation seed 1 (every rollout the paper's full episode), from a
fresh output folder, and times it end to end: the start of the workers (and of the Ray
cluster) included, as a user meets it. The tables are checked byte for byte against the
local 1-worker one. Also the per-rollout cost and the projected time of Table I's protocol
(55 rollouts x 4 cells x N training seeds) on K nodes of 2 cores from it.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from tools.bench.bench_output import add_output_flags, check_output, print_result, write_result

ROOT = Path(__file__).resolve().parents[2]
POLICY = ROOT / "tests" / "data" / "chunked-mlp-w-s0.pt"


def timed_evaluation(executor: str, workers: int, rollouts: int, out: Path) -> float:
    from learning.evaluate import evaluate

    start = time.perf_counter()
    evaluate([POLICY], [4.5], rollouts, out, workers, seed=1, progress=False, executor=executor)
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_output_flags(parser)
    parser.add_argument("--rollouts", type=int, default=8, help="rollouts per setting")
    args = parser.parse_args(argv)
    check_output(parser, args.json, args.force)
    if args.rollouts < 2:
        parser.error("--rollouts must be >= 2")
    result: dict = {"rollouts": args.rollouts, "settings": {}}
    tables = {}
    with tempfile.TemporaryDirectory() as tmp:
        for executor in ("local", "ray"):
            for workers in (1, 2):
                name = f"{executor}-{workers}"
                out = Path(tmp) / name
                seconds = timed_evaluation(executor, workers, args.rollouts, out)
                tables[name] = (out / "success.json").read_bytes()
                result["settings"][name] = {
                    "seconds": round(seconds, 2),
                    "rollouts_per_s": round(args.rollouts / seconds, 4),
                }
                print(f"{name}: {seconds:.1f} s", flush=True)
    result["tables_identical"] = len(set(tables.values())) == 1
    settings = result["settings"]
    result["ray_overhead_at_2_workers"] = round(
        settings["ray-2"]["seconds"] / settings["local-2"]["seconds"] - 1, 4
    )
    per_rollout_cpu_s = settings["local-1"]["seconds"] / args.rollouts
    result["rollout_cpu_s"] = round(per_rollout_cpu_s, 2)
    # Table I: 55 rollouts per cell, 4 cells, per training seed; a node of 2 cores runs 2.
    result["table1_hours_per_seed_on_k_nodes"] = {
        k: round(55 * 4 * per_rollout_cpu_s / (2 * k) / 3600, 3) for k in (1, 4, 16)
    }
    print_result(result, 34)
    if args.json is not None:
        write_result(args.json, result)
    return 0 if result["tables_identical"] else 1


if __name__ == "__main__":
    sys.exit(main())
