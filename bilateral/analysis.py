"""Linear models of the simulated pair for analysis: the numbers behind analyze_bilateral."""

from __future__ import annotations

import numpy as np

from bilateral.operator import JointImpedanceOperator
from controllers.linear_model import JointModel, delay_margin
from controllers.params import ControllerParams
from robot_model import spec
from robot_model.dynamics import ArmDynamics
from robot_model.kinematics import READY_POSE

#: The bilateral joints (joint 2 is locked, not teleoperated).
JOINTS = [j for j in range(spec.N_JOINTS) if j != spec.LOCKED_JOINT]
#: Environment of the contact case [Nm/rad]; critically damped like MuJoCo's soft contacts.
CONTACT_STIFFNESS = 300.0


def joint_models(params: ControllerParams) -> list[JointModel]:
    """One JointModel per joint: the controller's gains, the actual inertia (Pinocchio's M_ii at
    the ready pose, armature included) and the simulated hand's impedance."""
    actual = np.diag(ArmDynamics().mass(READY_POSE))
    hand = JointImpedanceOperator(lambda t: (READY_POSE, np.zeros(8)))
    return [
        JointModel(
            J=float(params.J[j]),
            Kp=float(params.Kp[j]),
            Kd=float(params.Kd[j]),
            Kf=float(params.Kf[j]),
            g=float(params.g[j]),
            J_actual=float(actual[j]),
            Kh=float(hand.stiffness[j]),
            Bh=float(hand.damping[j]),
            Ts=params.Ts,
        )
        for j in range(spec.N_JOINTS)
    ]


def contact_damping(model: JointModel, stiffness: float = CONTACT_STIFFNESS) -> float:
    return 2.0 * float(np.sqrt(stiffness * model.J_actual))


def smallest_delay_margin_s(params: ControllerParams) -> float:
    """The smallest round-trip delay margin over the bilateral joints, free and in contact."""
    models = joint_models(params)
    return min(
        min(
            delay_margin(models[j]),
            delay_margin(models[j], CONTACT_STIFFNESS, contact_damping(models[j])),
        )
        for j in JOINTS
    )
