"""URDF of one CRANE-X7, generated from :mod:`robot_model.spec` (for Pinocchio, RViz, others).

URDF cannot carry joint armature (the servos' reflected rotor inertia); :func:`armature` gives it
and :mod:`robot_model.dynamics` adds it to the Pinocchio model. finger_b carries a ``<mimic>`` tag
for viewers; the dynamic model treats it as its own joint and couples it explicitly.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from robot_model import geometry, spec
from robot_model.mjcf import _fmt, to_string

BASE_LINK = "base_link"
TCP_LINK = "gripper_tcp"


def _inertial(link_el: ET.Element, link: spec.LinkSpec) -> None:
    inertial = ET.SubElement(link_el, "inertial")
    ET.SubElement(inertial, "origin", xyz=_fmt(link.com), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=repr(float(link.mass)))
    i = link.inertia_matrix()
    names = {
        "ixx": (0, 0),
        "ixy": (0, 1),
        "ixz": (0, 2),
        "iyy": (1, 1),
        "iyz": (1, 2),
        "izz": (2, 2),
    }
    ET.SubElement(inertial, "inertia", **{k: repr(float(i[r, c])) for k, (r, c) in names.items()})


def _shapes(link_el: ET.Element, name: str) -> None:
    for shape in geometry.link_shapes(name):
        tags = ["visual", "collision"] if shape.collide else ["visual"]
        for tag in tags:
            el = ET.SubElement(link_el, tag)
            geom = ET.Element("geometry")
            if shape.kind == "box":
                ET.SubElement(el, "origin", xyz=_fmt(shape.pos), rpy="0 0 0")
                ET.SubElement(geom, "box", size=_fmt(2 * np.asarray(shape.size)))
            else:  # capsule/cylinder along fromto: URDF cylinders are along z, centred
                a, b = np.asarray(shape.fromto[:3]), np.asarray(shape.fromto[3:])
                ET.SubElement(el, "origin", xyz=_fmt((a + b) / 2), rpy="0 0 0")
                ET.SubElement(
                    geom,
                    "cylinder",
                    radius=repr(float(shape.size[0])),
                    length=repr(float(np.linalg.norm(b - a))),
                )
            el.append(geom)


def _link(root: ET.Element, name: str) -> ET.Element:
    el = ET.SubElement(root, "link", name=name)
    return el


def urdf_string() -> str:
    """URDF text of one arm whose root link ``base_link`` is the mounting surface."""
    root = ET.Element("robot", name="crane_x7")
    _link(root, BASE_LINK)
    base = _link(root, "shoulder_fixed_part")
    _inertial(base, spec.link("shoulder_fixed_part"))
    _shapes(base, "shoulder_fixed_part")
    fixed = ET.SubElement(root, "joint", name="crane_x7_base_fixed_joint", type="fixed")
    ET.SubElement(fixed, "parent", link=BASE_LINK)
    ET.SubElement(fixed, "child", link="shoulder_fixed_part")
    ET.SubElement(fixed, "origin", xyz=_fmt((0.0, 0.0, spec.BASE_PLATE_Z)), rpy="0 0 0")
    for joint in (*spec.ARM_JOINTS, spec.MIMIC_FINGER):
        child = _link(root, joint.child)
        _inertial(child, spec.link(joint.child))
        _shapes(child, joint.child)
        el = ET.SubElement(root, "joint", name=joint.name, type="revolute")
        ET.SubElement(el, "parent", link=joint.parent)
        ET.SubElement(el, "child", link=joint.child)
        ET.SubElement(el, "origin", xyz=_fmt(joint.origin), rpy="0 0 0")
        ET.SubElement(el, "axis", xyz=_fmt(joint.axis))
        effort = joint.torque_clip if joint.torque_clip > 0 else spec.TORQUE_CLIP[spec.GRIPPER]
        ET.SubElement(
            el,
            "limit",
            lower=repr(joint.lower),
            upper=repr(joint.upper),
            effort=repr(float(effort)),
            velocity=repr(spec.VELOCITY_LIMIT),
        )
        ET.SubElement(
            el,
            "dynamics",
            damping=repr(joint.viscous_damping),
            friction=repr(joint.coulomb_friction),
        )
        if joint is spec.MIMIC_FINGER:
            ET.SubElement(
                el, "mimic", joint=spec.ARM_JOINTS[spec.GRIPPER].name, multiplier="1", offset="0"
            )
    _link(root, TCP_LINK)
    tcp = ET.SubElement(root, "joint", name="crane_x7_gripper_tcp_joint", type="fixed")
    ET.SubElement(tcp, "parent", link="gripper_base")
    ET.SubElement(tcp, "child", link=TCP_LINK)
    ET.SubElement(tcp, "origin", xyz=_fmt(spec.TCP_OFFSET), rpy="0 0 0")
    return '<?xml version="1.0"?>\n' + to_string(root)
