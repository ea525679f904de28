"""The safety layer: one implementation used by teleoperation, replay and autonomous mode.

Checks every tick, vectorised over arms and joints:

- NaN/Inf in a measurement or a command,
- joint velocity beyond the per-joint abort limit,
- torque beyond the servo clip (clipped, counted).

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
NONFINITE_COMMAND = "non-finite command"
VELOCITY_LIMIT = "velocity limit"
EMERGENCY_STOP = "emergency stop"
#: Interventions that do not trip the arm.
TORQUE_CLIPPED = "torque clipped"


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

    def __init__(self, n_arms: int, velocity_limit: np.ndarray, torque_clip: np.ndarray) -> None:
        self.velocity_limit = np.asarray(velocity_limit, dtype=float)
        self.torque_clip = np.asarray(torque_clip, dtype=float)
        self.safe = np.zeros(n_arms, dtype=bool)
        self.any_safe = False  # mirrors safe.any(), read every tick
        self.events: list[SafetyEvent] = []
        self.counts: dict[str, int] = {}
        self._ratio = np.zeros((n_arms, self.torque_clip.size))
        self._inv_velocity_limit = 1.0 / self.velocity_limit
        self._inv_torque_clip = 1.0 / self.torque_clip

    def reset(self) -> None:
        self.safe[:] = False
        self.any_safe = False
        self.events.clear()
        self.counts.clear()

    def trip(self, arm: int, reason: str, tick: int, joints=()) -> None:
        """Put ``arm`` into its safe state (once per fault; repeated trips are not re-recorded)."""
        self.counts[reason] = self.counts.get(reason, 0) + 1
        if not self.safe[arm]:
            self.safe[arm] = True
            self.any_safe = True
            self.events.append(SafetyEvent(tick, arm, reason, tuple(int(j) for j in joints)))

    def rearm(self, arm: int | None = None) -> None:
        """Leave the safe state (all arms when ``arm`` is None)."""
        if arm is None:
            self.safe[:] = False
        else:
            self.safe[arm] = False
        self.any_safe = bool(self.safe.any())

    def emergency_stop(self, tick: int) -> None:
        for arm in range(self.safe.size):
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

    def check_velocity(self, omega: np.ndarray, tick: int) -> None:
        np.multiply(omega, self._inv_velocity_limit, out=self._ratio)
        np.abs(self._ratio, out=self._ratio)
        if np.maximum.reduce(self._ratio, axis=None) > 1.0:
            over = np.abs(omega) > self.velocity_limit
            for arm in np.flatnonzero(over.any(axis=1)):
                self.trip(int(arm), VELOCITY_LIMIT, tick, np.flatnonzero(over[arm]))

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


class CommandGuard:
    """Checks each new command (theta, omega, tau^res) for one arm before it reaches the
    controller: NaN/Inf -> keep the last good command; theta clamped inside the joint limits
    (minus a margin); the change of theta per update bounded; omega and tau^res clamped at the
    velocity limit and the torque clip. Every intervention is counted in ``counts``.
    """

    def __init__(
        self,
        lower: np.ndarray,
        upper: np.ndarray,
        velocity_limit: np.ndarray,
        torque_clip: np.ndarray,
        max_step_rad: float = 0.1,
        margin_rad: float = 0.02,
    ) -> None:
        self.lower = np.asarray(lower, float) + margin_rad
        self.upper = np.asarray(upper, float) - margin_rad
        self.velocity_limit = np.asarray(velocity_limit, float)
        self.torque_clip = np.asarray(torque_clip, float)
        self.max_step = float(max_step_rad)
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
