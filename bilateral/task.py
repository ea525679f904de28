"""The paper's task as an operator would perform it: pick the object at grid position p, lift
it, and place it at the centre of the workspace (paper, Task design).

:func:`plan_demonstration` turns the object's position into a joint-space reference for the
operator's hand: TCP waypoints (top-down grasp) solved with inverse kinematics on the Pinocchio
model, joined by minimum-jerk segments, with seeded per-demonstration variation the way a
person's demonstrations differ: segment timing (+-15 %), waypoints (a few mm), grasp timing and
squeeze. The reference is what the hand aims at; the leader (and through bilateral control the
follower) moves because the hand's impedance pulls it there.

A :class:`Detour` (off by default, not the paper's) makes some approaches go first above a decoy
beside the object and then across to it: corrective demonstrations, in which where the arm is
heading no longer tells where the object is.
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
class Detour:
    """Corrective approaches: with ``probability``, a demonstration's hand first goes above a
    decoy point beside the object (lateral offset ``offset_m`` drawn uniformly, either side at
    random) and from there across to above the object in ``duration_s``.

    Not the paper's (its operator goes straight to the object). Why: a next-step policy trained
    with teacher forcing can read where a reach is going from the joint history alone, so the
    image matters only for the first steps; in closed loop a reach that starts toward the
    middle of the row then continues there ("lateral misses", results/README.md: table1_seeds). In a
    detoured demonstration the history points at the decoy and only the image says where to
    turn: the data-side cure for compounding error of DART (Laskey et al. 2017), here through
    the planner instead of injected noise. Drawn after every other variation of the plan, so
    a demonstration that does not detour is the same as with no Detour."""

    probability: float = 0.0
    offset_m: tuple[float, float] = (0.03, 0.06)  # 1-2 grid units (3 cm each)
    duration_s: float = 0.8

    def validate(self) -> None:
        if not 0.0 <= self.probability <= 1.0:
            raise ValueError(f"detour probability must be in [0, 1], got {self.probability}")
        low, high = self.offset_m
        if not 0.0 <= low <= high:
            raise ValueError(f"detour offset_m must be 0 <= low <= high [m], got {self.offset_m}")
        if not self.duration_s > 0.0:
            raise ValueError(f"detour duration_s must be > 0 [s], got {self.duration_s}")


NO_DETOUR = Detour()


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
    """Quintic segments through joint-space knots: (theta, omega) at any time [s].

    Every knot has zero acceleration; its velocity is ``velocities[k]`` [rad/s], zero by default,
    which makes each segment the minimum-jerk motion between two rests."""

    times: np.ndarray  # (K,) knot times, strictly increasing, times[0] = 0
    knots: np.ndarray  # (K, 8) joint angles [rad]
    velocities: np.ndarray | None = None  # (K, 8) knot velocities [rad/s]; None: all zero
    #: Signed lateral (y) offset [m] of the decoy the approach passed (Detour); 0 = none.
    detour_m: float = 0.0

    def __post_init__(self) -> None:
        self.times = np.asarray(self.times, float)
        self.knots = np.asarray(self.knots, float)
        self._delta = np.diff(self.knots, axis=0)
        self._dt = np.diff(self.times)
        self._segment = 0  # last segment used: time usually moves forward by one tick
        self._coeffs = None
        if self.velocities is not None:
            self.velocities = np.asarray(self.velocities, float)
            if self.velocities.shape != self.knots.shape:
                raise ValueError(
                    f"velocities: expected shape {self.knots.shape}, got {self.velocities.shape}"
                )
            # Quintic with zero end accelerations in u = (t - t_k) / T: position
            # q_k + V0 u + c3 u^3 + c4 u^4 + c5 u^5, with D the change and V = v T.
            v0 = self.velocities[:-1] * self._dt[:, None]
            v1 = self.velocities[1:] * self._dt[:, None]
            d = self._delta
            self._coeffs = (
                v0,
                10.0 * d - 6.0 * v0 - 4.0 * v1,
                -15.0 * d + 8.0 * v0 + 7.0 * v1,
                6.0 * d - 3.0 * v0 - 3.0 * v1,
            )

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    @property
    def detour_end_s(self) -> float:
        """When the hand is above the decoy [s] (the first knot); 0 without a detour."""
        return float(self.times[1]) if self.detour_m else 0.0

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        if t >= self.times[-1]:
            last = self.velocities[-1] if self.velocities is not None else 0.0
            return self.knots[-1], np.zeros(self.knots.shape[1]) + last
        k = self._segment
        if not self.times[k] <= t < self.times[k + 1]:
            k = max(int(np.searchsorted(self.times, t, side="right")) - 1, 0)
            self._segment = k
        dt = self._dt[k]
        u = (t - self.times[k]) / dt
        if self._coeffs is None:
            shape = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
            rate = 30.0 * u * u * (1.0 - u) ** 2 / dt
            return self.knots[k] + self._delta[k] * shape, self._delta[k] * rate
        v0, c3, c4, c5 = (c[k] for c in self._coeffs)
        theta = self.knots[k] + u * (v0 + u * u * (c3 + u * (c4 + u * c5)))
        omega = (v0 + u * u * (3.0 * c3 + u * (4.0 * c4 + u * 5.0 * c5))) / dt
        return theta, omega


#: Segments of a demonstration, in order (plan_demonstration).
SEGMENTS = ("approach", "descend", "grasp", "lift", "carry", "lower", "release", "retreat", "rest")


def via_velocities(times: np.ndarray, knots: np.ndarray, through: list[int]) -> np.ndarray:
    """Knot velocities [rad/s] that pass through the knots ``through`` without stopping: per
    joint the mean of the two adjacent segments' average rates where they have the same sign,
    else zero (the hand turns back there, so it stops); every other knot is a rest."""
    slopes = np.diff(knots, axis=0) / np.diff(times)[:, None]
    velocities = np.zeros_like(knots)
    for k in through:
        before, after = slopes[k - 1], slopes[k]
        same_way = np.sign(before) == np.sign(after)
        velocities[k] = np.where(same_way, 0.5 * (before + after), 0.0)
    return velocities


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
    flow_through: tuple[str, ...] = (),
    detour: Detour = NO_DETOUR,
) -> JointTrajectory:
    """Joint reference for pick-and-place of the object at ``object_xyz`` (world = follower base
    frame) [m]. ``rng`` draws the variation; ``None`` with NO_VARIATION gives the nominal plan.

    The hand comes to rest at the end of every segment (minimum jerk), except the segments named
    in ``flow_through`` (of SEGMENTS but the last), whose end it passes moving on into the next
    (:func:`via_velocities`): ``("approach",)`` goes on from above the object into the descent
    without the stop a next-step policy can settle in. Default: every segment ends at rest.
    ``detour``: see :class:`Detour`; the hand passes above the decoy without stopping (where a
    joint turns back it stops, :func:`via_velocities`)."""
    detour.validate()
    unknown = [name for name in flow_through if name not in SEGMENTS[:-1]]
    if unknown:
        raise ValueError(
            f"flow_through: unknown segment(s) {unknown}; expected some of {SEGMENTS[:-1]}"
        )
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
    assert tuple(name for name, _, _ in segments) == SEGMENTS
    durations = [d for _, _, d in segments]
    poses = [start] + [q for _, q, _ in segments]
    through = [SEGMENTS.index(name) + 1 for name in flow_through]  # the segment's end knot
    detour_m = 0.0
    if detour.probability > 0.0 and rng.uniform() < detour.probability:
        # Drawn last, so the rest of the plan is the one without a detour.
        detour_m = float(rng.choice([-1.0, 1.0]) * rng.uniform(*detour.offset_m))
        decoy = ik(jitter(obj + [0, detour_m, geometry.hover]), READY_POSE, opened)
        poses.insert(1, decoy)
        durations.insert(1, detour.duration_s)  # the approach reaches the decoy, then crosses
        through = [1] + [k + 1 for k in through]
    times = np.concatenate([[0.0], np.cumsum(durations)])
    knots = np.stack(poses)
    if not through:
        return JointTrajectory(times, knots, detour_m=detour_m)
    return JointTrajectory(times, knots, via_velocities(times, knots, through), detour_m)
