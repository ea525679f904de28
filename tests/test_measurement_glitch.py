"""A glitched encoder reading (one tick, finite, valid-looking) must not move an arm: the
reading is refused, the arm trips and holds the last angle it really had, and the healthy peer
does not follow a phantom. Through the real MuJoCo pair under the 4-channel law."""

import numpy as np
import pytest

from bilateral.operator import JointImpedanceOperator
from bilateral.session import BilateralSession
from bilateral.task import START_POSE
from controllers.hybrid import HybridController
from controllers.params import ControllerParams
from controllers.safety import IMPLAUSIBLE_MEASUREMENT, VELOCITY_LIMIT

LEADER, FOLLOWER = 0, 1


def _run_with_glitch(arm: int, joint: int, offset: float, at_tick: int = 200, ticks: int = 700):
    """The pair at rest, a hand holding the leader still; one reading of ``arm``'s ``joint``
    off by ``offset`` [rad] at ``at_tick``. Returns the session and each arm's largest
    excursion from where it was at the glitch [rad]."""
    session = BilateralSession()
    session.reset(2.0, START_POSE, START_POSE)
    hand = JointImpedanceOperator(lambda t: (START_POSE, np.zeros(8)))
    read = session.arms.read
    excursion = np.zeros(2)
    before = None
    for k in range(ticks):
        if k == at_tick:
            before = session.scene.true_angles().copy()

            def glitched():
                values = read().copy()
                values[arm, joint] += offset
                return values

            session.arms.read = glitched
        elif k == at_tick + 1:
            session.arms.read = read
        session.tick(hand)
        if before is not None:
            moved = np.abs(session.scene.true_angles() - before).max(axis=1)
            excursion = np.maximum(excursion, moved)
    return session, excursion


@pytest.mark.parametrize("arm", [LEADER, FOLLOWER])
@pytest.mark.parametrize("offset", [0.3, 1000.0])
@pytest.mark.parametrize("joint", range(8))
def test_a_one_tick_glitch_moves_no_arm(arm, offset, joint):
    session, excursion = _run_with_glitch(arm, joint, offset, ticks=450)
    assert excursion.max() < 0.01, excursion  # before: 0.31 rad toward the phantom, both arms
    events = session.controller.safety.events
    assert [(e.arm, e.reason, e.joints) for e in events] == [
        (arm, IMPLAUSIBLE_MEASUREMENT, (joint,))
    ]
    held = session.controller._hold[arm]
    assert np.abs(held - START_POSE)[:7].max() < 0.005  # the pose it had, not the glitch


def test_a_fast_but_possible_motion_is_measured_and_trips_on_velocity():
    """0.025 rad a tick (12.5 rad/s) is over the abort limit, not beyond what the servo could
    reach: the angles are taken, the velocity trip fires."""
    ctl = HybridController(ControllerParams.preset("simulation"))
    q = START_POSE[None].copy()
    ctl.reset(q)
    for _ in range(12):
        q[0, 4] += 0.025
        ctl.observe(q)
        ctl.control(q, np.zeros((1, 8)), np.zeros((1, 8)))
    assert ctl.theta[0, 4] == pytest.approx(q[0, 4])
    assert [e.reason for e in ctl.safety.events] == [VELOCITY_LIMIT]


def test_a_reading_is_accepted_again_once_the_arm_could_have_got_there():
    """A run of refused readings: the bound grows with the ticks since the last accepted one,
    so a real arm that moved meanwhile is measured again; a reading 1000 rad off never is."""
    ctl = HybridController(ControllerParams.preset("simulation"))
    q = START_POSE[None].copy()
    ctl.reset(q)
    far = q.copy()
    far[0, 1] += 0.2  # 0.2 rad: 7 ticks at 3 x the abort velocity of 4.817 rad/s
    accepted_at = None
    for k in range(20):
        ctl.observe(far)
        ctl.control(q, np.zeros((1, 8)), np.zeros((1, 8)))
        if accepted_at is None and ctl.theta[0, 1] == far[0, 1]:
            accepted_at = k
    assert accepted_at == 6
    wild = q.copy()
    wild[0, 1] += 1000.0
    for _ in range(500):
        ctl.observe(wild)
    assert ctl.theta[0, 1] == pytest.approx(far[0, 1])


def test_the_held_leader_of_a_real_arm_run_is_guarded_like_every_arm():
    """bilateral-run --backend dynamixel held the leader with a bare PD: a reading of 1e6 rad
    on joint 1 became the full 8.47 Nm on the shoulder. Now the reading is refused and the
    hold's torque stays at what holding the pose needs."""
    from controllers.safety import LEADER_HELD
    from learning.follower_rig import GuardedLeaderHold
    from robot_model import spec
    from robot_model.dynamics import ArmDynamics

    params = ControllerParams.preset("hardware")
    hold = GuardedLeaderHold(START_POSE, params)
    gravity = ArmDynamics().gravity(START_POSE)
    at_rest = hold.torque(START_POSE)
    assert np.abs(at_rest - gravity).max() < 1e-6
    wild = START_POSE.copy()
    wild[1] = 1e6
    for reading in (wild, np.full(8, np.nan), START_POSE):
        tau = hold.torque(reading)
        assert np.all(np.isfinite(tau)) and np.abs(tau - gravity).max() < 0.05, tau
        assert np.all(np.abs(tau) <= spec.TORQUE_CLIP)
    reasons = [e.reason for e in hold.safety.events]
    assert reasons == [LEADER_HELD]  # the hold from the start; later trips only counted
    assert hold.safety.counts[IMPLAUSIBLE_MEASUREMENT] == 1
    hold.trip("servo communication lost", 7, (2,))
    assert "servo communication lost" in hold.safety.reasons[0]
