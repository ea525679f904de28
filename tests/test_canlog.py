"""CAN bus logs: python-can's ASC and BLF loggers record every frame of the link, and
tools/canlog.py reads them back (real virtual buses, real log files)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bilateral.codec import BASE_ID
from bilateral.faults import Faults
from bilateral.link import FOLLOWER, LEADER
from bilateral.link_cli import make_link
from bilateral.session import BilateralSession
from bilateral.task import START_POSE

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
from canlog import read_log  # noqa: E402


@pytest.mark.parametrize("suffix", [".asc", ".blf"])
@pytest.mark.parametrize("fd", [True, False])
def test_a_logged_session_reads_back_frame_for_frame(tmp_path, suffix, fd):
    path = tmp_path / f"bus{suffix}"
    link = make_link("can", fd=fd, faults=Faults(loss=0.05, seed=3), can_log=path)
    session = BilateralSession(link=link, link_period=1 if fd else 2)
    session.reset(2.0, START_POSE, START_POSE)
    for _ in range(600):
        session.tick()
    link.inner.send_raw(LEADER, BASE_ID, bytes([1]) * (64 if fd else 8), fd)  # a bad check
    stats = {side: link.stats[side] for side in (LEADER, FOLLOWER)}
    link.close()
    summary = read_log(path)
    parts = 1 if fd else 10
    for side, name in ((LEADER, "leader"), (FOLLOWER, "follower")):
        sender = summary["senders"][name]
        peer = stats[FOLLOWER if side == LEADER else LEADER]
        assert sender["messages"] == peer.sent and sender["frames"] == parts * peer.sent
        assert sender["sequence_gaps"] == peer.dropped  # lost before the bus: gaps in the log
        assert sender["rate_hz"] == pytest.approx((500 if fd else 250) * 0.95, rel=0.05)
        assert sender["out_of_order"] == 0
    assert summary["rejected"] == {"bad crc": 1}
    assert summary["frames"] == parts * sum(s.sent for s in stats.values()) + 1


def test_collect_writes_a_bus_log_and_the_reader_cli_reports_it(tmp_path):
    log = tmp_path / "collect.asc"
    collect = [sys.executable, "-m", "bilateral.collect", "--out", str(tmp_path / "data"),
               "--positions", "2", "--per-position", "1", "--val-per-position", "0",
               "--no-progress", "--link", "can", "--can-log", str(log)]  # fmt: skip
    result = subprocess.run(collect, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    out = tmp_path / "log.json"
    read = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "canlog.py"), str(log), "--json", str(out)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert read.returncode == 0, read.stderr
    summary = json.loads(out.read_text())
    episode = json.loads((tmp_path / "data" / "summary.json").read_text())["episodes"][0]
    ticks = round(episode["duration_s"] * 500)
    assert summary["senders"]["leader"]["messages"] == ticks
    assert summary["senders"]["leader"]["rate_hz"] == pytest.approx(500.0, rel=1e-6)
    again = subprocess.run(collect, capture_output=True, text=True)
    assert again.returncode == 2 and "exists" in again.stderr  # a log is never overwritten
    local = subprocess.run(
        collect[:-4] + ["--can-log", str(tmp_path / "x.asc")], capture_output=True, text=True
    )
    assert local.returncode == 2 and "--link can" in local.stderr
    bad = tmp_path / "bad.asc"
    bad.write_bytes(np.random.default_rng(0).bytes(300))
    broken = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "canlog.py"), str(bad)], capture_output=True,
        text=True,
    )  # fmt: skip
    assert broken.returncode in (0, 2) and "Traceback" not in broken.stderr
