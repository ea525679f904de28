"""MuJoCo (MJCF) model of one CRANE-X7, generated from :mod:`robot_model.spec`.

The arm is emitted as an XML subtree with a name prefix, so a scene can hold several arms (the
leader and the follower). Joint armature carries the servos' reflected rotor inertia, joint
damping and frictionloss the servo friction, and each motor is clipped at the servo's usable torque.
finger_b follows finger_a through a joint equality constraint (the URDF mimic).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from robot_model import geometry, spec
from robot_model.timing import CONTROL_PERIOD_S

#: MuJoCo option block used by the standalone model and the scene (2 ms = one control tick).
TIMESTEP = CONTROL_PERIOD_S
PAD_FRICTION = "1.5 0.02 0.001"


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _inertial(parent: ET.Element, link: spec.LinkSpec) -> None:
    inertia = link.inertia_matrix()
    full = (
        inertia[0, 0],
        inertia[1, 1],
        inertia[2, 2],
        inertia[0, 1],
        inertia[0, 2],
        inertia[1, 2],
    )
    ET.SubElement(
        parent, "inertial", pos=_fmt(link.com), mass=repr(link.mass), fullinertia=_fmt(full)
    )


def _geoms(body: ET.Element, prefix: str, link_name: str, collide: bool, rgba: str) -> None:
    for k, shape in enumerate(geometry.link_shapes(link_name)):
        attrs = {"name": f"{prefix}{link_name}_geom{k}", "type": shape.kind, "rgba": rgba}
        if shape.fromto is not None:
            attrs["fromto"] = _fmt(shape.fromto)
            attrs["size"] = _fmt(shape.size)
        else:
            attrs["size"] = _fmt(shape.size)
            attrs["pos"] = _fmt(shape.pos)
        if collide and shape.collide:
            # Hand geoms: contype 2 touches the object and the table (their conaffinity has bit 2).
            attrs.update(contype="2", conaffinity="0", condim="4" if shape.pad else "3")
            if shape.pad:
                attrs.update(friction=PAD_FRICTION, rgba="0.15 0.15 0.15 1")
        else:
            attrs.update(contype="0", conaffinity="0")
        attrs["group"] = "1" if collide else "3"
        ET.SubElement(body, "geom", **attrs)


def _joint(body: ET.Element, prefix: str, joint: spec.JointSpec) -> None:
    ET.SubElement(
        body,
        "joint",
        name=prefix + joint.name,
        type="hinge",
        axis=_fmt(joint.axis),
        range=_fmt((joint.lower, joint.upper)),
        limited="true",
        armature=repr(joint.armature),
        damping=repr(joint.viscous_damping),
        frictionloss=repr(joint.coulomb_friction),
    )


def arm_body(
    prefix: str, pos=(0.0, 0.0, 0.0), collide: bool = True, rgba: str = "0.85 0.85 0.88 1"
) -> ET.Element:
    """The arm's body tree, mounted at ``pos`` (world frame, base plate bottom) [m].

    ``collide=False`` gives an arm that touches nothing (the leader, in free space); its geoms go to
    visual group 3 so cameras can hide it.
    """
    mount = ET.Element("body", name=f"{prefix}mount", pos=_fmt(pos))
    base = ET.SubElement(
        mount, "body", name=f"{prefix}shoulder_fixed_part", pos=_fmt((0.0, 0.0, spec.BASE_PLATE_Z))
    )
    _inertial(base, spec.link("shoulder_fixed_part"))
    _geoms(base, prefix, "shoulder_fixed_part", collide, rgba)
    bodies = {"shoulder_fixed_part": base}
    for joint in (*spec.ARM_JOINTS, spec.MIMIC_FINGER):
        body = ET.SubElement(
            bodies[joint.parent], "body", name=prefix + joint.child, pos=_fmt(joint.origin)
        )
        _inertial(body, spec.link(joint.child))
        _joint(body, prefix, joint)
        _geoms(body, prefix, joint.child, collide, rgba)
        bodies[joint.child] = body
    ET.SubElement(
        bodies["gripper_base"],
        "site",
        name=f"{prefix}tcp",
        pos=_fmt(spec.TCP_OFFSET),
        size="0.004",
        rgba="1 0.2 0.2 0.5",
        group="4",
    )
    return mount


def arm_actuators(prefix: str) -> list[ET.Element]:
    """One torque motor per controlled joint (8), clipped at the servo's usable torque [Nm]."""
    motors = []
    for joint in spec.ARM_JOINTS:
        motors.append(
            ET.Element(
                "motor",
                name=f"{prefix}{joint.name}_motor",
                joint=prefix + joint.name,
                ctrlrange=_fmt((-joint.torque_clip, joint.torque_clip)),
                ctrllimited="true",
                gear="1",
            )
        )
    return motors


def arm_equalities(prefix: str) -> list[ET.Element]:
    """finger_b = finger_a (URDF mimic, multiplier 1)."""
    return [
        ET.Element(
            "joint",
            name=f"{prefix}finger_mimic",
            joint1=prefix + spec.MIMIC_FINGER.name,
            joint2=prefix + spec.ARM_JOINTS[spec.GRIPPER].name,
            polycoef="0 1 0 0 0",
            solref="0.004 1",
        )
    ]


def header(root: ET.Element) -> None:
    """Compiler, physics options and rendering quality shared by every generated model."""
    ET.SubElement(root, "compiler", angle="radian", inertiafromgeom="auto", autolimits="true")
    ET.SubElement(
        root,
        "option",
        timestep=repr(TIMESTEP),
        integrator="implicitfast",
        gravity="0 0 -9.81",
        cone="elliptic",
        impratio="10",
    )
    visual = ET.SubElement(root, "visual")
    # Shadows and multisampling cost ~30x per 64x64 frame on a software renderer.
    ET.SubElement(visual, "quality", shadowsize="0", offsamples="0")
    ET.SubElement(visual, "global", offwidth="1280", offheight="960")


def standalone_mjcf() -> str:
    """MJCF text of one arm on the ground, for export and for model-level tests."""
    root = ET.Element("mujoco", model="crane_x7")
    header(root)
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", pos="0 0 1.5", dir="0 0 -1")
    world.append(arm_body(prefix=""))
    actuator = ET.SubElement(root, "actuator")
    actuator.extend(arm_actuators(""))
    equality = ET.SubElement(root, "equality")
    equality.extend(arm_equalities(""))
    return to_string(root)


def to_string(root: ET.Element) -> str:
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")
