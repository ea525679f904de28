"""Controller parameters: one dataclass, reference defaults, TOML round trip, validation.

Defaults are the lab's CRANE-X7 values (``docs/reference/bilateral_control.md``, "Default
parameters"), indexed 0-7 as in the paper (7 = gripper). Every array has one entry per joint.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from robot_model import spec
from robot_model.timing import CONTROL_PERIOD_S


class ParameterError(ValueError):
    """A controller parameter has the wrong type, length, sign or a non-finite value, or a
    safety limit looser than the robot's specification."""


def _arr(values) -> np.ndarray:
    return np.array(values, dtype=float)


# fmt: off
_J = (0.012258, 0.11299, 0.012028, 0.04, 0.005676, 0.0066, 0.006281, 0.006891)  # kg m^2
_D = (0.0501, 0.0, 0.242, 0.0, 0.040, 0.0391, 0.05, 0.021)  # Nm s/rad
_KP = (256, 196, 961, 144, 289, 324, 144, 324)  # 1/s^2 (= wn^2)
_KD = (40, 28, 66, 24, 34, 36, 24, 36)  # 1/s (~ 2 wn)
_KF = (0.7, 0.7, 1.0, 1.0, 0.8, 1.0, 0.8, 1.0)
_G = (15, 15, 20, 20, 20, 20, 20, 20)  # rad/s, DOB/RFOB/pseudo-derivative cutoff
# rad/s, velocity abort limit: the servos' rated 4.817 rad/s (robot_model.spec.VELOCITY_LIMIT) on
# joints 0-6, 2 on the locked joint; the simulated gripper has no speed limit and its
# demonstrations close at up to 7.7 rad/s, so its abort stays at 10 (README: safety).
# fmt: on
_V = spec.VELOCITY_LIMIT
_VLIM = (_V, _V, 2.0, _V, _V, _V, _V, 10.0)

#: Gains the simulated arms need to meet the tracking bounds of the test suite. The simulated
#: servos carry the URDF's 0.2 Nm Coulomb friction; with the reference gains the position
#: stiffness (J/2) Kp is only 0.45 Nm/rad on the wrist roll, so stick-slip limit cycles of ~0.02
#: rad remain at rest (tools/analyze_bilateral.py reports the compliance of each joint).
#: Doubling wn (Kp x4, Kd x2), a stiffer lock on joint 2, and faster observers (g 40-80 rad/s,
#: lower on the heavy joint 1 where encoder quantisation noise, amplified by g J, dominates) bring
#: the free-motion error below 0.002 rad.
SIMULATION_GAINS = {
    "Kp": (1024.0, 784.0, 7744.0, 576.0, 1156.0, 1296.0, 576.0, 1296.0),
    "Kd": (80.0, 56.0, 176.0, 48.0, 68.0, 72.0, 48.0, 72.0),
    "g": (60.0, 40.0, 80.0, 50.0, 60.0, 60.0, 60.0, 60.0),
}
#: The share of the modelled friction (Coulomb and viscous) the reaction-force observer subtracts
#: on the real arms. Subtracting all of it over-compensates a plant with less friction than
#: modelled, and the force loop then pushes along the motion (teleoperation lifted 13 of 22 on
#: a plant with half the friction); 0.75 lifts 22 of 22 on plants with half and 1.5 times the
#: friction, +-20 % masses and a tick of bus delay, and the released pair settles instead of
#: drifting (results/hardware_friction). The operator then feels a quarter of the friction.
HARDWARE_FRICTION_SHARE = 0.75
#: The presets of the bilateral pair (both arms under the 4-channel law); ``position`` is the
#: follower alone under position control (autonomous mode of a policy without force output).
BILATERAL_PRESETS = ("reference", "simulation", "hardware")
PRESETS = (*BILATERAL_PRESETS, "position")

#: The loosest safety limits the specification allows (robot_model.spec, the servos' rated
#: speed and torque). A file may tighten each of them, never loosen it.
SPEC_LIMITS = {
    "velocity_limit": _arr(_VLIM),
    "torque_clip": spec.TORQUE_CLIP.copy(),
}
MAX_COMMAND_STEP = 0.12  # rad per tick: the cap on the rated-speed step bound
#: The largest gains a file may set, per joint (the loop runs at 500 Hz; the defaults and
#: presets lie well inside): Kp <= 150^2 (a natural frequency of 150 rad/s, 0.1 of the
#: sampling rate's 1571 rad/s Nyquist frequency; the ``position`` preset's highest is 124),
#: Kd <= 500 1/s (its highest 352), Kf <= 2 (the defaults 0.7-1), g <= 300 rad/s (the
#: defaults 15-80; encoder quantisation times g J is torque noise), and safe_damping <= 100
#: (the default 20). A gain beyond these turns an encoder count of error into the torque clip.
GAIN_BOUNDS = {"Kp": 150.0**2, "Kd": 500.0, "Kf": 2.0, "g": 300.0}
MAX_SAFE_DAMPING = 100.0
MIN_SOFT_LIMIT_MARGIN = 0.02  # rad inside the joint limits
BOOL_FIELDS = ("rfob_gravity", "rfob_friction", "rfob_coriolis", "rfob_inertia")

#: Array fields (one value per joint) and their meaning, in the order they are saved.
ARRAY_FIELDS = {
    "J": "nominal inertia [kg m^2]",
    "D": "viscous friction [Nm s/rad]",
    "Kp": "position gain [1/s^2]",
    "Kd": "velocity gain [1/s]",
    "Kf": "force gain [-]",
    "g": "observer and pseudo-derivative cutoff [rad/s]",
    "velocity_limit": "velocity abort limit [rad/s]",
    "torque_clip": "servo torque clip [Nm]",
    "coulomb": "modelled Coulomb friction [Nm]",
}


@dataclass
class ControllerParams:
    """Gains and limits of the position/force hybrid controller of one arm (8 joints).

    ``Kp`` and ``Kd`` act on acceleration: the position part of the law is
    ``(J / 2) (Kp e + Kd de)`` [Nm]. ``coulomb`` and ``D`` are the friction the reaction-force
    observer subtracts (the simulated servos carry the same, see robot_model.spec).
    """

    J: np.ndarray = field(default_factory=lambda: _arr(_J))
    D: np.ndarray = field(default_factory=lambda: _arr(_D))
    Kp: np.ndarray = field(default_factory=lambda: _arr(_KP))
    Kd: np.ndarray = field(default_factory=lambda: _arr(_KD))
    Kf: np.ndarray = field(default_factory=lambda: _arr(_KF))
    g: np.ndarray = field(default_factory=lambda: _arr(_G))
    velocity_limit: np.ndarray = field(default_factory=lambda: _arr(_VLIM))
    torque_clip: np.ndarray = field(default_factory=lambda: spec.TORQUE_CLIP.copy())
    coulomb: np.ndarray = field(default_factory=lambda: spec.COULOMB_FRICTION.copy())
    #: Control period [s] (500 Hz).
    Ts: float = CONTROL_PERIOD_S
    #: Discretisation of the first-order filters: "euler" (forward Euler, the lab code's
    #: recursion; exact slope on sampled ramps) or "zoh" (exact for inputs held over Ts, but it
    #: overestimates a sampled ramp's slope by ~g Ts / 2). Both are checked against scipy.
    discretisation: str = "euler"
    #: Velocity scale of the smooth Coulomb-friction sign, tanh(omega / scale) [rad/s].
    coulomb_velocity: float = 0.05
    #: Which model terms the reaction-force observer subtracts from the DOB estimate. Each one
    #: makes tau^res a better estimate of the external torque in fast free motion (measured in
    #: tests/test_bilateral_physics.py); the inertia term uses the pseudo-derivative of omega.
    rfob_gravity: bool = True
    rfob_friction: bool = True
    rfob_coriolis: bool = True
    rfob_inertia: bool = True
    #: Damping of the safe-state hold, as a multiple of J [1/s].
    safe_damping: float = 20.0
    #: Position commands are kept this far inside the joint limits [rad].
    soft_limit_margin: float = 0.02
    #: Largest change of a position command from one tick to the next [rad]; larger steps are
    #: rate-limited (a policy's 20 ms step at the servo velocity limit is ~0.1 rad).
    max_command_step: float = 0.12
    #: Bumpless re-arm: after leaving the safe state the command ramps from the held pose to
    #: the live one (and the force command from 0) over this long [s].
    rearm_ramp_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ARRAY_FIELDS:
            value = getattr(self, name)
            items = value.tolist() if isinstance(value, np.ndarray) else value
            items = items if isinstance(items, list | tuple) else [items]
            if any(isinstance(v, bool | str) for v in items):
                raise ParameterError(
                    f"{name} ({ARRAY_FIELDS[name]}) must be numbers, got {value!r}"
                )
            setattr(self, name, np.array(value, dtype=float))
        self.validate()

    def validate(self) -> None:
        """Raise :class:`ParameterError` naming the first bad field: types, shapes, signs, the
        gains within GAIN_BOUNDS and MAX_SAFE_DAMPING, and the safety limits against the
        specification (SPEC_LIMITS, MAX_COMMAND_STEP, MIN_SOFT_LIMIT_MARGIN, the 2 ms period):
        tighter is accepted, looser refused."""
        for name in BOOL_FIELDS:
            if not isinstance(getattr(self, name), bool | np.bool_):
                raise ParameterError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if not isinstance(self.discretisation, str):
            raise ParameterError(f"discretisation must be text, got {self.discretisation!r}")
        for name, meaning in ARRAY_FIELDS.items():
            value = getattr(self, name)
            if value.shape != (spec.N_JOINTS,):
                raise ParameterError(
                    f"{name} ({meaning}) must have {spec.N_JOINTS} values, got shape {value.shape}"
                )
            if not np.all(np.isfinite(value)):
                raise ParameterError(f"{name} ({meaning}) contains NaN or Inf: {value.tolist()}")
            if np.any(value < 0):
                raise ParameterError(f"{name} ({meaning}) must be >= 0, got {value.tolist()}")
        for name in ("J", "g", "velocity_limit", "torque_clip"):
            if np.any(getattr(self, name) <= 0):
                raise ParameterError(
                    f"{name} ({ARRAY_FIELDS[name]}) must be > 0, got {getattr(self, name).tolist()}"
                )
        for name in (
            "Ts",
            "coulomb_velocity",
            "safe_damping",
            "soft_limit_margin",
            "max_command_step",
            "rearm_ramp_s",
        ):
            value = getattr(self, name)
            number = isinstance(value, int | float) and not isinstance(value, bool)
            if not (number and math.isfinite(value) and value > 0):
                raise ParameterError(f"{name} must be a positive number, got {value!r}")
        if self.Ts != CONTROL_PERIOD_S:
            raise ParameterError(
                f"Ts = {self.Ts!r}: the control period is {CONTROL_PERIOD_S} s (500 Hz); the "
                "filters, the limits and the link are built for it"
            )
        for name, loosest in SPEC_LIMITS.items():
            value = getattr(self, name)
            if np.any(value > loosest + 1e-12):
                raise ParameterError(
                    f"{name} ({ARRAY_FIELDS[name]}) = {value.tolist()} is looser than the "
                    f"specification's {loosest.tolist()} at joints "
                    f"{np.flatnonzero(value > loosest + 1e-12).tolist()}; a file may only "
                    "tighten it"
                )
        for name, bound in GAIN_BOUNDS.items():
            value = getattr(self, name)
            if np.any(value > bound):
                raise ParameterError(
                    f"{name} ({ARRAY_FIELDS[name]}) = {value.tolist()} is over the bound "
                    f"{bound:g} at joints {np.flatnonzero(value > bound).tolist()} "
                    "(controllers.params.GAIN_BOUNDS)"
                )
        if self.safe_damping > MAX_SAFE_DAMPING:
            raise ParameterError(
                f"safe_damping = {self.safe_damping!r} is over the bound {MAX_SAFE_DAMPING:g} "
                "(a multiple of J [1/s])"
            )
        if self.max_command_step > MAX_COMMAND_STEP:
            raise ParameterError(
                f"max_command_step = {self.max_command_step!r} rad is looser than "
                f"{MAX_COMMAND_STEP}; a file may only tighten it"
            )
        if self.soft_limit_margin < MIN_SOFT_LIMIT_MARGIN:
            raise ParameterError(
                f"soft_limit_margin = {self.soft_limit_margin!r} rad is looser than "
                f"{MIN_SOFT_LIMIT_MARGIN}; a file may only tighten it"
            )
        if self.discretisation not in ("zoh", "euler"):
            raise ParameterError(
                f"discretisation must be 'zoh' or 'euler', got {self.discretisation!r}"
            )
        if self.discretisation == "euler" and np.any(self.g * self.Ts >= 1.0):
            raise ParameterError(
                f"forward Euler needs g * Ts < 1; g = {self.g.tolist()}, Ts = {self.Ts}"
            )

    # ------------------------------------------------------------------------------ TOML
    def to_dict(self) -> dict:
        out = {}
        for f in fields(self):
            value = getattr(self, f.name)
            out[f.name] = value.tolist() if isinstance(value, np.ndarray) else value
        return out

    def to_toml(self) -> str:
        """TOML text of every field (one array per joint-indexed field)."""
        lines = ["# Position/force hybrid controller parameters, joints 0-7 (7 = gripper)."]
        for key, value in self.to_dict().items():
            if key in ARRAY_FIELDS:
                lines.append(f"# {ARRAY_FIELDS[key]}")
                lines.append(f"{key} = [{', '.join(repr(float(v)) for v in value)}]")
            elif isinstance(value, bool):
                lines.append(f"{key} = {'true' if value else 'false'}")
            elif isinstance(value, str):
                lines.append(f'{key} = "{value}"')
            else:
                lines.append(f"{key} = {float(value)!r}")
        return "\n".join(lines) + "\n"

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.to_toml())

    @classmethod
    def from_dict(cls, data: dict, source: str = "parameters") -> ControllerParams:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ParameterError(f"{source}: unknown field(s) {unknown}; known: {sorted(known)}")
        try:
            return cls(**data)
        except ParameterError as exc:
            raise ParameterError(f"{source}: {exc}") from None
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"{source}: {exc}") from None

    @classmethod
    def preset(cls, name: str) -> ControllerParams:
        """Named parameter sets: ``reference`` (the lab's gains), ``simulation`` (see
        SIMULATION_GAINS), ``hardware`` (the simulation gains, the observer subtracting
        HARDWARE_FRICTION_SHARE of the modelled friction: the real arms' default) or
        ``position`` (position control of one arm: no force term, Kf = 0, and the position
        gains doubled, since the 4-channel law's position part (J/2)(Kp e + Kd de) splits the
        correction between two arms; the follower then tracks a position command with the
        bilateral pair's bandwidth and does not yield to a push, which a zero force command
        in the 4-channel law would: its force term -Kf/2 tau^res gives way)."""
        if name == "reference":
            return cls()
        if name == "simulation":
            return cls(**SIMULATION_GAINS)
        if name == "position":  # the follower alone under position control (see docstring)
            gains = dict(SIMULATION_GAINS)
            gains["Kp"] = tuple(2.0 * k for k in gains["Kp"])
            gains["Kd"] = tuple(2.0 * k for k in gains["Kd"])
            return cls(**gains, Kf=np.zeros(spec.N_JOINTS))
        if name == "hardware":
            share = HARDWARE_FRICTION_SHARE
            return cls(
                **SIMULATION_GAINS, coulomb=spec.COULOMB_FRICTION * share, D=_arr(_D) * share
            )
        raise ParameterError(f"unknown controller preset {name!r}; expected one of {PRESETS}")

    @classmethod
    def load(cls, path: str | Path) -> ControllerParams:
        """Parameters from a TOML file; missing fields keep their reference defaults."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise ParameterError(f"{path}: no such file") from None
        except tomllib.TOMLDecodeError as exc:
            raise ParameterError(f"{path}: not valid TOML ({exc})") from None
        return cls.from_dict(data, source=str(path))
