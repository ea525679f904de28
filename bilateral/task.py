"""The paper's task as an operator would perform it: pick the object at grid position p, lift
it, and place it at the centre of the workspace (paper, Task design).

:func:`plan_demonstration` turns the object's position into a joint-space reference for the
operator's hand: TCP waypoints (top-down grasp) solved with inverse kinematics on the Pinocchio
model, joined by minimum-jerk segments, with seeded per-demonstration variation the way a
person's demonstrations differ: segment timing (+-15 %), waypoints (a few mm), grasp timing and
squeeze. The reference is what the hand aims at; the leader (and through bilateral control the
follower) moves because the hand's impedance pulls it there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_model import spec
from robot_model.dynamics import ArmDynamics
from robot_model.kinematics import READY_POSE, solve_ik, top_down_rotation
from sim.scene import TARGET_XY

#: The start pose of every demonstration (both arms): ready above the workspace, hand half open.
START_POSE = READY_POSE.copy()
START_POSE[spec.GRIPPER] = 0.3


@dataclass(frozen=True)
class Variation:
    """Ranges of the per-demonstration variation (all drawn uniformly, seeded)."""

    timing: float = 0.15  # +- fraction of each segment's duration
    waypoint_m: float = 0.003  # +- per axis of each TCP waypoint
    grasp_hold_s: tuple[float, float] = (0.35, 0.7)  # closing time of the hand
    squeeze_rad: tuple[float, float] = (-0.05, 0.05)  # how far past contact the hand aims
    yaw_rad: float = 0.05  # +- wrist yaw about the vertical


NO_VARIATION = Variation(0.0, 0.0, (0.5, 0.5), (0.0, 0.0), 0.0)
#: The variation of collected demonstrations.
DEMO_VARIATION = Variation()


@dataclass(frozen=True)
class TaskTiming:
    """Nominal segment durations [s]."""

    approach: float = 1.6
    descend: float = 1.0
    lift: float = 1.0
    carry: float = 1.4
    lower: float = 0.9
    release: float = 0.5
    retreat: float = 0.8
    rest: float = 0.6


@dataclass
class JointTrajectory:
    """Minimum-jerk segments through joint-space knots: (theta, omega) at any time [s]."""

    times: np.ndarray  # (K,) knot times, strictly increasing, times[0] = 0
    knots: np.ndarray  # (K, 8) joint angles [rad]

    def __post_init__(self) -> None:
        self.times = np.asarray(self.times, float)
        self.knots = np.asarray(self.knots, float)
        self._delta = np.diff(self.knots, axis=0)
        self._dt = np.diff(self.times)
        self._segment = 0  # last segment used: time usually moves forward by one tick

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        if t >= self.times[-1]:
            return self.knots[-1], np.zeros(self.knots.shape[1])
        k = self._segment
        if not self.times[k] <= t < self.times[k + 1]:
            k = max(int(np.searchsorted(self.times, t, side="right")) - 1, 0)
            self._segment = k
        dt = self._dt[k]
        u = (t - self.times[k]) / dt
        shape = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
        rate = 30.0 * u * u * (1.0 - u) ** 2 / dt
        return self.knots[k] + self._delta[k] * shape, self._delta[k] * rate


@dataclass(frozen=True)
class TaskGeometry:
    """Heights of the TCP waypoints above the object's centre / the table [m]."""

    hover: float = 0.10  # above the object's centre before descending and after lifting
    grasp: float = 0.005  # TCP above the object's centre when the hand closes
    place: float = 0.008  # TCP above the placed object's centre when the hand opens
    retreat: float = 0.12


def plan_demonstration(
    dyn: ArmDynamics,
    object_xyz: np.ndarray,
    object_half_height: float,
    rng: np.random.Generator | None = None,
    variation: Variation = NO_VARIATION,
    timing: TaskTiming = TaskTiming(),
    geometry: TaskGeometry = TaskGeometry(),
) -> JointTrajectory:
    """Joint reference for pick-and-place of the object at ``object_xyz`` (world = follower base
    frame) [m]. ``rng`` draws the variation; ``None`` with NO_VARIATION gives the nominal plan."""
    rng = rng or np.random.default_rng(0)
    obj = np.asarray(object_xyz, float)
    target = np.array([TARGET_XY[0], TARGET_XY[1], object_half_height])

    def jitter(p: np.ndarray) -> np.ndarray:
        return p + rng.uniform(-1.0, 1.0, 3) * variation.waypoint_m

    yaw = rng.uniform(-1.0, 1.0) * variation.yaw_rad
    rot = top_down_rotation(yaw)
    grasp_closed = 0.0 + rng.uniform(*variation.squeeze_rad)
    opened = spec.GRIPPER_OPEN

    def ik(p: np.ndarray, seed: np.ndarray, gripper: float) -> np.ndarray:
        q = solve_ik(dyn, p, rot, seed)
        q[spec.GRIPPER] = gripper
        return q

    start = START_POSE.copy()
    above = ik(jitter(obj + [0, 0, geometry.hover]), READY_POSE, opened)
    at_grasp = ik(jitter(obj + [0, 0, geometry.grasp]), above, opened)
    closed = at_grasp.copy()
    closed[spec.GRIPPER] = grasp_closed
    lifted = ik(jitter(obj + [0, 0, geometry.hover]), at_grasp, grasp_closed)
    over_target = ik(jitter(target + [0, 0, geometry.hover]), lifted, grasp_closed)
    at_place = ik(jitter(target + [0, 0, geometry.place]), over_target, grasp_closed)
    released = at_place.copy()
    released[spec.GRIPPER] = opened
    retreat = ik(jitter(target + [0, 0, geometry.retreat]), at_place, opened)

    def scaled(d: float) -> float:
        return d * (1.0 + rng.uniform(-1.0, 1.0) * variation.timing)

    segments = [
        ("approach", above, scaled(timing.approach)),
        ("descend", at_grasp, scaled(timing.descend)),
        ("grasp", closed, rng.uniform(*variation.grasp_hold_s)),
        ("lift", lifted, scaled(timing.lift)),
        ("carry", over_target, scaled(timing.carry)),
        ("lower", at_place, scaled(timing.lower)),
        ("release", released, scaled(timing.release)),
        ("retreat", retreat, scaled(timing.retreat)),
        ("rest", retreat, scaled(timing.rest)),
    ]
    times = np.concatenate([[0.0], np.cumsum([d for _, _, d in segments])])
    knots = np.stack([start] + [q for _, q, _ in segments])
    return JointTrajectory(times, knots)
