"""The bilateral session: both arms in the scene at 500 Hz, each with its controller.

One tick, in order (the whole path a reader needs)::

    theta  = scene.measured_angles()          sim: encoders of both arms (2, 8)
    tau    = bilateral.step(theta)            controllers: observers, 4-channel law, safety
    tau_op = operator.torque(...)             operator: the hand on the leader only
    scene.step(tau, tau_op)                   sim: one 2 ms physics step
    recorder(...)                             logger (when given)
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from controllers.hybrid import FourChannelBilateral
from controllers.params import ControllerParams
from robot_model.dynamics import ArmDynamics
from sim.scene import CONTROL_PERIOD, Scene


class BilateralSession:
    """A leader and a follower under 4-channel bilateral control in one scene."""

    def __init__(self, scene: Scene | None = None, params: ControllerParams | None = None) -> None:
        self.scene = scene or Scene()
        self.params = params or ControllerParams.preset("simulation")
        self.dynamics = [ArmDynamics(), ArmDynamics()]
        self.bilateral = FourChannelBilateral(self.params, self.dynamics)
        self.controller = self.bilateral.controller
        self.operator_torque = np.zeros(8)
        self.tau = np.zeros((2, 8))

    def reset(
        self,
        position: float = 2.0,
        q_leader=None,
        q_follower=None,
        perturbation_seed: int | None = None,
    ) -> None:
        self.scene.reset(position, q_leader, q_follower, perturbation_seed)
        self.bilateral.reset(self.scene.measured_angles())
        self.operator_torque[:] = 0.0

    @property
    def time(self) -> float:
        return self.scene.time

    def tick(
        self, operator=None, follower_external: np.ndarray | None = None, recorder=None
    ) -> np.ndarray:
        """One 2 ms tick; ``operator`` has ``torque(t, theta_l, omega_l)`` or is None.

        ``recorder`` (an :class:`bilateral.recorder.EpisodeRecorder`) logs the tick's signals,
        all taken at the tick's start time, before the physics step.
        """
        scene = self.scene
        t = scene.time
        self.tau = self.bilateral.step(scene.measured_angles())
        if operator is not None:
            leader_q = scene.true_angles()[0]
            leader_v = scene.true_velocities()[0]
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
                scene.object_qpos,
            )
        scene.step(self.tau, self.operator_torque, follower_external)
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
