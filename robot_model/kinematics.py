"""Inverse kinematics of the tool centre point on the Pinocchio model.

The arm is used as a 6-DoF arm (paper, Experimental setup): joint 2 stays at 0 rad and the
gripper is not part of the solve, so the six joints 0, 1, 3, 4, 5, 6 meet a full 6-D pose.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from robot_model import spec
from robot_model.dynamics import ArmDynamics

#: The joints the IK moves (the arm without the locked twist and the gripper).
IK_JOINTS = np.array([0, 1, 3, 4, 5, 6])
MAX_STEP = 0.2  # rad per iteration
#: A top-down "ready" posture above the workspace (TCP about (0.25, 0, 0.15) m): the IK seed.
READY_POSE = np.array([0.0, -0.1, 0.0, -1.92, 0.0, -1.12, 0.0, 0.0046])


class IKError(RuntimeError):
    """The target pose could not be reached within tolerance."""


def top_down_rotation(yaw: float) -> np.ndarray:
    """Gripper pointing straight down (its z axis along -z of the base), turned by ``yaw`` [rad].

    ``yaw = 0`` is the orientation the arm reaches with the wrist roll at 0 when it leans forward
    along +x: gripper x along -x, y along +y. The fingers close along the gripper's x axis.
    """
    c, s = np.cos(yaw), np.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return rz @ np.diag([-1.0, 1.0, -1.0])


def solve_ik(
    dyn: ArmDynamics,
    position: np.ndarray,
    rotation: np.ndarray,
    q0: np.ndarray,
    tol: float = 1e-5,
    iters: int = 300,
    damping: float = 1e-4,
) -> np.ndarray:
    """Joint angles (8) placing the TCP at ``position`` [m] with ``rotation`` (3x3), near ``q0``.

    Damped least squares on the 6 IK joints, joint limits enforced by clipping each step. The
    locked joint and the gripper keep their values from ``q0``. Raises :class:`IKError` when the
    residual stays above ``tol`` (m and rad, combined norm).
    """
    target = pin.SE3(np.asarray(rotation, dtype=float), np.asarray(position, dtype=float))
    q = np.array(q0, dtype=float)
    q[spec.LOCKED_JOINT] = 0.0
    err = np.inf
    for _ in range(iters):
        current = dyn.tcp_pose(q)
        # Error in the world-aligned frame: position difference and orientation log.
        err_vec = np.concatenate(
            [
                target.translation - current.translation,
                pin.log3(target.rotation @ current.rotation.T),
            ]
        )
        err = float(np.linalg.norm(err_vec))
        if err < tol:
            return q
        jac = dyn.tcp_jacobian(q)[:, IK_JOINTS]
        step = jac.T @ np.linalg.solve(jac @ jac.T + damping * np.eye(6), err_vec)
        norm = np.linalg.norm(step)
        if norm > MAX_STEP:  # keep each Newton step inside the linearisation's validity
            step *= MAX_STEP / norm
        q[IK_JOINTS] = np.clip(
            q[IK_JOINTS] + step, spec.LOWER_LIMIT[IK_JOINTS], spec.UPPER_LIMIT[IK_JOINTS]
        )
    raise IKError(
        f"IK did not converge: residual {err:.2e} > {tol:.1e} for target "
        f"{np.round(position, 4).tolist()}"
    )
