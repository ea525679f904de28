"""Loss of single CAN frames (bilateral.faults.Faults.frame_loss): a classic message that lost a
part is never assembled from parts of two messages, it is counted as incomplete, and the
teleoperation loop rides through it."""

import json
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest

from bilateral.codec import CLASSIC_PARTS, FOLLOWER, LEADER, SCALE, FrameCodec
from bilateral.faults import Faults, FaultyLink
from bilateral.link import INCOMPLETE, CanLink, LocalLink

ROOT = Path(__file__).resolve().parents[1]


def _stream(link, n: int, period: int, seed: int = 0) -> tuple[dict, dict]:
    """Send ``n`` distinct messages from the leader, one every ``period`` ticks, receiving every
    tick: (values sent by tick, values accepted by tick)."""
    rng = np.random.default_rng(seed)
    sent, got = {}, {}
    for tick in range(n * period):
        if tick % period == 0:
            values = rng.uniform(-3.0, 3.0, 24)
            sent[tick] = FrameCodec.quantise(values).astype(float) * SCALE
            link.send(LEADER, tick, values)
        msg = link.receive(FOLLOWER, tick)
        if msg is not None:
            got[msg.tick] = msg.values
    return sent, got


def test_a_classic_message_missing_a_part_is_counted_incomplete_and_never_mixed():
    n, p = 600, 0.05
    link = FaultyLink(
        CanLink("virtual", f"fl-{uuid.uuid4().hex[:8]}", fd=False), Faults(frame_loss=p)
    )
    sent, got = _stream(link, n, period=2)
    stats = link.stats[FOLLOWER]
    link.close()
    for tick, values in got.items():  # every accepted message is exactly the one sent then
        np.testing.assert_array_equal(values, sent[tick])
    frames = n * CLASSIC_PARTS
    assert abs(stats.frames_lost - p * frames) < 4 * np.sqrt(frames * p * (1 - p))
    complete = (1 - p) ** CLASSIC_PARTS  # 0.60: a message arrives whole
    assert abs(len(got) / n - complete) < 4 * np.sqrt(complete * (1 - complete) / n)
    # Every other message is counted when its sender's next one starts (the last one never is).
    assert set(stats.rejected) == {INCOMPLETE}
    assert n - 1 <= len(got) + stats.rejected[INCOMPLETE] <= n
    assert stats.sent == n and stats.dropped == 0


def test_on_can_fd_a_lost_frame_is_a_lost_message():
    n = 400
    link = FaultyLink(CanLink("virtual", f"fl-{uuid.uuid4().hex[:8]}"), Faults(frame_loss=0.1))
    sent, got = _stream(link, n, period=1)
    stats = link.stats[FOLLOWER]
    link.close()
    assert 20 < stats.frames_lost < 60
    assert len(got) + stats.frames_lost == n and stats.rejected == {}
    assert all(np.array_equal(v, sent[t]) for t, v in got.items())


class _RecordingCanLink(CanLink):
    """A CAN link that also notes the send tick of each message the fault injection hands it."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.handed: list[int] = []

    def transmit(self, msg) -> None:
        self.handed.append(msg.tick)
        super().transmit(msg)


def test_adding_frame_loss_leaves_the_message_faults_of_a_seed_as_they_were():
    def handed(frame_loss: float) -> tuple[list[int], int]:
        faults = Faults(jitter_ms=6.0, loss=0.2, seed=5, frame_loss=frame_loss)
        inner = _RecordingCanLink("virtual", f"fl-{uuid.uuid4().hex[:8]}")
        link = FaultyLink(inner, faults)
        _stream(link, 300, period=1)
        lost = link.stats[FOLLOWER].frames_lost
        link.close()
        return inner.handed, lost

    order, none_lost = handed(0.0)
    order_fl, lost = handed(0.1)
    assert none_lost == 0 and lost > 10
    assert order_fl == order  # the same messages dropped, delayed and reordered alike
    assert 40 < 300 - len(order) < 80 and order != sorted(order)


def test_frame_loss_needs_a_can_link_and_a_fraction():
    with pytest.raises(ValueError, match="CAN link"):
        FaultyLink(LocalLink(), Faults(frame_loss=0.1))
    with pytest.raises(ValueError, match="frame loss must be"):
        Faults(frame_loss=1.0).validate()
    for extra, expected in (
        (["--frame-loss", "5"], "needs --link can"),
        (["--link", "can", "--frame-loss", "150"], "--frame-loss 150.0: expected a percentage"),
    ):
        result = subprocess.run(
            [sys.executable, "-m", "bilateral.collect", "--out", "/nonexistent", *extra],
            capture_output=True,
            text=True,
        )
        assert result.returncode == 2 and expected in result.stderr, result.stderr


def test_a_classic_soak_with_lost_frames_lifts_and_counts_them(tmp_path):
    out = tmp_path / "soak.json"
    args = [
        sys.executable,
        str(ROOT / "tools" / "soak.py"),
        "--minutes",
        "0.01",
        "--classic",
        "--frame-loss",
        "1",
        "--no-progress",
        "--json",
        str(out),
    ]
    result = subprocess.run(args, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    report = json.loads(out.read_text())
    assert report["episodes"] == 1 and report["success_rate"] == 1.0
    assert report["nan_values"] == 0 and report["max_torque_over_clip"] <= 1.0
    assert report["faults"]["frame_loss"] == 0.01
    lost, sent = report["frames_lost_by_faults"], report["messages_sent"] * CLASSIC_PARTS
    assert 0.005 < lost / sent < 0.015
    assert report["messages_rejected"][INCOMPLETE] > 0.5 * lost


def test_evaluation_workers_build_the_frame_loss_they_were_given():
    """bilateral-eval hands its workers the link as data (link_spec): frame loss must travel."""
    import argparse

    from bilateral.link_cli import add_link_arguments, link_from_spec, link_spec

    parser = argparse.ArgumentParser()
    add_link_arguments(parser)
    spec = link_spec(parser.parse_args(["--link", "can", "--frame-loss", "2"]), parser)
    assert spec["faults"]["frame_loss"] == pytest.approx(0.02)
    link, _ = link_from_spec(spec)
    assert isinstance(link, FaultyLink) and link.inner.lose_frame is not None
    link.close()
    plain = link_spec(parser.parse_args(["--link", "can", "--loss", "2"]), parser)
    assert "frame_loss" not in plain["faults"]  # cached rollouts from before stay resumable
