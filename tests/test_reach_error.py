"""tools/research/reach_error.py on rollout files written here (Pinocchio forward kinematics of the
CRANE-X7): the reach point is where the hand closes, the object is where the MuJoCo scene puts
it, and a hand that follows the object has slope 1 and no error."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robot_model.dynamics import ArmDynamics
from sim.scene import GRID_CENTER, GRID_SPACING, Scene, object_xy
from tools.research.reach_error import closing_step, main, rollout_reach

pytestmark = pytest.mark.research  # a research tool's test: make test-research

#: Shoulder and elbow [rad] with the tool point 0.006 m above the table (failure_classes test).
LOW = {1: -0.9, 3: -1.5}
OPEN, SHUT = 1.1, 0.2  # gripper [rad]


def _posture(yaw: float, grip: float) -> np.ndarray:
    q = np.zeros(8)
    q[0], q[7] = yaw, grip
    for joint, angle in LOW.items():
        q[joint] = angle
    return q


def _yaw_to(y: float, dyn: ArmDynamics) -> float:
    """The base yaw that puts the low tool point at world y, from where it is at yaw 0: turning
    about the vertical base axis moves it on a circle, y = R sin(yaw + alpha)."""
    x0, y0 = np.array(dyn.tcp_pose(_posture(0.0, OPEN)).translation)[:2]
    return math.asin(y / math.hypot(x0, y0)) - math.atan2(y0, x0)


def _write(folder, name, theta, position, lifted, seed=None):
    features = np.zeros((len(theta), 24))
    features[:, :8] = theta
    np.savez(folder / f"{name}.npz", features=features, predictions=features)
    meta = {"position": position, "lifted": lifted, "seed": seed}
    (folder / f"{name}.json").write_text(json.dumps(meta))


def test_the_object_is_where_the_scene_puts_it():
    scene = Scene()
    for position, seed in ((2.5, 7), (-0.5, 122), (4.5, None)):
        scene.reset(position, perturbation_seed=seed)
        np.testing.assert_allclose(scene.object_pose()[:2], object_xy(position, seed), atol=1e-12)
    assert object_xy(2.5, 7) != object_xy(2.5)  # the seed moves it
    assert np.allclose(object_xy(2.5, 7), object_xy(2.5), atol=3e-3 + 1e-12)  # by <= 3 mm


def test_the_closing_step_is_the_grasp_after_the_hand_opened():
    grip = np.r_[np.full(5, 0.3), np.full(10, OPEN), np.full(10, SHUT), np.full(5, OPEN)]
    assert closing_step(grip) == 15
    twitch = grip.copy()
    twitch[8:10] = OPEN - 0.3  # a brief close in the air before the grasp
    assert closing_step(twitch) == 15
    assert closing_step(np.full(20, 0.3)) is None  # never opened
    assert closing_step(np.r_[np.full(5, 0.3), np.full(10, OPEN)]) is None  # never closed
    assert closing_step(np.r_[np.full(5, OPEN), np.full(5, SHUT)]) is None  # started open


def test_the_reach_point_is_where_the_hand_closes_not_the_lowest():
    dyn = ArmDynamics()
    at_grasp = (3.0 - GRID_CENTER) * GRID_SPACING  # the hand closes above position 3 ...
    yaw_grasp, yaw_place = _yaw_to(at_grasp, dyn), _yaw_to(-0.05, dyn)
    theta = np.array(
        [_posture(yaw_grasp, OPEN)] * 5
        + [_posture(yaw_grasp, SHUT)] * 5
        + [_posture(yaw_place, SHUT)] * 5  # ... and later goes as low elsewhere
    )
    theta[:2, 7] = 0.3  # starts half shut, then opens
    reach = rollout_reach({"position": 4.0, "lifted": False, "seed": 3}, theta, dyn)
    assert reach["closed"] and reach["reached"] == pytest.approx(3.0, abs=1e-6)
    expected = (at_grasp - object_xy(4.0, 3)[1]) * 100
    assert reach["error_cm"] == pytest.approx(expected, abs=1e-4)
    assert abs(reach["error_cm"] + 3.0) < 0.31  # one grid unit short, within the perturbation
    high = theta.copy()
    high[:, 1] = high[:, 3] = 0.0  # upright: never below 8 cm, no reach
    assert rollout_reach({"position": 4.0, "lifted": False}, high, dyn)["reached"] is None


def test_slope_one_for_a_hand_that_follows_the_object_zero_for_one_motion(tmp_path, capsys):
    dyn = ArmDynamics()
    follows, repeats = tmp_path / "follows", tmp_path / "repeats"
    follows.mkdir(), repeats.mkdir()
    for p in (0.0, 2.0, 4.0):
        y = (p - GRID_CENTER) * GRID_SPACING
        grasp = [_posture(0.0, 0.3)] * 2 + [_posture(_yaw_to(y, dyn), OPEN)] * 3
        _write(follows, f"p{p}", grasp + [_posture(_yaw_to(y, dyn), SHUT)] * 3, p, True)
        one = [_posture(0.0, 0.3)] * 2 + [_posture(0.0, OPEN)] * 3 + [_posture(0.0, SHUT)] * 3
        _write(repeats, f"p{p}", one, p, p == 2.0)
    stem = tmp_path / "out" / "reach"
    assert main([str(follows), str(repeats), "--out", str(stem)]) == 0
    summary = json.loads(stem.with_suffix(".json").read_text())["summary"]
    assert summary["follows"]["slope"] == pytest.approx(1.0, abs=1e-6)
    assert summary["follows"]["rms_error_cm_lifted"] == pytest.approx(0.0, abs=1e-4)
    assert summary["repeats"]["slope"] == pytest.approx(0.0, abs=1e-6)
    x0, y0 = np.array(dyn.tcp_pose(_posture(0.0, OPEN)).translation)[:2]
    cell = summary["repeats"]["per_position"]["+4.0"]
    assert cell["error_cm_mean"] == pytest.approx((y0 - 2 * GRID_SPACING) * 100, abs=1e-4)
    assert cell["lifted"] == 0 and cell["rollouts"] == 1
    assert "| follows | 1.00 |" in stem.with_suffix(".md").read_text()
    assert stem.with_suffix(".png").stat().st_size > 0
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:  # outputs exist: not overwritten without --force
        main([str(follows), "--out", str(stem)])
    assert exc.value.code == 2 and "--force" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit) as exc:
        main([str(tmp_path / "empty"), "--out", str(tmp_path / "other")])
    assert exc.value.code == 2 and "no rollout" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:  # its own report is no rollout
        main([str(tmp_path / "out"), "--out", str(tmp_path / "other")])
    assert exc.value.code == 2 and "reach.json: not a rollout" in capsys.readouterr().err
    (follows / "p0.0.npz").unlink()
    with pytest.raises(SystemExit) as exc:
        main([str(follows), "--out", str(tmp_path / "other")])
    assert exc.value.code == 2 and "p0.0.npz are missing" in capsys.readouterr().err
    assert not (tmp_path / "other.md").exists()


def test_the_tool_runs_as_a_script_from_a_checkout():
    tool = Path(__file__).resolve().parents[1] / "tools" / "research" / "reach_error.py"
    result = subprocess.run([sys.executable, str(tool), "--help"], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert "--out" in result.stdout
