"""Simple collision and visual shapes of the CRANE-X7, derived from the kinematic chain.

RT's meshes are not redistributable, so each moving link is a capsule from its own frame origin to
its child joint; the hand is a box with two plate fingers and fingertip pads. Only the hand
(gripper_base and the fingers) is given collision geometry: the task only needs the hand to touch
the object and the table, and fewer contact candidates keep the 500 Hz physics fast.
"""

from __future__ import annotations

from dataclasses import dataclass

from robot_model import spec


@dataclass(frozen=True)
class Shape:
    """One primitive in a link frame. ``size`` follows MuJoCo's convention for ``kind``."""

    kind: str  # "capsule" (fromto), "box" (half sizes), "cylinder" (fromto)
    size: tuple[float, ...]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fromto: tuple[float, ...] | None = None
    collide: bool = False
    pad: bool = False  # high-friction fingertip pad


def _child_offset(link_name: str) -> tuple[float, float, float]:
    for joint in spec.ARM_JOINTS:
        if joint.parent == link_name:
            return joint.origin
    return (0.0, 0.0, 0.03)


def _finger_shapes() -> list[Shape]:
    # The finger frame sits at the pivot; +x points inward (toward the other finger) for finger_a.
    # finger_b is the mirror image, so it uses the same shapes with x negated (see mirrored()).
    px, pz = spec.FINGER_PAD_CENTER
    hx, hy, hz = spec.FINGER_PAD_HALF
    length = spec.FINGER_LENGTH
    return [
        Shape("box", (0.003, 0.010, length / 2), pos=(-0.001, 0.0, length / 2), collide=True),
        Shape("box", (hx, hy, hz), pos=(px, 0.0, pz), collide=True, pad=True),
    ]


def mirrored(shape: Shape) -> Shape:
    """The shape mirrored across the gripper's y-z plane (finger_a -> finger_b)."""
    x, y, z = shape.pos
    return Shape(shape.kind, shape.size, (-x, y, z), shape.fromto, shape.collide, shape.pad)


def link_shapes(link_name: str) -> list[Shape]:
    """Primitives of ``link_name`` in its link frame."""
    if link_name == "shoulder_fixed_part":
        return [Shape("cylinder", (0.045,), fromto=(0, 0, -0.005, 0, 0, 0.036))]
    if link_name == "gripper_base":
        return [Shape("box", (0.024, 0.022, 0.014), pos=(0.0, 0.0, 0.012), collide=True)]
    if link_name == "finger_a":
        return _finger_shapes()
    if link_name == "finger_b":
        return [mirrored(s) for s in _finger_shapes()]
    x, y, z = _child_offset(link_name)
    radius = 0.03 if link_name.startswith(("shoulder", "upper")) else 0.025
    return [Shape("capsule", (radius,), fromto=(0.0, 0.0, 0.0, x, y, z))]
