"""bilateral-export --format lerobot: the layout, the values against the HDF5 source, and (where
lerobot imports: tools/check_lerobot_export.sh) loading with lerobot's own LeRobotDataset."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bilateral.storage import list_episodes, read_episode
from learning import export
from learning.dataset import BuilderConfig, build_training_set

pq = pytest.importorskip("pyarrow.parquet")

MAX_MEAN_PIXEL_ERROR = 4.0  # of 255: AV1 at LeRobot's CRF 30, 4:2:0, on 64x64 frames


@pytest.fixture(scope="module")
def exported(small_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("lerobot") / "ds"
    assert export.main([str(small_dataset), "--out", str(out), "--no-progress"]) == 0
    return out


def _source_sequences(small_dataset):
    """The builder's offset-0 sequences (unpadded), training episodes first: the reference."""
    ts = build_training_set(small_dataset, BuilderConfig(offsets=(0,)))
    order = sorted(range(len(ts.files)), key=lambda k: ts.split[k] != "train")
    for k in order:
        n = ts.lengths[k]
        yield (
            ts.files[k],
            ts.split[k],
            ts.inputs[k, :n],
            ts.targets[k, :n],
            ts.image_index[k, :n],
            ts,
        )


def test_layout_and_metadata(exported, small_dataset):
    info = json.loads((exported / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 50
    assert info["total_episodes"] == 3 and info["total_tasks"] == 1
    assert info["splits"] == {"train": "0:2", "val": "2:3"}
    feats = info["features"]
    assert feats["observation.state"]["shape"] == [24] and feats["action"]["shape"] == [24]
    assert feats["observation.state"]["names"][:2] == ["theta_0", "theta_1"]
    assert feats["observation.images.follower"]["dtype"] == "video"
    assert feats["observation.images.follower"]["info"]["video.codec"] == "av1"

    data = pq.read_table(exported / "data/chunk-000/file-000.parquet")
    assert data.num_rows == info["total_frames"]
    state_type = data.schema.field("observation.state").type
    assert state_type.list_size == 24 and str(state_type.value_type) == "float"
    episodes = pq.read_table(exported / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [e["split"] for e in episodes] == ["train", "train", "val"]
    assert episodes[0]["dataset_from_index"] == 0
    for a, b in zip(episodes, episodes[1:], strict=False):
        assert b["dataset_from_index"] == a["dataset_to_index"]
        key = "videos/observation.images.follower/"
        assert b[key + "from_timestamp"] == pytest.approx(a[key + "to_timestamp"])
    assert episodes[-1]["dataset_to_index"] == info["total_frames"]
    sources = {
        p.name: read_episode(p, images=False) for p in list_episodes(small_dataset / "episodes")
    }
    for e in episodes:
        assert e["length"] == e["dataset_to_index"] - e["dataset_from_index"]
        attrs = sources[e["source_file"]].attrs
        assert (e["split"], e["object_position"], e["seed"]) == (
            attrs["split"],
            attrs["object_position"],
            attrs["seed"],
        )

    # LeRobot reads the tasks with pandas, the task text being the index (pandas metadata).
    tasks = pq.read_table(exported / "meta/tasks.parquet")
    index = json.loads(tasks.schema.metadata[b"pandas"])["index_columns"]
    assert tasks.column(index[0]).to_pylist() == [export.DEFAULT_TASK]
    assert tasks.column("task_index").to_pylist() == [0]

    stats = json.loads((exported / "meta/stats.json").read_text())
    state = np.stack(data.column("observation.state").to_numpy(zero_copy_only=False))
    np.testing.assert_allclose(
        stats["observation.state"]["mean"], state.mean(0), rtol=1e-5, atol=1e-7
    )
    np.testing.assert_allclose(
        stats["action"]["max"],
        np.stack(data.column("action").to_numpy(zero_copy_only=False)).max(0),
        rtol=1e-6,
    )
    assert np.array(stats["observation.images.follower"]["mean"]).shape == (3, 1, 1)


def test_values_match_the_hdf5_source(exported, small_dataset):
    data = pq.read_table(exported / "data/chunk-000/file-000.parquet")
    state = np.stack(data.column("observation.state").to_numpy(zero_copy_only=False))
    action = np.stack(data.column("action").to_numpy(zero_copy_only=False))
    episode = data.column("episode_index").to_numpy()
    timestamp = data.column("timestamp").to_numpy()
    video = export.read_video(
        exported / "videos/observation.images.follower/chunk-000/file-000.mp4"
    )
    assert len(video) == data.num_rows
    for e, (file, _, x, y, frame, ts) in enumerate(_source_sequences(small_dataset)):
        rows = np.flatnonzero(episode == e)
        assert len(rows) == len(x), file
        np.testing.assert_array_equal(state[rows], x)
        np.testing.assert_array_equal(action[rows], y)
        np.testing.assert_allclose(timestamp[rows], np.arange(len(x)) * 0.02, atol=1e-6)
        err = np.abs(video[rows].astype(float) - ts.frames[frame]).mean()
        assert err < MAX_MEAN_PIXEL_ERROR, (file, err)
    # A wrong frame per step would show: the frames change over an episode.
    assert np.abs(video[1:].astype(float) - video[:-1]).mean() > 0.2


def test_refuses_to_overwrite_and_names_bad_input(exported, small_dataset, tmp_path, capsys):
    before = (exported / "meta/info.json").read_text()
    assert export.main([str(small_dataset), "--out", str(exported), "--no-progress"]) == 2
    assert "exists" in capsys.readouterr().err
    assert (exported / "meta/info.json").read_text() == before
    assert export.main([str(tmp_path), "--out", str(tmp_path / "x"), "--no-progress"]) == 2
    assert "no episode" in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "x.partial").exists()
    bad = tmp_path / "config.toml"
    bad.write_text("crf = 10\ncolour = 'red'\n")
    assert (
        export.main([str(small_dataset), "--out", str(tmp_path / "y"), "--config", str(bad)]) == 2
    )
    assert "colour" in capsys.readouterr().err


def test_video_options_reach_the_file(small_dataset, tmp_path):
    out = tmp_path / "ds"
    argv = [str(small_dataset), "--out", str(out), "--no-progress", "--vcodec", "libx264",
            "--pix-fmt", "yuv444p", "--crf", "0", "--task", "pick and place"]  # fmt: skip
    assert export.main(argv) == 0
    info = json.loads((out / "meta/info.json").read_text())
    video = info["features"]["observation.images.follower"]["info"]
    assert (video["video.codec"], video["video.pix_fmt"]) == ("h264", "yuv444p")
    frames = export.read_video(out / "videos/observation.images.follower/chunk-000/file-000.mp4")
    (file, _, _, _, frame, ts), *_ = _source_sequences(small_dataset)
    # Lossless H.264 in 4:4:4: only the RGB <-> YUV rounding is left.
    assert np.abs(frames[: len(frame)].astype(float) - ts.frames[frame]).mean() < 0.6
    tasks = pq.read_table(out / "meta/tasks.parquet")
    assert tasks.column("__index_level_0__").to_pylist() == ["pick and place"]


def _lerobot_dataset_class():
    try:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
    except Exception as exc:  # noqa: BLE001 - a broken torchvision raises RuntimeError
        pytest.skip(
            f"lerobot does not import here ({type(exc).__name__}: {exc}); "
            "tools/check_lerobot_export.sh runs this test where it does"
        )
    return LeRobotDataset


def test_loads_in_lerobot(exported, small_dataset):
    LeRobotDataset = _lerobot_dataset_class()
    ds = LeRobotDataset("local/crane_x7_pick_place", root=exported, video_backend="pyav")
    sources = list(_source_sequences(small_dataset))
    assert ds.num_episodes == 3 and len(ds) == sum(len(s[2]) for s in sources)
    start = 0
    for e, (_, _, x, y, frame, ts) in enumerate(sources):
        for i in (0, len(x) // 2, len(x) - 1):
            item = ds[start + i]
            assert int(item["episode_index"]) == e and int(item["frame_index"]) == i
            np.testing.assert_array_equal(item["observation.state"].numpy(), x[i])
            np.testing.assert_array_equal(item["action"].numpy(), y[i])
            image = item["observation.images.follower"].numpy()  # (3, H, W) in [0, 1]
            err = np.abs(image.transpose(1, 2, 0) * 255.0 - ts.frames[frame[i]]).mean()
            assert err < MAX_MEAN_PIXEL_ERROR
            assert item["task"] == export.DEFAULT_TASK
        start += len(x)


def test_config_from_toml_sets_the_builder_and_names_bad_keys(tmp_path):
    good = tmp_path / "good.toml"
    good.write_text("crf = 5\n[builder]\noffsets = [3]\nlowpass_hz = 8.0\n")
    config = export.ExportConfig.from_toml(good)
    assert config.crf == 5 and config.builder.offsets == (3,)
    assert config.builder.lowpass_hz == 8.0 and config.builder.decimation == 10
    bad = tmp_path / "bad.toml"
    bad.write_text("[builder]\ncutoff = 8.0\n")
    with pytest.raises(export.ExportError, match=r"bad\.toml: \[builder\].*cutoff"):
        export.ExportConfig.from_toml(bad)
