"""4-channel bilateral control in MuJoCo: tracking, action = reaction, observers, lock, stability.

Every figure here is measured on the simulated pair with the ``simulation`` gain preset (see
controllers.params.SIMULATION_GAINS for why the reference gains are not enough against the
simulated servos' Coulomb friction).
"""

import numpy as np
import pytest

from bilateral.operator import JointImpedanceOperator
from bilateral.session import BilateralSession
from controllers.hybrid import HybridController
from controllers.params import ControllerParams
from robot_model import spec
from robot_model.kinematics import READY_POSE
from sim.scene import Scene, SceneConfig

CONTROLLED = [j for j in range(spec.N_JOINTS) if j != spec.LOCKED_JOINT]
START = READY_POSE.copy()
START[spec.GRIPPER] = 0.5
# Per-joint amplitude [rad]; frequencies chosen so each joint peaks at 0.5 rad/s.
AMPLITUDE = np.array([0.3, 0.25, 0.0, 0.3, 0.4, 0.3, 0.4, 0.3])
OMEGA = np.divide(0.5, AMPLITUDE, out=np.zeros(8), where=AMPLITUDE > 0)
MOTION_S, REST_S = 5.0, 2.0


def free_motion_reference(t: float):
    """Sinusoids of 0.5 rad/s peak speed, faded in over 1 s, frozen at 5 s."""
    t = min(t, MOTION_S)
    fade = min(1.0, t)
    theta = START + AMPLITUDE * np.sin(OMEGA * t) * fade
    omega = AMPLITUDE * OMEGA * np.cos(OMEGA * t) * fade if t < MOTION_S else np.zeros(8)
    return theta, omega


@pytest.fixture(scope="module")
def free_motion():
    """One 7 s free-motion run (5 s moving, 2 s at rest), recorded at 500 Hz."""
    session = BilateralSession()
    session.reset(2.0, START, START)
    operator = JointImpedanceOperator(free_motion_reference)
    n = int((MOTION_S + REST_S) / 0.002)
    rec = {k: np.empty((n, 2, 8)) for k in ("q", "tau_res", "tau")}
    for k in range(n):
        session.tick(operator)
        rec["q"][k] = session.scene.true_angles()
        rec["tau_res"][k] = session.controller.tau_res
        rec["tau"][k] = session.tau
    rec["session"] = session
    return rec


def test_free_motion_tracking(free_motion):
    q = free_motion["q"]
    moving = slice(0, int(MOTION_S / 0.002))
    rest = slice(int((MOTION_S + 1.0) / 0.002), None)  # 1 s after the hand stops
    err = q[:, 0] - q[:, 1]
    rms_moving = np.sqrt((err[moving] ** 2).mean(axis=0))
    rms_rest = np.sqrt((err[rest] ** 2).mean(axis=0))
    # The motion really happened: the leader moved at up to ~0.5 rad/s on the driven joints
    # (speed over 20 ms windows, which ignores the servo-level vibration of the true velocity).
    speed = np.abs(q[10:, 0] - q[:-10, 0]) / 0.02
    peak = speed[: int(MOTION_S / 0.002)].max(axis=0)
    # The gripper (0.8 Nm Coulomb friction on a 0.007 kg m^2 joint) moves by brief stick-slip.
    assert np.all(peak[CONTROLLED] > 0.35) and np.all(peak[:7][CONTROLLED[:-1]] < 0.8), peak
    assert np.all(rms_moving[CONTROLLED] <= 0.02), rms_moving
    assert np.all(rms_rest[CONTROLLED] <= 0.002), rms_rest


def test_reaction_estimate_is_small_in_free_motion(free_motion):
    # No contact on the follower: tau_f^res is model error and quantisation noise only.
    # Bound reached: |tau^res| <= 1 Nm at every instant, RMS <= 0.15 Nm on every joint.
    res = free_motion["tau_res"][500:, 1]
    assert np.abs(res).max() <= 1.0, np.abs(res).max(axis=0)
    assert np.sqrt((res**2).mean(axis=0)).max() <= 0.15


def test_locked_joint_stays_at_zero(free_motion):
    assert np.abs(free_motion["q"][:, :, spec.LOCKED_JOINT]).max() <= 1e-3


def test_no_safety_trips_in_normal_operation(free_motion):
    assert free_motion["session"].controller.safety.events == []


FAST_AMPLITUDE = np.array([0.6, 0.3, 0.0, 0.5, 0.6, 0.5, 0.6, 0.0])
FAST_OMEGA = np.divide(2.0, FAST_AMPLITUDE, out=np.zeros(8), where=FAST_AMPLITUDE > 0)


def _fast_reference(t):
    """2 rad/s peak on the arm joints: fast enough for Coriolis and inertia to matter."""
    fade = min(1.0, t)
    theta = START + FAST_AMPLITUDE * np.sin(FAST_OMEGA * t) * fade
    return theta, FAST_AMPLITUDE * FAST_OMEGA * np.cos(FAST_OMEGA * t) * fade


def _rfob_free_motion_rms(**flags) -> float:
    """RMS of the follower's tau^res [Nm] in fast free motion (the true external torque is 0)."""
    params = ControllerParams.preset("simulation")
    for key, value in flags.items():
        setattr(params, key, value)
    session = BilateralSession(params=params)
    session.reset(2.0, START, START)
    operator = JointImpedanceOperator(_fast_reference)
    res = []
    for _ in range(2500):
        session.tick(operator)
        res.append(session.controller.tau_res[1].copy())
    return float(np.sqrt((np.array(res[500:]) ** 2).mean()))


def test_which_model_terms_improve_the_reaction_estimate():
    """Gravity and friction are indispensable; Coriolis and the inertia the nominal J misses
    each make tau^res better in fast motion, so the defaults subtract all four."""
    full = _rfob_free_motion_rms()
    no_inertia = _rfob_free_motion_rms(rfob_inertia=False)
    no_coriolis = _rfob_free_motion_rms(rfob_coriolis=False)
    rigid_static = _rfob_free_motion_rms(rfob_coriolis=False, rfob_inertia=False)
    no_friction = _rfob_free_motion_rms(rfob_friction=False)
    no_gravity = _rfob_free_motion_rms(rfob_gravity=False)
    assert full < 0.8 * no_inertia < 0.8 * rigid_static
    assert full < no_coriolis
    assert full < 0.7 * no_friction and full < 0.5 * no_gravity
    defaults = ControllerParams.preset("simulation")
    assert defaults.rfob_coriolis and defaults.rfob_inertia


def _follower_alone(params, external, seconds=2.0):
    """The follower under hybrid control with a fixed command; the leader held by gravity."""
    scene = Scene()
    scene.reset(2.0, START, START)
    controller = HybridController(params, n_arms=1)
    controller.reset(scene.measured_angles()[1:])
    gravity_hold = HybridController(params, n_arms=1)
    target = scene.measured_angles()[1:].copy()
    zeros = np.zeros((1, 8))
    torque = np.zeros((2, 8))
    out = []
    for k in range(int(seconds / 0.002)):
        q = scene.measured_angles()
        controller.observe(q[1:])
        torque[1] = controller.control(target, zeros, zeros)[0]
        torque[0] = gravity_hold.dynamics[0].gravity(q[0])
        scene.step(torque, follower_external=external(k * 0.002))
        out.append((scene.true_angles()[1].copy(), controller.tau_res[0].copy()))
    return out, target[0]


@pytest.mark.parametrize(("joint", "torque"), [(0, 1.5), (1, 3.0), (3, -1.5), (5, 1.0)])
def test_rfob_estimates_a_known_external_torque(joint, torque):
    external = np.zeros(8)
    external[joint] = torque
    out, _ = _follower_alone(ControllerParams.preset("simulation"), lambda t: external * (t > 0.2))
    estimate = np.mean([res[joint] for _, res in out[-250:]])  # last 0.5 s
    # tau^res is the reaction: minus the applied external torque.
    assert estimate == pytest.approx(-torque, rel=0.10)


def test_dob_removes_a_constant_load_under_position_control():
    params = ControllerParams.preset("simulation")
    params.Kf = np.zeros(8)  # pure position control
    external = np.array([1.0, 2.5, 0.0, -1.0, 0.5, 0.5, 0.5, 0.3])
    load_on = 0.5
    out, target = _follower_alone(params, lambda t: external * (t > load_on), seconds=3.0)
    err = np.array([q for q, _ in out]) - target
    settled = err[int((load_on + 0.5) / 0.002) :]  # from 0.5 s after the load
    # The offset a PD law without the DOB would keep: load / position stiffness (J/2) Kp.
    pd_offset = np.abs(external) / (0.5 * params.J * params.Kp)
    assert np.all(pd_offset[CONTROLLED] > 10 * spec.ENCODER_RESOLUTION)
    # With the DOB: no steady-state error (mean within one encoder count); what remains is a
    # small stick-slip cycle against the servos' Coulomb friction.
    steady = np.abs(settled.mean(axis=0))
    assert np.all(steady[CONTROLLED] <= spec.ENCODER_RESOLUTION), steady
    assert np.abs(settled[:, CONTROLLED]).max() <= 0.01
    # The load was really felt: a transient error well above the encoder resolution.
    assert np.abs(err[:, 1]).max() > 3 * spec.ENCODER_RESOLUTION


def test_action_and_reaction_against_a_rigid_obstacle():
    obstacle = ((0.25, 0.0, 0.10), (0.06, 0.06, 0.025))  # block under the follower's hand
    session = BilateralSession(Scene(SceneConfig(obstacle=obstacle)))
    session.reset(2.0, START, START)
    push = session.dynamics[0].tcp_jacobian(START).T @ np.array([0, 0, -8.0, 0, 0, 0])
    hold = JointImpedanceOperator(
        lambda t: (START, np.zeros(8)),
        stiffness=np.array([3.0, 0, 0, 0, 1.0, 0, 1.0, 1.0]),
        damping=np.array([0.3, 0.5, 0, 0.3, 0.1, 0.1, 0.1, 0.1]),
    )

    class PushDown:  # the hand presses the leader's TCP down with 8 N, ramped over 0.5 s
        def torque(self, t, q, v):
            return hold.torque(t, q, v) + push * min(1.0, t / 0.5)

    sums, res_f, op, contact = [], [], [], []
    for k in range(2000):
        session.tick(PushDown())
        if k >= 1500:  # steady contact, last second
            r = session.controller.tau_res
            sums.append(r[0] + r[1])
            res_f.append(r[1].copy())
            op.append(session.operator_torque.copy())
            contact.append(session.scene.contact_joint_torque()[1])
    sums, res_f = np.mean(sums, axis=0), np.mean(res_f, axis=0)
    op, contact = np.mean(op, axis=0), np.mean(contact, axis=0)
    loaded = [j for j in CONTROLLED if abs(contact[j]) > 0.5]
    assert loaded == [1, 3]  # the pitch joints carry the push
    assert np.all(np.abs(sums[loaded]) <= 0.10 * np.abs(res_f[loaded])), (sums, res_f)
    assert np.all(np.abs(op[loaded] + contact[loaded]) <= 0.15 * np.abs(contact[loaded]))
    assert session.scene.tcp_position(1)[2] < 0.145  # the follower is on the block


def test_sixty_seconds_of_random_pushes_stay_bounded():
    session = BilateralSession()
    session.reset(2.0, START, START)
    rng = np.random.default_rng(3)
    # Pushes in free space: the pitch joints move less so the hand never reaches the table.
    span = np.array([0.4, 0.2, 0.0, 0.2, 0.4, 0.2, 0.4, 0.0])
    low, high = START - span, START + span
    low[spec.GRIPPER], high[spec.GRIPPER] = 0.1, 1.0
    targets = rng.uniform(low, high, size=(31, 8))

    def reference(t):
        k = int(t // 2.0)  # a new target every 2 s, smoothly blended
        u = (t % 2.0) / 2.0
        blend = u * u * (3 - 2 * u)
        prev = START if k == 0 else targets[k - 1]
        return prev + (targets[k] - prev) * blend, np.zeros(8)

    operator = JointImpedanceOperator(reference)
    clip = session.params.torque_clip
    worst_err, worst_tau, q2, touched = 0.0, 0.0, 0.0, 0.0
    for _ in range(30000):
        tau = session.tick(operator)
        q = session.scene.true_angles()
        assert np.all(np.isfinite(tau)) and np.all(np.isfinite(q))
        worst_tau = max(worst_tau, float(np.max(np.abs(tau) / clip)))
        worst_err = max(worst_err, float(np.abs(q[0] - q[1])[CONTROLLED].max()))
        q2 = max(q2, float(np.abs(q[:, spec.LOCKED_JOINT]).max()))
        touched = max(touched, float(np.abs(session.scene.contact_joint_torque()).max()))
    assert touched == 0.0  # free space: the follower's hand touched nothing
    assert worst_tau <= 1.0 + 1e-12
    assert worst_err <= 0.05, worst_err
    assert q2 <= 1e-3
    assert session.controller.safety.events == []
