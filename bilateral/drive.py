"""The one 500 Hz loop that drives a follower from a command source, and its shutdown.

Every run in which something other than a leader commands the follower goes through
:func:`drive_follower`: a policy in simulation (learning.autonomous), on the force task
(learning.wipe_rollout) and on the real arms (learning.autonomous_hardware), and a recorded
leader response (bilateral.replay, both backends). Per tick::

    read the arms -> hand their faults to the safety layers -> the follower observes
    -> the source gives the command -> the follower's control law -> the leader's torque
    -> on_tick (figures, video) -> write (the plant advances) -> after_write

The teleoperated session (bilateral.session) is the other loop: there the command comes from
the other arm over the link. :func:`hold_then_release` is the end of a run on real arms: the
follower in its safe state holding its last pose for :data:`HOLD_S`, then the arms closed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from robot_model import spec
from robot_model.timing import CONTROL_PERIOD_S

#: How long a run on real arms holds the follower's last pose before torque off [s].
HOLD_S = 0.5

Command = tuple[np.ndarray, np.ndarray, np.ndarray]


class CommandSource(Protocol):
    """What commands the follower: a policy behind its guard, or a recording."""

    def command(self, k: int, response) -> Command:
        """The follower's command (theta [rad], omega [rad/s], tau^res [Nm], each (8,)) for
        tick ``k``, after the follower observed ``response`` (controllers.hybrid)."""
        ...


class LeaderTorque(Protocol):
    def torque(self, measured: np.ndarray) -> np.ndarray:
        """The leader's joint torques [Nm] (8,) for its measured angles [rad]."""
        ...


@dataclass
class DriveResult:
    #: The last tick run (the tick a stop came at, if one did).
    last_tick: int
    #: True when ``stop()`` ended the run before its ticks were done.
    stopped: bool


def drive_follower(
    arms,
    follower,
    source: CommandSource,
    n_ticks: int,
    leader: LeaderTorque | None = None,
    stop: Callable[[], bool] | None = None,
    first_measured: np.ndarray | None = None,
    on_tick: Callable[[int, np.ndarray, np.ndarray], None] | None = None,
    after_write: Callable[[int], None] | None = None,
) -> DriveResult:
    """Run ``n_ticks`` 2 ms ticks of ``follower`` (a one-arm controllers.hybrid controller) on
    ``arms`` (bilateral.arms.ArmPair) commanded by ``source``; ``leader`` gives the leader's
    torque (None: zero, a limp or kinematically played leader). ``first_measured`` (2, 8) is
    tick 0's reading when the caller has just read the arms. ``on_tick(k, measured, torque)``
    sees the tick before the plant advances, ``after_write(k)`` after. A fault the arms report
    trips the follower's safety layer (arm 1) or the leader's (arm 0, if it has ``trip``)."""
    torque = np.zeros((2, spec.N_JOINTS))
    k = 0
    for k in range(n_ticks):
        if stop is not None and stop():
            return DriveResult(k, True)
        measured = first_measured if (k == 0 and first_measured is not None) else arms.read()
        for arm, reason, joints in arms.take_faults():
            if arm == 1:
                follower.safety.trip(0, reason, k, joints)
            elif hasattr(leader, "trip"):
                leader.trip(reason, k, joints)
        response = follower.observe(measured[1:])
        theta, omega, tau_res = source.command(k, response)
        torque[1] = follower.control(theta[None], omega[None], tau_res[None])[0]
        torque[0] = leader.torque(measured[0]) if leader is not None else 0.0
        if on_tick is not None:
            on_tick(k, measured, torque)
        arms.write(torque)
        if after_write is not None:
            after_write(k)
    return DriveResult(k, False)


def hold_then_release(
    arms, follower, theta: np.ndarray, tick: int, leader: LeaderTorque | None = None
) -> None:
    """The end of a run on real arms: the follower's safety layer to its safe state at
    ``tick``, its pose ``theta`` [rad] (8,) held (no velocity or force command) for
    :data:`HOLD_S`, the leader under ``leader`` (None: zero torque); the caller closes the
    arms (torque off) after, in its ``finally``."""
    follower.safety.emergency_stop(tick)
    torque = np.zeros((2, spec.N_JOINTS))
    zeros = np.zeros((1, spec.N_JOINTS))
    for _ in range(int(math.ceil(HOLD_S / CONTROL_PERIOD_S))):
        measured = arms.read()
        follower.observe(measured[1:])
        torque[1] = follower.control(np.asarray(theta)[None], zeros, zeros)[0]
        torque[0] = leader.torque(measured[0]) if leader is not None else 0.0
        arms.write(torque)
