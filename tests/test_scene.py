"""The two-arm scene: grid placement, encoders, gravity compensation, camera, a scripted grasp."""

import math

import numpy as np
import pytest

from robot_model import spec
from robot_model.kinematics import READY_POSE, solve_ik, top_down_rotation
from sim import GRID_POSITIONS, Scene, grid_to_xy
from sim.render import Camera
from sim.scene import GRID_SPACING, PositionError

NOMINAL_J = np.array([0.012258, 0.11299, 0.012028, 0.04, 0.005676, 0.0066, 0.006281, 0.006891])


@pytest.fixture(scope="module")
def scene():
    return Scene()


def test_grid_spans_the_paper_positions():
    assert GRID_POSITIONS == (-0.5, 0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5)
    span = grid_to_xy(4.5)[1] - grid_to_xy(-0.5)[1]
    assert 0.10 <= span <= 0.15
    assert grid_to_xy(1.0)[1] - grid_to_xy(0.0)[1] == pytest.approx(GRID_SPACING)


@pytest.mark.parametrize("bad", [-0.51, 4.6, math.nan, math.inf])
def test_positions_off_the_grid_are_errors(scene, bad):
    with pytest.raises(PositionError, match="outside the grid"):
        scene.reset(bad)


def test_seeded_perturbation_is_small_and_reproducible(scene):
    scene.reset(1.0, perturbation_seed=7)
    a = scene.object_pose()[:2]
    scene.reset(1.0, perturbation_seed=7)
    np.testing.assert_array_equal(a, scene.object_pose()[:2])
    nominal = np.array(grid_to_xy(1.0))
    assert 0 < np.abs(a - nominal).max() <= 3e-3
    scene.reset(1.0, perturbation_seed=8)
    assert not np.array_equal(a, scene.object_pose()[:2])


def test_encoder_resolution(scene):
    scene.reset(2.0)
    scene.data.qpos[scene.arms[1].qpos[0]] = 0.123456
    measured = scene.measured_angles()[1, 0]
    counts = measured / spec.ENCODER_RESOLUTION
    assert counts == pytest.approx(round(counts), abs=1e-9)
    assert abs(measured - 0.123456) <= spec.ENCODER_RESOLUTION / 2


def test_gravity_compensation_holds_both_arms(scene, dyn):
    for pose in (spec.HOME_POSE, READY_POSE):
        scene.reset(2.0, q_leader=pose, q_follower=pose)
        start = scene.true_angles().copy()
        torque = np.zeros((2, 8))
        worst = 0.0
        for _ in range(2500):  # 5 s
            q = scene.measured_angles()
            torque[0] = dyn.gravity(q[0])
            torque[1] = dyn.gravity(q[1])
            scene.step(torque)
            worst = max(worst, float(np.abs(scene.true_angles() - start).max()))
        assert worst <= 1e-3, worst
        assert not scene.lifted()


def _red_mask(image):
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return (r > 120) & (g < 70) & (b < 70)


def test_camera_sees_the_object_at_every_position(scene):
    camera = Camera(scene.model, "policy", 64)
    centroids = []
    for p in GRID_POSITIONS:
        scene.reset(p)
        frame = camera.render(scene.data)
        assert frame.shape == (64, 64, 3) and frame.dtype == np.uint8
        mask = _red_mask(frame)
        assert mask.sum() >= 6, f"object not visible at position {p}"
        rows, cols = np.nonzero(mask)
        centroids.append(cols.mean())
    steps = np.diff(centroids)
    assert np.all(steps > 0) or np.all(steps < 0), centroids
    camera.close()


def test_leader_is_hidden_from_the_policy_camera(scene):
    camera = Camera(scene.model, "side", 96, width=128)
    with_leader = Camera(scene.model, "side", 96, width=128, show_leader=True)
    scene.reset(2.0)
    assert (
        np.abs(
            camera.render(scene.data).astype(int) - with_leader.render(scene.data).astype(int)
        ).sum()
        > 0
    )


def scripted_pick(scene, dyn, position):
    """Joint-space pick with the follower alone: PD + gravity to IK waypoints (min-jerk)."""
    scene.reset(position)
    obj = scene.object_pose()[:3]
    rot = top_down_rotation(0.0)
    above = solve_ik(dyn, obj + [0, 0, 0.10], rot, READY_POSE)
    grasp = solve_ik(dyn, obj + [0, 0, 0.005], rot, above)
    lift = solve_ik(dyn, obj + [0, 0, 0.10], rot, grasp)
    opened, closed = spec.GRIPPER_OPEN, 0.0
    start = scene.true_angles()[1].copy()
    waypoints = [
        (start, start[7]),
        (above, opened),
        (grasp, opened),
        (grasp, closed),
        (lift, closed),
        (lift, closed),
    ]
    durations = [1.5, 1.0, 0.6, 1.0, 0.5]
    kp, kd = NOMINAL_J * 400.0, NOMINAL_J * 40.0
    torque = np.zeros((2, 8))
    for (qa, ga), (qb, gb), duration in zip(waypoints[:-1], waypoints[1:], durations, strict=True):
        qa, qb = qa.copy(), qb.copy()
        qa[7], qb[7] = ga, gb
        n = int(duration / 0.002)
        for k in range(n):
            u = k / n
            target = qa + (qb - qa) * u**3 * (10 - 15 * u + 6 * u * u)
            q = scene.measured_angles()
            v = scene.true_velocities()[1]
            torque[0] = dyn.gravity(q[0])
            torque[1] = dyn.gravity(q[1]) + kp * (target - q[1]) - kd * v
            torque[1, 7] = np.clip(8.0 * (target[7] - q[1, 7]) - 0.1 * v[7], -1.0, 1.0)
            scene.step(torque)
    return scene


@pytest.mark.parametrize("position", [-0.5, 2.0, 4.5])
def test_scripted_pick_lifts_the_object(scene, dyn, position):
    scripted_pick(scene, dyn, position)
    assert scene.lifted()
    assert scene.object_lowest_z() > 0.05
    assert scene.object_in_hand_contact()
    assert not scene.placed()


def test_placed_needs_the_target_the_table_and_an_open_hand(scene):
    from sim.scene import TARGET_XY

    scene.reset(2.0)
    adr = scene._obj_qpos
    scene.data.qpos[adr : adr + 2] = TARGET_XY
    import mujoco

    mujoco.mj_forward(scene.model, scene.data)
    assert scene.placed() and not scene.lifted()
    scene.data.qpos[adr] = TARGET_XY[0] + 0.06  # outside the 4 cm disc
    mujoco.mj_forward(scene.model, scene.data)
    assert not scene.placed()
    scene.data.qpos[adr : adr + 3] = (*TARGET_XY, 0.025 + 0.03)  # above the target, in the air
    mujoco.mj_forward(scene.model, scene.data)
    assert not scene.placed() and scene.lifted()


def test_render_scene_tool(tmp_path):
    import subprocess
    import sys

    import imageio.v3 as iio

    out = tmp_path / "view.png"
    cmd = [sys.executable, "tools/render_scene.py", "--position", "4.5", "--out", str(out)]
    subprocess.run(cmd + ["--size", "48"], check=True, capture_output=True)
    assert iio.imread(out).shape == (48, 48, 3)
    again = subprocess.run(cmd, capture_output=True, text=True)
    assert again.returncode == 2 and "exists" in again.stderr  # never overwrites silently
    bad = subprocess.run(
        cmd[:3] + ["7", "--out", str(tmp_path / "x.png")], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "outside the grid" in bad.stderr
    assert "Traceback" not in bad.stderr and not (tmp_path / "x.png").exists()


def test_missing_gl_backend_is_a_clear_error():
    import os
    import subprocess
    import sys

    env = {**os.environ, "MUJOCO_GL": "no-such-backend"}
    result = subprocess.run(
        [sys.executable, "-c", "import sim"], env=env, capture_output=True, text=True
    )
    assert result.returncode != 0
    assert "apt-get install libegl1" in result.stderr and "no-such-backend" in result.stderr
