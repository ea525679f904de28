"""The two arms as the session sees them, in SI units: angles in, joint torques out, every 2 ms.

:class:`ArmPair` is the interface; :class:`SimArms` is the MuJoCo scene behind it (the default
backend, where a simulated operator's hand acts on the leader); the real servos are
:class:`bilateral.dynamixel.backend.DynamixelArms`. Arrays are (2, 8): row 0 the leader, row 1
the follower, columns the paper's joints 0-7.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from robot_model.timing import CONTROL_PERIOD_S


@runtime_checkable
class ArmPair(Protocol):
    """Two arms behind one 2 ms tick: everything a session, a policy rollout or a replay
    calls (bilateral.session, bilateral.drive), on every backend.

    :meth:`open` once, then per tick :meth:`read` once, :meth:`take_faults`, the torques,
    :meth:`write` once (what advances the plant: the physics step, or the servos' next
    period); :meth:`close` always, in a ``finally``."""

    #: True when a simulated world stands behind the arms (object, camera, scripted hand).
    simulated: bool

    def open(self) -> None:
        """Make the arms ready (a real backend: check and configure every servo, torque on at
        zero current; its error names the step that failed)."""
        ...

    def read(self) -> np.ndarray:
        """(2, 8) joint angles as the encoders report them [rad]."""
        ...

    def take_faults(self) -> list[tuple[int, str, tuple[int, ...]]]:
        """The trips the backend found since the last call, (arm 0/1, reason, joints), for the
        caller to hand to its safety layers (a simulation has none of its own)."""
        ...

    def write(self, torque: np.ndarray, operator_torque: np.ndarray | None = None) -> None:
        """Apply (2, 8) joint torques [Nm] for the next 2 ms. ``operator_torque`` (8,) is the
        simulated hand on the leader [Nm]; a real backend has a real hand and refuses one."""
        ...

    def reboot(self, arm: int, servo_id: int) -> None:
        """Clear a servo's latched hardware error (a simulation has no servos: refused)."""
        ...

    @property
    def time(self) -> float:
        """Seconds since the episode started."""
        ...

    def report(self) -> dict:
        """The backend's own figures for a run's report (bus counters, faults)."""
        ...

    def close(self) -> None:
        """Leave the arms safe (a real backend: zero current, then torque off)."""
        ...


class SimArms:
    """The MuJoCo scene as an :class:`ArmPair` (the simulation backend).

    ``follower_external`` (8,) is a known external joint torque on the follower [Nm] (tests)."""

    simulated = True

    def __init__(self, scene) -> None:
        self.scene = scene
        self.follower_external: np.ndarray | None = None

    def open(self) -> None:
        return None

    def read(self) -> np.ndarray:
        return self.scene.measured_angles()

    def take_faults(self) -> list[tuple[int, str, tuple[int, ...]]]:
        return []

    def reboot(self, arm: int, servo_id: int) -> None:
        raise ValueError("the simulation has no servos to reboot")

    def report(self) -> dict:
        return {"backend": "simulation", "ticks": int(round(self.scene.time / CONTROL_PERIOD_S))}

    def hand_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The leader's true (angles [rad], velocities [rad/s]): what a simulated hand feels."""
        return self.scene.true_angles()[0], self.scene.true_velocities()[0]

    def write(self, torque: np.ndarray, operator_torque: np.ndarray | None = None) -> None:
        self.scene.step(torque, operator_torque, self.follower_external)

    @property
    def time(self) -> float:
        return self.scene.time

    def close(self) -> None:
        return None
