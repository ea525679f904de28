"""The bilateral session: both arms at 500 Hz, each with its controller.

One tick, in order (the whole path a reader needs)::

    theta  = arms.read()                      arms: encoders of both arms (2, 8) [rad]
    tau    = bilateral.step(theta)            controllers: observers, 4-channel law, safety
             (or, over a link: observe -> link.send both responses -> link.receive the
              other side's newest -> watchdog -> control)
    tau_op = operator.torque(...)             operator: the simulated hand on the leader only
    recorder.record(...)                      logger (when given)
    arms.write(tau, tau_op)                   arms: one 2 ms physics step, or the servos'
                                              Goal Current (bilateral.arms, bilateral.dynamixel)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from bilateral.arms import ArmPair, SimArms
from bilateral.codec import FLAG_SAFE, NonFiniteMessage
from bilateral.link import FOLLOWER, LEADER, BusError, Link
from controllers.hybrid import RESPONSE_SIZE, FourChannelBilateral, unpack_response
from controllers.params import ControllerParams
from controllers.safety import BUS_ERROR, LINK_TIMEOUT, NONFINITE_COMMAND, STALE_COMMAND
from robot_model import spec
from robot_model.dynamics import ArmDynamics
from sim.scene import CONTROL_PERIOD, Scene

__all__ = [
    "BUS_ERROR",
    "LINK_TIMEOUT",
    "STALE_COMMAND",
    "BilateralSession",
    "Watchdog",
    "WatchedReceiver",
]


@dataclass
class Watchdog:
    """Trips a side to its safe state after ``timeout_ticks`` without a fresh frame, or when
    the command it applies is older than ``max_age_ticks`` (sent that many ticks ago: a link
    that delivers, but late). When ``rearm_after`` is set (unattended runs), a side tripped
    *only* by the link is re-armed after that many consecutive good frames; every other trip
    (emergency stop, velocity, NaN, limits) needs an explicit :meth:`BilateralSession.rearm`."""

    timeout_ticks: int = 10  # 20 ms
    rearm_after: int | None = None
    max_age_ticks: int = 25  # 50 ms

    def __post_init__(self) -> None:
        if self.timeout_ticks < 1:
            raise ValueError("watchdog timeout must be at least one tick (2 ms)")
        if self.rearm_after is not None and self.rearm_after < 1:
            raise ValueError("rearm_after must be >= 1 frame")
        if self.max_age_ticks < 1:
            raise ValueError("the largest command age must be at least one tick (2 ms)")


class WatchedReceiver:
    """One receiving end of a link with its watchdog: the newest command accepted, its age on
    the receiver's clock at every tick, and the fault transitions of the side: LINK_TIMEOUT
    after ``timeout_ticks`` without a fresh frame, STALE_COMMAND as soon as the applied command
    is older than ``max_age_ticks`` (checked every tick, between frames too), "rearm" after
    ``rearm_after`` consecutive good frames when set. A command whose age cannot be known yet
    (two hosts before the first clock-offset sample) is not applied."""

    def __init__(self, link: Link, side: int, watchdog: Watchdog, initial: np.ndarray) -> None:
        self.link, self.side, self.watchdog = link, side, watchdog
        self.values = np.array(initial, dtype=float)
        self.flags = 0
        self.last_rx, self.good, self.tripped = 0, 0, False
        #: Send tick of the applied command on the receiver's clock (the initial hold: tick 0).
        self.sent_at = 0.0
        self.max_age_ticks = 0

    def age(self, tick: int) -> float:
        """Ticks since the applied command was sent, on the receiver's clock."""
        return tick - self.sent_at

    def poll(self, tick: int) -> str | None:
        msg = self.link.receive(self.side, tick)
        fresh = False
        if msg is not None:
            at = self.link.sent_at(self.side, msg)
            if at is not None:
                self.values, self.flags, self.sent_at, self.last_rx = (
                    msg.values,
                    msg.flags,
                    at,
                    tick,
                )
                fresh = True
        age = self.age(tick)
        self.max_age_ticks = max(self.max_age_ticks, int(round(age)))
        stale = age > self.watchdog.max_age_ticks
        if fresh and not stale:
            self.good += 1
            rearm = self.watchdog.rearm_after
            if self.tripped and rearm and self.good >= rearm:
                self.tripped = False
                return "rearm"
            return None
        silent = tick - self.last_rx >= self.watchdog.timeout_ticks
        if stale or silent:
            self.good = 0
            if not self.tripped:
                self.tripped = True
                return LINK_TIMEOUT if silent else STALE_COMMAND
        return None


class BilateralSession:
    """A leader and a follower under 4-channel bilateral control.

    ``arms`` is the backend (:class:`bilateral.arms.ArmPair`); by default the MuJoCo ``scene``
    (a new one when None). ``scene`` is None on a real backend."""

    def __init__(
        self,
        scene: Scene | None = None,
        params: ControllerParams | None = None,
        link: Link | None = None,
        watchdog: Watchdog | None = None,
        link_period: int = 1,
        arms: ArmPair | None = None,
    ) -> None:
        if arms is not None and scene is not None:
            raise ValueError("give the session a scene or an arm backend, not both")
        self.arms: ArmPair = arms if arms is not None else SimArms(scene or Scene())
        self.scene: Scene | None = self.arms.scene if self.arms.simulated else None
        #: On a real backend nothing tracks the object: the pose recorded every tick is this
        #: one, the nominal start pose where the person placed it (bilateral.collect_hardware).
        self.untracked_object_pose = np.array([np.nan, np.nan, np.nan, 1.0, 0.0, 0.0, 0.0])
        self.params = params or ControllerParams.preset("simulation")
        self.dynamics = [ArmDynamics(), ArmDynamics()]
        self.bilateral = FourChannelBilateral(self.params, self.dynamics)
        self.controller = self.bilateral.controller
        self.operator_torque = np.zeros(8)
        self.tau = np.zeros((2, 8))
        self.link = link
        self.watchdog = watchdog or Watchdog()
        self.link_period = int(link_period)
        self.link_events: list[dict] = []
        self._receivers: list[WatchedReceiver] = []
        self._cmd = np.zeros((2, RESPONSE_SIZE))  # the command each side applies this tick
        self._out = np.zeros(RESPONSE_SIZE)
        self._bus_fault: str | None = None
        self.tick_index = 0

    def reset(
        self,
        position: float = 2.0,
        q_leader=None,
        q_follower=None,
        perturbation_seed: int | None = None,
    ) -> None:
        """Start an episode. On the simulation the scene is reset (object at grid ``position``,
        arms at rest at the given angles); a real backend's arms stay where they are."""
        if self.scene is not None:
            self.scene.reset(position, q_leader, q_follower, perturbation_seed)
        self.bilateral.reset(self.arms.read())
        self.operator_torque[:] = 0.0
        ctl = self.controller
        if self.link is not None:  # each side starts holding the other's start pose
            self.link.reset()  # nothing of the last episode is still in flight
            self._receivers = [
                WatchedReceiver(
                    self.link,
                    side,
                    self.watchdog,
                    ctl.response.vector(1 - side),
                )
                for side in (LEADER, FOLLOWER)
            ]
        self.link_events = []
        self.tick_index = 0

    @property
    def time(self) -> float:
        return self.arms.time

    def rearm(self, side: int | None = None) -> None:
        """Leave the safe state, whatever the trip (both sides when ``side`` is None): the
        explicit re-arm by a person. Bumpless (controllers.hybrid: the command ramps)."""
        sides = (LEADER, FOLLOWER) if side is None else (side,)
        for s in sides:
            self.controller.rearm(s)
            if self._receivers:
                self._receivers[s].tripped = False
            self.link_events.append({"tick": self.tick_index, "side": s, "event": "rearmed"})

    def _unattended_rearm(self, side: int) -> None:
        """The link came back: re-arm ``side`` only if the link is all it tripped for."""
        safety = self.controller.safety
        if safety.only_link_trips(side):
            self.rearm(side)
        elif safety.tripped[side]:
            self.link_events.append(
                {
                    "tick": self.tick_index,
                    "side": side,
                    "event": "rearm refused",
                    "reasons": sorted(safety.reasons[side]),
                }
            )

    def reboot(self, side: int, servo_id: int) -> None:
        """Reboot a servo of ``side`` after a hardware error (a real backend), and hold that
        side where it is now: its torque was off, it may have sagged, and its hold must not
        pull it back to the pose it tripped at. The side stays in its safe state until an
        explicit :meth:`rearm`."""
        self.arms.reboot(side, servo_id)
        self.controller.reseed_hold(side)

    def emergency_stop(self) -> None:
        """Both arms to their safe state now (damped hold, zero force command)."""
        self.controller.safety.emergency_stop(self.tick_index)

    def _exchange(self, theta: np.ndarray) -> np.ndarray:
        """Observe, exchange responses over the link, guard with the watchdog, control."""
        ctl, k = self.controller, self.tick_index
        r = ctl.observe(theta)
        try:
            self._send_and_poll(r, k)
            self._bus_fault = None
        except BusError as exc:  # both sides to the safe state, the driver's text recorded
            for side in (LEADER, FOLLOWER):
                ctl.safety.trip(side, BUS_ERROR, k)
                if self._receivers:
                    self._receivers[side].tripped = True
                    self._receivers[side].good = 0
            if self._bus_fault != str(exc):
                self.link_events.append({"tick": k, "event": BUS_ERROR, "error": str(exc)})
            self._bus_fault = str(exc)
        return ctl.control(*unpack_response(self._cmd))

    def _send_and_poll(self, r, k: int) -> None:
        ctl, link = self.controller, self.link
        if k % self.link_period == 0:
            for side in (LEADER, FOLLOWER):
                out = r.vector(side, self._out)
                safe = bool(ctl.safety.tripped[side])
                if safe:  # a side in its safe state commands no velocity or force (hybrid)
                    out[spec.N_JOINTS :] = 0.0
                try:
                    link.send(side, k, out, FLAG_SAFE if safe else 0)
                except NonFiniteMessage:
                    ctl.safety.trip(side, NONFINITE_COMMAND, k)
        for side, receiver in enumerate(self._receivers):
            event = receiver.poll(k)
            if event in (LINK_TIMEOUT, STALE_COMMAND):
                ctl.safety.trip(side, event, k)
                self.link_events.append(
                    {
                        "tick": k,
                        "side": side,
                        "event": event,
                        "last_frame_tick": receiver.last_rx,
                        "command_age_ticks": round(receiver.age(k), 3),
                    }
                )
            elif event == "rearm":
                self._unattended_rearm(side)
            self._cmd[side] = receiver.values
            if receiver.flags & FLAG_SAFE:  # the peer is in its safe state (also sent as 0)
                self._cmd[side, spec.N_JOINTS :] = 0.0

    def tick(
        self, operator=None, follower_external: np.ndarray | None = None, recorder=None
    ) -> np.ndarray:
        """One 2 ms tick; ``operator`` has ``torque(t, theta_l, omega_l)`` or is None (a real
        backend: always None, the hand is real).

        ``recorder`` (an :class:`bilateral.recorder.EpisodeRecorder`) logs the tick's signals,
        all taken at the tick's start time, before the plant advances. ``follower_external``
        (8,): a known external joint torque on the simulated follower [Nm] (tests).
        """
        arms, scene = self.arms, self.scene
        t = arms.time
        theta = arms.read()
        for side, reason, joints in arms.take_faults():  # communication, hardware error, health
            self.controller.safety.trip(side, reason, self.tick_index, joints)
        self.tau = self.bilateral.step(theta) if self.link is None else self._exchange(theta)
        if operator is not None:
            if scene is None:
                raise ValueError("a simulated operator needs the simulation backend")
            leader_q, leader_v = arms.hand_state()
            self.operator_torque = operator.torque(t, leader_q, leader_v)
        if recorder is not None:
            ctl = self.controller
            recorder.record(
                t,
                ctl.theta,
                ctl.omega,
                ctl.tau_res,
                self.tau,
                self.operator_torque,
                scene.object_qpos if scene is not None else self.untracked_object_pose,
            )
        if scene is not None:
            arms.follower_external = follower_external
            arms.write(self.tau, self.operator_torque)
        else:
            arms.write(self.tau)
        self.tick_index += 1
        return self.tau

    def run(
        self,
        seconds: float,
        operator=None,
        on_tick: Callable[[BilateralSession], None] | None = None,
    ) -> None:
        """Run ``seconds`` of simulated time; ``on_tick(session)`` is called after each tick."""
        for _ in range(int(round(seconds / CONTROL_PERIOD))):
            self.tick(operator)
            if on_tick is not None:
                on_tick(self)

    def link_report(self) -> dict:
        if self.link is None:
            return {"kind": "in-process"}
        return {
            "kind": type(self.link).__name__,
            "stats": self.link.report(),
            "events": list(self.link_events),
            "watchdog_ms": self.watchdog.timeout_ticks * CONTROL_PERIOD * 1e3,
            "max_command_age_ms": self.watchdog.max_age_ticks * CONTROL_PERIOD * 1e3,
            "applied_command_age_ticks": {str(r.side): r.max_age_ticks for r in self._receivers},
        }
