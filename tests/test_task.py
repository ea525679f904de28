"""The simulated operator's plan (bilateral.task): knots reached at rest, or passed through
moving where ``flow_through`` says, and a demonstration that flows still lifts the object."""

import json
import subprocess
import sys

import numpy as np
import pytest

from bilateral.collect import SEGMENTS, collect
from bilateral.session import BilateralSession
from bilateral.storage import list_episodes, read_episode
from bilateral.task import (
    DEMO_VARIATION,
    Detour,
    JointTrajectory,
    plan_demonstration,
    via_velocities,
)
from robot_model.dynamics import ArmDynamics
from sim.scene import grid_to_xy

TIMES = np.array([0.0, 1.0, 1.5, 3.0])
KNOTS = np.array([[0.0, 0.2], [0.6, 0.1], [1.0, -0.4], [1.2, -0.4]])


def _sample(trajectory, times):
    theta, omega = zip(*(trajectory(t) for t in times), strict=True)
    return np.array(theta), np.array(omega)


def test_zero_knot_velocities_are_the_minimum_jerk_plan():
    times = np.linspace(0.0, 3.2, 321)
    rest = _sample(JointTrajectory(TIMES, KNOTS), times)
    quintic = _sample(JointTrajectory(TIMES, KNOTS, np.zeros_like(KNOTS)), times)
    np.testing.assert_allclose(quintic[0], rest[0], atol=1e-12)
    np.testing.assert_allclose(quintic[1], rest[1], atol=1e-12)


def test_a_via_knot_is_passed_at_its_velocity_with_smooth_motion():
    velocities = via_velocities(TIMES, KNOTS, [1, 2])
    # Knot 1: both joints go on the same way (0.6 then 0.8 rad/s: mean 0.7; -0.1 then -1.0:
    # mean -0.55). Knot 2: joint 1 stops (-1.0, then 0 rad/s: no common direction).
    np.testing.assert_allclose(velocities[1], [0.7, -0.55])
    np.testing.assert_allclose(velocities[2], [0.5 * (0.8 + 0.2 / 1.5), 0.0])
    assert not velocities[0].any() and not velocities[3].any()
    trajectory = JointTrajectory(TIMES, KNOTS, velocities)
    for k, t in enumerate(TIMES[:-1]):
        theta, omega = trajectory(t)
        np.testing.assert_allclose(theta, KNOTS[k], atol=1e-12)
        np.testing.assert_allclose(omega, velocities[k], atol=1e-12)
    # Continuous position and velocity, zero acceleration at the knot (finite differences).
    h = 1e-4
    theta, omega = _sample(trajectory, [1.0 - h, 1.0 + h])
    np.testing.assert_allclose(theta[0], theta[1], atol=1e-3)
    np.testing.assert_allclose(omega[0], omega[1], atol=1e-3)
    theta, omega = _sample(trajectory, np.linspace(0.0, 3.0, 30001))
    np.testing.assert_allclose(np.gradient(theta, 1e-4, axis=0), omega, atol=1e-3)
    acceleration = np.gradient(omega, 1e-4, axis=0)
    np.testing.assert_allclose(acceleration[10000], 0.0, atol=1e-2)
    assert trajectory(5.0)[0].tolist() == KNOTS[-1].tolist()


def test_flow_through_the_approach_keeps_the_plan_and_removes_the_stop():
    """Same seed: the same knots and times (the variation draws do not change), but the hand
    leaves the hover point above the object moving, where the default plan rests."""
    dyn = ArmDynamics()
    obj = np.array([*grid_to_xy(0.0), 0.025])

    def plan(flow):
        return plan_demonstration(
            dyn, obj, 0.025, np.random.default_rng(5), DEMO_VARIATION, flow_through=flow
        )

    rest, flow = plan(()), plan(("approach",))
    np.testing.assert_array_equal(rest.knots, flow.knots)
    np.testing.assert_array_equal(rest.times, flow.times)
    hover = rest.times[SEGMENTS.index("approach") + 1]
    peak = max(np.linalg.norm(rest(t)[1][:7]) for t in np.linspace(0.0, hover, 80))
    assert np.linalg.norm(rest(hover)[1]) == 0.0
    assert np.linalg.norm(flow(hover)[1][:7]) > 0.2 * peak
    # Only that knot moves: the grasp (end of the descent) is still reached at rest.
    assert np.linalg.norm(flow(flow.times[SEGMENTS.index("descend") + 1])[1]) == 0.0
    with pytest.raises(ValueError, match="unknown segment.*'hover'"):
        plan(("hover",))


def test_a_flowing_demonstration_lifts_and_a_dataset_keeps_one_way_of_moving(tmp_path):
    """Collected through 4-channel bilateral control (MuJoCo): the leader no longer comes to
    rest above the object, the object is still lifted; appending demonstrations of the other
    way to that dataset is refused (exit 2) and leaves it as it was."""
    out = tmp_path / "flow"
    session = BilateralSession()
    summary = collect(out, [1.0], 1, 0, seed=3, progress=False, session=session,
                      flow_through=("approach",))  # fmt: skip
    assert summary["operator"] == {"flow_through": ["approach"]}
    assert summary["total"]["lifted"] == 1
    episode = read_episode(list_episodes(out / "episodes")[0])
    assert episode.attrs["flow_through"] == "approach"
    still = _slowest_before_descent(episode)
    rest = tmp_path / "rest"
    collect(rest, [1.0], 1, 0, seed=3, progress=False, session=session)
    baseline = read_episode(list_episodes(rest / "episodes")[0])
    assert "operator" not in json.loads((rest / "summary.json").read_text())
    assert _slowest_before_descent(baseline) < 0.02  # rad/s: the default plan stops there
    assert still > 5 * _slowest_before_descent(baseline)
    done = subprocess.run(
        [sys.executable, "-m", "bilateral.collect", "--out", str(out), "--positions", "1",
         "--per-position", "1", "--val-per-position", "0", "--no-progress"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 2
    assert "flow_through ['approach']" in done.stderr and str(out) in done.stderr
    assert len(list_episodes(out / "episodes")) == 1


def _slowest_before_descent(episode) -> float:
    """The leader's lowest joint speed [rad/s] (joints 0-6) from 0.8 s to 2 s: the end of the
    approach, where the default plan comes to rest."""
    speed = np.linalg.norm(episode.omega[:, 0, :7], axis=1)
    window = (episode.time > 0.8) & (episode.time < 2.0)
    return float(speed[window].min())


def test_a_detour_passes_above_a_decoy_beside_the_object_and_leaves_the_rest_of_the_plan():
    """probability 1: one knot more, the TCP there at the hover height beside the object by the
    drawn offset (within 1-2 grid units), then above the object; every other knot and duration
    is the plan without a detour for the same seed. probability 0 is that plan itself."""
    dyn = ArmDynamics()
    obj = np.array([*grid_to_xy(1.0), 0.025])

    def plan(detour):
        return plan_demonstration(
            dyn,
            obj,
            0.025,
            np.random.default_rng(7),
            DEMO_VARIATION,
            flow_through=("approach",),
            detour=detour,
        )

    straight, off = plan(Detour()), plan(Detour(probability=0.0))
    np.testing.assert_array_equal(straight.knots, off.knots)
    assert straight.detour_m == 0.0
    detoured = plan(Detour(probability=1.0))
    assert 0.03 <= abs(detoured.detour_m) <= 0.06
    assert detoured.knots.shape[0] == straight.knots.shape[0] + 1
    np.testing.assert_array_equal(detoured.knots[2:], straight.knots[1:])
    np.testing.assert_allclose(np.diff(detoured.times)[2:], np.diff(straight.times)[1:])
    assert np.diff(detoured.times)[1] == pytest.approx(Detour().duration_s)
    decoy = dyn.tcp_pose(detoured.knots[1]).translation.copy()  # a view of pin data
    above = dyn.tcp_pose(detoured.knots[2]).translation
    # Waypoint jitter is +-3 mm per axis.
    assert abs(decoy[1] - obj[1] - detoured.detour_m) < 0.004
    assert abs(decoy[0] - obj[0]) < 0.004 and abs(above[1] - obj[1]) < 0.004
    assert abs(decoy[2] - above[2]) < 0.008  # both at the hover height
    # The approach still flows into the descent (moving at the hover point above the object).
    assert np.linalg.norm(detoured(detoured.times[2])[1][:7]) > 0.05
    with pytest.raises(ValueError, match="probability must be in"):
        plan(Detour(probability=1.5))


def test_a_detoured_demonstration_lifts_and_a_dataset_keeps_one_detour_probability(tmp_path):
    """Collected through bilateral control (MuJoCo): the follower's hand really goes beside
    the object first (its lateral TCP position passes the decoy's side) and the object is
    still lifted; appending with another probability is refused (exit 2), nothing written."""
    out = tmp_path / "detour"
    summary = collect(out, [2.0], 1, 0, seed=4, progress=False, session=BilateralSession(),
                      flow_through=("approach",), detour=Detour(probability=1.0))  # fmt: skip
    assert summary["total"]["lifted"] == 1
    assert summary["operator"]["detour_probability"] == [1.0]
    assert summary["operator"]["detoured"] == 1
    episode = read_episode(list_episodes(out / "episodes")[0])
    offset = float(episode.attrs["detour_m"])
    assert 0.03 <= abs(offset) <= 0.06
    dyn = ArmDynamics()
    object_y = episode.object_pose[0, 1]
    lateral = np.array([float(dyn.tcp_pose(q).translation[1]) for q in episode.theta[::50, 1]])
    beside = (lateral - object_y) * np.sign(offset)
    assert beside.max() > 0.7 * abs(offset)  # the follower went most of the way to the decoy
    done = subprocess.run(
        [sys.executable, "-m", "bilateral.collect", "--out", str(out), "--positions", "2",
         "--per-position", "1", "--val-per-position", "0", "--flow-through", "approach",
         "--no-progress"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 2
    assert "detour probability [1.0]" in done.stderr and str(out) in done.stderr
    assert len(list_episodes(out / "episodes")) == 1
