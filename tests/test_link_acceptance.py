"""The acceptance rule and the age rule of the link (bilateral.acceptance), on every transport:
classic CAN's order and age, the age enforced every tick, clocks of two hosts, who may speak on
the bus, error frames, bus errors, resync after a restart or a long outage."""

import uuid

import can
import numpy as np
import pytest

from bilateral.acceptance import (
    AUTONOMOUS,
    FROM_FUTURE,
    NOT_ALLOWED,
    OLD_EPOCH,
    TELEOPERATION,
    WRONG_SESSION,
    Acceptance,
)
from bilateral.codec import BASE_ID, FOLLOWER, LEADER, POLICY, STALE, FrameCodec, LinkStats, Message
from bilateral.faults import Faults, FaultyLink
from bilateral.link import INCOMPLETE, CanLink, LocalLink
from bilateral.session import BUS_ERROR, STALE_COMMAND, BilateralSession, Watchdog
from bilateral.task import START_POSE

VALUES = np.linspace(-1.0, 1.0, 24)


def _channel() -> str:
    return f"acc-{uuid.uuid4().hex[:8]}"


@pytest.fixture(params=["local", "fd", "classic"])
def link(request):
    made = {
        "local": lambda: LocalLink(),
        "fd": lambda: CanLink("virtual", _channel(), fd=True),
        "classic": lambda: CanLink("virtual", _channel(), fd=False),
    }[request.param]()
    yield made
    made.close()


def test_a_held_back_message_is_refused_and_the_genuine_ones_after_it_accepted(link):
    """On every transport (classic CAN included, whose 5-bit sequence wrapped before): a
    message held back 40 ticks is stale, and every genuine message after it is applied."""
    held = link.stamp(LEADER, 2, VALUES)
    for tick in range(4, 84, 2):
        link.send(LEADER, tick, VALUES)
        assert link.receive(FOLLOWER, tick).tick == tick
    link.transmit(held)  # delivered 80 ms late
    assert link.receive(FOLLOWER, 84) is None
    assert link.stats[FOLLOWER].rejected == {STALE: 1}
    for tick in range(86, 100, 2):
        link.send(LEADER, tick, VALUES)
        assert link.receive(FOLLOWER, tick).tick == tick


def test_a_frame_stamped_in_the_future_is_refused(link):
    """After reset the first frame is not taken on trust: one stamped tick 5000, arriving at
    tick 3, is refused and never applied."""
    link.reset()
    ahead = link.stamp(LEADER, 5000, VALUES)
    link.transmit(ahead)
    assert link.receive(FOLLOWER, 3) is None
    assert link.stats[FOLLOWER].rejected == {FROM_FUTURE: 1}
    link.send(LEADER, 4, VALUES)
    assert link.receive(FOLLOWER, 5).tick == 4  # two ticks of slack are allowed


def test_classic_can_carries_the_send_tick_and_a_200_ms_delay_trips_both_sides():
    """Classic CAN used to count a command's age from its reception, so a constant 200 ms delay
    re-armed and ran on 200 ms-old commands. Now it trips as CAN-FD does, and no applied command
    is older than the limit plus one tick."""
    inner = CanLink("virtual", _channel(), fd=False)
    link = FaultyLink(inner, Faults(delay_ms=200.0))
    watchdog = Watchdog(50, rearm_after=5, max_age_ticks=25)
    session = BilateralSession(link=link, watchdog=watchdog, link_period=2)
    session.reset(2.0, START_POSE, START_POSE)
    for _ in range(300):
        session.tick()
    stale = [e for e in session.link_events if e["event"] == STALE_COMMAND]
    assert {e["side"] for e in stale} == {LEADER, FOLLOWER}
    assert not [e for e in session.link_events if e["event"] == "rearmed"]
    assert session.controller.safety.tripped.all()
    assert inner.stats[FOLLOWER].max_age_ticks == 100  # every accepted frame was 200 ms old
    link.close()


def test_a_late_command_in_a_gap_shorter_than_the_timeout_trips_as_stale():
    """Frames 20 ticks old, then a gap of 8 ticks (shorter than the 10-tick timeout): the
    applied command's age passes 25 inside the gap and the side trips there, at age 26."""
    link = FaultyLink(LocalLink(), Faults(delay_ms=40.0, outages=((0.1, 0.016),)))
    watchdog = Watchdog(10, rearm_after=5, max_age_ticks=25)  # re-armed after the start
    session = BilateralSession(link=link, watchdog=watchdog)
    session.reset(2.0, START_POSE, START_POSE)
    for _ in range(120):
        session.tick()
    stale = [e for e in session.link_events if e["event"] == STALE_COMMAND]
    # Frames sent at ticks 50-57 are lost; the one sent at 49 lands at 69, the next at 78.
    assert [(e["tick"], e["command_age_ticks"]) for e in stale] == [(75, 26), (75, 26)]
    assert all(e["last_frame_tick"] == 69 for e in stale)


def test_two_hosts_clocks_are_aligned_from_the_echoes():
    """Two ends whose tick counters differ by 5000 (two hosts), 3 ticks of one-way delay: the
    offset is measured from the echoes and the age is the true delay, not 5000 ticks."""
    stats = {LEADER: LinkStats(), FOLLOWER: LinkStats()}
    rule = {side: Acceptance(TELEOPERATION[side], shared_clock=False) for side in stats}
    heard: dict[int, tuple[int, int]] = {}
    in_flight: list[tuple[int, int, Message]] = []
    ages = []
    for t in range(200):
        clocks = {LEADER: t + 5000, FOLLOWER: t}  # one real time, two tick counters
        for side in (LEADER, FOLLOWER):
            echo, hold = heard.get(side, (0xFFFFFFFF, 255))
            hold = min(clocks[side] - hold, 255) if side in heard else 255
            msg = Message(side, t, clocks[side], VALUES, echo=echo, hold=hold)
            in_flight.append((t + 3, 1 - side, msg))
        for due, receiver, msg in [m for m in in_flight if m[0] == t]:
            in_flight.remove((due, receiver, msg))
            now = clocks[receiver]
            if rule[receiver].accept(msg, now, stats[receiver]):
                heard[receiver] = (msg.tick, now)
                at = rule[receiver].sent_at(msg)
                if at is not None:
                    ages.append(now - at)
    assert rule[FOLLOWER].offset(LEADER) == pytest.approx(5000.0)
    assert rule[LEADER].offset(FOLLOWER) == pytest.approx(-5000.0)
    assert ages and all(age == pytest.approx(3.0) for age in ages)
    assert not stats[FOLLOWER].rejected and not stats[LEADER].rejected


def test_until_the_clock_is_known_a_two_host_command_is_not_applied():
    link = LocalLink(shared_clock=False)
    session = BilateralSession(link=link, watchdog=Watchdog(10, None, 25))
    session.reset(2.0, START_POSE, START_POSE)
    receiver = session._receivers[FOLLOWER]
    start = receiver.values.copy()
    link.send(LEADER, 0, VALUES)  # no echo yet: its age cannot be known
    receiver.poll(0)
    np.testing.assert_array_equal(receiver.values, start)
    for _ in range(3):  # the exchange gives an offset after one round trip
        session.tick()
    assert receiver.last_rx > 0 and not session.controller.safety.tripped.any()


def test_in_teleoperation_the_follower_takes_commands_from_the_leader_only():
    link = CanLink("virtual", _channel())
    link.send(POLICY, 0, VALUES)  # a left-over bilateral-run on the same bus
    assert link.receive(FOLLOWER, 0) is None
    assert link.stats[FOLLOWER].rejected == {NOT_ALLOWED: 1}
    link.close()
    auto = CanLink("virtual", _channel(), allowed=AUTONOMOUS)
    auto.send(LEADER, 0, VALUES)
    auto.send(POLICY, 0, VALUES)
    assert auto.receive(FOLLOWER, 0).sender == POLICY
    assert auto.stats[FOLLOWER].rejected == {NOT_ALLOWED: 1}
    auto.close()


def test_two_rigs_on_one_bus_do_not_cross_talk():
    channel = _channel()
    ours, theirs = CanLink("virtual", channel, session=1), CanLink("virtual", channel, session=2)
    theirs.send(LEADER, 0, -VALUES)
    ours.send(LEADER, 0, VALUES)
    got = ours.receive(FOLLOWER, 0)
    assert got.session == 1 and got.values[0] == pytest.approx(VALUES[0], abs=1e-3)
    assert ours.stats[FOLLOWER].rejected == {WRONG_SESSION: 1}
    ours.close()
    theirs.close()


def test_error_and_remote_frames_are_refused():
    """socketcan's restart error frame has ID 0x100, a leader part's ID."""
    link = CanLink("virtual", _channel(), fd=False)
    link.send_raw(LEADER, can.Message(arbitration_id=BASE_ID, is_error_frame=True, data=bytes(8)))
    link.send_raw(LEADER, can.Message(arbitration_id=BASE_ID, is_remote_frame=True))
    assert link.receive(FOLLOWER, 0) is None
    assert link.stats[FOLLOWER].rejected == {"error or remote frame": 2}
    link.close()


def test_an_all_zero_classic_frame_fails_its_crc():
    link = CanLink("virtual", _channel(), fd=False)
    link.send_raw(LEADER, BASE_ID, bytes(8), fd=False)
    assert link.receive(FOLLOWER, 0) is None
    assert link.stats[FOLLOWER].rejected == {"bad crc": 1}
    link.close()


def test_parts_of_two_messages_never_make_one_command():
    """Half of one classic message, an error frame, the other half of another message of the
    same 4-bit number: every part is intact, the message CRC-16 refuses the mix."""
    codec = FrameCodec(False)
    a = codec.encode(Message(LEADER, 3, 10, VALUES))
    b = codec.encode(Message(LEADER, 3 + 16, 12, -VALUES))  # the same number mod 16
    link = CanLink("virtual", _channel(), fd=False)
    for arbitration_id, data in a[:5]:
        link.send_raw(LEADER, arbitration_id, data, fd=False)
    link.send_raw(LEADER, can.Message(arbitration_id=BASE_ID, is_error_frame=True, data=bytes(8)))
    for arbitration_id, data in b[5:]:
        link.send_raw(LEADER, arbitration_id, data, fd=False)
    assert link.receive(FOLLOWER, 12) is None
    assert link.stats[FOLLOWER].rejected == {"error or remote frame": 1, "bad message crc": 1}
    link.close()


def test_a_classic_message_left_incomplete_is_counted_when_the_next_one_starts():
    """Half of one message, then the whole next one: the next is applied, the first counted."""
    codec = FrameCodec(False)
    first = codec.encode(Message(LEADER, 3, 10, VALUES))
    second = codec.encode(Message(LEADER, 4, 12, -VALUES))
    link = CanLink("virtual", _channel(), fd=False)
    for arbitration_id, data in [*first[:5], *second]:
        link.send_raw(LEADER, arbitration_id, data, fd=False)
    msg = link.receive(FOLLOWER, 12)
    assert msg is not None and msg.tick == 12
    assert np.allclose(msg.values, -VALUES, atol=1e-3)
    assert link.stats[FOLLOWER].rejected == {INCOMPLETE: 1}
    link.close()


def test_a_bus_error_puts_both_sides_into_the_safe_state_and_is_recorded():
    link = CanLink("virtual", _channel())
    session = BilateralSession(link=link, watchdog=Watchdog(10, rearm_after=5, max_age_ticks=25))
    session.reset(2.0, START_POSE, START_POSE)
    for _ in range(20):
        session.tick()
    assert not session.controller.safety.tripped.any()
    link._bus[FOLLOWER].shutdown()  # the driver fails: every send and receive raises
    for _ in range(20):
        session.tick()  # no exception leaves the tick
    assert session.controller.safety.tripped.all()
    errors = [e for e in session.link_events if e["event"] == BUS_ERROR]
    assert len(errors) == 1 and "closed bus" in errors[0]["error"]
    assert {e.reason for e in session.controller.safety.events} == {BUS_ERROR}
    assert link.stats[FOLLOWER].bus_errors + link.stats[LEADER].bus_errors >= 1


def test_a_restarted_sender_is_adopted_at_once_and_a_straggler_refused():
    channel = _channel()
    receiver = CanLink("virtual", channel)  # its FOLLOWER end receives
    first = CanLink("virtual", channel, epoch=7)
    for tick in range(100):
        first.send(LEADER, tick, VALUES)
        assert receiver.receive(FOLLOWER, tick) is not None
    straggler = first.stamp(LEADER, 100, VALUES)
    first.close()
    restarted = CanLink("virtual", channel, epoch=3)  # ticks start again at 0
    restarted.send(LEADER, 0, -VALUES)
    got = receiver.receive(FOLLOWER, 105)  # the old one silent for 5 ticks: not live
    assert got is not None and got.epoch == 3 and receiver.stats[FOLLOWER].resyncs == 1
    restarted.transmit(straggler)  # the old process's last frame, late
    assert receiver.receive(FOLLOWER, 106) is None
    assert receiver.stats[FOLLOWER].rejected == {OLD_EPOCH: 1}
    # A restart that draws a retired epoch is adopted after 25 frames in order.
    again = CanLink("virtual", channel, epoch=7)
    accepted = []
    for tick in range(30):
        again.send(LEADER, tick, VALUES)
        accepted.append(receiver.receive(FOLLOWER, 112 + tick) is not None)
    assert accepted.index(True) == 24 and all(accepted[24:])
    for end in (receiver, restarted, again):
        end.close()


def test_an_80_s_outage_keeps_the_order_and_the_link_resumes_at_once(link):
    link.send(LEADER, 0, VALUES)
    assert link.receive(FOLLOWER, 0) is not None
    link.send(LEADER, 40_000, VALUES)  # 80 s later, same epoch
    assert link.receive(FOLLOWER, 40_000).tick == 40_000
    assert not link.stats[FOLLOWER].rejected


def test_an_episode_reset_refuses_the_last_episodes_frames(link):
    """Frames of the last episode still in flight after a reset: its late ones are stamped
    ahead of the new episode's clock, and once the new epoch is heard the old one is retired."""
    for tick in range(50):
        link.send(LEADER, tick, VALUES)
        link.receive(FOLLOWER, tick)
    late = [link.stamp(LEADER, tick, VALUES) for tick in (50, 51)]
    link.reset()
    link.transmit(late[0])
    assert link.receive(FOLLOWER, 0) is None
    assert link.stats[FOLLOWER].rejected == {FROM_FUTURE: 1}
    link.send(LEADER, 0, VALUES)
    assert link.receive(FOLLOWER, 0).tick == 0 and link.stats[FOLLOWER].resyncs == 1
    link.transmit(late[1])
    assert link.receive(FOLLOWER, 1) is None
    assert link.stats[FOLLOWER].rejected == {FROM_FUTURE: 1, OLD_EPOCH: 1}


def test_parts_left_over_from_16_messages_ago_do_not_complete_a_new_one():
    """The 4-bit message number repeats every 16 messages: the second half of a message whose
    first half was lost, then 16 messages lost whole, then a message of the same number at
    rest (the same values). Its first half completed the stale one, whose CRC then held, and
    the command carried the old tick (the age rule tripped it)."""
    codec = FrameCodec(False)
    old = codec.encode(Message(LEADER, 3, 10, VALUES))
    new = codec.encode(Message(LEADER, 3 + 16, 42, VALUES))  # 16 messages later, at rest
    link = CanLink("virtual", _channel(), fd=False)
    for arbitration_id, data in old[5:]:
        link.send_raw(LEADER, arbitration_id, data, fd=False)
    assert link.receive(FOLLOWER, 10) is None
    for arbitration_id, data in new:
        link.send_raw(LEADER, arbitration_id, data, fd=False)
    msg = link.receive(FOLLOWER, 42)
    assert msg is not None and msg.tick == 42
    assert link.stats[FOLLOWER].rejected == {INCOMPLETE: 1}
    link.close()


def test_a_host_stall_does_not_corrupt_the_two_host_clock_offset():
    """The leader's host stalls 90 ms: it sends and reads nothing, and its tick counter stops
    (the missed deadlines are skipped), so it is 45 ticks behind ever after. The kept offset
    was that of the smallest round trip of the epoch, and every later age 45 ticks wrong."""
    stats = {LEADER: LinkStats(), FOLLOWER: LinkStats()}
    rule = {side: Acceptance(TELEOPERATION[side], shared_clock=False) for side in stats}
    heard: dict[int, tuple[int, int]] = {}
    in_flight: list[tuple[int, int, Message]] = []
    ages = {}
    stall = range(200, 245)
    for t in range(400):
        lag = 45 if t >= stall.stop else 0
        clocks = {LEADER: t + 5000 - lag, FOLLOWER: t}
        for side in (LEADER, FOLLOWER):
            if side == LEADER and t in stall:
                continue
            echo, hold = heard.get(side, (0xFFFFFFFF, 255))
            hold = min(max(clocks[side] - hold, 0), 255) if side in heard else 255
            msg = Message(side, t, clocks[side], VALUES, echo=echo, hold=hold)
            in_flight.append((t + 3, 1 - side, msg))
        for due, receiver, msg in [m for m in in_flight if m[0] <= t]:
            if receiver == LEADER and t in stall:
                continue  # read when the host comes back
            in_flight.remove((due, receiver, msg))
            now = clocks[receiver]
            if rule[receiver].accept(msg, now, stats[receiver]):
                heard[receiver] = (msg.tick, now)
                at = rule[receiver].sent_at(msg)
                if receiver == FOLLOWER and at is not None:
                    ages[t] = now - at
    assert rule[FOLLOWER].offset(LEADER) == pytest.approx(4955.0)
    late = {t: age for t, age in ages.items() if t >= stall.stop + 20}  # after 40 ms
    assert late and all(age == pytest.approx(3.0) for age in late.values()), late
    assert rule[FOLLOWER]._senders[LEADER].clock_jumps >= 1


def test_a_sender_restarted_on_the_same_epoch_is_adopted_without_a_lockout():
    """A restart that draws the epoch of the run before (the only one before: every start
    was epoch 0) was refused as stale until its ticks passed the last run's: 59.9 s after a
    60 s run. Now: after 25 frames in order; a straggler of the live sender is still refused,
    and so is a replay of old frames while the live sender runs."""
    channel = _channel()
    receiver = CanLink("virtual", channel)
    live = CanLink("virtual", channel, epoch=5)
    for tick in range(300):
        live.send(LEADER, tick, VALUES)
        assert receiver.receive(FOLLOWER, tick) is not None
    replay = [live.stamp(LEADER, tick, -VALUES) for tick in range(100, 140)]
    for k, frame in enumerate(replay):  # old frames in order, the live sender between them
        live.transmit(frame)
        live.send(LEADER, 300 + k, VALUES)
        got = receiver.receive(FOLLOWER, 300 + k)
        assert got is not None and got.tick == 300 + k
    assert receiver.stats[FOLLOWER].rejected == {STALE: 40}
    live.close()
    again = CanLink("virtual", channel, epoch=5)  # a restart: ticks from 0 again
    accepted = []
    for tick in range(30):
        again.send(LEADER, tick, VALUES)
        accepted.append(receiver.receive(FOLLOWER, 400 + tick) is not None)
    assert accepted.index(True) == 24 and all(accepted[24:])
    assert CanLink("virtual", channel)._epoch[LEADER] in range(256)
    for end in (receiver, again):
        end.close()


def test_a_second_rig_on_the_bus_with_default_flags_commands_nothing():
    """Two rigs, both with the default session, on one bus: the second's frames, of another
    epoch, arrive between the live rig's. They were adopted at once, and the follower took
    commands from both (about half the ticks, 41 resyncs in 2 s). Now every one of the second's
    is refused, and the live rig's all pass; when the live rig stops, a restart is adopted."""
    from bilateral.acceptance import CONFLICTING_EPOCH

    channel = _channel()
    receiver, ours, theirs = (CanLink("virtual", channel, epoch=e) for e in (1, 10, 20))
    for tick in range(1000):  # 2 s
        ours.send(LEADER, tick, VALUES)
        theirs.send(LEADER, tick, -VALUES)
        got = receiver.receive(FOLLOWER, tick)
        assert got is not None and got.epoch == 10
        assert np.allclose(got.values, VALUES, atol=1e-3)  # ours, never theirs (-VALUES)
    stats = receiver.stats[FOLLOWER]
    assert stats.rejected == {CONFLICTING_EPOCH: 1000} and stats.resyncs == 0
    ours.close()
    heard = []
    for tick in range(1000, 1010):  # the live rig is gone: the other is heard after 5 ticks
        theirs.send(LEADER, tick, -VALUES)
        heard.append(receiver.receive(FOLLOWER, tick) is not None)
    assert heard == [False] * 4 + [True] * 6 and stats.resyncs == 1
    for end in (receiver, theirs):
        end.close()
