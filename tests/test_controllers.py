"""Controllers as pure code: parameters, filters against scipy, guards, and no NaN ever out."""

import numpy as np
import pytest
from scipy import signal

from controllers.hybrid import FourChannelBilateral, HybridController
from controllers.params import ControllerParams, ParameterError
from controllers.safety import NONFINITE_COMMAND, NONFINITE_MEASUREMENT, VELOCITY_LIMIT
from robot_model import spec
from robot_model.kinematics import READY_POSE

TS = 0.002


def test_reference_defaults():
    p = ControllerParams()
    assert p.J[1] == pytest.approx(0.11299) and p.Kp[2] == 961 and p.g[0] == 15
    np.testing.assert_allclose(p.torque_clip[[0, 1, 7]], [3.28, 8.47, 3.28])


def test_toml_round_trip(tmp_path):
    p = ControllerParams.preset("simulation")
    p.discretisation = "euler"
    path = tmp_path / "gains.toml"
    p.save(path)
    q = ControllerParams.load(path)
    for name, value in p.to_dict().items():
        assert np.all(np.asarray(getattr(q, name)) == np.asarray(value)), name


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("Kp = [1.0, 2.0]", "Kp .* must have 8 values"),
        ("g = [15, 15, 20, 20, -20, 20, 20, 20]", "g .* must be >= 0"),
        ("Kd = [nan, 1, 1, 1, 1, 1, 1, 1]", "Kd .* NaN"),
        ("Ts = -0.002", "Ts must be a positive number"),
        ("discretisation = 'tustin'", "discretisation must be"),
        ("gains = 3", "unknown field"),
        ("Kp = [", "not valid TOML"),
    ],
)
def test_bad_parameter_files_name_the_field(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text + "\n")
    with pytest.raises(ParameterError, match=match) as info:
        ControllerParams.load(path)
    assert str(path) in str(info.value)


def test_missing_parameter_file(tmp_path):
    with pytest.raises(ParameterError, match="no such file"):
        ControllerParams.load(tmp_path / "absent.toml")


def _ss(a, b, c, d):
    return tuple(np.array([[x]], dtype=float) for x in (a, b, c, d))


POSE = READY_POSE.copy()
POSE[spec.GRIPPER] = 0.3  # away from the finger limit, where the soft limit would act


def _drive(method: str, theta: np.ndarray):
    """Run a one-arm controller on the angle sequence ``theta`` (N, 8) with a zero command;
    return its omega, tau^ref (applied), tau^dis, tau^res and tau^model per tick."""
    params = ControllerParams.preset("simulation")
    params.discretisation = method
    params.max_command_step = 10.0
    ctl = HybridController(params)
    ctl.reset(theta[:1])
    zeros = np.zeros((1, 8))
    out = {k: [] for k in ("omega", "tau_ref", "tau_dis", "tau_res", "tau_model")}
    for q in theta:
        ctl.observe(q[None])
        out["omega"].append(ctl.omega[0].copy())
        out["tau_dis"].append(ctl.tau_dis[0].copy())
        out["tau_res"].append(ctl.tau_res[0].copy())
        out["tau_model"].append(ctl.tau_model[0].copy())
        ctl.control(q[None], zeros, zeros)
        out["tau_ref"].append(ctl.tau_ref[0].copy())
    return params, ctl, {k: np.array(v) for k, v in out.items()}


def _lsim(a, b, c, d, u, x0, method):
    disc = signal.cont2discrete(
        tuple(np.array([[v]], float) for v in (a, b, c, d)), TS, method=method
    )
    _, y, _ = signal.dlsim(disc[:4] + (TS,), u, x0=[x0])
    return y[:, 0]


@pytest.mark.parametrize("method", ["zoh", "euler"])
def test_controller_recursions_equal_scipy_discretisation(method):
    """The controller's own pseudo-derivative, DOB and RFOB recursions against scipy's
    discretisation of g s/(s+g), Q(tau^ref + g J omega) - g J omega and Q tau^model."""
    rng = np.random.default_rng(1)
    theta = POSE + np.cumsum(rng.normal(scale=2e-4, size=(400, 8)), axis=0)
    params, ctl, out = _drive(method, theta)
    gravity0 = ctl.dynamics[0].gravity(theta[0])
    for j in range(8):
        g, gj = params.g[j], params.g[j] * params.J[j]
        # g s / (s + g) = g - g^2 / (s + g): A = -g, B = g, C = -g, D = g (state = Q theta)
        omega = _lsim(-g, g, -g, g, theta[:, j], theta[0, j], method)
        np.testing.assert_allclose(out["omega"][:, j], omega, rtol=0, atol=1e-9)
        drive = out["tau_ref"][:, j] + gj * out["omega"][:, j]
        dis = _lsim(-g, g, 1.0, 0.0, drive, gravity0[j], method) - gj * out["omega"][:, j]
        np.testing.assert_allclose(out["tau_dis"][:, j], dis, rtol=0, atol=1e-9)
        model = _lsim(-g, g, 1.0, 0.0, out["tau_model"][:, j], gravity0[j], method)
        np.testing.assert_allclose(out["tau_res"][:, j], dis - model, rtol=0, atol=1e-9)


@pytest.mark.parametrize("method", ["zoh", "euler"])
def test_pseudo_derivative_slope_on_a_ramp(method):
    theta = POSE + 0.5 * TS * np.arange(1000)[:, None] * np.ones(8)
    params, _, out = _drive(method, theta)
    # Forward Euler is exact on sampled ramps; ZOH (which assumes held inputs) overestimates
    # the slope by g Ts / (1 - exp(-g Ts)), about 6 % at g = 60 rad/s.
    g = params.g
    gain = np.ones(8) if method == "euler" else g * TS / (1.0 - np.exp(-g * TS))
    np.testing.assert_allclose(out["omega"][-1], 0.5 * gain, rtol=1e-6)


def _controller(dyn_pair=None):
    ctl = FourChannelBilateral(ControllerParams.preset("simulation"))
    q = np.stack([POSE, POSE])
    ctl.reset(q)
    return ctl, q


def test_at_rest_under_gravity_the_reaction_estimate_is_zero():
    ctl, q = _controller()
    for _ in range(200):
        tau = ctl.step(q)
    np.testing.assert_allclose(ctl.controller.tau_res, 0.0, atol=1e-9)
    # The torque is exactly the model gravity: nothing to correct.
    gravity = ctl.controller.dynamics[0].gravity(POSE)
    np.testing.assert_allclose(tau[0], gravity, atol=1e-9)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nonfinite_measurement_gives_finite_torque_and_safe_state(bad):
    ctl, q = _controller()
    for _ in range(20):
        ctl.step(q)
    corrupted = q.copy()
    corrupted[1, 3] = bad
    for _ in range(50):
        tau = ctl.step(corrupted)
        assert np.all(np.isfinite(tau))
        assert np.all(np.abs(tau) <= ctl.controller.params.torque_clip + 1e-12)
    safety = ctl.controller.safety
    assert safety.tripped[1] and not safety.tripped[0]
    assert safety.events[0].reason == NONFINITE_MEASUREMENT and safety.events[0].joints == (3,)
    # Safe state: a hold at the last good angles, gravity from the model, no force term.
    hold = ctl.controller.dynamics[1].gravity(q[1])
    np.testing.assert_allclose(tau[1], hold, atol=1e-6)


def test_nonfinite_command_never_reaches_the_motors():
    ctl = HybridController(ControllerParams.preset("simulation"))
    q = READY_POSE[None, :]
    ctl.reset(q)
    ctl.observe(q)
    cmd = q.copy()
    cmd[0, 5] = np.nan
    tau = ctl.control(cmd, np.zeros((1, 8)), np.zeros((1, 8)))
    assert np.all(np.isfinite(tau)) and ctl.safety.tripped[0]
    assert ctl.safety.events[0].reason == NONFINITE_COMMAND


def test_velocity_guard_trips_and_rearms():
    ctl, q = _controller()
    limit = ctl.controller.params.velocity_limit
    moving = q.copy()
    for _ in range(10):  # 0.025 rad/tick on joint 4 of the leader: 12.5 rad/s, a fast arm
        moving[0, 4] += 0.025
        ctl.step(moving)
    assert ctl.controller.safety.tripped[0]
    assert ctl.controller.safety.events[0].reason == VELOCITY_LIMIT
    assert ctl.controller.safety.events[0].joints == (4,)
    assert np.abs(ctl.controller.omega[0, 4]) > limit[4]
    ctl.controller.rearm()
    assert not ctl.controller.safety.tripped.any()


def test_torque_is_clipped_at_the_servo_limit():
    """Every command within its bound (a 0.09 rad step, 95 % of the rated speed, 1.9x the clip
    as force), together beyond what the servos give: the torque is clipped, nothing trips."""
    params = ControllerParams.preset("simulation")
    ctl = HybridController(params)
    q = READY_POSE[None, :]
    ctl.reset(q)
    ctl.observe(q)
    joints = [0, 1, 3]
    omega, force = np.zeros((1, 8)), np.zeros((1, 8))
    omega[0, joints] = 0.95 * params.velocity_limit[joints]
    force[0, joints] = -1.9 * spec.TORQUE_CLIP[joints]
    tau = ctl.control(q + 0.09, omega, force)
    np.testing.assert_allclose(np.abs(tau[0, joints]), spec.TORQUE_CLIP[joints])
    assert ctl.safety.counts["torque clipped"] == 1
    assert not ctl.safety.tripped.any()


def test_locked_joint_ignores_its_command():
    ctl = HybridController(ControllerParams.preset("simulation"))
    q = READY_POSE[None, :]
    ctl.reset(q)
    ctl.observe(q)
    cmd_theta = q.copy()
    cmd_tau = np.zeros((1, 8))
    tau_a = ctl.control(cmd_theta, np.zeros((1, 8)), cmd_tau).copy()
    ctl.reset(q)
    ctl.observe(q)
    cmd_theta[0, 2] = 0.7
    cmd_tau[0, 2] = 2.0
    tau_b = ctl.control(cmd_theta, np.zeros((1, 8)), cmd_tau)
    np.testing.assert_array_equal(tau_a, tau_b)


def test_commands_are_kept_inside_soft_limits_and_rate_limited():
    params = ControllerParams.preset("simulation")
    ctl = HybridController(params)
    q = POSE[None, :].copy()
    ctl.reset(q)
    zeros = np.zeros((1, 8))
    ctl.observe(q)
    jump = q.copy()
    jump[0, 0] += 0.5  # one tick: far beyond the bound
    ctl.control(jump, zeros, zeros)
    # Ten ticks of the rated speed (the budget after a reset) plus 2 encoder counts, not the
    # 0.12 rad cap; then one tick's worth per tick.
    tick = params.velocity_limit[0] * params.Ts
    counts = 2 * 2 * np.pi / 4096
    assert ctl.signals[ctl.THETA_CMD, 0, 0] == pytest.approx(q[0, 0] + 10 * tick + counts)
    assert ctl.safety.counts["command step rate-limited"] == 1
    ctl.observe(q)
    ctl.control(jump, zeros, zeros)
    # the 2 counts are allowed once, not again each tick
    assert ctl.signals[ctl.THETA_CMD, 0, 0] == pytest.approx(q[0, 0] + 11 * tick + counts)
    beyond = q.copy()
    beyond[0, 3] = spec.UPPER_LIMIT[3] + 0.3
    for _ in range(200):  # reached at the rated speed: the soft limit is ~1.94 rad away
        ctl.observe(q)
        ctl.control(beyond, zeros, zeros)
    assert ctl.signals[ctl.THETA_CMD, 0, 3] == pytest.approx(
        spec.UPPER_LIMIT[3] - params.soft_limit_margin
    )
    assert ctl.safety.counts["command clamped to soft limits"] == 200
    assert not ctl.safety.tripped.any()  # limiting is not a fault


def test_a_ramp_commanded_faster_than_rated_is_held_at_the_rated_speed():
    """A command ramping at 10 rad/s for 0.5 s: after the 10-tick budget the command moves at
    the rated 4.817 rad/s (it passed 6.35 rad/s when the 2-count allowance came every tick)."""
    params = ControllerParams.preset("simulation")
    ctl = HybridController(params)
    q = POSE[None, :].copy()
    ctl.reset(q)
    zeros = np.zeros((1, 8))
    applied = []
    for k in range(1, 251):
        ctl.observe(q)
        cmd = q.copy()
        cmd[0, 0] += 10.0 * params.Ts * k
        ctl.control(cmd, zeros, zeros)
        applied.append(ctl.signals[ctl.THETA_CMD, 0, 0])
    speed = (applied[-1] - applied[49]) / (200 * params.Ts)
    assert speed == pytest.approx(params.velocity_limit[0], rel=1e-9)
    assert not ctl.safety.tripped.any()


def test_emergency_stop_holds_both_arms():
    ctl, q = _controller()
    for _ in range(5):
        ctl.step(q)
    ctl.controller.safety.emergency_stop(5)
    moved = q.copy()
    moved[:, 0] += 0.02  # within a tick's reach of the servo (a larger jump is refused)
    tau = ctl.step(moved)
    assert ctl.controller.safety.tripped.all()
    assert {e.reason for e in ctl.controller.safety.events} == {"emergency stop"}
    # Damped hold back to the stop pose: the torque opposes the displacement, no force term.
    assert np.all(tau[:, 0] < ctl.controller.dynamics[0].gravity(q[0])[0])
