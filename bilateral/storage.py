"""Episode files: one HDF5 file per demonstration, written crash-safely, read with validation.

Schema (version 1; units SI; N joint samples at 500 Hz, M camera frames at 50 Hz)::

    /joints/time                 (N,)        float64  s        sample times, t_k = k / 500
    /joints/leader/theta         (N, 8)      float64  rad      encoder angles
    /joints/leader/omega         (N, 8)      float64  rad/s    pseudo-derivative
    /joints/leader/tau_res       (N, 8)      float64  Nm       reaction-torque estimate
    /joints/leader/tau_ref       (N, 8)      float64  Nm       torque reference sent
    /joints/follower/...         same four datasets for the follower
    /joints/operator_torque      (N, 8)      float64  Nm       the hand's torque on the leader
    /object/pose                 (N, 7)      float64  m, -     position, quaternion (w first)
    /images/follower_camera      (M, 64, 64, 3) uint8          RGB, policy camera
    /images/time                 (M,)        float64  s
    /images/tick                 (M,)        int64             joint sample index of each frame

Attributes of the root: ``schema_version``, ``complete`` (True only once everything is written),
``joint_rate_hz`` (500), ``image_rate_hz`` (50), ``object_position`` (grid units),
``object_perturbation_m`` (dx, dy), ``seed``, ``split`` ("train" / "val"), ``success_lifted``,
``success_placed``, ``duration_s``, ``controller_params`` (TOML text), ``package_version``,
``mujoco_version``, ``created_utc``, ``safety`` (JSON: counts and events), ``link`` (JSON);
from bilateral-collect also ``flow_through`` (segment names, "" = none), ``detour_probability``
``detour_m`` (the approach's decoy offset [m], 0 = straight; bilateral.task.Detour) and
``detour_until_s`` (when the hand is above the decoy [s], 0 = straight).

Crash safety: an episode is written to ``.<name>.<pid>.partial`` in the same directory, flushed
and fsynced, then hard-linked to its final name (``os.link`` fails instead of overwriting) and
the partial name removed; the directory is fsynced. A SIGKILL at any moment leaves either a
complete ``episode_*.h5`` or only a ``.partial`` file, which readers never list and the next
writer removes (when the process that wrote it is gone). A write that fails (a full disk, an
I/O error) removes its own partial or temporary file before it raises; a directory fsync that
fails after the file has its final name is a warning, the file being complete. Episode numbers
have 5 digits or more (``episode_00000.h5`` .. ``episode_99999.h5``, then
``episode_100000.h5``) and are listed in numeric order; a writer that finds no free name in
MAX_WRITE_ATTEMPTS tries raises.

Integrity: every dataset carries HDF5's Fletcher-32 checksum, so a corrupted data chunk is an
error on reading (:class:`EpisodeError` naming the file and the dataset), not silently wrong
numbers. Every failure while reading an episode is an :class:`EpisodeError`.
"""

from __future__ import annotations

import json
import os
import re
import sys
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

import h5py
import numpy as np

from robot_model.timing import CAMERA_RATE_HZ, CONTROL_RATE_HZ

SCHEMA_VERSION = 1
JOINT_RATE_HZ = CONTROL_RATE_HZ  # robot_model.timing
IMAGE_RATE_HZ = CAMERA_RATE_HZ
IMAGE_SIZE = 64
_EPISODE_RE = re.compile(r"^episode_(\d{5,})\.h5$")
#: Attempts of one write to find a free episode name (other writers taking them) before it fails.
MAX_WRITE_ATTEMPTS = 100
ARMS = ("leader", "follower")
SIGNALS = ("theta", "omega", "tau_res", "tau_ref")
UNITS = {"theta": "rad", "omega": "rad/s", "tau_res": "Nm", "tau_ref": "Nm"}


class EpisodeError(ValueError):
    """An episode file is missing, unreadable, incomplete or does not match the schema."""

    def __init__(self, path, field: str | None, message: str) -> None:
        where = f"{path}" + (f": {field}" if field else "")
        super().__init__(f"{where}: {message}")
        self.path, self.field = path, field


@dataclass
class Episode:
    """One demonstration in memory (arrays as in the schema; arm arrays are (N, 2, 8))."""

    time: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    tau_res: np.ndarray
    tau_ref: np.ndarray
    operator_torque: np.ndarray
    object_pose: np.ndarray
    images: np.ndarray
    image_time: np.ndarray
    image_tick: np.ndarray
    attrs: dict = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        return int(self.time.shape[0])


def _json(value) -> str:
    return json.dumps(value, sort_keys=True)


def write_episode(directory: str | Path, episode: Episode) -> Path:
    """Write ``episode`` as the next free ``episode_NNNNN.h5`` in ``directory``; never
    overwrites. Returns the final path."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    for _ in range(MAX_WRITE_ATTEMPTS):
        index = next_index(directory)
        final = directory / f"episode_{index:05d}.h5"
        partial = directory / f".{final.name}.{os.getpid()}.partial"
        remove_stale_partials(directory)
        try:
            _write_h5(partial, episode)
            os.link(partial, final)  # atomic, and fails if another writer took the name
        except FileExistsError:
            partial.unlink()
            continue
        except BaseException:  # a full disk, an I/O error: no partial file is left behind
            partial.unlink(missing_ok=True)
            raise
        partial.unlink()
        _fsync_dir_after_write(directory, final)
        return final
    raise OSError(
        f"{directory}: no free episode name in {MAX_WRITE_ATTEMPTS} attempts (other writers "
        "took every one); nothing was written"
    )


_PARTIAL_RE = re.compile(r"^\.episode_\d{5,}\.h5\.(\d+)\.partial$")


def remove_stale_partials(directory: str | Path) -> list[Path]:
    """Remove the ``.partial`` files of writers that are no longer running (killed inside the
    write window); returns them. A live writer's partial file is left alone."""
    removed = []
    for path in Path(directory).iterdir():
        m = _PARTIAL_RE.match(path.name)
        if m is None or int(m.group(1)) == os.getpid() or process_alive(int(m.group(1))):
            continue
        path.unlink(missing_ok=True)
        removed.append(path)
    return removed


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` runs (on this host)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def next_index(directory: Path) -> int:
    used = [int(m.group(1)) for p in directory.iterdir() if (m := _EPISODE_RE.match(p.name))]
    return max(used, default=-1) + 1


def fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_json_atomic(path: Path, data: dict, indent: int = 1) -> None:
    """Write, fsync, rename over ``path``, fsync the directory: after a crash ``path`` holds
    the old or the new content, never a torn one. ``data`` is serialised first, so data that
    is not JSON raises before any file is touched."""
    write_text_atomic(path, json.dumps(data, indent=indent) + "\n")


def write_text_atomic(path: Path, text: str) -> None:
    """:func:`write_json_atomic` for text that is already serialised."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with tmp.open("w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:  # a full disk, an I/O error: the old file stays, no .tmp is left
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir_after_write(path.parent, path)


def _fsync_dir_after_write(directory: Path, written: Path) -> None:
    """fsync ``directory`` once ``written`` has its final name. The file is complete and
    named then; a failed directory fsync only leaves the name's durability over a power cut
    unconfirmed, so it is a warning, not a failure of the write."""
    try:
        fsync_dir(directory)
    except OSError as exc:
        print(f"warning: {written} is written, but fsync of {directory} failed ({exc}): "
              "its name may not survive a power cut", file=sys.stderr)  # fmt: skip


def _write_h5(path: Path, ep: Episode) -> None:
    with h5py.File(path, "w") as f:
        f.attrs["schema_version"] = SCHEMA_VERSION
        f.attrs["complete"] = False
        joints = f.create_group("joints")
        ck = {"fletcher32": True}  # a checksum per chunk: corruption is detected on reading
        joints.create_dataset("time", data=ep.time, **ck).attrs["units"] = "s"
        joints.attrs["rate_hz"] = JOINT_RATE_HZ
        for a, arm in enumerate(ARMS):
            group = joints.create_group(arm)
            for name in SIGNALS:
                ds = group.create_dataset(name, data=getattr(ep, name)[:, a, :], **ck)
                ds.attrs["units"] = UNITS[name]
        joints.create_dataset("operator_torque", data=ep.operator_torque, **ck).attrs["units"] = (
            "Nm"
        )
        f.create_dataset("object/pose", data=ep.object_pose, **ck).attrs["units"] = (
            "m, quaternion wxyz"
        )
        images = f.create_group("images")
        images.attrs["rate_hz"] = IMAGE_RATE_HZ
        images.create_dataset(
            "follower_camera", data=ep.images, chunks=(1, IMAGE_SIZE, IMAGE_SIZE, 3), **ck
        )
        images.create_dataset("time", data=ep.image_time, **ck).attrs["units"] = "s"
        images.create_dataset("tick", data=ep.image_tick, **ck)
        for key, value in ep.attrs.items():
            f.attrs[key] = _json(value) if isinstance(value, (dict, list)) else value
        f.attrs["joint_rate_hz"] = JOINT_RATE_HZ
        f.attrs["image_rate_hz"] = IMAGE_RATE_HZ
        f.attrs.setdefault("package_version", _package_version())
        f.attrs.setdefault("mujoco_version", _mujoco_version())
        f.attrs.setdefault("created_utc", datetime.now(UTC).isoformat(timespec="seconds"))
        f.flush()
        f.attrs["complete"] = True
        f.flush()
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _package_version() -> str:
    try:
        return metadata.version("crane-x7-bilateral")
    except metadata.PackageNotFoundError:
        from robot_model import __version__

        return __version__


def _mujoco_version() -> str:
    import mujoco

    return mujoco.__version__


def list_episodes(directory: str | Path) -> list[Path]:
    """Finished episode files in ``directory`` (``.partial`` files are never listed)."""
    directory = Path(directory)
    if not directory.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in directory.iterdir() if (m := _EPISODE_RE.match(p.name))]
    return [p for _, p in sorted(found)]


def _dataset(
    f: h5py.File, path: Path, name: str, shape_tail: tuple, dtype_kind: str, n: int | None
) -> np.ndarray:
    try:
        present = name in f
        obj = f[name] if present else None
    except Exception as exc:  # a corrupted object header or link
        raise EpisodeError(path, name, f"unreadable ({type(exc).__name__}: {exc})") from None
    if obj is None:
        raise EpisodeError(path, name, "missing dataset")
    if not isinstance(obj, h5py.Dataset):
        raise EpisodeError(path, name, "expected a dataset, found a group")
    if obj.dtype.kind != dtype_kind:
        raise EpisodeError(path, name, f"expected dtype kind {dtype_kind!r}, got {obj.dtype}")
    expected = ((n,) if n is not None else (obj.shape[0],)) + shape_tail
    if obj.shape != expected:
        raise EpisodeError(path, name, f"expected shape {expected}, got {obj.shape}")
    try:
        data = obj[()]
    except Exception as exc:  # h5py: OSError for a bad checksum, others for bad headers
        raise EpisodeError(path, name, f"unreadable data ({exc})") from None
    if dtype_kind == "f" and not np.all(np.isfinite(data)):
        bad = np.argwhere(~np.isfinite(data))[0]
        raise EpisodeError(path, name, f"NaN or Inf at index {tuple(int(i) for i in bad)}")
    return data


def read_episode_attrs(path: str | Path) -> dict:
    """An episode's attributes alone (summaries, dataset checks); :class:`EpisodeError` for a
    file that cannot be read (truncated, not HDF5, missing)."""
    try:
        with h5py.File(path, "r") as f:
            return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in f.attrs.items()}
    except Exception as exc:
        raise EpisodeError(path, None, f"unreadable ({type(exc).__name__}: {exc})") from None


def read_episode(path: str | Path, images: bool = True) -> Episode:
    """Load and validate one episode; raise :class:`EpisodeError` naming the file and field
    (every failure while reading, whatever h5py raises)."""
    try:
        return _read_episode(Path(path), images)
    except EpisodeError:
        raise
    except Exception as exc:
        raise EpisodeError(path, None, f"unreadable ({type(exc).__name__}: {exc})") from None


def _read_episode(path: Path, images: bool) -> Episode:
    if not path.is_file():
        raise EpisodeError(path, None, "no such file")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise EpisodeError(path, None, f"not a readable HDF5 file ({exc})") from None
    with f:
        version = f.attrs.get("schema_version")
        if version != SCHEMA_VERSION:
            raise EpisodeError(
                path, "schema_version", f"expected {SCHEMA_VERSION}, got {version!r}"
            )
        if not bool(f.attrs.get("complete", False)):
            raise EpisodeError(path, "complete", "the episode was not finished")
        for key, expected in (("joint_rate_hz", JOINT_RATE_HZ), ("image_rate_hz", IMAGE_RATE_HZ)):
            if f.attrs.get(key) != expected:
                raise EpisodeError(path, key, f"expected {expected} Hz, got {f.attrs.get(key)!r}")
        time = _dataset(f, path, "joints/time", (), "f", None)
        n = time.shape[0]
        if n < 2:
            raise EpisodeError(path, "joints/time", f"needs at least 2 samples, got {n}")
        steps = np.diff(time)
        if not np.allclose(steps, 1.0 / JOINT_RATE_HZ, rtol=0, atol=1e-9):
            raise EpisodeError(
                path,
                "joints/time",
                f"sample spacing is not 1/{JOINT_RATE_HZ} s (median {np.median(steps):.6f} s)",
            )
        arm_data = {}
        for name in SIGNALS:
            arm_data[name] = np.stack(
                [_dataset(f, path, f"joints/{arm}/{name}", (8,), "f", n) for arm in ARMS], axis=1
            )
        operator = _dataset(f, path, "joints/operator_torque", (8,), "f", n)
        pose = _dataset(f, path, "object/pose", (7,), "f", n)
        image_tick = _dataset(f, path, "images/tick", (), "i", None)
        m = image_tick.shape[0]
        image_time = _dataset(f, path, "images/time", (), "f", m)
        if m == 0:
            raise EpisodeError(path, "images/tick", "no camera frames")
        if np.any(image_tick < 0) or np.any(image_tick >= n) or np.any(np.diff(image_tick) <= 0):
            raise EpisodeError(path, "images/tick", "frame ticks must increase within [0, N)")
        if not np.allclose(np.diff(image_tick), JOINT_RATE_HZ // IMAGE_RATE_HZ):
            raise EpisodeError(
                path,
                "images/tick",
                f"frames are not every {JOINT_RATE_HZ // IMAGE_RATE_HZ} ticks ({IMAGE_RATE_HZ} Hz)",
            )
        shape = (IMAGE_SIZE, IMAGE_SIZE, 3)
        if images:
            frames = _dataset(f, path, "images/follower_camera", shape, "u", m)
        else:
            if "images/follower_camera" not in f:
                raise EpisodeError(path, "images/follower_camera", "missing dataset")
            frames = np.zeros((0, *shape), np.uint8)
        attrs = {}
        for key, value in f.attrs.items():
            if isinstance(value, str) and value[:1] in "{[":
                try:
                    value = json.loads(value)
                except json.JSONDecodeError:
                    pass
            attrs[key] = value.item() if isinstance(value, np.generic) else value
    for key in ("object_position", "split", "seed"):
        if key not in attrs:
            raise EpisodeError(path, key, "missing attribute")
    if attrs["split"] not in ("train", "val"):
        raise EpisodeError(path, "split", f"expected 'train' or 'val', got {attrs['split']!r}")
    return Episode(
        time,
        arm_data["theta"],
        arm_data["omega"],
        arm_data["tau_res"],
        arm_data["tau_ref"],
        operator,
        pose,
        frames,
        image_time,
        image_tick,
        attrs,
    )
