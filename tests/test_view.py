"""bilateral-view: a recording written from a real episode holds the episode's values."""

from __future__ import annotations

import numpy as np
import pytest

from bilateral import view
from bilateral.storage import list_episodes, read_episode, write_episode
from sim.scene import LEADER_BASE

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402


def _columns(path, entity: str, component: str) -> tuple[np.ndarray, list]:
    """(time [s], values) of one entity's component, gathered from every chunk."""
    times, values = [], []
    for chunk in RrdReader(path).store().stream().to_chunks():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        col = next(n for n in names if n.endswith(component))
        times.append(batch.column("time").cast("int64").to_numpy() * 1e-9)
        values.extend(batch.column(col).to_pylist())
    t = np.concatenate(times)
    order = np.argsort(t, kind="stable")
    return t[order], [values[i] for i in order]


def test_recording_holds_the_episode(small_dataset, tmp_path):
    src = list_episodes(small_dataset / "episodes")[0]
    ep = read_episode(src)
    # A real trip record, as the safety supervisor writes it, so that the events are exercised.
    ep.attrs["safety"] = {
        "counts": {"velocity": 1},
        "events": [{"tick": 1234, "arm": "follower", "reason": "velocity", "joints": [3]}],
    }
    episode = write_episode(tmp_path / "episodes", ep)
    out = tmp_path / "ep.rrd"
    assert view.main([str(episode), "--save", str(out)]) == 0
    assert out.stat().st_size > 100_000

    t, theta = _columns(out, "/follower/theta", "Scalars:scalars")
    assert len(t) == ep.n_samples
    np.testing.assert_allclose(t, ep.time, atol=1e-9)
    np.testing.assert_allclose(np.array(theta, float), ep.theta[:, 1], atol=1e-12)
    _, tau_ref = _columns(out, "/leader/tau_ref", "Scalars:scalars")
    np.testing.assert_allclose(np.array(tau_ref, float), ep.tau_ref[:, 0], atol=1e-12)

    t_img, frames = _columns(out, "/follower/camera", "Image:buffer")
    assert len(frames) == len(ep.images)
    np.testing.assert_allclose(t_img, ep.image_time, atol=1e-9)
    k = len(frames) // 2
    np.testing.assert_array_equal(np.asarray(frames[k][0], np.uint8), ep.images[k].reshape(-1))

    _, xyz = _columns(out, "/world/object", "Transform3D:translation")
    np.testing.assert_allclose(np.array(xyz, float)[:, 0], ep.object_pose[:, :3], atol=1e-6)
    _, quat = _columns(out, "/world/object", "Transform3D:quaternion")
    wxyz = ep.object_pose[:, 3:]  # storage: w first; rerun: x, y, z, w
    np.testing.assert_allclose(np.array(quat, float)[:, 0], wxyz[:, [1, 2, 3, 0]], atol=1e-6)

    t_tcp, tcp = _columns(out, "/world/follower/tcp", "Points3D:positions")
    assert len(t_tcp) == len(range(0, ep.n_samples, 10))
    # The follower's tool point starts above the table and reaches down to the object.
    z = np.array([p[0][2] for p in tcp])
    assert z[0] > 0.1 and z.min() < ep.object_pose[0, 2] + 0.05

    # The leader stands at the scene's leader base and starts in the follower's pose.
    _, leader_tcp = _columns(out, "/world/leader/tcp", "Points3D:positions")
    offset = np.array(leader_tcp[0][0]) - np.array(tcp[0][0])
    np.testing.assert_allclose(offset, LEADER_BASE, atol=0.01)

    t_ev, text = _columns(out, "/events/safety", "TextLog:text")
    assert [row[0] for row in text] == ["follower: velocity (joints [3])"]
    np.testing.assert_allclose(t_ev, [1234 * 0.002])


def test_cli_refuses_overwrite_and_bad_input(small_dataset, tmp_path, capsys):
    src = list_episodes(small_dataset / "episodes")[0]
    out = tmp_path / "ep.rrd"
    out.write_bytes(b"keep")
    assert _exit(view.main, [str(src), "--save", str(out)]) == 2
    assert out.read_bytes() == b"keep"
    assert "exists" in capsys.readouterr().err
    assert _exit(view.main, [str(src), "--save", str(tmp_path / "ep.txt")]) == 2
    bad = tmp_path / "episode_00000.h5"
    bad.write_bytes(b"not hdf5")
    assert view.main([str(bad), "--save", str(tmp_path / "bad.rrd")]) == 2
    assert str(bad) in capsys.readouterr().err
    assert not (tmp_path / "bad.rrd").exists()


def _exit(fn, argv) -> int:
    try:
        return fn(argv)
    except SystemExit as exc:
        return int(exc.code)
