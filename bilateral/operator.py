"""Simulated operators: models of a human hand acting on the leader arm only.

:class:`JointImpedanceOperator` pulls the leader toward a reference joint trajectory through a
spring-damper in joint space, the way a hand guides a backdrivable arm: it senses the leader's
actual pose (it is part of the physical world, not of the controller) and applies a joint torque.
Joint 2 (locked) is never pushed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from controllers.params import ControllerParams
from robot_model import spec

#: reference(t) -> (theta_ref [rad] (8,), omega_ref [rad/s] (8,))
Reference = Callable[[float], tuple[np.ndarray, np.ndarray]]

# A hand guiding the pair: the bilateral pair in free motion feels like an inertia of about 2 J
# per joint (J: the nominal inertia), so K = 2 J wn^2 and B = 2 zeta wn 2 J with wn = 20 rad/s,
# zeta = 0.7: a firm, well-damped grip that stays far above the servos' Coulomb friction.
_NOMINAL_J = ControllerParams().J
_K_HAND = 2.0 * _NOMINAL_J * 20.0**2  # Nm/rad
_B_HAND = 2.0 * 0.7 * 20.0 * 2.0 * _NOMINAL_J  # Nm s/rad


@dataclass
class JointImpedanceOperator:
    """tau_op = K (theta_ref - theta_l) + B (omega_ref - omega_l), clipped at ``max_torque``."""

    reference: Reference
    stiffness: np.ndarray = field(default_factory=lambda: _K_HAND.copy())
    damping: np.ndarray = field(default_factory=lambda: _B_HAND.copy())
    #: What a hand can apply per joint [Nm]: twice the servo clip.
    max_torque: np.ndarray = field(default_factory=lambda: 2.0 * spec.TORQUE_CLIP)

    def __post_init__(self) -> None:
        self.stiffness = np.asarray(self.stiffness, dtype=float)
        self.damping = np.asarray(self.damping, dtype=float)
        self.stiffness[spec.LOCKED_JOINT] = 0.0
        self.damping[spec.LOCKED_JOINT] = 0.0
        self._tau = np.zeros(spec.N_JOINTS)

    def torque(self, t: float, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """Joint torque [Nm] the hand applies to the leader at time ``t`` [s]."""
        theta_ref, omega_ref = self.reference(t)
        tau = self._tau
        np.subtract(theta_ref, theta, out=tau)
        tau *= self.stiffness
        tau += self.damping * (omega_ref - omega)
        np.clip(tau, -self.max_torque, self.max_torque, out=tau)
        return tau
