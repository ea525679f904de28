"""Link ordering and freshness, re-arm semantics, episode boundaries, safe-state coupling and the
codec's refusals (issue: link, safety and storage holes). Real links: in process and
python-can's ``virtual`` bus; real MuJoCo sessions."""

import uuid

import numpy as np
import pytest

from bilateral.codec import FLAG_SAFE, SCALE, FrameCodec, NonFiniteMessage
from bilateral.faults import Faults, FaultyLink
from bilateral.link import FOLLOWER, LEADER, POLICY, STALE, CanLink, LocalLink
from bilateral.operator import JointImpedanceOperator
from bilateral.session import LINK_TIMEOUT, STALE_COMMAND, BilateralSession, Watchdog
from bilateral.task import START_POSE
from controllers.params import ControllerParams
from controllers.safety import EMERGENCY_STOP, VELOCITY_LIMIT
from robot_model import spec


def _inner(kind):
    return LocalLink() if kind == "local" else CanLink("virtual", f"t-{uuid.uuid4().hex[:8]}")


@pytest.mark.parametrize("kind", ["local", "can"])
def test_jitter_reorders_but_no_older_frame_is_ever_applied(kind):
    inner = _inner(kind)
    link = FaultyLink(inner, Faults(delay_ms=6.0, jitter_ms=5.0, seed=3))
    accepted = []
    for tick in range(600):  # each message carries its send tick as theta_0
        values = np.zeros(24)
        values[0] = tick * 1e-3
        link.send(LEADER, tick, values)
        msg = link.receive(FOLLOWER, tick)
        if msg is not None:
            accepted.append(msg.tick)
            assert msg.values[0] == pytest.approx(msg.tick * 1e-3, abs=1e-4)
    stats = link.stats[FOLLOWER]
    assert np.all(np.diff(accepted) > 0)  # strictly newer, every time
    assert stats.rejected[STALE] > 20  # the jitter did reorder them, and they were refused
    ages = stats.as_dict()["age_ticks"]
    assert 1 <= ages["max"] <= 6 and 1.0 <= ages["mean"] <= 4.5  # 6 +- 5 ms: 0.5-5.5 ticks
    link.close()


def test_a_late_but_arriving_command_trips_the_stale_command_guard():
    """The age is enforced at every tick: with every frame 40 ticks old on arrival, the held
    start command trips both sides the first tick it is older than 25, before a frame lands."""
    link = FaultyLink(LocalLink(), Faults(delay_ms=80.0))  # 40 ticks old on arrival
    session = BilateralSession(link=link, watchdog=Watchdog(100, None, max_age_ticks=25))
    session.reset(2.0, START_POSE, START_POSE)
    for _ in range(60):
        session.tick()
    events = [e for e in session.link_events if e["event"] == STALE_COMMAND]
    assert {e["side"] for e in events} == {LEADER, FOLLOWER}
    assert all(e["command_age_ticks"] == 26 and e["tick"] == 26 for e in events)
    assert session.controller.safety.tripped.all()
    assert session.link_report()["applied_command_age_ticks"]["1"] >= 40


def _outage_session(rearm_after=25):
    link = FaultyLink(LocalLink(), Faults(outages=((0.2, 0.1),)))
    session = BilateralSession(link=link, watchdog=Watchdog(10, rearm_after=rearm_after))
    session.reset(2.0, START_POSE, START_POSE)
    return session


@pytest.mark.parametrize("reason", [EMERGENCY_STOP, VELOCITY_LIMIT])
def test_unattended_rearm_clears_link_trips_only(reason):
    session = _outage_session()
    for k in range(400):
        if k == 50:  # a trip a person must clear, before the outage at 0.2-0.3 s
            session.controller.safety.trip(FOLLOWER, reason, k)
        session.tick()
    safety = session.controller.safety
    assert safety.tripped[FOLLOWER] and safety.reasons[FOLLOWER] == {reason, LINK_TIMEOUT}
    assert not safety.tripped[LEADER]  # the leader tripped for the link only: re-armed
    refused = [e for e in session.link_events if e["event"] == "rearm refused"]
    assert refused and refused[0]["side"] == FOLLOWER and reason in refused[0]["reasons"]
    session.rearm()  # the explicit re-arm clears everything
    assert not safety.tripped.any() and not any(safety.reasons)


def _rearm_run(ramp_s: float):
    params = ControllerParams.preset("simulation")
    params.rearm_ramp_s = ramp_s
    session = BilateralSession(params=params)
    session.reset(2.0, START_POSE, START_POSE)
    target = START_POSE.copy()
    target[:2] += (0.15, 0.1)
    operator = JointImpedanceOperator(lambda t: (target if t > 0.1 else START_POSE, np.zeros(8)))
    push = np.zeros(8)
    push[1] = 1.0
    taus, gap = [], None
    for k in range(2000):
        if k == 50:
            session.controller.safety.trip(FOLLOWER, EMERGENCY_STOP, k)
        if k == 1000:
            gap = np.abs(np.diff(session.scene.true_angles()[:, :2], axis=0)).max()
            session.rearm(FOLLOWER)
        taus.append(session.tick(operator, follower_external=push if k < 1000 else None)[1].copy())
    q = session.scene.true_angles()
    return np.array(taus), gap, np.abs(q[0, :7] - q[1, :7]).max(), session


def test_rearm_is_bumpless():
    taus, gap, final_gap, session = _rearm_run(0.5)
    assert gap > 0.03  # the leader moved away while the follower was held
    step = np.abs(taus[1000] - taus[999]).max()
    assert step < 0.05  # Nm: the first re-armed tick is the hold's torque plus 1/250 of the law
    assert np.abs(np.diff(taus[1000:1250], axis=0)).max() < 0.6
    assert final_gap < 0.005 and len(session.controller.safety.events) == 1
    jump, *_ = _rearm_run(0.002)  # one-tick ramp: what re-arm did before
    assert np.abs(jump[1000] - jump[999]).max() > 20 * step


@pytest.mark.parametrize("over_link", [False, True])
def test_a_tripped_side_does_not_command_force_to_the_other(over_link):
    session = BilateralSession(link=LocalLink() if over_link else None)
    session.reset(2.0, START_POSE, START_POSE)
    push_leader = np.zeros(8)
    push_leader[0] = 0.3  # the operator keeps pushing the leader

    class Pushing:
        def torque(self, t, theta, omega):
            return push_leader

    push_follower = np.zeros(8)
    push_follower[1] = 1.0  # and something pushes the tripped follower
    for k in range(1000):
        if k == 50:
            session.controller.safety.trip(FOLLOWER, EMERGENCY_STOP, k)
        session.tick(Pushing(), follower_external=push_follower if k >= 50 else None)
        if k > 60:
            sig = session.controller.signals
            assert not sig[session.controller.TAU_CMD, LEADER].any()
            assert not sig[session.controller.OMEGA_CMD, LEADER].any()
    ctl = session.controller
    assert ctl.tau_res[FOLLOWER, 1] < -0.8  # the follower does feel its push...
    q, v = session.scene.true_angles(), session.scene.true_velocities()
    assert abs(q[LEADER, 1] - q[FOLLOWER, 1]) < 0.002  # ...and the leader is not driven by it
    assert np.abs(v[LEADER]).max() < 0.01  # it rests against the held pose (a stiff spring)
    assert ctl.safety.tripped.tolist() == [False, True]


def test_reset_drops_frames_in_flight():
    link = FaultyLink(LocalLink(), Faults(delay_ms=10.0))
    for tick in range(990, 1000):
        link.send(LEADER, tick, np.ones(24))
    link.reset()  # a new episode: its ticks start at 0 again
    assert all(link.receive(FOLLOWER, tick) is None for tick in range(0, 1200))
    can = CanLink("virtual", f"t-{uuid.uuid4().hex[:8]}")
    can.send(LEADER, 5, np.ones(24))
    can.reset()
    assert can.receive(FOLLOWER, 6) is None
    can.send(LEADER, 0, np.ones(24))  # after the reset: accepted though its tick is older
    assert can.receive(FOLLOWER, 1) is not None
    can.close()


def test_no_frame_of_one_episode_reaches_the_next_session_episode():
    link = FaultyLink(LocalLink(), Faults(delay_ms=10.0))
    session = BilateralSession(link=link)
    session.reset(2.0, START_POSE, START_POSE)
    for _ in range(1000):  # the episode ends with 5 ticks of frames still in flight
        session.tick()
    before = {side: (s.received, sum(s.rejected.values())) for side, s in link.stats.items()}
    session.reset(0.0, START_POSE, START_POSE)
    for _ in range(1100):  # past the ticks at which the old episode's frames were due
        session.tick()
    for side, stats in link.stats.items():
        assert sum(stats.rejected.values()) == before[side][1]  # nothing old arrived
        assert stats.received - before[side][0] == 1100 - 5  # every frame of this episode
    assert session.controller.safety.events == []


def test_non_finite_values_are_refused_not_quantised():
    codec = FrameCodec(True)
    from bilateral.codec import Message

    bad = np.zeros(24)
    bad[3] = np.nan
    with pytest.raises(NonFiniteMessage, match=r"\[3\]"):
        codec.encode(Message(LEADER, 1, 0, bad))
    for link in (LocalLink(), CanLink("virtual", f"t-{uuid.uuid4().hex[:8]}")):
        with pytest.raises(NonFiniteMessage):
            link.send(LEADER, 0, bad)
        assert link.receive(FOLLOWER, 0) is None and link.stats[FOLLOWER].sent == 0
        link.close()


def test_safe_flag_crosses_can_fd():
    link = CanLink("virtual", f"t-{uuid.uuid4().hex[:8]}")
    link.send(LEADER, 0, np.ones(24), FLAG_SAFE)
    msg = link.receive(FOLLOWER, 0)
    assert msg.flags == FLAG_SAFE
    link.close()


def test_classic_reassembly_never_mixes_two_senders():
    """Parts are reassembled per sender (here both may command the follower, to see it)."""
    both = {LEADER: frozenset({FOLLOWER}), FOLLOWER: frozenset({LEADER, POLICY})}
    link = CanLink("virtual", f"t-{uuid.uuid4().hex[:8]}", fd=False, allowed=both)
    codec = FrameCodec(False)
    from bilateral.codec import Message

    a, b = np.full(24, 0.5), np.full(24, -0.25)
    leader = codec.encode(Message(LEADER, 1, 0, a))
    policy = codec.encode(Message(POLICY, 1, 0, b))  # same sequence number, same receiver
    got = []
    # Interleaved on the bus: the first 10 frames are 10 distinct parts of one message number.
    for arbitration_id, data in leader[:4] + policy[4:] + policy[:4] + leader[4:]:
        link.send_raw(LEADER, arbitration_id, data, fd=False)
        if (msg := link.receive(FOLLOWER, 0)) is not None:
            got.append((msg.sender, msg.values))
    assert [sender for sender, _ in got] == [POLICY, LEADER]
    for (_, values), sent in zip(got, (b, a), strict=True):
        assert np.array_equal(values, np.round(sent / SCALE) * SCALE)  # never a mix
    link.close()


def test_velocity_abort_limits_come_from_the_servos_rated_speed():
    limit = ControllerParams().velocity_limit
    joints = [j for j in range(7) if j != spec.LOCKED_JOINT]
    assert np.allclose(limit[joints], spec.VELOCITY_LIMIT)
    assert limit[spec.LOCKED_JOINT] <= spec.VELOCITY_LIMIT
    assert limit[spec.GRIPPER] <= 10.0


def test_soak_tool_reports_the_run(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    out = tmp_path / "soak.json"
    tool = Path(__file__).resolve().parents[1] / "tools" / "soak.py"
    args = [sys.executable, str(tool), "--minutes", "0.01", "--no-progress", "--json", str(out)]
    result = subprocess.run(args, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    report = json.loads(out.read_text())
    assert report["episodes"] == 1 and report["nan_values"] == 0
    assert report["success_rate"] == 1.0 and report["max_torque_over_clip"] <= 1.0
    assert report["link_trip_events"][LINK_TIMEOUT] == 2  # the outage, on both sides
    assert report["messages_rejected"][STALE] > 0  # the jitter reordered messages
    again = subprocess.run(args, capture_output=True, text=True)
    assert again.returncode == 2 and "exists" in again.stderr  # never overwritten
