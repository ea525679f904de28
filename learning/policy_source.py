"""A trained policy as the follower's command source (bilateral.drive.CommandSource).

Every tick the policy's runner observes the follower's (theta, omega, tau^res) through the
training data's low-pass filter; every 10 ticks (50 Hz) the policy acts on the newest frame
and its prediction, through :class:`controllers.safety.CommandGuard`, is the follower's
command until the next act (held, or with ``interpolate`` theta ramped from the previous
command). One class for every backend and task: the frame comes from a callable (the
simulated camera, or a frame file on the real arms); a policy whose ``signals`` do not
command force gets a zero tau^res command (the position preset's replay).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from bilateral.frames import FrameError
from bilateral.link import FOLLOWER, POLICY, BusError
from bilateral.recorder import TICKS_PER_FRAME
from bilateral.session import BUS_ERROR, LINK_TIMEOUT, STALE_COMMAND, WatchedReceiver
from controllers.hybrid import pack_response, unpack_response
from controllers.safety import CAMERA_STALLED
from robot_model import spec


class PolicyCommand:
    """``runner`` (learning.runner.PolicyRunner, reset) behind ``guard`` on ``rig``'s follower
    (learning.follower_rig.FollowerRig); ``read_frame(out)`` fills a (64, 64, 3) uint8 frame
    or raises :class:`bilateral.frames.FrameError` (the follower then trips CAMERA_STALLED).

    ``act_when_tripped`` False: no policy step while the follower is in its safe state (the
    real arms). ``on_observe(k, response, features)`` and ``on_act(step, frame, features,
    prediction)`` see every observation and every policy step; ``prediction_hook(step,
    prediction) -> prediction`` can alter the policy's output before the guard (tests)."""

    def __init__(
        self,
        runner,
        rig,
        read_frame: Callable[[np.ndarray], None],
        commands_force: bool = True,
        interpolate: bool = False,
        act_when_tripped: bool = True,
        prediction_hook=None,
        on_observe=None,
        on_act=None,
    ) -> None:
        self.runner, self.guard, self.follower = runner, rig.guard, rig.follower
        self.read_frame = read_frame
        self.commands_force = commands_force
        self.interpolate = interpolate
        self.act_when_tripped = act_when_tripped
        self.prediction_hook, self.on_observe, self.on_act = prediction_hook, on_observe, on_act
        self.frame = np.zeros((64, 64, 3), np.uint8)
        #: The guarded command of the latest policy step (before it: hold where the follower
        #: stands); the start of the interpolation ramp.
        self.cmd = rig.hold_command()
        self.start_theta = self.cmd[0].copy()
        self.steps = 0
        self.camera_error: str | None = None

    def command(self, k: int, response) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        features = self.runner.observe(response.theta[0], response.omega[0], response.tau_res[0])
        if self.on_observe is not None:
            self.on_observe(k, response, features)
        if k % TICKS_PER_FRAME == 0 and (
            self.act_when_tripped or not self.follower.safety.tripped[0]
        ):
            try:
                self.read_frame(self.frame)
            except FrameError as exc:
                self.camera_error = str(exc)
                self.follower.safety.trip(0, CAMERA_STALLED, k)
            else:
                self._act()
        theta = self.cmd[0]
        if self.interpolate:
            u = (k % TICKS_PER_FRAME + 1) / TICKS_PER_FRAME
            theta = self.start_theta + (self.cmd[0] - self.start_theta) * u
        return theta, self.cmd[1], self.cmd[2]

    def _act(self) -> None:
        prediction = self.runner.act(self.frame)
        if self.prediction_hook is not None:
            prediction = self.prediction_hook(self.steps, prediction)
        if self.on_act is not None:
            self.on_act(self.steps, self.frame, self.runner.features, prediction)
        self.start_theta = self.cmd[0]
        cmd = self.guard(*unpack_response(prediction))
        if not self.commands_force:
            cmd = (cmd[0], cmd[1], np.zeros(spec.N_JOINTS))
        self.cmd = cmd
        self.steps += 1


class LinkedCommand:
    """``inner``'s command carried to the follower over ``link`` (bilateral.link), streamed
    every tick and guarded by ``receiver``'s watchdog: a timeout or a stale command trips the
    follower, a bus error trips it with the driver's text, the link's return re-arms it when
    the link is all it tripped for. ``events`` lists what happened, tick by tick."""

    def __init__(self, inner, link, receiver: WatchedReceiver, follower) -> None:
        self.inner, self.link, self.receiver, self.follower = inner, link, receiver, follower
        self.events: list[dict] = []

    def command(self, k: int, response) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cmd = self.inner.command(k, response)
        receiver, safety = self.receiver, self.follower.safety
        try:
            self.link.send(POLICY, k, pack_response(*cmd))  # finite: the guard holds NaN
            event = receiver.poll(k)
        except BusError as exc:
            safety.trip(0, BUS_ERROR, k)
            receiver.tripped, receiver.good, event = True, 0, None
            if not self.events or self.events[-1].get("error") != str(exc):
                self.events.append({"tick": k, "event": BUS_ERROR, "error": str(exc)})
        if event in (LINK_TIMEOUT, STALE_COMMAND):
            safety.trip(0, event, k)
            self.events.append({"tick": k, "event": event, "last_frame_tick": receiver.last_rx})
        elif event == "rearm" and safety.only_link_trips(0):
            self.follower.rearm()
            self.events.append({"tick": k, "event": "rearmed"})
        return unpack_response(receiver.values)


def link_allows_policy(link) -> bool:
    """Whether ``link`` lets the policy command the follower (built for autonomous mode)."""
    return POLICY in link.allowed[FOLLOWER]
