"""The CRANE-X7 model: MuJoCo and Pinocchio agree, and both match the reference numbers."""

import subprocess
import sys

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from robot_model import mjcf, spec
from robot_model.dynamics import ArmDynamics, armature

N_SAMPLES = 120


def _mujoco_single_arm(xml_path=None):
    if xml_path is None:
        model = mujoco.MjModel.from_xml_string(mjcf.standalone_mjcf())
    else:
        model = mujoco.MjModel.from_xml_path(str(xml_path))
    # Compare rigid-body dynamics only: no constraints, contacts, friction or passive forces.
    model.opt.disableflags |= (
        mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
        | mujoco.mjtDisableBit.mjDSBL_CONTACT
        | mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
        | mujoco.mjtDisableBit.mjDSBL_LIMIT
        | mujoco.mjtDisableBit.mjDSBL_DAMPER
        | mujoco.mjtDisableBit.mjDSBL_SPRING
    )
    return model, mujoco.MjData(model)


def _order(model_mj, model_pin):
    """Pinocchio velocity index of each MuJoCo dof."""
    order = []
    for j in range(model_mj.njnt):
        order.append(model_pin.idx_vs[model_pin.getJointId(model_mj.joint(j).name)])
    return np.array(order)


def _close(a, b, rtol=1e-6):
    scale = max(np.abs(b).max(), 1e-12)
    return np.abs(a - b).max() <= rtol * scale


def _check_agreement(model_mj, data_mj, model_pin):
    data_pin = model_pin.createData()
    order = _order(model_mj, model_pin)
    rng = np.random.default_rng(0)
    lower = model_mj.jnt_range[:, 0]
    upper = model_mj.jnt_range[:, 1]
    tcp = mujoco.mj_name2id(model_mj, mujoco.mjtObj.mjOBJ_SITE, "tcp")
    frame = model_pin.getFrameId("gripper_tcp")
    for _ in range(N_SAMPLES):
        q = rng.uniform(lower, upper)
        v = rng.uniform(-2.0, 2.0, model_mj.nv)
        a = rng.uniform(-10.0, 10.0, model_mj.nv)
        qp, vp, ap = np.empty(9), np.empty(9), np.empty(9)
        qp[order], vp[order], ap[order] = q, v, a

        data_mj.qpos[:], data_mj.qvel[:] = q, v
        mujoco.mj_forward(model_mj, data_mj)
        m_mj = np.zeros((model_mj.nv, model_mj.nv))
        mujoco.mj_fullM(model_mj, data_mj, m_mj)
        bias_mj = data_mj.qfrc_bias.copy()
        data_mj.qacc[:] = a  # mj_forward replaced it with the forward-dynamics acceleration
        mujoco.mj_inverse(model_mj, data_mj)
        inv_mj = data_mj.qfrc_inverse.copy()

        m_pin = pin.crba(model_pin, data_pin, qp)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
        bias_pin = pin.nonLinearEffects(model_pin, data_pin, qp, vp)
        inv_pin = pin.rnea(model_pin, data_pin, qp, vp, ap)
        grav_pin = pin.computeGeneralizedGravity(model_pin, data_pin, qp)
        data_mj.qvel[:] = 0.0
        mujoco.mj_forward(model_mj, data_mj)
        grav_mj = data_mj.qfrc_bias.copy()

        assert _close(m_pin[np.ix_(order, order)], m_mj)
        assert _close(bias_pin[order], bias_mj)
        assert _close(inv_pin[order], inv_mj)
        assert _close(grav_pin[order], grav_mj)
        pin.framesForwardKinematics(model_pin, data_pin, qp)
        assert np.abs(data_pin.oMf[frame].translation - data_mj.site_xpos[tcp]).max() <= 1e-9


def test_generated_models_agree():
    model_mj, data_mj = _mujoco_single_arm()
    _check_agreement(model_mj, data_mj, ArmDynamics().model)


def test_exported_files_agree(tmp_path):
    subprocess.run(
        [sys.executable, "-m", "robot_model", "export", str(tmp_path)],
        check=True,
        capture_output=True,
    )
    model_mj, data_mj = _mujoco_single_arm(tmp_path / "crane_x7.xml")
    model_pin = pin.buildModelFromUrdf(str(tmp_path / "crane_x7.urdf"))
    assert model_pin.nv == 9
    model_pin.armature = armature(model_pin)  # URDF has no armature field
    _check_agreement(model_mj, data_mj, model_pin)


def test_export_refuses_to_overwrite(tmp_path):
    cmd = [sys.executable, "-m", "robot_model", "export", str(tmp_path)]
    subprocess.run(cmd, check=True, capture_output=True)
    (tmp_path / "crane_x7.xml").write_text("keep me")
    result = subprocess.run(cmd, capture_output=True, text=True)
    assert result.returncode == 2
    assert "already exist" in result.stderr
    assert (tmp_path / "crane_x7.xml").read_text() == "keep me"


def test_joint_heights_match_reference(dyn):
    data = dyn.model.createData()
    pin.forwardKinematics(dyn.model, data, np.zeros(9))
    heights = [data.oMi[dyn.model.getJointId(n)].translation[2] for n in spec.JOINT_NAMES[:7]]
    np.testing.assert_allclose(
        heights, [0.041, 0.105, 0.170, 0.355, 0.476, 0.605, 0.624], atol=5e-4
    )
    finger = data.oMi[dyn.model.getJointId(spec.JOINT_NAMES[spec.GRIPPER])].translation[2]
    assert finger == pytest.approx(0.648, abs=5e-4)


def test_link_masses_match_reference():
    model = mujoco.MjModel.from_xml_string(mjcf.standalone_mjcf())
    reference = {
        "shoulder_revolute_part": 0.253,
        "upper_arm_fixed_part": 0.136,
        "upper_arm_revolute_part": 0.321,
        "lower_arm_fixed_part": 0.222,
        "lower_arm_revolute_part": 0.207,
        "wrist": 0.14,
        "gripper_base": 0.121,
        "finger_a": 0.0158,
        "finger_b": 0.0139,
        "shoulder_fixed_part": 0.388,
    }
    for name, mass in reference.items():
        assert model.body(name).mass[0] == pytest.approx(mass, rel=1e-9)
    moving = sum(reference.values()) - reference["shoulder_fixed_part"]
    assert moving == pytest.approx(1.43, abs=0.01)


def test_joint_inertia_is_of_the_order_of_nominal(dyn):
    nominal = np.array([0.012258, 0.11299, 0.012028, 0.04, 0.005676, 0.0066, 0.006281, 0.006891])
    diag = np.diag(dyn.mass(spec.HOME_POSE))
    ratio = diag / nominal
    assert np.all(ratio > 0.5) and np.all(ratio < 2.5), ratio


def test_torque_limits_and_mimic_in_mujoco():
    model = mujoco.MjModel.from_xml_string(mjcf.standalone_mjcf())
    np.testing.assert_allclose(model.actuator_ctrlrange[:, 1], spec.TORQUE_CLIP)
    assert model.neq == 1 and model.nu == spec.N_JOINTS


def test_index_convention():
    assert spec.LOCKED_JOINT == 2 and spec.GRIPPER == 7 and spec.N_JOINTS == 8
    assert "twist" in spec.JOINT_NAMES[spec.LOCKED_JOINT]
    assert "finger_a" in spec.JOINT_NAMES[spec.GRIPPER]


def test_reduced_dynamics_couple_the_mimic_finger(dyn):
    """The 8-coordinate dynamics are G^T (full dynamics)(G q, G v, G a), G copying the gripper
    angle to finger_b."""
    rng = np.random.default_rng(5)
    data = dyn.model.createData()
    g = dyn.coupling
    for _ in range(20):
        q, v, a = rng.uniform(-1, 1, 8), rng.uniform(-2, 2, 8), rng.uniform(-5, 5, 8)
        q[7] = abs(q[7]) + 0.01
        full = pin.rnea(dyn.model, data, g @ q, g @ v, g @ a)
        np.testing.assert_allclose(dyn.rnea(q, v, a), g.T @ full, atol=1e-12)
        grav = pin.computeGeneralizedGravity(dyn.model, data, g @ q)
        np.testing.assert_allclose(dyn.gravity(q), g.T @ grav, atol=1e-12)
        # M_r a = rnea(q, 0, a) - g(q): the reduced mass matrix is consistent with the RNEA.
        np.testing.assert_allclose(
            dyn.mass(q) @ a, dyn.rnea(q, 0 * v, a) - dyn.gravity(q), atol=1e-9
        )
