"""Classify the failed rollouts of evaluated runs by what the follower did (ad-hoc diagnostic
for the reports' "no descent" counts).

A failed rollout (object not lifted) is ``no descent`` when the follower's tool point never gets
below 8 cm above the table (Pinocchio forward kinematics of the rollout's 50 Hz angles, every
5th step), ``descends, hand never closes`` when the gripper angle moves by less than 0.2 rad,
and ``descends and closes, not lifted`` otherwise. For the ``no descent`` failures it also
counts those whose *command* (the policy's predicted leader angles) never gets below 8 cm
either (``no descent: command too``): the policy stalled, not the follower's tracking; and
those whose tool point never moves more than 5 cm from where it started (``no descent: never
left the start``): the policy did not begin the reach at all (the demonstrations' begins within
about 0.6 s). Of the ``descends and closes, not lifted`` failures it counts the
``half-close``s: after the tool point first gets below 4 cm, the gripper starts closing (below
1.05 rad from the open 1.14) and opens again by at least 0.05 rad before it ever gets below
0.5 rad (the demonstrations close in one sweep to about 0.2 rad, results/ensemble); and the
``lifted before gripping``: when the tool point, having been below 4 cm, first rises above
6 cm, the gripper is still above 0.3 rad (a closed grip on the 4 cm object stops at 0.19-0.25
rad; a close on air goes below 0.1), i.e. the arm lifted before the fingers held anything.

    python tools/research/failure_classes.py results/open_questions/rollouts/mlp-w-s0 [...]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from robot_model.dynamics import ArmDynamics
from robot_model.spec import GRIPPER

NO_DESCENT_Z_M = 0.08
GRIPPER_MOVE_RAD = 0.2
STALLED = "no descent: command too"
NEVER_LEFT_M = 0.05
NEVER_LEFT = "no descent: never left the start"
CLOSED_NOT_LIFTED = "descends and closes, not lifted"
HALF_CLOSE = "descends and closes, not lifted: half-close"
LIFTED_EARLY = "descends and closes, not lifted: lifted before gripping"
HALF_CLOSE_Z_M = 0.04
LIFT_Z_M = 0.06
GRIPPED_RAD = 0.3
CLOSE_BEGAN_RAD = 1.05
CLOSED_RAD = 0.5
REOPEN_RAD = 0.05


def _lowest_tool_point(theta: np.ndarray, dyn: ArmDynamics) -> float:
    """The tool point's lowest height above the table [m] over 50 Hz joint angles [rad]."""
    return min(dyn.tcp_pose(q).translation[2] for q in theta[::5])


def _tool_travel(theta: np.ndarray, dyn: ArmDynamics) -> float:
    """How far [m] the tool point gets from its first position over 50 Hz joint angles."""
    start = np.array(dyn.tcp_pose(theta[0]).translation)  # a copy: the pose is reused
    return max(float(np.linalg.norm(dyn.tcp_pose(q).translation - start)) for q in theta[::5])


def _tool_heights(theta: np.ndarray, dyn: ArmDynamics) -> np.ndarray:
    """The tool point's height above the table [m] at each of the 50 Hz joint angles [rad]."""
    return np.array([dyn.tcp_pose(q).translation[2] for q in theta])


def half_closed(theta: np.ndarray, z: np.ndarray) -> bool:
    """Whether the gripper, once the tool point is low, starts closing and re-opens before
    it has closed (module docstring); joint angles [rad] and tool heights ``z`` [m] at 50 Hz."""
    low = np.flatnonzero(z < HALF_CLOSE_Z_M)
    if not low.size:
        return False
    grip = theta[low[0] :, GRIPPER]
    began = np.flatnonzero(grip < CLOSE_BEGAN_RAD)
    if not began.size:
        return False
    grip = grip[began[0] :]
    closed = np.flatnonzero(grip < CLOSED_RAD)
    if closed.size:
        grip = grip[: closed[0]]
    return bool(np.any(grip - np.minimum.accumulate(grip) >= REOPEN_RAD))


def lifted_before_gripping(theta: np.ndarray, z: np.ndarray) -> bool:
    """Whether the gripper is still above 0.3 rad when the tool point, having been below
    4 cm, first rises above 6 cm (module docstring); angles [rad] and heights [m] at 50 Hz."""
    low = np.flatnonzero(z < HALF_CLOSE_Z_M)
    if not low.size:
        return False
    rise = np.flatnonzero(z[low[0] :] > LIFT_Z_M)
    return bool(rise.size and theta[low[0] + rise[0], GRIPPER] > GRIPPED_RAD)


def classify(rollouts: Path, dyn: ArmDynamics) -> dict[str, int]:
    counts: dict[str, int] = {}
    for meta_path in sorted(rollouts.glob("*.json")):
        meta = json.loads(meta_path.read_text())
        if meta["lifted"]:
            continue
        arrays = np.load(meta_path.with_suffix(".npz"))
        theta = arrays["features"][:, :8]
        grip = theta[:, GRIPPER]
        if _lowest_tool_point(theta, dyn) > NO_DESCENT_Z_M:
            kind = "no descent"
            command = arrays["predictions"][:, :8]
            if _lowest_tool_point(command, dyn) > NO_DESCENT_Z_M:
                counts[STALLED] = counts.get(STALLED, 0) + 1
            if _tool_travel(theta, dyn) < NEVER_LEFT_M:
                counts[NEVER_LEFT] = counts.get(NEVER_LEFT, 0) + 1
        elif np.ptp(grip) < GRIPPER_MOVE_RAD:
            kind = "descends, hand never closes"
        else:
            kind = CLOSED_NOT_LIFTED
            z = _tool_heights(theta, dyn)
            if half_closed(theta, z):
                counts[HALF_CLOSE] = counts.get(HALF_CLOSE, 0) + 1
            if lifted_before_gripping(theta, z):
                counts[LIFTED_EARLY] = counts.get(LIFTED_EARLY, 0) + 1
        counts[kind] = counts.get(kind, 0) + 1
    return counts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("rollouts", type=Path, nargs="+", help="rollout directories of runs")
    parser.add_argument("--json", type=Path, help="also write the counts here (a new file)")
    args = parser.parse_args(argv)
    if args.json is not None and args.json.exists():
        parser.exit(2, f"failure_classes: error: --json {args.json} exists; name a new file\n")
    dyn = ArmDynamics()
    out = {}
    names = [d.name for d in args.rollouts]
    for d in args.rollouts:
        if not list(d.glob("*.json")):
            parser.exit(2, f"failure_classes: error: {d}: no rollout *.json files\n")
        # Runs of one name from different experiments (ss-w-s0 of two folders) keep apart.
        key = d.name if names.count(d.name) == 1 else str(d)
        out[key] = classify(d, dyn)
        print(f"{key}: {out[key]}")
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
