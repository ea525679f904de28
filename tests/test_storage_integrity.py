"""Episode files: checksums catch corruption, every read failure is an EpisodeError, and a writer
killed inside its write window loses nothing (real HDF5 files from a real collection)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from bilateral.storage import EpisodeError, list_episodes, read_episode, write_episode

ROOT = Path(__file__).resolve().parents[1]


def _data_regions(path: Path) -> list[tuple[str, int, int]]:
    """(dataset, byte offset, size) of every stored chunk of every dataset."""
    regions = []
    with h5py.File(path, "r") as f:

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                for i in range(obj.id.get_num_chunks()):
                    info = obj.id.get_chunk_info(i)
                    regions.append((name, info.byte_offset, info.size))

        f.visititems(visit)
    return regions


def _corrupt_and_read(path: Path, offset: int, rng) -> Exception | None:
    with path.open("r+b") as fh:
        fh.seek(offset)
        original = fh.read(16)
        noise = bytes(
            b ^ int(x) for b, x in zip(original, rng.integers(1, 256, len(original)), strict=True)
        )
        fh.seek(offset)
        fh.write(noise)
    try:
        read_episode(path)
        error = None
    except Exception as exc:  # noqa: BLE001 - the test is about which exceptions come out
        error = exc
    with path.open("r+b") as fh:
        fh.seek(offset)
        fh.write(original)
    return error


def test_corrupted_data_regions_are_detected_and_named(small_dataset, tmp_path):
    path = tmp_path / "episode_00000.h5"
    path.write_bytes(list_episodes(small_dataset / "episodes")[0].read_bytes())
    regions = _data_regions(path)
    sizes = np.array([size for _, _, size in regions], float)
    rng = np.random.default_rng(5)
    detected, named, trials = 0, 0, 200
    for _ in range(trials):
        name, start, size = regions[rng.choice(len(regions), p=sizes / sizes.sum())]
        error = _corrupt_and_read(path, start + int(rng.integers(0, max(1, size - 16))), rng)
        assert error is None or isinstance(error, EpisodeError), repr(error)
        if error is not None:
            detected += 1
            named += str(path) in str(error) and name in str(error)
    assert detected >= 0.95 * trials and named >= 0.95 * trials, (detected, named)
    read_episode(path)  # restored: reads clean again


def test_any_corruption_is_an_episode_error_never_a_raw_exception(small_dataset, tmp_path):
    path = tmp_path / "episode_00000.h5"
    path.write_bytes(list_episodes(small_dataset / "episodes")[0].read_bytes())
    size = path.stat().st_size
    rng = np.random.default_rng(6)
    head = min(size, 64 * 1024)  # headers and metadata live near the start
    for k in range(150):
        offset = int(rng.integers(0, head if k % 2 else size - 16))
        error = _corrupt_and_read(path, offset, rng)
        assert error is None or isinstance(error, EpisodeError), repr(error)


_PAUSED_WRITER = """
import os, sys, time
from pathlib import Path
import bilateral.storage as storage
from tests.test_dataset import hand_built

def paused_link(src, dst):  # inside the write window: the partial file is complete
    Path(sys.argv[2]).write_text(str(src))
    time.sleep(120)

storage.os.link = paused_link
storage.write_episode(sys.argv[1], hand_built(600, seed=3))
"""


def test_a_writer_killed_inside_its_write_window_loses_nothing(tmp_path):
    from tests.test_dataset import hand_built

    episodes = tmp_path / "episodes"
    for seed in (1, 2):
        write_episode(episodes, hand_built(600, seed=seed))
    before = {p.name: p.read_bytes() for p in list_episodes(episodes)}
    marker = tmp_path / "in_window"
    proc = subprocess.Popen(
        [sys.executable, "-c", _PAUSED_WRITER, str(episodes), str(marker)], cwd=ROOT
    )
    deadline = time.time() + 60
    while not marker.exists() and time.time() < deadline:
        time.sleep(0.02)
    assert marker.exists(), "the writer never reached its write window"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    partial = Path(marker.read_text())
    assert partial.exists() and partial.name.startswith(".")  # left behind by the kill
    assert {p.name: p.read_bytes() for p in list_episodes(episodes)} == before  # all intact
    for path in list_episodes(episodes):
        read_episode(path)
    # The next writer removes the dead writer's partial file and takes the next index.
    new = write_episode(episodes, hand_built(600, seed=4))
    assert new.name == "episode_00002.h5" and not partial.exists()
    assert [p.name for p in episodes.iterdir() if p.name.endswith(".partial")] == []


def test_a_live_writers_partial_file_is_left_alone(tmp_path):
    from bilateral.storage import remove_stale_partials

    tmp_path.joinpath(f".episode_00007.h5.{os.getppid()}.partial").write_bytes(b"x")
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()  # fmt: skip
    tmp_path.joinpath(f".episode_00008.h5.{dead}.partial").write_bytes(b"x")
    removed = remove_stale_partials(tmp_path)
    assert [p.name for p in removed] == [f".episode_00008.h5.{dead}.partial"]


@pytest.mark.parametrize("field", ["joints/leader/theta", "images/follower_camera"])
def test_checksums_are_on_every_dataset(small_dataset, field):
    with h5py.File(list_episodes(small_dataset / "episodes")[0], "r") as f:
        assert f[field].fletcher32
        assert all(
            obj.fletcher32 for obj in (f[n] for n in _names(f)) if isinstance(obj, h5py.Dataset)
        )


def _names(f):
    names = []
    f.visit(names.append)
    return names


def test_a_full_disk_leaves_no_partial_or_tmp_file_and_the_old_json_intact(
    tmp_path, monkeypatch, small_dataset
):
    import errno

    from bilateral import storage
    from bilateral.storage import list_episodes, read_episode, write_episode, write_json_atomic

    episode = read_episode(list_episodes(small_dataset / "episodes")[0])
    write_json_atomic(tmp_path / "summary.json", {"episodes": 1})
    real_fsync = storage.os.fsync

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(storage.os, "fsync", full)
    with pytest.raises(OSError, match="No space left"):
        write_json_atomic(tmp_path / "summary.json", {"episodes": 2})
    monkeypatch.setattr(storage, "_write_h5", lambda path, ep: (path.write_bytes(b"x"), full(0)))
    with pytest.raises(OSError, match="No space left"):
        write_episode(tmp_path / "episodes", episode)
    left = sorted(p.name for p in tmp_path.rglob("*"))
    assert left == ["episodes", "summary.json"], left  # no .partial, no .tmp
    assert json.loads((tmp_path / "summary.json").read_text()) == {"episodes": 1}
    monkeypatch.setattr(storage.os, "fsync", real_fsync)


def test_a_failed_directory_fsync_after_the_write_is_a_warning_not_a_failure(
    tmp_path, monkeypatch, capsys, small_dataset
):
    import errno

    from bilateral import storage
    from bilateral.storage import list_episodes, read_episode, write_episode, write_json_atomic

    def fsync_dir(directory):
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(storage, "fsync_dir", fsync_dir)
    episode = read_episode(list_episodes(small_dataset / "episodes")[0])
    path = write_episode(tmp_path / "episodes", episode)
    assert path.name == "episode_00000.h5" and read_episode(path).n_samples == episode.n_samples
    write_json_atomic(tmp_path / "s.json", {"a": 1})
    assert json.loads((tmp_path / "s.json").read_text()) == {"a": 1}
    err = capsys.readouterr().err
    assert err.count("is written, but fsync of") == 2
