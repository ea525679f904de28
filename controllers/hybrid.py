"""Position/force hybrid control of each joint, with DOB and RFOB on Pinocchio dynamics.

Per joint, with nominal inertia J (``docs/reference/bilateral_control.md``)::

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
control, paper: Experimental setup). Arms in the safe state get a damped hold at the last
accepted angle when they tripped (a reading the arm cannot have reached is refused, never
held: controllers.safety), gravity from the model, and no force term. Re-arming is bumpless: over
``rearm_ramp_s`` the position command moves from the held pose to the live command and the
velocity and force terms fade in from zero.

Safe-state coupling (bilateral pair): a side in its safe state is not a source of commands for
its peer. Its response still reports its angle, but its velocity and reaction torque are sent
as zero, so the healthy side position-tracks the held pose with no velocity or force command:
the operator feels the frozen follower as a stiff spring and the follower's contact forces do
not drive the leader.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.filters import FilterBank
from controllers.params import ControllerParams
from controllers.safety import NONFINITE_COMMAND, NONFINITE_MEASUREMENT, SafetyLayer
from robot_model import spec
from robot_model.dynamics import ArmDynamics

#: The 24-value response layout, defined once: [theta_0..7, omega_0..7, tau^res_0..7] (rad,
#: rad/s, Nm). Links carry it, the logger stores it, the policy reads and predicts it.
RESPONSE_SIZE = 3 * spec.N_JOINTS


def pack_response(theta, omega, tau_res, out: np.ndarray | None = None) -> np.ndarray:
    """(..., 8) x 3 -> (..., 24) in the response layout (into ``out`` when given)."""
    if out is None:
        return np.concatenate([theta, omega, tau_res], axis=-1)
    n = spec.N_JOINTS
    out[..., :n], out[..., n : 2 * n], out[..., 2 * n :] = theta, omega, tau_res
    return out


def unpack_response(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(..., 24) -> views (theta, omega, tau^res), each (..., 8)."""
    n = spec.N_JOINTS
    return values[..., :n], values[..., n : 2 * n], values[..., 2 * n :]


@dataclass
class Response:
    """What one side reports each tick: (theta [rad], omega [rad/s], tau^res [Nm]), (n_arms, 8)."""

    theta: np.ndarray
    omega: np.ndarray
    tau_res: np.ndarray

    def vector(self, arm: int, out: np.ndarray | None = None) -> np.ndarray:
        """Arm ``arm``'s response as the 24-value layout."""
        return pack_response(self.theta[arm], self.omega[arm], self.tau_res[arm], out)


class HybridController:
    """Hybrid position/force controllers for ``n_arms`` CRANE-X7 arms (see module docstring).

    Every signal of a tick lives once, as a row of one (9, n_arms, 8) buffer::

        0 theta^cmd  1 omega^cmd  2 tau^cmd  3 tau^res  4 tau^dis  5 theta  6 omega
        7 dob input (tau^ref + g J omega)  8 tau^model

    The law is a weighted sum of rows 0-6; the four filters (Q theta for omega, Q omega for the
    acceleration, the DOB and the RFOB's model filter) advance together on rows 5-8. A tick is a
    few dozen small numpy operations and one Pinocchio RNEA per arm, with no loop over joints.
    """

    THETA_CMD, OMEGA_CMD, TAU_CMD, TAU_RES, TAU_DIS, THETA, OMEGA, DOB_IN, MODEL = range(9)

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
        self.safety = SafetyLayer(
            n_arms,
            p.velocity_limit,
            p.torque_clip,
            spec.LOWER_LIMIT + p.soft_limit_margin,
            spec.UPPER_LIMIT - p.soft_limit_margin,
            p.max_command_step,
            p.Ts,
        )
        self.signals = np.zeros((9, *shape))
        sig = self.signals
        self.theta, self.omega = sig[self.THETA], sig[self.OMEGA]
        self.tau_res, self.tau_dis = sig[self.TAU_RES], sig[self.TAU_DIS]
        self.tau_model = sig[self.MODEL]
        self._commands = sig[: self.TAU_CMD + 1]
        self._law_rows = sig[: self.OMEGA + 1]
        # Filter states, aligned with rows 5-8: Q theta, Q omega, DOB, Q tau^model.
        self._filters = FilterBank(p.g, p.Ts, p.discretisation, (4, *shape))
        self._q_theta, self._q_omega, self._dob, self._q_model = self._filters.state
        self.g = p.g
        self.gJ = p.g * p.J
        # Weights of rows 0-6. Joint 2 (locked) ignores its command and has no force term:
        # tau_2 = -(J/2) Kp theta_2 - (J/2) Kd omega_2 + tau^dis_2.
        kp, kd, kf = 0.5 * p.J * p.Kp, 0.5 * p.J * p.Kd, 0.5 * p.Kf
        weights = np.stack([kp, kd, -kf, -kf, np.ones(spec.N_JOINTS), -kp, -kd])
        weights[[self.THETA_CMD, self.OMEGA_CMD, self.TAU_CMD, self.TAU_RES], spec.LOCKED_JOINT] = (
            0.0
        )
        self._weights = weights[:, None, :]
        self.kp = kp
        self.safe_kd = p.safe_damping * p.J
        self._inv_coulomb_velocity = 1.0 / p.coulomb_velocity
        self._model_on = p.rfob_gravity or p.rfob_coriolis or p.rfob_inertia
        self.tau_ref = np.zeros(shape)
        self.alpha = np.zeros(shape)
        self._terms = np.zeros_like(self._law_rows)
        self._tmp = np.zeros(shape)
        self._zeros = np.zeros(shape)
        self._hold = np.zeros(shape)
        self._hold_set = np.zeros(n_arms, dtype=bool)
        self.ramp_ticks = max(1, int(round(p.rearm_ramp_s / p.Ts)))
        self._ramp_left = np.zeros(n_arms, dtype=int)  # ticks left of a re-arm ramp
        self._ramp_from = np.zeros(shape)
        self.response = Response(self.theta, self.omega, self.tau_res)
        self.tick = 0

    def reset(self, theta: np.ndarray) -> None:
        """Start at rest at ``theta`` (n_arms, 8): filters primed so tau^res starts at 0."""
        theta = np.asarray(theta, dtype=float).reshape(self.n_arms, spec.N_JOINTS)
        self.signals[:] = 0.0
        self._filters.state[:] = 0.0
        self.theta[:] = theta
        self._q_theta[:] = theta
        for arm, dyn in enumerate(self.dynamics):
            self.tau_model[arm] = dyn.gravity(theta[arm])
        self._dob[:] = self.tau_model
        self._q_model[:] = self.tau_model
        self.tau_dis[:] = self.tau_model
        self.signals[self.DOB_IN] = self.tau_model
        self.tau_ref[:] = self.tau_model
        self.alpha[:] = 0.0
        self.safety.reset(theta)
        self._hold_set[:] = False
        self._ramp_left[:] = 0
        self.tick = 0

    # --------------------------------------------------------------------- measurement side
    def observe(self, theta: np.ndarray) -> Response:
        """Velocity, disturbance and reaction-torque estimates from the measured angles [rad].

        Returns :attr:`response`, whose arrays are overwritten by the next call.
        """
        p = self.params
        missing = None
        if not (math.isfinite(theta.sum()) or np.isfinite(theta).all()):  # cheap test first
            missing = self.safety.check_finite(theta, self.tick, NONFINITE_MEASUREMENT)
            theta = np.where(missing[:, None], self.theta, theta)
        # A reading the arm cannot have reached is refused like a missing one: the faulty arm
        # keeps its last accepted angles, and its safe state holds it there.
        wild = self.safety.check_plausible(theta, self.theta, self.tick, missing)
        if wild is None:
            np.copyto(self.theta, theta)
        else:
            self.theta[~wild] = theta[~wild]
        omega, tmp, model = self.omega, self._tmp, self.tau_model
        np.subtract(self.theta, self._q_theta, out=omega)  # omega = g (theta - Q theta)
        omega *= self.g
        self.safety.check_velocity(omega, self.tick)
        if self._model_on:
            if p.rfob_inertia:
                np.subtract(omega, self._q_omega, out=self.alpha)
                self.alpha *= self.g
            velocity = omega if p.rfob_coriolis else self._zeros
            for arm, dyn in enumerate(self.dynamics):  # one RNEA per arm: M a + C v + g
                model[arm] = dyn.rnea(self.theta[arm], velocity[arm], self.alpha[arm])
                if not p.rfob_gravity:
                    model[arm] -= dyn.gravity(self.theta[arm])
            if p.rfob_inertia:  # the nominal J alpha is the DOB's own model
                np.multiply(self.alpha, p.J, out=tmp)
                model -= tmp
        else:
            model[:] = 0.0
        if p.rfob_friction:  # D omega + Fc tanh(omega / w_c)
            np.multiply(omega, self._inv_coulomb_velocity, out=tmp)
            np.tanh(tmp, out=tmp)
            tmp *= p.coulomb
            model += tmp
            np.multiply(omega, p.D, out=tmp)
            model += tmp
        drive = self.signals[self.DOB_IN]
        np.multiply(omega, self.gJ, out=drive)  # g J omega; the torque is added in control()
        np.subtract(self._dob, drive, out=self.tau_dis)
        np.subtract(self.tau_dis, self._q_model, out=self.tau_res)
        return self.response

    # ------------------------------------------------------------------------- command side
    def control(
        self, theta_cmd: np.ndarray, omega_cmd: np.ndarray, tau_cmd: np.ndarray
    ) -> np.ndarray:
        """Torque reference (n_arms, 8) [Nm] for the command (theta, omega, tau^res)^cmd.

        Call after :meth:`observe` in the same tick. Advances the filters with the torque that
        is actually sent (after the clip). The returned array is overwritten by the next call.
        """
        sig = self.signals
        np.copyto(sig[self.THETA_CMD], theta_cmd)
        np.copyto(sig[self.OMEGA_CMD], omega_cmd)
        np.copyto(sig[self.TAU_CMD], tau_cmd)
        if not (math.isfinite(self._commands.sum()) or np.isfinite(self._commands).all()):
            for row in self._commands:
                self.safety.check_finite(row, self.tick, NONFINITE_COMMAND)
            np.nan_to_num(self._commands, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
        ramping = np.flatnonzero(self._ramp_left) if self._ramp_left.any() else None
        if ramping is not None:
            share = self._ramp_commands(ramping)
        self.safety.limit_command(sig[self.THETA_CMD], self.tick)
        self.safety.check_command(sig[self.OMEGA_CMD : self.TAU_CMD + 1], self.tick)
        tau = self.tau_ref
        np.multiply(self._law_rows, self._weights, out=self._terms)
        np.add.reduce(self._terms, axis=0, out=tau)
        if self.safety.any_tripped:
            self._safe_hold(tau)
        if ramping is not None:  # the torque moves from the hold's to the law's
            for arm, s in zip(ramping, share, strict=True):
                hold = self._hold_torque(arm, self._ramp_from[arm])
                tau[arm] = (1.0 - s) * hold + s * tau[arm]
            self._ramp_left[ramping] -= 1
        self.safety.clip(tau)
        sig[self.DOB_IN] += tau  # the DOB sees the applied torque
        self._filters.update(sig[self.THETA :])
        self.tick += 1
        return tau

    def _hold_torque(self, arm: int, pose: np.ndarray) -> np.ndarray:
        return (
            self.dynamics[arm].gravity(pose)
            + self.kp * (pose - self.theta[arm])
            - self.safe_kd * self.omega[arm]
        )

    def _safe_hold(self, tau: np.ndarray) -> None:
        """Damped position hold at the trip angle with model gravity; no force term."""
        for arm in np.flatnonzero(self.safety.tripped):
            if not self._hold_set[arm]:
                self._hold[arm] = self.theta[arm]
                self._hold_set[arm] = True
            tau[arm] = self._hold_torque(arm, self._hold[arm])

    def _ramp_commands(self, ramping: np.ndarray) -> np.ndarray:
        """Blend the commands of re-armed arms from the held pose (share s = 0) to the live
        ones (s = 1); returns s per ramping arm."""
        sig = self.signals
        share = 1.0 - (self._ramp_left[ramping] - 1) / self.ramp_ticks
        for arm, s in zip(ramping, share, strict=True):
            start = self._ramp_from[arm]
            sig[self.THETA_CMD, arm] = start + s * (sig[self.THETA_CMD, arm] - start)
            sig[self.OMEGA_CMD, arm] *= s
            # -Kf/2 (tau^cmd + tau^res) becomes s times itself: the force term fades in.
            sig[self.TAU_CMD, arm] = s * sig[self.TAU_CMD, arm] - (1.0 - s) * self.tau_res[arm]
        return share

    def reseed_hold(self, arm: int) -> None:
        """Hold ``arm`` where it is now, not where it tripped (a servo rebooted after it lost
        torque: the arm may have sagged, and the old pose would be pulled back to at once)."""
        if self.safety.tripped[arm]:
            self._hold[arm] = self.theta[arm]
            self._hold_set[arm] = True

    def rearm(self, arm: int | None = None) -> None:
        """Leave the safe state, bumplessly: the command ramps from the held pose to the live
        one over ``rearm_ramp_s`` (the observers have kept running)."""
        for a in range(self.n_arms) if arm is None else (arm,):
            if self.safety.tripped[a]:
                self._ramp_from[a] = self._hold[a] if self._hold_set[a] else self.theta[a]
                self._ramp_left[a] = self.ramp_ticks
            self._hold_set[a] = False
        self.safety.rearm(arm)

    def peer_commands(self, r: Response, out: np.ndarray) -> np.ndarray:
        """The 4-channel commands (3, 2, 8) of a pair from the responses: each side gets the
        other's (theta, omega, tau^res), with omega and tau^res zero from a side in its safe
        state (module docstring: safe-state coupling)."""
        out[0], out[1], out[2] = r.theta[::-1], r.omega[::-1], r.tau_res[::-1]
        if self.safety.any_tripped:
            for arm in np.flatnonzero(self.safety.tripped):
                out[1:, 1 - arm] = 0.0
        return out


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
        self._cmd = np.zeros((3, 2, spec.N_JOINTS))

    def reset(self, theta: np.ndarray) -> None:
        self.controller.reset(theta)

    def step(self, theta: np.ndarray) -> np.ndarray:
        """Torque references (2, 8) [Nm] from the measured angles (2, 8) [rad]."""
        r = self.controller.observe(theta)
        cmd = self.controller.peer_commands(r, self._cmd)
        return self.controller.control(cmd[0], cmd[1], cmd[2])
