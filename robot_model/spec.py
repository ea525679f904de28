"""The CRANE-X7 as numbers: the single source of truth for every model of the arm.

Every figure below comes from ``docs/reference/crane_x7.md`` (RT Corporation's public
description package and hardware table) or from the lab's identified bilateral-control parameters
in ``docs/reference/bilateral_control.md``. Both the MuJoCo model (:mod:`robot_model.mjcf`)
and the Pinocchio model (:mod:`robot_model.dynamics`, via :mod:`robot_model.urdf`) are generated
from this module, so the two cannot drift apart.

Index convention (the paper's): joints 0-6 are the arm, 7 is the gripper (finger_a); finger_b is a
mirrored mimic of finger_a and is not an independent degree of freedom.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Number of controlled degrees of freedom per arm (7 arm joints + gripper), as in the paper.
N_JOINTS = 8
#: Index of the gripper DoF (finger_a).
GRIPPER = 7
#: The redundant upper-arm twist, locked by position control at 0 rad (paper, Experimental setup).
LOCKED_JOINT = 2
#: Encoder resolution of the Dynamixel X servos: 4096 counts per turn [rad/count].
ENCODER_RESOLUTION = 2.0 * math.pi / 4096.0
#: Joint velocity limit of every servo [rad/s].
VELOCITY_LIMIT = 4.81710873
#: Height of the joint-0 origin above the mounting surface [m] (5 mm base plate + 36 mm).
BASE_PLATE_Z = 0.005


@dataclass(frozen=True)
class LinkSpec:
    """Inertial data of one link, in the link frame.

    ``inertia`` holds (ixx, ixy, ixz, iyy, iyz, izz) about the centre of mass in the *inertial*
    frame; ``rotated`` marks links whose inertial frame is rotated by rpy = (pi/2, 0, 0).
    """

    name: str
    mass: float  # kg
    com: tuple[float, float, float]  # m, link frame
    inertia: tuple[float, float, float, float, float, float]  # kg m^2
    rotated: bool = False

    def inertia_matrix(self) -> np.ndarray:
        """3x3 inertia about the CoM expressed in the link frame [kg m^2]."""
        ixx, ixy, ixz, iyy, iyz, izz = self.inertia
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        if self.rotated:
            c, s = math.cos(math.pi / 2), math.sin(math.pi / 2)
            rot = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
            inertia = rot @ inertia @ rot.T
        return 0.5 * (inertia + inertia.T)


@dataclass(frozen=True)
class JointSpec:
    """One revolute joint: kinematics, limits and joint-space dynamics (armature, friction)."""

    name: str  # RT's URDF name
    parent: str
    child: str
    origin: tuple[float, float, float]  # m, in the parent frame, rpy = 0
    axis: tuple[float, float, float]
    lower: float  # rad
    upper: float  # rad
    torque_clip: float  # Nm, usable servo torque (the real robot's clip)
    coulomb_friction: float  # Nm (URDF dynamics friction)
    viscous_damping: float  # Nm s/rad
    armature: float  # kg m^2, reflected rotor inertia
    servo: str = "XM430-W350"


# Link inertials (reference table "Link inertials").
# fmt: off
LINKS: tuple[LinkSpec, ...] = (
    LinkSpec("shoulder_fixed_part", 0.388, (-6.73e-3, -1.00e-6, 1.79e-2),
             (3.25e-4, 1.20e-9, -4.71e-5, 4.83e-4, 1.95e-8, 5.86e-4)),
    LinkSpec("shoulder_revolute_part", 0.253, (2.43e-4, -1.05e-4, 4.70e-2),
             (1.79e-4, -7.32e-8, 8.89e-7, 1.76e-4, 6.23e-7, 8.96e-5)),
    LinkSpec("upper_arm_fixed_part", 0.136, (3.10e-5, 1.90e-5, 3.42e-2),
             (1.68e-4, 2.05e-8, -4.00e-7, 9.62e-5, 6.24e-8, 1.34e-4), rotated=True),
    LinkSpec("upper_arm_revolute_part", 0.321, (-1.37e-2, -8.10e-5, 9.52e-2),
             (1.82e-3, 7.54e-7, -3.73e-5, 1.88e-3, 4.15e-6, 1.59e-4)),
    LinkSpec("lower_arm_fixed_part", 0.222, (-9.39e-3, 6.40e-5, 8.04e-2),
             (4.89e-4, -3.90e-6, 8.29e-8, 1.14e-4, 2.82e-6, 5.03e-4), rotated=True),
    LinkSpec("lower_arm_revolute_part", 0.207, (-8.40e-5, 4.62e-4, 6.37e-2),
             (2.90e-4, 1.00e-7, -4.77e-7, 2.57e-4, -1.69e-5, 8.75e-5)),
    LinkSpec("wrist", 0.14, (6.10e-3, 8.26e-4, -3.55e-3),
             (4.01e-5, -2.91e-6, 6.39e-7, 6.13e-5, -4.90e-7, 7.35e-5), rotated=True),
    LinkSpec("gripper_base", 0.121, (1.08e-4, -1.03e-3, 2.08e-2),
             (3.20e-5, -9.45e-8, 2.61e-7, 4.14e-5, 3.88e-7, 4.29e-5)),
    LinkSpec("finger_a", 0.0158, (-2.65e-3, 3.54e-3, 2.69e-2),
             (1.01e-5, -1.97e-7, -9.89e-8, 4.95e-6, 5.37e-7, 6.24e-6), rotated=True),
    LinkSpec("finger_b", 0.0139, (3.01e-3, 2.85e-3, 3.09e-2),
             (7.48e-6, 3.61e-7, 6.34e-8, 4.09e-6, 2.28e-7, 4.37e-6), rotated=True),
)
# fmt: on

# Viscous friction: the lab's identified D (bilateral_control.md) is the real servos' viscous
# friction, so the simulated joints carry it; the URDF's 1e-6 is a placeholder. Coulomb friction is
# the URDF's 0.2 Nm (arm) and 0.8 Nm (finger_a servo; the mimic finger adds none).
#
# Armature: the servos' reflected rotor inertia dominates the real joint inertia. It is chosen so
# that the simulated joint inertia (armature + links, arm at the `home` pose) is of the order of the
# lab's identified nominal inertia J: armature = max(J - M_ii(home, links only), J / 2), rounded
# (tests/test_robot_model.py checks M_ii(home) against J).
_PI2 = math.pi / 2
# fmt: off
ARM_JOINTS: tuple[JointSpec, ...] = (
    JointSpec("crane_x7_shoulder_fixed_part_pan_joint", "shoulder_fixed_part",
              "shoulder_revolute_part", (0.0, 0.0, 0.036), (0.0, 0.0, 1.0),
              -2.97132, 2.97132, 3.28, 0.2, 0.0501, 0.0061),
    JointSpec("crane_x7_shoulder_revolute_part_tilt_joint", "shoulder_revolute_part",
              "upper_arm_fixed_part", (0.0, 0.0, 0.064), (0.0, -1.0, 0.0),
              -_PI2, _PI2, 8.47, 0.2, 0.0, 0.0674, servo="XM540-W270"),
    JointSpec("crane_x7_upper_arm_revolute_part_twist_joint", "upper_arm_fixed_part",
              "upper_arm_revolute_part", (0.0, 0.0, 0.065), (0.0, 0.0, 1.0),
              -_PI2, _PI2, 3.28, 0.2, 0.242, 0.0060),
    JointSpec("crane_x7_upper_arm_revolute_part_rotate_joint", "upper_arm_revolute_part",
              "lower_arm_fixed_part", (0.0, 0.0, 0.185), (0.0, -1.0, 0.0),
              -2.80718, 0.04141, 3.28, 0.2, 0.0, 0.0200),
    JointSpec("crane_x7_lower_arm_fixed_part_joint", "lower_arm_fixed_part",
              "lower_arm_revolute_part", (0.0, 0.0, 0.121), (0.0, 0.0, 1.0),
              -2.77343, 2.77343, 3.28, 0.2, 0.040, 0.0056),
    JointSpec("crane_x7_lower_arm_revolute_part_joint", "lower_arm_revolute_part", "wrist",
              (0.0, 0.0, 0.129), (0.0, -1.0, 0.0), -_PI2, _PI2, 3.28, 0.2, 0.0391, 0.0062),
    JointSpec("crane_x7_wrist_joint", "wrist", "gripper_base", (0.0, 0.0, 0.019),
              (0.0, 0.0, 1.0), -2.96365, 2.97132, 3.28, 0.2, 0.05, 0.0063),
    JointSpec("crane_x7_gripper_finger_a_joint", "gripper_base", "finger_a",
              (-0.012, 0.0, 0.024), (0.0, -1.0, 0.0), 0.0046, 1.62601, 3.28, 0.8, 0.021, 0.0069),
)

#: finger_b mirrors finger_a (URDF mimic, multiplier 1, offset 0). No servo, no friction of its own.
MIMIC_FINGER = JointSpec("crane_x7_gripper_finger_b_joint", "gripper_base", "finger_b",
                         (0.012, 0.0, 0.024), (0.0, 1.0, 0.0), 0.0046, 1.62601, 0.0, 0.0, 0.0, 0.0)
# fmt: on

#: Joint names in the paper's index order 0-7.
JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in ARM_JOINTS)
#: Short labels for plots and tables.
JOINT_LABELS: tuple[str, ...] = (
    "pan",
    "tilt",
    "twist",
    "elbow",
    "fore",
    "wrist_pitch",
    "wrist_roll",
    "gripper",
)

TORQUE_CLIP = np.array([j.torque_clip for j in ARM_JOINTS])  # Nm
LOWER_LIMIT = np.array([j.lower for j in ARM_JOINTS])  # rad
UPPER_LIMIT = np.array([j.upper for j in ARM_JOINTS])  # rad
COULOMB_FRICTION = np.array([j.coulomb_friction for j in ARM_JOINTS])  # Nm
ARMATURE = np.array([j.armature for j in ARM_JOINTS])  # kg m^2

# Named poses (ROS2 SRDF), 8-vectors with the gripper appended.
HOME_POSE = np.array([0.0, 0.3979, 0.0, -2.1994, 0.0563, 0.4817, 0.0, 0.0046])
#: RT's pick-and-place example opens the gripper to 60 deg (finger_a angle).
GRIPPER_OPEN = math.radians(60.0)

# Simple collision and visual geometry: the reference gives meshes only, so the fingertips are ours.
#: Finger length from pivot to tip along the finger's z axis [m].
FINGER_LENGTH = 0.065
#: Fingertip pad: centre (x inward, z along the finger) and half sizes [m].
FINGER_PAD_CENTER = (0.004, 0.052)
FINGER_PAD_HALF = (0.002, 0.012, 0.013)
#: Tool centre point: midway between the pads, in the gripper_base frame [m].
TCP_OFFSET = (0.0, 0.0, 0.024 + 0.052)


def link(name: str) -> LinkSpec:
    """The link called ``name``."""
    for spec in LINKS:
        if spec.name == name:
            return spec
    raise KeyError(f"no link named {name!r}; known: {[s.name for s in LINKS]}")
