"""Pinocchio model of one CRANE-X7 and its dynamics in the paper's 8 controlled coordinates.

The model is parsed from the URDF that :mod:`robot_model.urdf` generates from the spec, then the
servos' armature is added (URDF cannot carry it). Pinocchio sees finger_b as a ninth joint; the
controlled coordinates are the 8 paper joints with finger_b = finger_a, so every quantity is
reduced with the coupling matrix G (9x8): M_r = G^T M G, tau_r = G^T tau(G q, G v, G a).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from robot_model import spec, urdf


def coupling_matrix(model: pin.Model) -> np.ndarray:
    """G (nv x 8) with v_full = G v_controlled: finger_b copies the gripper coordinate."""
    g = np.zeros((model.nv, spec.N_JOINTS))
    for k, name in enumerate(spec.JOINT_NAMES):
        g[model.idx_vs[model.getJointId(name)], k] = 1.0
    g[model.idx_vs[model.getJointId(spec.MIMIC_FINGER.name)], spec.GRIPPER] = 1.0
    return g


def armature(model: pin.Model) -> np.ndarray:
    """Armature vector in ``model``'s velocity order [kg m^2]."""
    arm = np.zeros(model.nv)
    for joint in (*spec.ARM_JOINTS, spec.MIMIC_FINGER):
        arm[model.idx_vs[model.getJointId(joint.name)]] = joint.armature
    return arm


def build_model(urdf_path: str | Path | None = None) -> pin.Model:
    """The Pinocchio model (fixed base at the mounting surface), armature included."""
    if urdf_path is None:
        model = pin.buildModelFromXML(urdf.urdf_string())
    else:
        model = pin.buildModelFromUrdf(str(urdf_path))
    model.armature = armature(model)
    return model


class ArmDynamics:
    """Rigid-body dynamics of one arm in the 8 controlled coordinates (rad, rad/s, Nm).

    Holds its own ``pinocchio.Data``; not thread-safe. Each call costs one Pinocchio algorithm plus
    a few small matrix products, so it is cheap enough for the 500 Hz loop.
    """

    def __init__(self, urdf_path: str | Path | None = None) -> None:
        self.model = build_model(urdf_path)
        self.data = self.model.createData()
        self.coupling = coupling_matrix(self.model)
        self._coupling_t = np.ascontiguousarray(self.coupling.T)
        self.tcp_frame = self.model.getFrameId(urdf.TCP_LINK)
        # Index forms of G and G^T for the 500 Hz path (cheaper than the matrix products).
        self._expand = np.argmax(self.coupling, axis=1)  # full index -> controlled index
        self._take = np.argmax(self.coupling, axis=0)  # controlled index -> one full index
        self._mimic = self.model.idx_vs[self.model.getJointId(spec.MIMIC_FINGER.name)]

    def _reduce(self, tau_full: np.ndarray) -> np.ndarray:
        """G^T tau: the mimic finger's torque adds to the gripper coordinate."""
        tau = tau_full[self._take]
        tau[spec.GRIPPER] += tau_full[self._mimic]
        return tau

    def rnea(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Inverse dynamics M(q) a + C(q, v) v + g(q), armature included [Nm]."""
        e = self._expand
        return self._reduce(pin.rnea(self.model, self.data, q[e], v[e], a[e]))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity torque g(q) [Nm]."""
        return self._reduce(pin.computeGeneralizedGravity(self.model, self.data, q[self._expand]))

    def mass(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia G^T M(q) G, armature included [kg m^2]."""
        m = pin.crba(self.model, self.data, self.coupling @ q)
        m = np.triu(m) + np.triu(m, 1).T
        return self._coupling_t @ m @ self.coupling

    def tcp_pose(self, q: np.ndarray) -> pin.SE3:
        """Tool centre point pose in the arm's base frame (the mounting surface)."""
        pin.framesForwardKinematics(self.model, self.data, self.coupling @ q)
        return self.data.oMf[self.tcp_frame]

    def tcp_jacobian(self, q: np.ndarray) -> np.ndarray:
        """6x8 TCP Jacobian, LOCAL_WORLD_ALIGNED (linear; angular) in controlled coordinates."""
        jac = pin.computeFrameJacobian(
            self.model,
            self.data,
            self.coupling @ q,
            self.tcp_frame,
            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
        )
        return jac @ self.coupling
