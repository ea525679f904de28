"""Demonstration collection: teleoperated success, schema, crash safety, replay."""

import json
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from bilateral.collect import run_demonstration
from bilateral.recorder import EpisodeRecorder
from bilateral.replay import replay
from bilateral.session import BilateralSession
from bilateral.storage import (
    IMAGE_SIZE,
    SIGNALS,
    list_episodes,
    read_episode,
)
from sim import GRID_POSITIONS

COLLECT = [sys.executable, "-m", "bilateral.collect"]


def test_teleoperation_lifts_at_every_grid_position():
    """Two seeded demonstrations per position through 4-channel bilateral control."""
    session = BilateralSession()
    recorder = EpisodeRecorder(20 * 500)
    results = {}
    for i, position in enumerate(GRID_POSITIONS):
        results[position] = [
            run_demonstration(session, None, recorder, position, seed=100 + 2 * i + k).metrics
            for k in range(2)
        ]
    for position, runs in results.items():
        assert all(r["success_lifted"] for r in runs), (position, runs)
        assert all(r["rms_position_error_rad"] < 0.01 for r in runs)
    placed = sum(r["success_placed"] for runs in results.values() for r in runs)
    assert placed >= 20  # of 22


def test_demonstrations_differ_like_a_persons(small_dataset):
    files = list_episodes(small_dataset / "episodes")
    a, b = read_episode(files[0]), read_episode(files[1])
    assert a.attrs["seed"] != b.attrs["seed"]
    assert a.n_samples != b.n_samples  # timing varies
    assert not np.allclose(a.attrs["object_perturbation_m"], b.attrs["object_perturbation_m"])


def test_schema_round_trip(small_dataset):
    files = list_episodes(small_dataset / "episodes")
    assert [f.name for f in files] == ["episode_00000.h5", "episode_00001.h5", "episode_00002.h5"]
    ep = read_episode(files[0])
    n, m = ep.n_samples, ep.images.shape[0]
    with h5py.File(files[0], "r") as f:
        assert f.attrs["complete"] and f.attrs["schema_version"] == 1
        assert f.attrs["joint_rate_hz"] == 500 and f.attrs["image_rate_hz"] == 50
        for arm in ("leader", "follower"):
            for name in SIGNALS:
                ds = f[f"joints/{arm}/{name}"]
                assert ds.shape == (n, 8) and ds.dtype == np.float64 and ds.attrs["units"]
        assert f["joints/operator_torque"].shape == (n, 8)
        assert f["object/pose"].shape == (n, 7)
        assert f["images/follower_camera"].shape == (m, IMAGE_SIZE, IMAGE_SIZE, 3)
        assert f["images/follower_camera"].dtype == np.uint8
        for key in (
            "object_position",
            "object_perturbation_m",
            "seed",
            "split",
            "controller_params",
            "package_version",
            "success_lifted",
        ):
            assert key in f.attrs, key
    np.testing.assert_allclose(np.diff(ep.time), 0.002, atol=1e-12)  # 500 Hz
    np.testing.assert_array_equal(np.diff(ep.image_tick), 10)  # 50 Hz
    np.testing.assert_allclose(ep.image_time, ep.time[ep.image_tick])
    assert m == (n + 9) // 10
    assert ep.images.mean() > 20  # real camera frames, not blanks
    assert ep.attrs["split"] == "train" and ep.attrs["success_lifted"]
    summary = json.loads((small_dataset / "summary.json").read_text())
    row = summary["episodes"][2]
    assert row["file"] == "episodes/episode_00002.h5" and row["split"] == "val"
    for key in (
        "position",
        "success_lifted",
        "success_placed",
        "duration_s",
        "rms_position_error_rad",
        "rms_force_sum_Nm",
    ):
        assert key in row
    assert summary["total"]["episodes"] == 3


def test_replay_reproduces_a_fresh_demonstration(small_dataset):
    path = list_episodes(small_dataset / "episodes")[1]
    ep = read_episode(path)
    result = replay(ep, path)
    assert result.report["outcome_reproduced"]
    assert result.lifted == ep.attrs["success_lifted"] is True
    assert result.report["max_rms_theta_diff_rad"] <= 0.01


def test_replay_cli_writes_json_plot_and_video(small_dataset, tmp_path):
    path = list_episodes(small_dataset / "episodes")[0]
    out = {k: tmp_path / f"replay.{k}" for k in ("json", "png", "mp4")}
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "bilateral.replay",
            str(path),
            "--json",
            str(out["json"]),
            "--plot",
            str(out["png"]),
            "--video",
            str(out["mp4"]),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "reproduced" in result.stdout
    report = json.loads(out["json"].read_text())
    assert report["outcome_reproduced"] and report["max_rms_theta_diff_rad"] <= 0.01
    assert set(report["rms_theta_diff_rad"]) >= {"pan", "gripper"}
    assert out["png"].stat().st_size > 20_000 and out["mp4"].stat().st_size > 20_000
    import imageio.v3 as iio

    frames = sum(1 for _ in iio.imiter(out["mp4"]))
    assert frames == (report["samples"] + 19) // 20  # 25 fps: one frame every 20 ticks


def _wait_for(predicate, timeout):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return False


def _start_collect(out, n):
    return subprocess.Popen(
        COLLECT
        + [
            "--out",
            str(out),
            "--positions",
            "1",
            "--per-position",
            str(n),
            "--val-per-position",
            "0",
            "--no-progress",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_collection_loses_nothing_finished(tmp_path, sig):
    episodes = tmp_path / "episodes"
    proc = _start_collect(tmp_path, 6)
    assert _wait_for(lambda: len(list_episodes(episodes)) >= 2, 120), proc.communicate()
    time.sleep(0.4)  # well inside the next episode (each takes about a second)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    finished = list_episodes(episodes)
    assert 2 <= len(finished) < 6
    for path in finished:
        ep = read_episode(path)  # complete and valid
        assert ep.attrs["complete"] and ep.n_samples > 3000
    if sig == signal.SIGTERM:
        assert proc.returncode == 130 and "SIGTERM" in err and "Traceback" not in err
    else:
        assert proc.returncode == -signal.SIGKILL
    # Whatever was in flight is never taken for an episode.
    stray = [p for p in episodes.iterdir() if p not in finished]
    assert all(p.name.startswith(".") and p.name.endswith(".partial") for p in stray)
    # A second collection into the same directory carries on, overwriting nothing.
    before = {p.name: p.stat().st_mtime_ns for p in finished}
    subprocess.run(
        COLLECT
        + [
            "--out",
            str(tmp_path),
            "--positions",
            "3",
            "--per-position",
            "1",
            "--val-per-position",
            "0",
            "--no-progress",
        ],
        check=True,
        capture_output=True,
    )
    after = list_episodes(episodes)
    assert len(after) == len(finished) + 1
    assert all(p.stat().st_mtime_ns == before[p.name] for p in after if p.name in before)
    assert after[-1].name == f"episode_{len(finished):05d}.h5"
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["total"]["episodes"] == len(after)
