"""``make demo``: the project's main job, end to end on the built-in simulation.

Collects a small teleoperated dataset, trains the paper's each-layer LSTM (``cpu`` preset,
a fixed number of epochs) and the chunked transformer (family ``chunked``) on it, evaluates
both over the paper's 11 positions in one table, computes the LSTM's attribution matrix,
records a video of each, and writes ``report.md`` into a new run directory (README: the
measured time). ``--quick`` shrinks every stage to a couple of minutes.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo loads: headless rendering

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from robot_model import spec  # noqa: E402
from robot_model.dynamics import ArmDynamics  # noqa: E402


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
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from bilateral.collect import add_flow_through_argument
    from learning.pipeline import PipelineConfig, run_pipeline
    from sim.render import RenderError

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("runs"),
        help="parent directory; each demo gets runs/demo-<UTC time>/",
    )
    parser.add_argument(
        "--epochs",
        type=int,
        default=PipelineConfig.train_epochs,
        help="training epochs (default %(default)s: the same model on every CPU; 13.6 min "
        "measured on an AVX2-only AMD EPYC, about 8 estimated on an Intel Xeon with AMX)",
    )
    parser.add_argument(
        "--train-minutes",
        type=float,
        default=None,
        help="also stop training after this many minutes (default: no cap; with a cap the "
        "trained model depends on the CPU's speed)",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="tiny dataset, at most 1 min of training, 3 positions (a smoke run)",
    )
    parser.add_argument(
        "--no-chunked",
        action="store_true",
        help="train and evaluate the paper's LSTM only (no chunked-transformer row)",
    )
    add_flow_through_argument(
        parser,
        "the simulated operator passes the end of these segments without stopping (default "
        f"{' '.join(PipelineConfig.flow_through)}; a bare --flow-through: the default operator, "
        "every segment ending at rest)",
        default=PipelineConfig.flow_through,
    )
    args = parser.parse_args(argv)
    out = args.out / time.strftime("demo-%Y%m%d-%H%M%S", time.gmtime())
    flow = tuple(args.flow_through)
    if args.epochs < 1:
        parser.error(f"--epochs: expected a positive number of epochs, got {args.epochs}")
    if args.train_minutes is not None and args.train_minutes <= 0:
        parser.error(f"--train-minutes: expected a positive number, got {args.train_minutes:g}")
    cfg = PipelineConfig(
        train_epochs=args.epochs,
        train_minutes=args.train_minutes,
        flow_through=flow,
        chunked=not args.no_chunked,
    )
    if args.quick:
        cfg = PipelineConfig(
            positions=(0.0, 2.0, 4.0),
            per_position=2,
            train_epochs=args.epochs,
            train_minutes=1.0,
            eval_positions=(0.0, 2.0, 4.0),
            eval_trials=1,
            flow_through=flow,
            chunked=not args.no_chunked,
            chunked_epochs=2,
        )
    print(model_summary())
    print(f"run directory: {out}")
    try:
        report = run_pipeline(out, cfg)
    except RenderError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"\nreport: {report}")
    print((out / "eval" / "success.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
