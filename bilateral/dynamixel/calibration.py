"""Calibration of the real arms: raw servo counts <-> joint angles, joint torque <-> Goal Current.

Per arm and joint: ``offsets_counts`` (the raw Present Position at the joint's zero),
``directions`` (+1 or -1: the servo's sense against the model's joint axis), the torque
constants [Nm/A] and, for the gripper, ``gripper_ratio`` (finger angle per servo angle). Joint 2
(locked, paper's Experimental setup) is held by the controller at 0 rad, which is raw
``offsets_counts[2]``. Stored as TOML::

    [leader]
    offsets_counts = [2048, 2048, 2048, 2048, 2048, 2048, 2048, 2048]
    directions = [1, 1, 1, 1, 1, 1, 1, 1]
    torque_constants_Nm_per_A = [2.318, 3.132, ...]
    gripper_ratio = 1.0
    [follower]
    ...

Torque constants: ROBOTIS's stall figures at 12 V (XM430-W350 1.783, XM540-W270 2.409 Nm/A)
times the paper's lab's 1.3; with them the lab's Goal Current clips (526 and 1006 units) are
exactly robot_model.spec's torque clips (docs/reference/dynamixel.md). Published values
disagree by up to 30 %: measure yours.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bilateral.dynamixel import table as tb
from robot_model import spec

STALL_TORQUE_CONSTANT = {tb.XM430: 4.1 / 2.3, tb.XM540: 10.6 / 4.4}  # Nm/A at 12 V
LAB_TORQUE_FACTOR = 1.3
COUNT_RAD = 2.0 * math.pi / tb.COUNTS_PER_TURN
ARM_NAMES = ("leader", "follower")


class CalibrationError(ValueError):
    """A calibration file or value that cannot be used; the message names file and field."""


def default_torque_constants() -> np.ndarray:
    return np.array([STALL_TORQUE_CONSTANT[m] * LAB_TORQUE_FACTOR for m in tb.SERVO_MODELS])


@dataclass
class ArmCalibration:
    offsets_counts: np.ndarray = field(
        default_factory=lambda: np.full(spec.N_JOINTS, tb.CENTER_COUNT, dtype=np.int64)
    )
    directions: np.ndarray = field(default_factory=lambda: np.ones(spec.N_JOINTS, np.int64))
    torque_constants_Nm_per_A: np.ndarray = field(default_factory=default_torque_constants)
    gripper_ratio: float = 1.0

    def __post_init__(self) -> None:
        self.offsets_counts = np.asarray(self.offsets_counts, dtype=np.int64)
        self.directions = np.asarray(self.directions, dtype=np.int64)
        self.torque_constants_Nm_per_A = np.asarray(self.torque_constants_Nm_per_A, dtype=float)
        self.gripper_ratio = float(self.gripper_ratio)
        self.validate()

    def validate(self, where: str = "calibration") -> None:
        for name in ("offsets_counts", "directions", "torque_constants_Nm_per_A"):
            if getattr(self, name).shape != (spec.N_JOINTS,):
                raise CalibrationError(f"{where}: {name} must have {spec.N_JOINTS} values")
        if not np.all((self.offsets_counts >= 0) & (self.offsets_counts < tb.COUNTS_PER_TURN)):
            raise CalibrationError(f"{where}: offsets_counts must lie in 0..4095")
        if not np.all(np.abs(self.directions) == 1):
            raise CalibrationError(f"{where}: directions must be +1 or -1")
        kt = self.torque_constants_Nm_per_A
        if not np.all(np.isfinite(kt) & (kt > 0.1) & (kt < 10.0)):
            raise CalibrationError(f"{where}: torque_constants_Nm_per_A must lie in 0.1..10 Nm/A")
        if not (math.isfinite(self.gripper_ratio) and 0.1 <= self.gripper_ratio <= 10.0):
            raise CalibrationError(f"{where}: gripper_ratio must lie in 0.1..10")

    def _scale(self) -> np.ndarray:
        """Joint radians per servo radian, signed."""
        scale = self.directions.astype(float)
        scale[spec.GRIPPER] *= self.gripper_ratio
        return scale

    def angles(self, raw_counts: np.ndarray) -> np.ndarray:
        """Joint angles [rad] of raw Present Position counts (signed 32-bit decoded)."""
        return (np.asarray(raw_counts) - self.offsets_counts) * COUNT_RAD * self._scale()

    def counts(self, angles_rad: np.ndarray) -> np.ndarray:
        """Raw counts of joint angles [rad] (nearest count)."""
        return self.offsets_counts + np.round(np.asarray(angles_rad) / (COUNT_RAD * self._scale()))

    def velocities(self, raw_velocity: np.ndarray) -> np.ndarray:
        """Joint velocities [rad/s] of raw Present Velocity (0.229 rpm units)."""
        return np.asarray(raw_velocity) * tb.VELOCITY_UNIT_RAD_S * self._scale()

    def current_units(self, torque_Nm: np.ndarray) -> np.ndarray:
        """Goal Current [2.69 mA units, not rounded] for joint torques [Nm]: a finger torque
        needs ratio times the servo torque."""
        servo_torque = np.asarray(torque_Nm) * self._scale()
        return servo_torque / (self.torque_constants_Nm_per_A * tb.CURRENT_UNIT_A)

    def torques(self, current_units: np.ndarray) -> np.ndarray:
        """Joint torques [Nm] of (Goal or Present) Current units."""
        servo_torque = (
            np.asarray(current_units) * tb.CURRENT_UNIT_A * self.torque_constants_Nm_per_A
        )
        return servo_torque / self._scale()

    def as_dict(self) -> dict:
        return {
            "offsets_counts": self.offsets_counts.tolist(),
            "directions": self.directions.tolist(),
            "torque_constants_Nm_per_A": [
                round(float(k), 6) for k in self.torque_constants_Nm_per_A
            ],
            "gripper_ratio": self.gripper_ratio,
        }


@dataclass
class Calibration:
    arms: tuple[ArmCalibration, ArmCalibration] = field(
        default_factory=lambda: (ArmCalibration(), ArmCalibration())
    )

    def to_toml(self) -> str:
        lines = []
        for name, arm in zip(ARM_NAMES, self.arms, strict=True):
            lines.append(f"[{name}]")
            for key, value in arm.as_dict().items():
                lines.append(f"{key} = {value}")
            lines.append("")
        return "\n".join(lines)

    def save(self, path: Path) -> None:
        from bilateral.storage import write_text_atomic

        write_text_atomic(Path(path), self.to_toml())

    @classmethod
    def load(cls, path: Path) -> Calibration:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except OSError as exc:
            raise CalibrationError(f"{path}: cannot read ({exc.strerror})") from None
        except tomllib.TOMLDecodeError as exc:
            raise CalibrationError(f"{path}: not TOML ({exc})") from None
        arms = []
        for name in ARM_NAMES:
            section = data.get(name)
            if not isinstance(section, dict):
                raise CalibrationError(f"{path}: missing table [{name}]")
            unknown = set(section) - set(ArmCalibration().as_dict())
            if unknown:
                raise CalibrationError(f"{path}: [{name}] unknown keys {sorted(unknown)}")
            try:
                arms.append(ArmCalibration(**section))
            except CalibrationError as exc:
                raise CalibrationError(f"{path}: [{name}] {str(exc).split(': ', 1)[1]}") from None
            except (TypeError, ValueError) as exc:
                raise CalibrationError(f"{path}: [{name}] {exc}") from None
        return cls((arms[0], arms[1]))


def calibrate_offsets(
    raw_counts: np.ndarray, known_pose_rad: np.ndarray, arm: ArmCalibration
) -> ArmCalibration:
    """A copy of ``arm`` whose offsets make ``raw_counts`` read as ``known_pose_rad`` (the arm
    held at a known pose; directions and ratio are the arm's design, kept)."""
    scale = arm._scale()
    offsets = np.round(np.asarray(raw_counts) - np.asarray(known_pose_rad) / (COUNT_RAD * scale))
    offsets = np.mod(offsets, tb.COUNTS_PER_TURN).astype(np.int64)
    return ArmCalibration(offsets, arm.directions.copy(), arm.torque_constants_Nm_per_A.copy(),
                          arm.gripper_ratio)  # fmt: skip
