"""The CRANE-X7 robot model: one set of numbers, from which the MuJoCo and Pinocchio models grow.

- :mod:`robot_model.spec`: kinematics, inertias, limits, friction, armature, index convention.
- :mod:`robot_model.mjcf` / :mod:`robot_model.urdf`: generated MuJoCo and URDF descriptions.
- :mod:`robot_model.dynamics`: Pinocchio dynamics in the paper's 8 controlled coordinates.
- :mod:`robot_model.kinematics`: inverse kinematics for the tool centre point.

``python -m robot_model export DIR`` writes ``crane_x7.xml`` and ``crane_x7.urdf``.
"""

from robot_model.spec import (
    ENCODER_RESOLUTION,
    GRIPPER,
    JOINT_LABELS,
    JOINT_NAMES,
    LOCKED_JOINT,
    N_JOINTS,
    TORQUE_CLIP,
)

__all__ = [
    "ENCODER_RESOLUTION",
    "GRIPPER",
    "JOINT_LABELS",
    "JOINT_NAMES",
    "LOCKED_JOINT",
    "N_JOINTS",
    "TORQUE_CLIP",
]
__version__ = "0.1.0"
