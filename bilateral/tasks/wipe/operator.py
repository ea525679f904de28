"""Wiping a pad of unknown height through the leader: the operator of the force task.

:class:`WipeOperator` is a hand that does not know the pad's height. It guides the leader's
tool point above the stroke's start, descends until it *feels* contact, presses with its
target force F* while it strokes 10 cm along the pad, lifts and retreats. It feels only what a
hand on the leader feels: the torque it applies, mapped to a force at the tool point through
the leader's Jacobian (the 4-channel law makes that the follower's contact force). Its
pressing is an admittance: the reference sinks while the felt force is below F* and rises
above it. The leader follows through a joint impedance toward the inverse kinematics of that
reference (top-down grasp, fingers closed).

:func:`run_wipe` performs one wipe on a scene with a pad (sim.wipe) and measures it: the ink
erased, the peak and RMS error of the normal force against F*, the share of the stroke without
contact, safety trips.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bilateral.operator import JointImpedanceOperator
from robot_model import spec
from robot_model.dynamics import ArmDynamics
from robot_model.kinematics import solve_ik, top_down_rotation
from robot_model.timing import CONTROL_PERIOD_S, ticks

#: The operator's phases, in order (WipeOperator.phase; WipeResult.phases per tick).
PHASES = ("approach", "settle", "descend", "press", "stroke", "lift", "retreat", "rest")
#: How far the tool point must have gone down before a felt push counts as contact [m].
MIN_TRAVEL_M = 0.01
#: Where the object of the pick-and-place task waits during a wipe (off the pad, off the path).
PARKED_OBJECT_XY = (0.45, -0.32)


@dataclass(frozen=True)
class WipeTiming:
    approach_s: float = 1.5
    #: Held above the stroke's start: the arm comes to rest and the hand learns what it feels
    #: without contact (the baseline the contact is detected against).
    settle_s: float = 0.4
    descent_speed_m_s: float = 0.02
    max_descend_s: float = 5.0
    press_s: float = 0.6
    stroke_s: float = 3.0
    lift_s: float = 0.8
    retreat_s: float = 1.2
    rest_s: float = 0.4
    #: The retreat ends this far above the start point [m]: a pose the wipe never passes
    #: before its stroke, so a policy that sees only the present (the chunked family) can tell
    #: a finished wipe from one not begun. 0: back to the start point.
    park_rise_m: float = 0.0

    def validate(self) -> None:
        durations = {k: v for k, v in vars(self).items() if k.endswith("_s")}
        for name, value in durations.items():
            if not (np.isfinite(value) and 0.0 <= value <= 30.0):
                raise ValueError(f"WipeTiming.{name} = {value}: expected 0..30 s")
        if not (np.isfinite(self.park_rise_m) and 0.0 <= self.park_rise_m <= 0.08):
            raise ValueError(f"WipeTiming.park_rise_m = {self.park_rise_m}: expected 0..0.08 m")


@dataclass
class WipeOperator:
    """The hand on the leader (see module docstring). ``force_n``: F* [N]; ``above_m``: the
    height of the tool point above the stroke's start where the descent begins."""

    dynamics: ArmDynamics
    start_q: np.ndarray
    stroke_start: tuple[float, float]
    stroke_length_m: float
    force_n: float = 3.0
    above_m: float = 0.12
    #: The hand starts and ends its stroke this far beyond the ink, as a person wiping does.
    overshoot_m: float = 0.006
    contact_force_n: float = 1.0
    admittance_m_per_n_s: float = 0.01
    felt_lowpass_hz: float = 20.0
    timing: WipeTiming = field(default_factory=WipeTiming)

    def __post_init__(self) -> None:
        self.timing.validate()
        self.rotation = top_down_rotation(0.0)
        x0, y0 = self.stroke_start
        self.stroke_start = (x0 - self.overshoot_m, y0)
        self.stroke_length_m = self.stroke_length_m + 2 * self.overshoot_m
        self.start_q = np.array(self.start_q, dtype=float)
        self.start_q[spec.GRIPPER] = spec.LOWER_LIMIT[spec.GRIPPER]  # fingers closed: the wiper
        self.start_p = self.dynamics.tcp_pose(self.start_q).translation.copy()
        self.hand = JointImpedanceOperator(lambda t: (self.q_ref, np.zeros(spec.N_JOINTS)))
        self.q_ref = self.start_q.copy()
        self.felt_n = 0.0
        self.vz = 0.0  # the tool point's vertical speed, low-passed [m/s]
        self.z_tool = self.start_p[2]
        self.baseline_n = 0.0
        self._baseline: list[float] = []
        self.phase = "approach"
        self.phase_start = 0.0
        self.z_ref = self.above_m
        self.contact_z: float | None = None
        self._last = np.zeros(spec.N_JOINTS)
        self._alpha = 1.0 - np.exp(-2 * np.pi * self.felt_lowpass_hz * CONTROL_PERIOD_S)
        self._controlled = [j for j in range(7) if j != spec.LOCKED_JOINT]

    def _felt(self, q: np.ndarray) -> float:
        """Upward contact force felt at the tool point [N], from the torque last applied."""
        jac = self.dynamics.tcp_jacobian(q)[:3, self._controlled]
        force = np.linalg.lstsq(jac.T, self._last[self._controlled], rcond=None)[0]
        self.felt_n += self._alpha * (-force[2] - self.felt_n)
        return self.felt_n

    def _enter(self, phase: str, t: float) -> None:
        if PHASES.index(phase) < PHASES.index(self.phase):  # ValueError for an unknown one
            raise RuntimeError(f"wipe operator: {self.phase} -> {phase} goes back")
        self.phase, self.phase_start = phase, t

    def _target(self, t: float) -> np.ndarray:
        tm, (x0, y0) = self.timing, self.stroke_start
        u = t - self.phase_start
        above = np.array([x0, y0, self.above_m])
        if self.phase == "approach":
            s = _min_jerk(u / tm.approach_s)
            if u >= tm.approach_s:
                self._enter("settle", t)
            return self.start_p + (above - self.start_p) * s
        if self.phase == "settle":
            if u >= tm.settle_s / 2:  # the second half: at rest
                self._baseline.append(self.felt_n)
            if u >= tm.settle_s:
                self.baseline_n = float(np.mean(self._baseline))
                self._enter("descend", t)
            return above
        if self.phase == "descend":  # the speed ramps in over 0.3 s: no felt jolt at the start
            ramp = 0.3
            travel = u * u / (2 * ramp) if u < ramp else u - ramp / 2
            self.z_ref = self.above_m - tm.descent_speed_m_s * travel
            # Contact is felt, after the arm got going (the pair sticks for a moment when it
            # starts down from rest: static friction is not the pad; the pad lies at least
            # 2 cm below the start, MIN_TRAVEL_M is less): the hand pushes harder than it did
            # in the air and the arm has stopped under it (a stiff surface), or, still moving,
            # twice as hard (a soft one gives way; moving the pair freely costs the hand
            # about contact_force_n).
            moved = self.above_m - self.z_tool >= MIN_TRAVEL_M
            stopped = -self.vz < 0.3 * tm.descent_speed_m_s
            push = self.felt_n - self.baseline_n
            felt_contact = push >= 2 * self.contact_force_n or (
                push >= self.contact_force_n and stopped
            )
            if felt_contact and moved:
                self.contact_z = self.z_ref
                self._enter("press", t)
            elif u >= tm.max_descend_s:  # nothing felt: give up, lift
                self._enter("lift", t)
            return np.array([x0, y0, self.z_ref])
        if self.phase in ("press", "stroke"):
            felt = self.felt_n - self.baseline_n
            self.z_ref += self.admittance_m_per_n_s * (felt - self.force_n) * CONTROL_PERIOD_S
            x = x0
            if self.phase == "press" and u >= tm.press_s:
                self._enter("stroke", t)
            elif self.phase == "stroke":
                x = x0 + self.stroke_length_m * min(1.0, u / tm.stroke_s)
                if u >= tm.stroke_s:
                    self._stroke_end = np.array([x, y0, self.z_ref])
                    self._enter("lift", t)
            return np.array([x, y0, self.z_ref])
        end = getattr(self, "_stroke_end", np.array([x0, y0, self.z_ref]))
        lifted = end + np.array([0.0, 0.0, 0.06])
        if self.phase == "lift":
            if u >= tm.lift_s:
                self._enter("retreat", t)
            return end + (lifted - end) * _min_jerk(u / tm.lift_s)
        park = self.start_p + np.array([0.0, 0.0, tm.park_rise_m])
        if self.phase == "retreat":
            if u >= tm.retreat_s:
                self._enter("rest", t)
            return lifted + (park - lifted) * _min_jerk(u / tm.retreat_s)
        return park

    def torque(self, t: float, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
        self._felt(theta)
        self.z_tool = float(self.dynamics.tcp_pose(theta).translation[2])
        vz = float(self.dynamics.tcp_jacobian(theta)[2] @ omega)
        self.vz += self._alpha * (vz - self.vz)
        target = self._target(t)
        try:
            self.q_ref = solve_ik(
                self.dynamics, target, self.rotation, self.q_ref, tol=1e-4, iters=30
            )
        except Exception:  # keep the last reachable reference (IKError)
            pass
        self.q_ref[spec.GRIPPER] = self.start_q[spec.GRIPPER]
        tau = self.hand.torque(t, theta, omega)
        np.copyto(self._last, tau)
        return tau

    @property
    def duration(self) -> float:
        tm = self.timing
        return (
            tm.approach_s + tm.settle_s + tm.max_descend_s + tm.press_s + tm.stroke_s + tm.lift_s
            + tm.retreat_s + tm.rest_s
        )  # fmt: skip


def _min_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s)


@dataclass
class WipeResult:
    metrics: dict  # sim.wipe.stroke_metrics
    trips: int
    contact_detected: bool
    forces: np.ndarray  # (N,) normal force of the hand on the pad per tick [N]
    tool_xz: np.ndarray  # (N, 2) the follower's tool point [m]
    phases: list[str]

    def __getattr__(self, name):  # erased_fraction, peak_force_n, ... from the metrics
        metrics = self.__dict__.get("metrics", {})
        if name in metrics:
            return metrics[name]
        raise AttributeError(name)

    def success(self, force_n: float) -> bool:
        from sim.wipe import wipe_success

        return wipe_success(self.metrics, force_n, self.trips)

    def as_dict(self, force_n: float) -> dict:
        return {"success": self.success(force_n), **self.metrics, "trips": self.trips,
                "contact_detected": self.contact_detected}  # fmt: skip


#: The operator's target force and its per-demonstration spread (issue: about 3 N, +-15 %).
TARGET_FORCE_N = 3.0
FORCE_SPREAD = 0.15


def demo_force(seed: int | None) -> float:
    """F* of the demonstration with ``seed``: 3 N times U(0.85, 1.15); 3 N for None."""
    if seed is None:
        return TARGET_FORCE_N
    from robot_model import seeds

    rng = seeds.stream(seeds.episode_seed(seed, 11))
    return float(TARGET_FORCE_N * rng.uniform(1.0 - FORCE_SPREAD, 1.0 + FORCE_SPREAD))


def run_wipe(
    session,
    pad,
    height: float,
    force_n: float,
    seed: int | None = None,
    recorder=None,
    stop=None,
    camera=None,
    timing: WipeTiming | None = None,
) -> WipeResult:
    """One teleoperated wipe of the pad at ``height`` [m] with target force ``force_n`` [N] on
    a session whose scene has ``pad`` (sim.wipe.WipePad); ``seed`` perturbs the pad's place.
    ``recorder`` logs it, with the 50 Hz frames of ``camera`` (sim.render.AsyncCamera);
    ``timing`` sets the operator's phases (default WipeTiming())."""
    import mujoco

    from bilateral.task import START_POSE
    from sim.wipe import InkTracker, check_force, pad_offset, set_pad_height, stroke_metrics

    check_force(force_n)
    scene = session.scene
    offset = pad_offset(pad, seed)
    set_pad_height(scene, pad, height, offset)
    start = START_POSE.copy()
    start[spec.GRIPPER] = spec.LOWER_LIMIT[spec.GRIPPER]
    session.reset(2.0, start, start)
    scene.object_qpos[:3] = (*PARKED_OBJECT_XY, scene.config.object_half_size[2])
    mujoco.mj_forward(scene.model, scene.data)
    operator = WipeOperator(
        session.dynamics[0],
        start,
        (pad.stroke_start_x + offset[0], pad.center_xy[1] + offset[1]),
        pad.stroke_length_m,
        force_n=force_n,
        timing=timing or WipeTiming(),
    )
    ink = InkTracker(scene, pad, 0.5 * force_n, offset)
    phases, tool = [], []
    if recorder is not None:
        recorder.reset()
    for _ in range(ticks(operator.duration)):
        if stop is not None and stop():
            session.emergency_stop()
            break
        if recorder is not None and recorder.frame_due():
            if camera is not None:
                camera.request(scene.data, recorder.frame_slot())
            recorder.frame_taken(scene.time)
        session.tick(operator, recorder=recorder)
        ink.update()
        phases.append(operator.phase)
        tcp = scene.tcp_position(1)
        tool.append((tcp[0], tcp[2]))
        if operator.phase == "rest" and len(phases) > 1 and phases[-2] != "rest":
            rest_until = len(phases) + ticks(operator.timing.rest_s)
        if operator.phase == "rest" and len(phases) >= locals().get("rest_until", 1 << 30):
            break
    if camera is not None:
        camera.wait()
    forces, tool_xz = np.array(ink.forces), np.array(tool)
    metrics = stroke_metrics(forces, tool_xz, pad, height, offset, force_n, ink.erased_fraction())
    return WipeResult(
        metrics,
        trips=len(session.controller.safety.events),
        contact_detected=operator.contact_z is not None,
        forces=forces,
        tool_xz=tool_xz,
        phases=phases,
    )
