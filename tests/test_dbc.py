"""The published DBC files: generated from the codec's constants, and a frame from the link
decodes with cantools and the DBC alone to the values that were sent."""

import sys
import uuid
from pathlib import Path

import can
import cantools
import numpy as np
import pytest

from bilateral.codec import CLASSIC_DBC, FD_DBC, SCALE, VALUE_NAMES
from bilateral.link import FOLLOWER, LEADER, CanLink

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
from make_dbc import dbc_texts  # noqa: E402


def test_the_committed_dbc_files_are_the_generated_ones():
    for path, text in dbc_texts().items():
        assert path.read_text() == text, f"{path} is stale: run python tools/make_dbc.py"


@pytest.mark.parametrize("fd", [True, False])
def test_a_link_frame_decodes_with_cantools_alone(fd):
    channel = f"dbc-{uuid.uuid4().hex[:8]}"
    link = CanLink("virtual", channel, fd, epoch=7)
    sniffer = can.Bus(interface="virtual", channel=channel)  # a third node on the bus
    values = np.random.default_rng(1).uniform(-3.0, 3.0, 24)
    link.send(LEADER, 1234, values)
    assert link.receive(FOLLOWER, 1234) is not None
    db = cantools.database.load_file(str(FD_DBC if fd else CLASSIC_DBC))
    decoded = {}
    for _ in range(1 if fd else 10):
        frame = sniffer.recv(1.0)
        message = db.get_message_by_frame_id(frame.arbitration_id)
        assert message.senders == ["leader"] and message.is_fd == fd
        decoded.update(message.decode(frame.data))
    got = np.array([decoded[name] for name in VALUE_NAMES])
    assert np.all(np.abs(got - values) <= SCALE / 2 + 1e-12)  # within the quantisation step
    assert decoded["tick"] == 1234 and decoded["session"] == 0 and decoded["epoch"] == 7
    sniffer.shutdown()
    link.close()
