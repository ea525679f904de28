"""Position/force hybrid control of each joint, with DOB and RFOB on Pinocchio dynamics.

Per joint, with nominal inertia J (``../shared/reference/bilateral_control.md``)::

    omega    = g s / (s + g) theta                                 pseudo-differentiation
    tau^dis  = g / (s + g) (tau^ref + g J omega) - g J omega        disturbance observer
    tau^res  = tau^dis - g / (s + g) tau^model                      reaction-force observer
    tau^ref  = (J/2) Kp (theta^cmd - theta) + (J/2) Kd (omega^cmd - omega)
               + (Kf/2) (-tau^cmd - tau^res) + tau^dis               hybrid law

tau^model is what the arm's own dynamics explain (rad, rad/s, Nm): gravity g(q), Coriolis
C(q, omega) omega, the inertia the nominal J misses (M(q) - diag J) alpha with alpha the
pseudo-derivative of omega, and friction D omega + Fc tanh(omega / w_c). All of it comes from one
Pinocchio RNEA call per arm. Filtering tau^model through the same Q(s) keeps it in phase with the
DOB estimate, so tau^res is the external torque the environment (or the operator) applies,
with the sign of a reaction: tau^res = -tau^ext.

The controller handles several arms at once (arrays of shape (n_arms, 8)), so the leader and
follower of a bilateral pair cost one set of numpy operations per tick. Each tick is two calls:
:meth:`HybridController.observe` (measurement -> response) and :meth:`HybridController.control`
(command -> torque), so the response can cross a link before the other side uses it.

Joint 2 is locked: its command is always (0, 0, 0) and its force gain is 0 (pure position
control, paper: Experimental setup). Arms in the safe state get a damped hold at the angle where
they tripped, gravity from the model, and no force term.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.filters import LowPass, PseudoDifferentiator
from controllers.params import ControllerParams
from controllers.safety import NONFINITE_COMMAND, NONFINITE_MEASUREMENT, SafetyLayer
from robot_model import spec
from robot_model.dynamics import ArmDynamics


@dataclass
class Response:
    """What one side reports each tick: (theta [rad], omega [rad/s], tau^res [Nm]), (n_arms, 8)."""

    theta: np.ndarray
    omega: np.ndarray
    tau_res: np.ndarray


class HybridController:
    """Hybrid position/force controllers for ``n_arms`` CRANE-X7 arms (see module docstring)."""

    def __init__(
        self,
        params: ControllerParams | None = None,
        n_arms: int = 1,
        dynamics: list[ArmDynamics] | None = None,
    ) -> None:
        self.params = p = params or ControllerParams()
        self.n_arms = n_arms
        shape = (n_arms, spec.N_JOINTS)
        self.dynamics = dynamics or [ArmDynamics() for _ in range(n_arms)]
        if len(self.dynamics) != n_arms:
            raise ValueError(f"need {n_arms} ArmDynamics, got {len(self.dynamics)}")
        self.safety = SafetyLayer(n_arms, p.velocity_limit, p.torque_clip)
        self._velocity = PseudoDifferentiator(p.g, p.Ts, p.discretisation, shape)
        self._acceleration = PseudoDifferentiator(p.g, p.Ts, p.discretisation, shape)
        self._dob = LowPass(p.g, p.Ts, p.discretisation, shape)
        self._model_filter = LowPass(p.g, p.Ts, p.discretisation, shape)
        self.gJ = p.g * p.J
        self.kp = 0.5 * p.J * p.Kp
        self.kd = 0.5 * p.J * p.Kd
        self.kf = 0.5 * p.Kf
        self.kf[spec.LOCKED_JOINT] = 0.0  # the locked twist is position-controlled only
        self.safe_kd = p.safe_damping * p.J
        # Per-tick buffers (no allocation in the hot path beyond numpy temporaries).
        self.theta = np.zeros(shape)
        self.tau_dis = np.zeros(shape)
        self.tau_res = np.zeros(shape)
        self.tau_model = np.zeros(shape)
        self.tau_ref = np.zeros(shape)
        self._alpha = np.zeros(shape)
        self._drive = np.zeros(shape)
        self._hold = np.zeros(shape)
        self._zeros = np.zeros(shape)
        self._hold_set = np.zeros(n_arms, dtype=bool)
        self.tick = 0

    @property
    def omega(self) -> np.ndarray:
        return self._velocity.output

    def reset(self, theta: np.ndarray) -> None:
        """Start at rest at ``theta`` (n_arms, 8): filters primed so tau^res starts at 0."""
        theta = np.asarray(theta, dtype=float).reshape(self.n_arms, spec.N_JOINTS)
        self.theta[:] = theta
        self._velocity.reset(theta)
        self._acceleration.reset(0.0)
        self._acceleration._filtered.reset(0.0)
        for arm, dyn in enumerate(self.dynamics):
            self.tau_model[arm] = dyn.gravity(theta[arm])
        self._dob.reset(self.tau_model)
        self._model_filter.reset(self.tau_model)
        self.tau_dis[:] = self.tau_model
        self.tau_res[:] = 0.0
        self.tau_ref[:] = self.tau_model
        self.safety.reset()
        self._hold_set[:] = False
        self.tick = 0

    # --------------------------------------------------------------------- measurement side
    def observe(self, theta: np.ndarray) -> Response:
        """Velocity, disturbance and reaction-torque estimates from the measured angles [rad]."""
        p = self.params
        bad = self.safety.check_finite(theta, self.tick, NONFINITE_MEASUREMENT)
        if bad is None:
            self.theta[:] = theta
        else:  # keep the last good angles of the faulty arm; its safe state holds it there
            self.theta[~bad] = theta[~bad]
        omega = self._velocity.step(self.theta)
        self.safety.check_velocity(omega, self.tick)
        alpha = self._acceleration.step(omega) if p.rfob_inertia else self._zeros
        velocity = omega if p.rfob_coriolis else self._zeros
        if p.rfob_gravity or p.rfob_coriolis or p.rfob_inertia:
            for arm, dyn in enumerate(self.dynamics):  # one RNEA per arm: M a + C v + g
                q = self.theta[arm]
                self.tau_model[arm] = dyn.rnea(q, velocity[arm], alpha[arm])
                if not p.rfob_gravity:
                    self.tau_model[arm] -= dyn.gravity(q)
        else:
            self.tau_model[:] = 0.0
        if p.rfob_inertia:
            np.multiply(alpha, p.J, out=self._alpha)
            self.tau_model -= self._alpha  # the nominal J a is the DOB's own model
        if p.rfob_friction:
            self.tau_model += p.D * omega + p.coulomb * np.tanh(omega / p.coulomb_velocity)
        np.multiply(omega, self.gJ, out=self._drive)
        np.subtract(self._dob.output, self._drive, out=self.tau_dis)
        np.subtract(self.tau_dis, self._model_filter.output, out=self.tau_res)
        return Response(self.theta, omega, self.tau_res)

    # ------------------------------------------------------------------------- command side
    def control(
        self, theta_cmd: np.ndarray, omega_cmd: np.ndarray, tau_cmd: np.ndarray
    ) -> np.ndarray:
        """Torque reference (n_arms, 8) [Nm] for the command (theta, omega, tau^res)^cmd.

        Call after :meth:`observe` in the same tick. Advances the observers with the torque that
        is actually sent (after the clip).
        """
        bad = self.safety.check_finite(theta_cmd, self.tick, NONFINITE_COMMAND)
        bad2 = self.safety.check_finite(omega_cmd, self.tick, NONFINITE_COMMAND)
        bad3 = self.safety.check_finite(tau_cmd, self.tick, NONFINITE_COMMAND)
        if bad is not None or bad2 is not None or bad3 is not None:
            theta_cmd = np.nan_to_num(theta_cmd)
            omega_cmd = np.nan_to_num(omega_cmd)
            tau_cmd = np.nan_to_num(tau_cmd)
        omega = self._velocity.output
        tau = self.tau_ref
        np.subtract(theta_cmd, self.theta, out=tau)
        tau *= self.kp
        tau += self.kd * (omega_cmd - omega)
        tau -= self.kf * (tau_cmd + self.tau_res)
        tau += self.tau_dis
        # The locked twist: command (0, 0, 0) whatever the other side sends.
        tau[:, spec.LOCKED_JOINT] = (
            self.tau_dis[:, spec.LOCKED_JOINT]
            - self.kp[spec.LOCKED_JOINT] * self.theta[:, spec.LOCKED_JOINT]
            - self.kd[spec.LOCKED_JOINT] * omega[:, spec.LOCKED_JOINT]
        )
        if self.safety.safe.any():
            self._safe_hold(tau)
        self.safety.clip(tau)
        # Observer updates with the applied torque: x <- a x + b (tau + g J omega).
        self._drive += tau
        self._dob.update(self._drive)
        self._model_filter.update(self.tau_model)
        self.tick += 1
        return tau

    def _safe_hold(self, tau: np.ndarray) -> None:
        """Damped position hold at the trip angle with model gravity; no force term."""
        for arm in np.flatnonzero(self.safety.safe):
            if not self._hold_set[arm]:
                self._hold[arm] = self.theta[arm]
                self._hold_set[arm] = True
            dyn = self.dynamics[arm]
            tau[arm] = (
                dyn.gravity(self._hold[arm])
                + self.kp * (self._hold[arm] - self.theta[arm])
                - self.safe_kd * self._velocity.output[arm]
            )

    def rearm(self, arm: int | None = None) -> None:
        """Leave the safe state; the observers have kept running, so there is no jump."""
        self.safety.rearm(arm)
        if arm is None:
            self._hold_set[:] = False
        else:
            self._hold_set[arm] = False


class FourChannelBilateral:
    """4-channel bilateral control of a leader (row 0) and a follower (row 1).

    Each side's command is the other side's response (theta, omega, tau^res): subtracting the two
    laws gives a position loop on theta_l - theta_f, adding them a force loop on
    tau_l^res + tau_f^res (law of action and reaction).
    """

    LEADER, FOLLOWER = 0, 1

    def __init__(
        self, params: ControllerParams | None = None, dynamics: list[ArmDynamics] | None = None
    ) -> None:
        self.controller = HybridController(params, n_arms=2, dynamics=dynamics)

    def reset(self, theta: np.ndarray) -> None:
        self.controller.reset(theta)

    def step(self, theta: np.ndarray) -> np.ndarray:
        """Torque references (2, 8) [Nm] from the measured angles (2, 8) [rad]."""
        r = self.controller.observe(theta)
        return self.controller.control(r.theta[::-1], r.omega[::-1], r.tau_res[::-1])
