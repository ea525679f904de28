"""Measure how often the simulated operator lifts the object through teleoperation.

    python tools/operator_success.py [--per-position 10] [--positions ...] [--json FILE]
    python tools/operator_success.py --task wipe [--trials 5 --first-trial 0] --json FILE

``--task wipe``: the force task's operator wipes the pad at the 11 evaluation heights, at the
evaluation's seeds (robot_model.seeds.wipe_trial_seed, seed 0), and the JSON holds every
wipe's figures and the summary per height (learning.wipe_eval.summarise).

Runs seeded demonstrations (the variation of bilateral-collect) at every grid position through
4-channel bilateral control, without camera or files, and reports lift and place rates per
position. The requirement: at least 95 % lifted at each of the paper's 11 positions.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from bilateral.collect import run_demonstration  # noqa: E402
from bilateral.recorder import EpisodeRecorder  # noqa: E402
from bilateral.session import BilateralSession  # noqa: E402
from robot_model import seeds  # noqa: E402
from sim import GRID_POSITIONS  # noqa: E402


def measure(positions, per_position: int, seed: int = 0, progress: bool = True) -> dict:
    session = BilateralSession()
    recorder = EpisodeRecorder(20 * 500)
    rows = {}
    jobs = [(p, k) for p in positions for k in range(per_position)]
    for p, k in tqdm(jobs, desc="demos", disable=not progress):
        m = run_demonstration(
            session, None, recorder, p, seeds.operator_trial_seed(seed, k, p)
        ).metrics
        rows.setdefault(str(p), []).append(m)
    result = {}
    for p, runs in rows.items():
        result[p] = {
            "demonstrations": len(runs),
            "lift_rate": float(np.mean([r["success_lifted"] for r in runs])),
            "place_rate": float(np.mean([r["success_placed"] for r in runs])),
            "mean_rms_position_error_rad": float(
                np.mean([r["rms_position_error_rad"] for r in runs])
            ),
            "mean_rms_force_sum_Nm": float(np.mean([r["rms_force_sum_Nm"] for r in runs])),
        }
    return result


def measure_wipe(trials: int, first_trial: int = 0, seed: int = 0) -> dict:
    """The wipe operator at the 11 evaluation heights x ``trials`` (from ``first_trial``)."""
    from bilateral.tasks.wipe.operator import demo_force, run_wipe
    from learning.wipe_eval import summarise
    from sim.scene import Scene, SceneConfig
    from sim.wipe import EVAL_HEIGHTS, WipePad

    pad = WipePad()
    session = BilateralSession(scene=Scene(SceneConfig(wipe_pad=pad)))
    rows = []
    for i, height in enumerate(EVAL_HEIGHTS):
        for t in range(first_trial, first_trial + trials):
            trial_seed = seeds.wipe_trial_seed(seed, i, t)
            force = demo_force(trial_seed)
            result = run_wipe(session, pad, height, force, trial_seed)
            rows.append({"height_m": height, "seed": trial_seed, "target_force_n": round(force, 3),
                         **result.as_dict(force)})  # fmt: skip
        ok = sum(r["success"] for r in rows if r["height_m"] == height)
        print(f"height {height * 100:+.1f} cm: {ok}/{trials}", flush=True)
    return {"rollouts": rows, **summarise(rows, trials)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", choices=("pick-place", "wipe"), default="pick-place")
    parser.add_argument("--per-position", type=int, default=10)
    parser.add_argument("--positions", type=float, nargs="+", default=list(GRID_POSITIONS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--trials", type=int, default=5, help="--task wipe: wipes per height")
    parser.add_argument(
        "--first-trial", type=int, default=0, help="--task wipe: the first trial's index"
    )
    parser.add_argument("--json", type=Path, help="write the figures here")
    args = parser.parse_args(argv)
    if args.task == "wipe":
        if not 1 <= args.trials <= 64 or args.first_trial < 0:
            parser.error("--trials must be 1..64 and --first-trial >= 0")
        summary = measure_wipe(args.trials, args.first_trial, args.seed)
        if args.json:
            args.json.write_text(json.dumps(summary, indent=1) + "\n")
        print(f"operator: {summary['success_rate']:.1%}")
        return 0 if summary["success_rate"] >= 0.95 else 1
    result = measure(args.positions, args.per_position, args.seed)
    print(f"{'position':>9} {'demos':>6} {'lifted':>7} {'placed':>7} {'RMS err [rad]':>14}")
    for p, r in result.items():
        print(
            f"{float(p):>9.1f} {r['demonstrations']:>6} {r['lift_rate']:>7.0%} "
            f"{r['place_rate']:>7.0%} {r['mean_rms_position_error_rad']:>14.4f}"
        )
    ok = all(r["lift_rate"] >= 0.95 for r in result.values())
    print(f"lift rate >= 95 % at every position: {ok}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
