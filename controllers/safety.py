"""The safety layer: one implementation used by teleoperation, replay and autonomous mode.

Checks every tick, vectorised over arms and joints:

- NaN/Inf in a measurement or a command,
- a measured angle that jumps farther than the joint could move (IMPLAUSIBLE_SPEED_RATIO times
  the abort velocity): refused, so the safe state holds the last accepted angle, never a
  glitch,
- joint velocity beyond the per-joint abort limit,
- position commands outside the soft joint limits (clamped, counted),
- a change of position command beyond the joint's rated speed (a budget of rated motion that
  refills every tick and holds up to ``command_hold_ticks`` ticks' worth, so a command that
  arrives every 10 ticks may move 10 ticks' worth at once), within 2 encoder counts of that
  rated-speed reference, capped at ``max_command_step`` (rate-limited, counted),
- a velocity command beyond the velocity limit, or a force command beyond twice the torque
  clip (the arm trips: the peer sent what no healthy arm measures),
- torque beyond the servo clip (clipped, counted),
- an emergency stop (API; the command-line tools map SIGINT/SIGTERM to a clean stop).

An arm that trips goes to its safe state (damped position hold, zero force command: see
:class:`controllers.hybrid.HybridController`) and stays there until re-armed. Every intervention
is counted by kind, and trips are recorded as events with the tick, arm, reason and joints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Reasons an arm is put into its safe state.
NONFINITE_MEASUREMENT = "non-finite measurement"
IMPLAUSIBLE_MEASUREMENT = "implausible measurement"
NONFINITE_COMMAND = "non-finite command"
VELOCITY_LIMIT = "velocity limit"
EMERGENCY_STOP = "emergency stop"
LINK_TIMEOUT = "link timeout"
STALE_COMMAND = "stale command"
BUS_ERROR = "bus error"
VELOCITY_COMMAND = "velocity command over limit"
FORCE_COMMAND = "force command over limit"
#: Trips from a real backend (bilateral.dynamixel.backend); each needs an explicit re-arm, a
#: servo hardware error a reboot of the servo first.
SERVO_COMMUNICATION = "servo communication lost"
SERVO_HARDWARE_ERROR = "servo hardware error"
SERVO_HEALTH = "servo temperature or voltage out of range"
POSITION_LIMIT = "measured angle beyond the joint limit"
#: The host missed more control deadlines in a row than the backend allows: for that long the
#: servos held their last goal current, with no loop closed around it.
HOST_STALL = "host stall (control deadlines missed)"
#: Autonomous mode on the real arms: the camera delivered no new frame for 5 policy steps.
CAMERA_STALLED = "camera stalled"
#: Autonomous mode on the real arms: the leader is held in its safe state from the start.
LEADER_HELD = "held: the leader in autonomous mode"
#: The trips an unattended re-arm may clear (the link came back); every other reason needs an
#: explicit re-arm by a person.
LINK_TRIPS = frozenset({LINK_TIMEOUT, STALE_COMMAND, BUS_ERROR})
#: A force command (the peer's tau^res) beyond this multiple of the torque clip trips the arm:
#: a legitimate reaction estimate can exceed 1x for a few ticks after an outage.
FORCE_COMMAND_RATIO = 2.0
#: The encoder's resolution [rad]: the command-step bound allows 2 counts beyond the rated speed.
ENCODER_COUNT_RAD = 2 * math.pi / 4096
#: A reading farther from the last accepted angle than this multiple of the abort velocity
#: could move the joint in the ticks since (plus 2 encoder counts) is no measurement (an encoder
#: or status-packet glitch): it is refused, and the arm trips and holds the last accepted angle.
IMPLAUSIBLE_SPEED_RATIO = 3.0
#: Interventions that do not trip the arm.
TORQUE_CLIPPED = "torque clipped"
COMMAND_SOFT_LIMIT = "command clamped to soft limits"
COMMAND_STEP_LIMIT = "command step rate-limited"


@dataclass(frozen=True)
class SafetyEvent:
    tick: int
    arm: int
    reason: str
    joints: tuple[int, ...]

    def as_dict(self) -> dict:
        return {
            "tick": self.tick,
            "arm": self.arm,
            "reason": self.reason,
            "joints": list(self.joints),
        }


class SafetyLayer:
    """Guards for ``n_arms`` arms of 8 joints. ``safe[i]`` is True while arm i is in safe state."""

    def __init__(
        self,
        n_arms: int,
        velocity_limit: np.ndarray,
        torque_clip: np.ndarray,
        soft_lower: np.ndarray | None = None,
        soft_upper: np.ndarray | None = None,
        max_command_step: float = np.inf,
        period_s: float = 0.002,
        command_hold_ticks: int = 10,
    ) -> None:
        self.velocity_limit = np.asarray(velocity_limit, dtype=float)
        n = self.velocity_limit.size
        self.soft_lower = np.full(n, -np.inf) if soft_lower is None else np.asarray(soft_lower)
        self.soft_upper = np.full(n, np.inf) if soft_upper is None else np.asarray(soft_upper)
        self.max_command_step = float(max_command_step)
        #: Per joint: the rated motion of one tick [rad], the most the budget holds, and the
        #: 2-count allowance for the encoder's quantisation.
        self._step_per_tick = self.velocity_limit * period_s
        self._budget_cap = self._step_per_tick * command_hold_ticks
        self._step_floor = 2 * ENCODER_COUNT_RAD
        #: The rated-speed reference the position commands stay within 2 counts of [rad].
        self._ref = np.zeros((n_arms, n))
        self._step = np.zeros((n_arms, n))
        self._bound = np.zeros((n_arms, n))
        self._budget = np.zeros((n_arms, n))  # rated motion not yet used [rad]
        self._budget_full = True
        self.torque_clip = np.asarray(torque_clip, dtype=float)
        #: Per arm: in its safe state (tripped, holding) until re-armed.
        self.tripped = np.zeros(n_arms, dtype=bool)
        self.any_tripped = False  # mirrors tripped.any(), read every tick
        #: Every reason each arm tripped for since it was last re-armed.
        self.reasons: list[set[str]] = [set() for _ in range(n_arms)]
        self.events: list[SafetyEvent] = []
        self.counts: dict[str, int] = {}
        self._ratio = np.zeros((n_arms, self.torque_clip.size))
        self._inv_velocity_limit = 1.0 / self.velocity_limit
        self._inv_torque_clip = 1.0 / self.torque_clip
        self._inv_command_limit = np.stack(
            [self._inv_velocity_limit, self._inv_torque_clip / FORCE_COMMAND_RATIO]
        )[:, None, :]
        self._command_ratio = np.zeros((2, n_arms, self.torque_clip.size))
        #: Plausibility of measurements: the most a joint may move in one tick [rad], ticks
        #: since each arm's last accepted reading, and a buffer.
        self._plausible_step = IMPLAUSIBLE_SPEED_RATIO * self._step_per_tick
        self._one_tick_bound = self._plausible_step + self._step_floor
        self._since = np.ones(n_arms)
        self._all_fresh = True
        self._jump = np.zeros((n_arms, n))

    def reset(self, theta: np.ndarray | None = None) -> None:
        """Clear faults and counts; ``theta`` (n_arms, 8) is the reference of the first
        command-step check (the arms' start angles)."""
        self.tripped[:] = False
        self.any_tripped = False
        for reasons in self.reasons:
            reasons.clear()
        if theta is not None:
            self._ref[:] = theta
        self._since[:] = 1
        self._all_fresh = True
        self._budget[:] = self._budget_cap
        self._budget_full = True
        self.events.clear()
        self.counts.clear()

    def trip(self, arm: int, reason: str, tick: int, joints=()) -> None:
        """Put ``arm`` into its safe state (once per fault; repeated trips are not re-recorded)."""
        self.counts[reason] = self.counts.get(reason, 0) + 1
        self.reasons[arm].add(reason)
        if not self.tripped[arm]:
            self.tripped[arm] = True
            self.any_tripped = True
            self.events.append(SafetyEvent(tick, arm, reason, tuple(int(j) for j in joints)))

    def rearm(self, arm: int | None = None) -> None:
        """Leave the safe state (all arms when ``arm`` is None)."""
        for a in range(self.tripped.size) if arm is None else (arm,):
            self.tripped[a] = False
            self.reasons[a].clear()
        self.any_tripped = bool(self.tripped.any())

    def only_link_trips(self, arm: int) -> bool:
        """True when every reason ``arm`` is in its safe state for is a link trip (an
        unattended re-arm may clear it)."""
        return bool(self.tripped[arm]) and self.reasons[arm] <= LINK_TRIPS

    def emergency_stop(self, tick: int) -> None:
        for arm in range(self.tripped.size):
            self.trip(arm, EMERGENCY_STOP, tick)

    def check_finite(self, values: np.ndarray, tick: int, reason: str) -> np.ndarray | None:
        """Per-arm mask of rows with NaN/Inf (None when all finite: the common, cheap case)."""
        if math.isfinite(values.sum()) or np.isfinite(values).all():
            return None
        bad = ~np.isfinite(values)
        rows = bad.any(axis=1)
        for arm in np.flatnonzero(rows):
            self.trip(int(arm), reason, tick, np.flatnonzero(bad[arm]))
        return rows

    def check_plausible(
        self, theta: np.ndarray, accepted: np.ndarray, tick: int, missing: np.ndarray | None
    ) -> np.ndarray | None:
        """Per-arm mask of readings ``theta`` (n_arms, 8) [rad] that jump from the last
        accepted angles ``accepted`` farther than the joint could move since (see
        IMPLAUSIBLE_SPEED_RATIO); those arms trip. ``missing``: arms with no reading this tick
        (non-finite), whose time since an accepted reading grows. None when all are plausible
        (the common, cheap case)."""
        jump = self._jump
        np.subtract(theta, accepted, out=jump)
        np.abs(jump, out=jump)
        if missing is None and self._all_fresh and (jump <= self._one_tick_bound).all():
            return None
        bound = self._plausible_step * self._since[:, None] + self._step_floor
        over = jump > bound
        wild = over.any(axis=1)
        for arm in np.flatnonzero(wild):
            self.trip(int(arm), IMPLAUSIBLE_MEASUREMENT, tick, np.flatnonzero(over[arm]))
        stale = wild if missing is None else wild | missing
        self._since[stale] += 1
        self._since[~stale] = 1
        self._all_fresh = not stale.any()
        return wild if wild.any() else None

    def check_velocity(self, omega: np.ndarray, tick: int) -> None:
        np.multiply(omega, self._inv_velocity_limit, out=self._ratio)
        np.abs(self._ratio, out=self._ratio)
        if np.maximum.reduce(self._ratio, axis=None) > 1.0:
            over = np.abs(omega) > self.velocity_limit
            for arm in np.flatnonzero(over.any(axis=1)):
                self.trip(int(arm), VELOCITY_LIMIT, tick, np.flatnonzero(over[arm]))

    def limit_command(self, theta_cmd: np.ndarray, tick: int) -> None:
        """Soft joint limits and the step bound on position commands, in place. A reference
        follows the commands at most at the rated speed: it moves by the joint's unused rated
        motion (refilled by one tick's worth every tick, up to ``command_hold_ticks`` ticks'
        worth), at most ``max_command_step``, and the command stays within 2 encoder counts of
        it. The 2 counts are the encoder's quantisation, once: a ramp is held at the rated
        speed (they were allowed again every tick, 6.35 rad/s against the rated 4.817)."""
        if (theta_cmd > self.soft_upper).any() or (theta_cmd < self.soft_lower).any():
            self.counts[COMMAND_SOFT_LIMIT] = self.counts.get(COMMAND_SOFT_LIMIT, 0) + 1
            np.clip(theta_cmd, self.soft_lower, self.soft_upper, out=theta_cmd)
        ref, budget, move, size = self._ref, self._budget, self._step, self._bound
        np.subtract(theta_cmd, ref, out=move)
        np.abs(move, out=size)
        size -= self._step_floor  # how far the reference must move: beyond the 2 counts
        np.maximum(size, 0.0, out=size)
        if self._budget_full and (size <= self._step_per_tick).all():
            # A full budget refills what this tick's motion used: nothing is limited.
            np.copysign(size, move, out=move)
            ref += move
            return
        budget += self._step_per_tick
        np.minimum(budget, self._budget_cap, out=budget)
        np.minimum(size, budget, out=size)
        np.minimum(size, self.max_command_step, out=size)
        budget -= size
        self._budget_full = bool((budget >= self._budget_cap).all())
        np.copysign(size, move, out=move)
        ref += move
        low, high = ref - self._step_floor, ref + self._step_floor
        if (theta_cmd < low).any() or (theta_cmd > high).any():
            self.counts[COMMAND_STEP_LIMIT] = self.counts.get(COMMAND_STEP_LIMIT, 0) + 1
            np.clip(theta_cmd, low, high, out=theta_cmd)

    def check_command(self, commands: np.ndarray, tick: int) -> None:
        """Trip an arm whose velocity command exceeds the velocity limit or whose force command
        exceeds FORCE_COMMAND_RATIO times the torque clip. ``commands``: (2, n_arms, 8), the
        velocity and force commands (one pass over both)."""
        ratio = self._command_ratio
        np.multiply(commands, self._inv_command_limit, out=ratio)
        np.abs(ratio, out=ratio)
        if np.maximum.reduce(ratio, axis=None) <= 1.0:
            return
        for row, reason in ((0, VELOCITY_COMMAND), (1, FORCE_COMMAND)):
            over = ratio[row] > 1.0
            for arm in np.flatnonzero(over.any(axis=1)):
                self.trip(int(arm), reason, tick, np.flatnonzero(over[arm]))

    def clip(self, tau: np.ndarray) -> None:
        """Clip ``tau`` in place at the servo limit, counting clipped ticks."""
        np.multiply(tau, self._inv_torque_clip, out=self._ratio)
        np.abs(self._ratio, out=self._ratio)
        if np.maximum.reduce(self._ratio, axis=None) > 1.0:
            self.counts[TORQUE_CLIPPED] = self.counts.get(TORQUE_CLIPPED, 0) + 1
            np.clip(tau, -self.torque_clip, self.torque_clip, out=tau)


#: Interventions of the command guard (autonomous mode).
COMMAND_NONFINITE = "command non-finite (held)"
COMMAND_OUT_OF_LIMITS = "command out of joint limits (clamped)"
COMMAND_JUMP = "command jump (rate-limited)"
COMMAND_SATURATED = "command velocity/torque saturated"


#: The command guard clamps omega and tau^res at this share of the velocity limit and the torque
#: clip, so that a guarded command never reaches the safety layer's trip thresholds.
GUARD_SHARE = 0.9


class CommandGuard:
    """Checks each new command (theta, omega, tau^res) for one arm before it reaches the
    controller: NaN/Inf -> keep the last good command; theta clamped inside the joint limits
    (minus a margin); the change of theta per update bounded by the rated speed over the update
    period (and ``max_step_rad``); omega and tau^res clamped at GUARD_SHARE of the velocity
    limit and the torque clip. Every intervention is counted in ``counts``.
    """

    def __init__(
        self,
        lower: np.ndarray,
        upper: np.ndarray,
        velocity_limit: np.ndarray,
        torque_clip: np.ndarray,
        max_step_rad: float = 0.1,
        margin_rad: float = 0.02,
        period_s: float = 0.02,
    ) -> None:
        self.lower = np.asarray(lower, float) + margin_rad
        self.upper = np.asarray(upper, float) - margin_rad
        self.velocity_limit = GUARD_SHARE * np.asarray(velocity_limit, float)
        self.torque_clip = GUARD_SHARE * np.asarray(torque_clip, float)
        #: Per joint: at most the rated motion of one update period, and max_step_rad.
        self.max_step = np.minimum(float(max_step_rad), np.asarray(velocity_limit) * period_s)
        self.counts: dict[str, int] = {}
        self.last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def reset(self, theta: np.ndarray) -> None:
        theta = np.asarray(theta, float)
        self.last = (theta.copy(), np.zeros_like(theta), np.zeros_like(theta))
        self.counts = {}

    def _count(self, key: str) -> None:
        self.counts[key] = self.counts.get(key, 0) + 1

    def __call__(self, theta, omega, tau):
        """The guarded command (three new arrays)."""
        theta, omega, tau = (np.asarray(a, float) for a in (theta, omega, tau))
        if not (np.isfinite(theta).all() and np.isfinite(omega).all() and np.isfinite(tau).all()):
            self._count(COMMAND_NONFINITE)
            held = self.last[0]
            return held.copy(), np.zeros_like(held), np.zeros_like(held)
        clamped = np.clip(theta, self.lower, self.upper)
        if not np.array_equal(clamped, theta):
            self._count(COMMAND_OUT_OF_LIMITS)
        previous = self.last[0]
        limited = np.clip(clamped, previous - self.max_step, previous + self.max_step)
        if not np.array_equal(limited, clamped):
            self._count(COMMAND_JUMP)
        omega_c = np.clip(omega, -self.velocity_limit, self.velocity_limit)
        tau_c = np.clip(tau, -self.torque_clip, self.torque_clip)
        if not (np.array_equal(omega_c, omega) and np.array_equal(tau_c, tau)):
            self._count(COMMAND_SATURATED)
        self.last = (limited, omega_c, tau_c)
        return limited.copy(), omega_c.copy(), tau_c.copy()
