"""Training-set builder and bad-input handling, on hand-built and real episode files."""

import subprocess
import sys

import h5py
import numpy as np
import pytest

from bilateral.storage import Episode, list_episodes, read_episode, write_episode
from controllers.filters import SignalLowPass
from learning.dataset import (
    BuilderConfig,
    DatasetError,
    EpisodeError,
    SkippedEpisodeWarning,
    build_training_set,
    padded_length,
)


def hand_built(n: int, split: str = "train", seed: int = 0) -> Episode:
    """An episode with known signals: sinusoids per joint, frames numbered by their index."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.002
    freq = rng.uniform(0.2, 2.0, size=(2, 8))
    theta = np.sin(2 * np.pi * freq[None] * t[:, None, None])
    omega = np.cos(2 * np.pi * freq[None] * t[:, None, None])
    tau = 0.1 * theta + 0.05
    ticks = np.arange(0, n, 10)
    frames = np.zeros((ticks.size, 64, 64, 3), np.uint8)
    frames[:, 0, 0, 0] = np.arange(ticks.size) % 256
    frames[:, 0, 0, 1] = np.arange(ticks.size) // 256
    attrs = {
        "object_position": 1.0,
        "object_perturbation_m": [0.0, 0.0],
        "seed": seed,
        "split": split,
        "controller_params": "",
        "success_lifted": True,
        "success_placed": False,
    }
    return Episode(
        t,
        theta,
        omega,
        tau,
        np.zeros_like(tau),
        np.zeros((n, 8)),
        np.tile([0.3, 0, 0.025, 1, 0, 0, 0], (n, 1)),
        frames,
        t[ticks],
        ticks,
        attrs,
    )


def test_offsets_targets_and_image_pairing(tmp_path):
    ep = hand_built(1234)
    write_episode(tmp_path, ep)
    ts = build_training_set(tmp_path)
    assert ts.inputs.shape[0] == 10  # one sequence per phase offset
    np.testing.assert_array_equal(ts.offset, np.arange(10))
    # The same filter, run over the whole 500 Hz signal, then sampled by hand.
    feats = [
        np.concatenate([ep.theta[:, a], ep.omega[:, a], ep.tau_res[:, a]], axis=1) for a in (0, 1)
    ]
    filtered = []
    for x in feats:
        lp = SignalLowPass(24)
        lp.reset(x[0])
        filtered.append(lp.filter(x))
    for s in range(10):
        ticks = np.arange(s, 1234, 10)
        length = ticks.size - 1
        assert ts.lengths[s] == length
        m = min(length, ts.seq_len)
        np.testing.assert_allclose(ts.inputs[s, :m], filtered[1][ticks[:-1]][:m], atol=1e-6)
        np.testing.assert_allclose(ts.targets[s, :m], filtered[0][ticks[1:]][:m], atol=1e-6)
        # Newest frame at or before each sample: frame number = tick // 10.
        frame_numbers = ts.frames[ts.image_index[s, :m], 0, 0, 0].astype(int) + 256 * ts.frames[
            ts.image_index[s, :m], 0, 0, 1
        ].astype(int)
        np.testing.assert_array_equal(frame_numbers, ticks[:-1][:m] // 10)


def test_padding_to_mean_plus_two_std(tmp_path):
    sizes = [900, 1000, 1100, 1500]
    for k, n in enumerate(sizes):
        write_episode(tmp_path, hand_built(n, seed=k))
    write_episode(tmp_path, hand_built(2000, split="val", seed=9))
    ts = build_training_set(tmp_path)
    train = ts.lengths[ts.split == "train"]
    assert ts.seq_len == int(round(train.mean() + 2 * train.std())) == padded_length(train)
    assert ts.n_cut == int(np.sum(ts.lengths > ts.seq_len)) >= 10  # the long val sequences
    short = int(np.argmin(ts.lengths))
    m = ts.lengths[short]
    np.testing.assert_array_equal(
        ts.inputs[short, m:], np.repeat(ts.inputs[short, m - 1 : m], ts.seq_len - m, axis=0)
    )
    assert np.all(ts.image_index[short, m:] == ts.image_index[short, m - 1])
    assert set(ts.split) == {"train", "val"} and ts.subset("val").size == 10


def test_lowpass_live_equals_offline():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(500, 24))
    offline = SignalLowPass(24)
    offline.reset(x[0])
    live = SignalLowPass(24)
    live.reset(x[0])
    y = offline.filter(x)
    z = np.stack([live.step(row) for row in x])
    np.testing.assert_allclose(y, z, rtol=0, atol=1e-12)


def test_real_dataset_builds(small_dataset):
    ts = build_training_set(small_dataset)
    assert ts.inputs.shape == (30, ts.seq_len, 24) and ts.frames.shape[1:] == (64, 64, 3)
    assert ts.subset("val").size == 10
    assert np.all(np.isfinite(ts.inputs)) and np.all(np.isfinite(ts.targets))


# ---------------------------------------------------------------------------- bad files
def _corrupt(kind: str, good, tmp_path):
    bad = tmp_path / "episodes" / "episode_00000.h5"
    bad.parent.mkdir(parents=True)
    if kind == "not hdf5":
        bad.write_text("this is not an HDF5 file\n")
        return bad, None
    data = good.read_bytes()
    if kind == "truncated":
        bad.write_bytes(data[: len(data) // 3])
        return bad, None
    bad.write_bytes(data)
    with h5py.File(bad, "r+") as f:
        if kind == "missing dataset":
            del f["joints/follower/tau_res"]
            return bad, "joints/follower/tau_res"
        if kind == "wrong shape":
            del f["joints/leader/omega"]
            f["joints/leader/omega"] = np.zeros((10, 7))
            return bad, "joints/leader/omega"
        if kind == "nan":
            f["joints/follower/theta"][5, 3] = np.nan
            return bad, "joints/follower/theta"
        if kind == "wrong rate":
            f["joints/time"][...] = np.arange(f["joints/time"].shape[0]) * 0.001
            return bad, "joints/time"
    raise AssertionError(kind)


KINDS = ["not hdf5", "truncated", "missing dataset", "wrong shape", "nan", "wrong rate"]


@pytest.mark.parametrize("kind", KINDS)
def test_bad_files_are_clear_errors_for_the_builder(small_dataset, tmp_path, kind):
    good = list_episodes(small_dataset / "episodes")[0]
    bad, field = _corrupt(kind, good, tmp_path)
    with pytest.raises(EpisodeError) as info:
        build_training_set(tmp_path, strict=True)
    assert str(bad) in str(info.value)
    if field:
        assert field in str(info.value)
    with pytest.warns(SkippedEpisodeWarning), pytest.raises(DatasetError) as info:
        build_training_set(tmp_path)  # skipped, and then nothing is left
    assert "no readable episodes" in str(info.value) and str(bad) in str(info.value)


def test_the_builder_skips_and_lists_a_bad_episode(small_dataset, tmp_path):
    source = list_episodes(small_dataset / "episodes")
    bad, field = _corrupt("nan", source[0], tmp_path)
    for k, path in enumerate(source[1:], start=1):
        (tmp_path / "episodes" / f"episode_{k:05d}.h5").write_bytes(path.read_bytes())
    with pytest.warns(SkippedEpisodeWarning, match=field):
        ts = build_training_set(tmp_path)
    assert [f for f, _ in ts.skipped] == [str(bad)] and field in ts.skipped[0][1]
    assert len(ts.files) == 2 and str(bad) not in ts.files
    assert ts.inputs.shape[0] == 20  # the two good episodes x 10 phase offsets
    result = subprocess.run(
        [sys.executable, "-m", "learning.train", "--data", str(tmp_path), "--preset", "smoke",
         "--out", str(tmp_path / "run"), "--epochs", "1", "--no-progress", "--strict"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert result.returncode == 2 and str(bad) in result.stderr
    assert "Traceback" not in result.stderr and not (tmp_path / "run" / "last.pt").exists()


@pytest.mark.parametrize("kind", KINDS)
def test_bad_files_are_clear_errors_for_replay(small_dataset, tmp_path, kind):
    good = list_episodes(small_dataset / "episodes")[0]
    bad, field = _corrupt(kind, good, tmp_path)
    out = tmp_path / "report.json"
    result = subprocess.run(
        [sys.executable, "-m", "bilateral.replay", str(bad), "--json", str(out)],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 2
    assert str(bad) in result.stderr and "Traceback" not in result.stderr
    if field:
        assert field in result.stderr
    assert not out.exists()


def test_missing_and_empty_datasets(tmp_path):
    with pytest.raises(DatasetError, match="no such dataset"):
        build_training_set(tmp_path / "absent")
    with pytest.raises(DatasetError, match="no episode files"):
        build_training_set(tmp_path)
    write_episode(tmp_path, hand_built(500, split="val"))
    with pytest.raises(DatasetError, match="no training episodes"):
        build_training_set(tmp_path)


def test_an_unfinished_file_is_never_read_as_an_episode(small_dataset, tmp_path):
    good = list_episodes(small_dataset / "episodes")[0]
    path = tmp_path / "episode_00000.h5"
    path.write_bytes(good.read_bytes())
    with h5py.File(path, "r+") as f:
        f.attrs["complete"] = False
    with pytest.raises(EpisodeError, match="complete: the episode was not finished"):
        read_episode(path)
    assert BuilderConfig().decimation == 10
