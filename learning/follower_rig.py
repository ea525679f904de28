"""What every autonomous rollout drives, in simulation (:mod:`learning.autonomous`), on the force
task (:mod:`learning.wipe_rollout`) and on the real arms (:mod:`learning.autonomous_hardware`):
the follower's 500 Hz hybrid controller started where the follower stands, the command guard
between the policy and that controller, and the leader held still at its start pose (it is gone
in autonomous mode: model gravity at that pose, computed once, plus a stiff PD on its encoder
angles)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.hybrid import HybridController
from controllers.params import ControllerParams
from controllers.safety import LEADER_HELD, CommandGuard
from learning.runner import command_guard
from robot_model import spec
from robot_model.dynamics import ArmDynamics

INITIAL_JOINT_NOISE_RAD = 0.01  # +- per joint, seeded: trials are not copies


def perturbed_start(start: np.ndarray, seed: int) -> np.ndarray:
    """``start`` [rad] with a seeded uniform +-INITIAL_JOINT_NOISE_RAD on every joint, the
    locked joint at 0 rad: the follower's start pose of one trial."""
    rng = np.random.default_rng(seed)
    q0 = start + rng.uniform(-1.0, 1.0, spec.N_JOINTS) * INITIAL_JOINT_NOISE_RAD
    q0[spec.LOCKED_JOINT] = 0.0
    return q0


class LeaderHold:
    """The leader held at ``pose`` [rad]: gravity at that pose plus a PD of stiffness
    0.5 J Kp on the measured angles (Nm)."""

    def __init__(self, pose: np.ndarray, params: ControllerParams) -> None:
        self.pose = np.array(pose, dtype=float)
        self.gravity = ArmDynamics().gravity(self.pose)
        self.kp = 0.5 * params.J * params.Kp

    def torque(self, measured: np.ndarray) -> np.ndarray:
        return self.gravity + self.kp * (self.pose - measured)


class GuardedLeaderHold:
    """The leader held at ``pose`` [rad] on the real arms, through the safety layer like every
    other arm: a controller in its safe state from the start (gravity at the held pose, a PD of
    stiffness 0.5 J Kp with damping), so a reading that is NaN or beyond the joint's reach is
    refused, not driven toward, the torque is clipped at the servos' limit, and the leader's
    servo faults are recorded (:meth:`trip`)."""

    def __init__(self, pose: np.ndarray, params: ControllerParams) -> None:
        self.controller = HybridController(params, n_arms=1, dynamics=[ArmDynamics()])
        self.controller.reset(np.asarray(pose, dtype=float)[None])
        self.controller.safety.trip(0, LEADER_HELD, 0)
        self._zeros = np.zeros((1, spec.N_JOINTS))

    def torque(self, measured: np.ndarray) -> np.ndarray:
        ctl = self.controller
        ctl.observe(np.asarray(measured, dtype=float)[None])
        return ctl.control(ctl.theta, self._zeros, self._zeros)[0]

    def trip(self, reason: str, tick: int, joints=()) -> None:
        self.controller.safety.trip(0, reason, tick, joints)

    @property
    def safety(self):
        return self.controller.safety


@dataclass
class FollowerRig:
    """The follower's controller, the guard in front of it and the held leader of one run."""

    follower: HybridController
    guard: CommandGuard
    leader: LeaderHold

    def hold_command(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The command before the policy's first: stay where the follower stands, no velocity
        or force; the guard's jump bound starts from there."""
        cmd = (self.follower.theta[0].copy(), np.zeros(spec.N_JOINTS), np.zeros(spec.N_JOINTS))
        self.guard.reset(cmd[0])
        return cmd


def follower_rig(
    measured: np.ndarray, leader_pose: np.ndarray, params: ControllerParams
) -> FollowerRig:
    """The rig for the arms measured at ``measured`` [rad] ((2, 8): leader, follower), the
    leader held at ``leader_pose`` [rad], under ``params``."""
    follower = HybridController(params, n_arms=1, dynamics=[ArmDynamics()])
    follower.reset(measured[1:])
    return FollowerRig(follower, command_guard(params), LeaderHold(leader_pose, params))
