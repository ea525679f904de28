"""The leader-follower link: codec, fuzzing, CAN teleoperation, faults, watchdog."""

import subprocess
import sys
import uuid

import numpy as np
import pytest

from bilateral.codec import SCALE, FrameCodec, LinkStats, bus_load
from bilateral.collect import run_demonstration
from bilateral.faults import Faults, FaultyLink
from bilateral.link import FOLLOWER, LEADER, STALE, CanLink, LocalLink
from bilateral.link_cli import make_link
from bilateral.recorder import EpisodeRecorder
from bilateral.session import LINK_TIMEOUT, BilateralSession, Watchdog
from sim import GRID_POSITIONS


def _values(rng):
    return np.concatenate(
        [rng.uniform(-3.2, 3.2, 8), rng.uniform(-30, 30, 8), rng.uniform(-30, 30, 8)]
    )


@pytest.mark.parametrize("fd", [True, False])
def test_codec_round_trip_is_bit_exact(fd):
    rng = np.random.default_rng(0)
    link = CanLink("virtual", f"codec-{uuid.uuid4().hex}", fd=fd)
    try:
        for tick in range(50):
            values = _values(rng)
            link.send(LEADER, tick, values)
            msg = link.receive(FOLLOWER, tick)
            expected = FrameCodec.quantise(values).astype(float) * SCALE
            np.testing.assert_array_equal(msg.values, expected)  # exact at the encoded precision
            assert np.abs(msg.values - values).max() <= 0.5 * SCALE.max() + 1e-12
            assert msg.sender == LEADER
    finally:
        link.close()
    assert link.stats[FOLLOWER].received == 50 and not link.stats[FOLLOWER].rejected


@pytest.mark.parametrize("fd", [True, False])
def test_fuzzed_frames_are_rejected_and_counted(fd):
    rng = np.random.default_rng(1)
    link = CanLink("virtual", f"fuzz-{uuid.uuid4().hex}", fd=fd)
    codec = FrameCodec(fd)
    try:
        good = _values(rng)
        link.send(LEADER, 0, good)
        first = link.receive(FOLLOWER, 0)
        size = 64 if fd else 8
        n_random = 0
        for _ in range(200):  # random bytes on valid and invalid IDs
            link.send_raw(
                LEADER,
                int(rng.integers(0, 0x7FF)),
                bytes(rng.integers(0, 256, size, dtype=np.uint8)),
                fd,
            )
            n_random += 1
        assert link.receive(FOLLOWER, 1) is None
        # A frame with a flipped bit after the check was computed.
        from bilateral.codec import Message

        frames = codec.encode(Message(LEADER, 9, 1, _values(rng)))
        for arbitration_id, data in frames:
            corrupt = bytearray(data)
            corrupt[3] ^= 0x10
            link.send_raw(LEADER, arbitration_id, bytes(corrupt), fd)
        # A replay of the accepted message's tick (0) in its epoch: stale.
        replayed = Message(LEADER, 1, 0, _values(rng), epoch=link._epoch[LEADER])
        for arbitration_id, data in codec.encode(replayed):
            link.send_raw(LEADER, arbitration_id, data, fd)
        # A follower frame arriving at the follower (a sender it does not take commands from).
        for arbitration_id, data in codec.encode(Message(FOLLOWER, 7, 1, _values(rng))):
            link.send_raw(LEADER, arbitration_id, data, fd)
        assert link.receive(FOLLOWER, 2) is None  # nothing was applied
        stats = link.stats[FOLLOWER]
        assert sum(stats.rejected.values()) >= n_random // (1 if fd else 10)
        assert stats.rejected.get("bad crc", 0) >= 1
        assert stats.rejected.get(STALE, 0) >= 1
        assert stats.rejected.get("sender not allowed", 0) >= 1
        assert stats.received == 1
        np.testing.assert_array_equal(first.values, FrameCodec.quantise(good).astype(float) * SCALE)
        # The link still works afterwards.
        link.send(LEADER, 3, good)
        assert link.receive(FOLLOWER, 3) is not None
    finally:
        link.close()


def _demos(link_factory, positions, seeds, period=1):
    out, rec = [], EpisodeRecorder(20 * 500)
    for p, seed in zip(positions, seeds, strict=True):
        link = link_factory()
        session = BilateralSession(link=link, link_period=period)
        out.append((run_demonstration(session, None, rec, p, seed).metrics, session))
        if link is not None:
            link.close()
    return out


def test_teleoperation_over_virtual_can_matches_in_process():
    positions, seeds = [0.0, 2.0, 4.5], [21, 22, 23]
    local = _demos(lambda: None, positions, seeds)
    can_fd = _demos(lambda: make_link("can"), positions, seeds)
    classic = _demos(lambda: make_link("can", fd=False), positions, seeds, period=2)
    for other in (can_fd, classic):
        assert [m["success_lifted"] for m, _ in other] == [m["success_lifted"] for m, _ in local]
        for (a, _), (b, _) in zip(local, other, strict=True):
            assert b["rms_position_error_rad"] == pytest.approx(
                a["rms_position_error_rad"], rel=0.10
            )
    assert all(m["success_lifted"] for m, _ in local)
    assert all(s.controller.safety.events == [] for _, s in can_fd + classic)


def test_ten_ms_delay_and_five_percent_loss_stay_stable_and_succeed():
    faults = Faults(delay_ms=10.0, loss=0.05, seed=4)
    results = _demos(
        lambda: FaultyLink(LocalLink(), faults), list(GRID_POSITIONS), list(range(300, 311))
    )
    lifted = [m["success_lifted"] for m, _ in results]
    assert np.mean(lifted) >= 0.95, lifted
    for metrics, session in results:
        assert metrics["rms_position_error_rad"] < 0.02
        assert session.controller.safety.events == []  # no watchdog trips, no velocity aborts
        stats = session.link.stats[FOLLOWER]
        assert 0.03 < stats.dropped / (stats.sent + stats.dropped) < 0.07


def test_outage_puts_the_follower_in_its_safe_state_within_22_ms():
    faults = Faults(outages=((1.0, 0.3),))
    session = BilateralSession(link=FaultyLink(LocalLink(), faults), watchdog=Watchdog(10))
    from bilateral.operator import JointImpedanceOperator
    from bilateral.task import START_POSE

    session.reset(2.0, START_POSE, START_POSE)
    hold = JointImpedanceOperator(lambda t: (START_POSE, np.zeros(8)))
    clip = session.params.torque_clip
    safe_at, worst = None, 0.0
    for k in range(1000):
        tau = session.tick(hold)
        worst = max(worst, float(np.max(np.abs(session.scene.applied_torque()) / clip)))
        assert np.all(np.abs(tau) <= clip + 1e-12)
        if safe_at is None and session.controller.safety.tripped[FOLLOWER]:
            safe_at = k
    last_good = 499  # frames sent at ticks >= 500 (t >= 1.0 s) are lost
    assert safe_at is not None and (safe_at - last_good) * 2.0 <= 22.0
    events = [e for e in session.link_events if e["event"] == LINK_TIMEOUT]
    assert {e["side"] for e in events} == {LEADER, FOLLOWER}
    assert worst <= 1.0
    # It stays safe after the outage until re-armed...
    assert session.controller.safety.tripped[FOLLOWER]
    session.rearm()
    assert not session.controller.safety.tripped.any()


def test_unattended_rearm_after_good_frames():
    faults = Faults(outages=((0.2, 0.1),))
    session = BilateralSession(
        link=FaultyLink(LocalLink(), faults), watchdog=Watchdog(10, rearm_after=25)
    )
    from bilateral.task import START_POSE

    session.reset(2.0, START_POSE, START_POSE)
    tripped = False
    for _ in range(300):
        session.tick()
        tripped = tripped or bool(session.controller.safety.tripped[FOLLOWER])
    assert tripped and not session.controller.safety.tripped.any()
    assert any(e["event"] == "rearmed" for e in session.link_events)


def test_fault_parameters_are_validated():
    with pytest.raises(ValueError, match="loss must be"):
        FaultyLink(LocalLink(), Faults(loss=1.5))
    with pytest.raises(ValueError, match="outage"):
        FaultyLink(LocalLink(), Faults(outages=((1.0, -1.0),)))
    result = subprocess.run(
        [sys.executable, "-m", "bilateral.collect", "--out", "/nonexistent", "--loss", "150"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 2 and "loss" in result.stderr


def test_bus_load_of_the_layout():
    fd = bus_load(True, 500.0)
    assert fd["fits"] and fd["bus_load"] < 0.25
    classic = bus_load(False, 500.0)
    assert not classic["fits"] and classic["bus_load"] > 1.0  # classic CAN cannot carry 500 Hz
    assert bus_load(False, 250.0)["fits"]
    out = subprocess.run(
        [sys.executable, "tools/can_busload.py", "--classic", "--rate", "500"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "does NOT fit" in out


def test_collect_cli_over_can_records_the_link(tmp_path):
    import json

    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "bilateral.collect",
            "--out",
            str(tmp_path),
            "--positions",
            "3",
            "--per-position",
            "1",
            "--val-per-position",
            "0",
            "--link",
            "can",
            "--delay-ms",
            "4",
            "--loss",
            "2",
            "--no-progress",
        ],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr
    from bilateral.storage import list_episodes, read_episode

    ep = read_episode(list_episodes(tmp_path / "episodes")[0])
    link = ep.attrs["link"]
    assert link["kind"] == "FaultyLink" and link["stats"]["1"]["dropped"] > 0
    assert ep.attrs["success_lifted"]
    assert json.loads((tmp_path / "summary.json").read_text())["total"]["lifted"] == 1
    assert isinstance(LinkStats().as_dict(), dict)
