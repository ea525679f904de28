"""``bilateral-export``: demonstrations as a LeRobot dataset (the LeRobotDataset v3.0 layout).

One exported frame per 50 Hz step of the training-set builder (:mod:`learning.dataset`) with
phase offset 0, so that a LeRobot policy sees exactly what this project's networks see:

=================================  ========================================================
LeRobot feature                    content
=================================  ========================================================
``observation.state`` (24,)        the follower's low-pass filtered (theta, omega, tau^res)
                                   at step i (rad, rad/s, Nm; controllers.hybrid's layout)
``action`` (24,)                   the leader's filtered (theta, omega, tau^res) at step i + 1
                                   (the paper's target: the next 20 ms step)
``observation.images.follower``    the 64x64 follower camera frame newest at step i (video)
``observation.environment_state``  the object's pose at step i (x, y, z [m], qw, qx, qy, qz):
                                   simulator ground truth, for analysis, not a policy input
``timestamp``, ``frame_index``,    LeRobot's bookkeeping columns (timestamp = i / 50 s)
``episode_index``, ``index``,
``task_index``
=================================  ========================================================

Left out: the 500 Hz signals (only every 10th tick, after the builder's filter), the other nine
phase offsets (the builder's 10x augmentation: a training-time choice, not data), tau^ref, the
operator's torque and the safety/link records (all still in the HDF5 episodes).

Episodes are ordered training first, then validation, so that ``info.json``'s ``splits`` are the
"start:end" ranges LeRobot expects; ``meta/episodes`` keeps each episode's source file, split,
grid position, seed and outcome.

Written with ``pyarrow`` and the ffmpeg of ``imageio-ffmpeg``, not through ``lerobot``: lerobot
0.4.4 (the newest here) requires torch < 2.11 and imports torchvision, whose only build for the
pinned torch 2.13 on the registry is CUDA-linked and does not load beside the CPU torch, so the
bound is not metadata only. ``tools/check_lerobot_export.sh`` loads an export with lerobot's own
``LeRobotDataset`` in a separate environment and compares it with the HDF5 source.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from bilateral.storage import EpisodeError, read_episode
from controllers.hybrid import RESPONSE_SIZE
from learning.dataset import (
    BuilderConfig,
    DatasetError,
    episode_files,
    episode_sequences,
    read_readable,
)
from learning.video_io import VideoFile, codec_name, read_video  # noqa: F401  (read_video: API)
from robot_model import spec
from robot_model.timing import CAMERA_RATE_HZ

CODEBASE_VERSION = "v3.0"  # the LeRobotDataset layout written here
FPS = CAMERA_RATE_HZ
IMAGE_KEY = "observation.images.follower"
CHUNKS_SIZE = 1000  # LeRobot's defaults: files per chunk directory, MB per data / video file
DATA_FILE_MB = 100
VIDEO_FILE_MB = 200
DEFAULT_TASK = "Pick up the object and place it at the centre of the workspace."
QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}
FEATURE_NAMES = [f"{s}_{j}" for s in ("theta", "omega", "tau_res") for j in range(spec.N_JOINTS)]
POSE_NAMES = ["x", "y", "z", "qw", "qx", "qy", "qz"]


class ExportError(ValueError):
    """The source cannot be exported or the output cannot be written."""


class ExportStopped(RuntimeError):
    """The export was stopped (SIGINT/SIGTERM); nothing was written."""


@dataclass(frozen=True)
class ExportConfig:
    """How episodes become a LeRobot dataset (TOML-settable through ``--config``)."""

    repo_id: str = "local/crane_x7_pick_place"
    task: str = DEFAULT_TASK
    robot_type: str = "crane_x7"
    #: Video encoding; the defaults are LeRobot's own (AV1 by SVT-AV1, 4:2:0, keyframe every
    #: 2 frames for fast random access, CRF 30).
    vcodec: str = "libsvtav1"
    pix_fmt: str = "yuv420p"
    gop: int = 2
    crf: int = 30
    builder: BuilderConfig = field(default_factory=lambda: BuilderConfig(offsets=(0,)))

    @classmethod
    def from_toml(cls, path: str | Path) -> ExportConfig:
        import tomllib

        path = Path(path)
        try:
            raw = tomllib.loads(path.read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise ExportError(f"{path}: {exc}") from exc
        known = {f for f in cls.__dataclass_fields__ if f != "builder"}
        unknown = set(raw) - known - {"builder"}
        if unknown:
            raise ExportError(f"{path}: unknown keys {sorted(unknown)}; expected {sorted(known)}")
        builder = raw.pop("builder", {})
        try:
            b = replace(cls().builder, **builder)
        except TypeError as exc:
            raise ExportError(f"{path}: [builder]: {exc}") from exc
        if b.offsets is not None:
            b = replace(b, offsets=tuple(b.offsets))
        return cls(**raw, builder=b)


@dataclass
class ExportedEpisode:
    source: str
    split: str
    state: np.ndarray  # (T, 24) float32
    action: np.ndarray  # (T, 24) float32
    environment: np.ndarray  # (T, 7) float32
    frames: np.ndarray  # (T, 64, 64, 3) uint8
    attrs: dict


def export_frames(path: str | Path, config: ExportConfig = ExportConfig()) -> ExportedEpisode:
    """The exported frames of one episode file (the builder's sequence at the config's offset)."""
    ep = read_episode(path)
    offsets = config.builder.offsets or (0,)
    if len(offsets) != 1:
        raise ExportError(f"builder.offsets: one phase offset per export, got {offsets}")
    ((x, y, frame, o, _),) = episode_sequences(ep, config.builder)
    ticks = np.arange(o, ep.n_samples, config.builder.decimation)[:-1]
    return ExportedEpisode(
        str(path),
        str(ep.attrs["split"]),
        x.astype(np.float32),
        y.astype(np.float32),
        ep.object_pose[ticks].astype(np.float32),
        ep.images[frame],
        ep.attrs,
    )


def _stats(values: np.ndarray, image: bool = False) -> dict[str, np.ndarray]:
    """LeRobot's per-feature statistics: over frames (per channel in [0, 1] for images,
    shaped (3, 1, 1))."""
    if image:
        v = values.reshape(-1, values.shape[-1]).astype(np.float64) / 255.0
    else:
        v = values.reshape(len(values), -1).astype(np.float64)
    out = {
        "min": v.min(0),
        "max": v.max(0),
        "mean": v.mean(0),
        "std": v.std(0),
        "count": np.array([len(values)]),
    }
    for key, q in QUANTILES.items():
        out[key] = np.quantile(v, q, axis=0)
    if image:
        out = {k: (a if k == "count" else a.reshape(-1, 1, 1)) for k, a in out.items()}
    return out


def _features(config: ExportConfig, frame_shape: tuple[int, int, int]) -> dict:
    h, w, c = frame_shape
    scalar = {"shape": [1], "names": None}
    return {
        "observation.state": {"dtype": "float32", "shape": [RESPONSE_SIZE], "names": FEATURE_NAMES},
        "action": {"dtype": "float32", "shape": [RESPONSE_SIZE], "names": FEATURE_NAMES},
        IMAGE_KEY: {
            "dtype": "video",
            "shape": [h, w, c],
            "names": ["height", "width", "channels"],
            "info": {
                "video.height": h,
                "video.width": w,
                "video.codec": codec_name(config.vcodec),
                "video.pix_fmt": config.pix_fmt,
                "video.is_depth_map": False,
                "video.fps": FPS,
                "video.channels": c,
                "has_audio": False,
            },
        },
        "observation.environment_state": {
            "dtype": "float32",
            "shape": [len(POSE_NAMES)],
            "names": POSE_NAMES,
        },
        "timestamp": {"dtype": "float32", **scalar},
        "frame_index": {"dtype": "int64", **scalar},
        "episode_index": {"dtype": "int64", **scalar},
        "index": {"dtype": "int64", **scalar},
        "task_index": {"dtype": "int64", **scalar},
    }


def _chunk_file(n: int) -> tuple[int, int]:
    return n // CHUNKS_SIZE, n % CHUNKS_SIZE


def _path(kind: str, chunk: int, file: int, key: str = "") -> str:
    if kind == "video":
        return f"videos/{key}/chunk-{chunk:03d}/file-{file:03d}.mp4"
    return f"{kind}/chunk-{chunk:03d}/file-{file:03d}.parquet"


def _write_parquet(path: Path, columns: dict, pandas_index: str | None = None) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    path.parent.mkdir(parents=True, exist_ok=True)
    table = pa.table(columns)
    if pandas_index is not None:
        # LeRobot reads meta/tasks.parquet with pandas and looks tasks up by the index.
        meta = {
            "index_columns": [pandas_index],
            "column_indexes": [],
            "columns": [
                {
                    "name": None if n == pandas_index else n,
                    "field_name": n,
                    "pandas_type": "unicode" if n == pandas_index else "int64",
                    "numpy_type": "object" if n == pandas_index else "int64",
                    "metadata": None,
                }
                for n in table.column_names
            ],
            "pandas_version": "2.0.0",
        }
        table = table.replace_schema_metadata({b"pandas": json.dumps(meta).encode()})
    pq.write_table(table, path)


def _vectors(a: np.ndarray):
    import pyarrow as pa

    a = np.ascontiguousarray(a, dtype=np.float32)
    return pa.FixedSizeListArray.from_arrays(pa.array(a.reshape(-1)), a.shape[1])


def export_lerobot(
    source: str | Path,
    out: str | Path,
    config: ExportConfig = ExportConfig(),
    force: bool = False,
    strict: bool = False,
    progress: bool = True,
    stop=None,
) -> dict:
    """Export the episodes of ``source`` (a dataset directory with ``episodes/`` or an episode
    directory) to ``out`` in the LeRobotDataset v3.0 layout. Written to ``out.partial`` first
    and moved into place at the end; an existing ``out`` is replaced only with ``force``.
    ``stop`` (a callable) is polled between episodes: when true, :class:`ExportStopped` is
    raised and the partial output removed. Returns ``meta/info.json``'s content."""
    try:
        import pyarrow as pa
    except ImportError as exc:
        raise ExportError("the LeRobot export needs pyarrow: pip install -e .[lerobot]") from exc
    source, out = Path(source), Path(out)
    if out.exists() and not force:
        raise ExportError(f"{out} exists; pass --force to replace it")

    def read(path: Path) -> ExportedEpisode:
        if stop is not None and stop():
            raise ExportStopped(str(out))
        return export_frames(path, config)

    files = episode_files(source)
    episodes, skipped = read_readable(_progress(files, progress, "read"), read, strict)
    if not episodes:
        raise ExportError(f"{source}: no readable episodes")
    splits = sorted({e.split for e in episodes}, key=lambda s: (s != "train", s))
    episodes.sort(key=lambda e: splits.index(e.split))  # stable: source order within a split

    tmp = out.with_name(out.name + ".partial")
    if tmp.exists():
        shutil.rmtree(tmp)
    frame_shape = episodes[0].frames.shape[1:]
    features = _features(config, frame_shape)
    bytes_per_frame = 4 * (2 * RESPONSE_SIZE + len(POSE_NAMES) + 1) + 8 * 4
    data_cols = {k: [] for k in ("state", "action", "env", "ts", "fi", "ei", "ix", "ti")}
    episode_rows: list[dict] = []
    file_no, index, file_from, video = 0, 0, 0, None
    try:
        for e, ep in enumerate(_progress(episodes, progress, "write")):
            if stop is not None and stop():
                raise ExportStopped(str(out))
            n = len(ep.state)
            if video is not None and (index + n - file_from) * bytes_per_frame > DATA_FILE_MB << 20:
                _flush_data(tmp, file_no, data_cols)
                video.close()
                file_no, file_from, video = file_no + 1, index, None
            chunk, file = _chunk_file(file_no)
            if video is None:
                video = VideoFile(tmp / _path("video", chunk, file, IMAGE_KEY), config, frame_shape)
            from_ts = video.frames / FPS
            video.add(ep.frames)
            t = np.arange(n, dtype=np.float32) / np.float32(FPS)
            for key, col in (
                ("state", ep.state),
                ("action", ep.action),
                ("env", ep.environment),
                ("ts", t),
                ("fi", np.arange(n)),
                ("ei", np.full(n, e)),
                ("ix", np.arange(index, index + n)),
                ("ti", np.zeros(n, np.int64)),
            ):
                data_cols[key].append(col)
            stats = {
                "observation.state": _stats(ep.state),
                "action": _stats(ep.action),
                IMAGE_KEY: _stats(ep.frames, image=True),
                "observation.environment_state": _stats(ep.environment),
                "timestamp": _stats(t),
                "frame_index": _stats(np.arange(n)),
                "episode_index": _stats(np.full(n, e)),
                "index": _stats(np.arange(index, index + n)),
                "task_index": _stats(np.zeros(n)),
            }
            row = {
                "episode_index": e,
                "tasks": [config.task],
                "length": n,
                "data/chunk_index": chunk,
                "data/file_index": file,
                "dataset_from_index": index,
                "dataset_to_index": index + n,
                f"videos/{IMAGE_KEY}/chunk_index": chunk,
                f"videos/{IMAGE_KEY}/file_index": file,
                f"videos/{IMAGE_KEY}/from_timestamp": from_ts,
                f"videos/{IMAGE_KEY}/to_timestamp": from_ts + n / FPS,
                "source_file": Path(ep.source).name,
                "split": ep.split,
                "object_position": float(ep.attrs.get("object_position", np.nan)),
                "seed": int(ep.attrs.get("seed", -1)),
                "success_lifted": bool(ep.attrs.get("success_lifted", False)),
                "success_placed": bool(ep.attrs.get("success_placed", False)),
                "meta/episodes/chunk_index": 0,
                "meta/episodes/file_index": 0,
            }
            for feat, s in stats.items():
                for k, v in s.items():
                    row[f"stats/{feat}/{k}"] = v.tolist()
            episode_rows.append(row)
            index += n
        _flush_data(tmp, file_no, data_cols)
        video.close()
        video = None

        all_stats = _dataset_stats(tmp, episodes, index)
        (tmp / "meta").mkdir(parents=True, exist_ok=True)
        _write_parquet(
            tmp / _path("meta/episodes", 0, 0),
            {k: [r[k] for r in episode_rows] for k in episode_rows[0]},
        )
        _write_parquet(
            tmp / "meta/tasks.parquet",
            {"task_index": pa.array([0], pa.int64()), "__index_level_0__": [config.task]},
            pandas_index="__index_level_0__",
        )
        bounds, start = {}, 0
        for s in splits:
            count = sum(ep.split == s for ep in episodes)
            bounds[s] = f"{start}:{start + count}"
            start += count
        info = {
            "codebase_version": CODEBASE_VERSION,
            "robot_type": config.robot_type,
            "total_episodes": len(episodes),
            "total_frames": index,
            "total_tasks": 1,
            "chunks_size": CHUNKS_SIZE,
            "data_files_size_in_mb": DATA_FILE_MB,
            "video_files_size_in_mb": VIDEO_FILE_MB,
            "fps": FPS,
            "splits": bounds,
            "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
            "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
            "features": features,
        }
        _write_json(tmp / "meta/info.json", info)
        _write_json(tmp / "meta/stats.json", all_stats)
        _write_json(
            tmp / "meta/crane_x7_export.json",
            {
                "source": str(source.resolve()),
                "repo_id": config.repo_id,
                "config": asdict(config),
                "skipped": skipped,
                "dropped": "500 Hz signals (every 10th tick kept after the builder's low-pass "
                "filter), phase offsets other than the configured one, tau_ref, operator torque, "
                "safety and link records",
                "package_version": _package_version(),
            },
        )
    except BaseException:
        if video is not None:
            video.close()
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if out.exists():
        old = out.with_name(out.name + ".old")
        shutil.rmtree(old, ignore_errors=True)
        out.rename(old)
        tmp.rename(out)
        shutil.rmtree(old)
    else:
        tmp.rename(out)
    return info


def _flush_data(root: Path, file_no: int, cols: dict) -> None:
    import pyarrow as pa

    if not cols["state"]:
        return
    cat = {k: np.concatenate(v) for k, v in cols.items()}
    chunk, file = _chunk_file(file_no)
    _write_parquet(
        root / _path("data", chunk, file),
        {
            "observation.state": _vectors(cat["state"]),
            "action": _vectors(cat["action"]),
            "observation.environment_state": _vectors(cat["env"]),
            "timestamp": pa.array(cat["ts"], pa.float32()),
            "frame_index": pa.array(cat["fi"], pa.int64()),
            "episode_index": pa.array(cat["ei"], pa.int64()),
            "index": pa.array(cat["ix"], pa.int64()),
            "task_index": pa.array(cat["ti"], pa.int64()),
        },
    )
    for v in cols.values():
        v.clear()


def _dataset_stats(root: Path, episodes: list[ExportedEpisode], total: int) -> dict:
    t = np.concatenate([np.arange(len(e.state), dtype=np.float32) / FPS for e in episodes])
    ei = np.concatenate([np.full(len(e.state), k) for k, e in enumerate(episodes)])
    stats = {
        "observation.state": _stats(np.concatenate([e.state for e in episodes])),
        "action": _stats(np.concatenate([e.action for e in episodes])),
        IMAGE_KEY: _stats(np.concatenate([e.frames for e in episodes]), image=True),
        "observation.environment_state": _stats(np.concatenate([e.environment for e in episodes])),
        "timestamp": _stats(t),
        "frame_index": _stats(np.concatenate([np.arange(len(e.state)) for e in episodes])),
        "episode_index": _stats(ei),
        "index": _stats(np.arange(total)),
        "task_index": _stats(np.zeros(total)),
    }
    return {f: {k: v.tolist() for k, v in s.items()} for f, s in stats.items()}


def _write_json(path: Path, value) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(value, indent=2) + "\n")


def _package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("crane-x7-bilateral")
    except PackageNotFoundError:
        return "unknown"


def _progress(items, enabled: bool, desc: str):
    if not enabled:
        return items
    from tqdm import tqdm

    return tqdm(items, desc=desc, unit="episode")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="bilateral-export",
        description="Export recorded demonstrations for other tools. --format lerobot writes a "
        "LeRobotDataset (v3.0 layout: Parquet frames, MP4 video, meta/ info, stats, episodes "
        "and tasks) at 50 Hz: the follower's filtered (theta, omega, tau_res) as the state, "
        "the leader's next one as the action, the follower camera as video.",
    )
    parser.add_argument(
        "data", type=Path, help="dataset directory (with episodes/) or an episode directory"
    )
    parser.add_argument(
        "--format", choices=["lerobot"], default="lerobot", help="output format (default lerobot)"
    )
    parser.add_argument("--out", type=Path, required=True, help="output dataset directory")
    parser.add_argument(
        "--config",
        type=Path,
        help="TOML with ExportConfig fields "
        "(repo_id, task, robot_type, vcodec, pix_fmt, gop, crf, [builder])",
    )
    parser.add_argument("--task", help=f"task description (default {DEFAULT_TASK!r})")
    parser.add_argument(
        "--vcodec", help="ffmpeg video encoder (default libsvtav1, as LeRobot; libx264 for H.264)"
    )
    parser.add_argument(
        "--pix-fmt",
        help="pixel format of the video (default yuv420p, as LeRobot; yuv444p keeps the chroma)",
    )
    parser.add_argument("--crf", type=int, help="video quality, lower is better (default 30)")
    parser.add_argument(
        "--force",
        action="store_true",
        help="overwrite an existing --out (replaced once the new export is complete)",
    )
    parser.add_argument(
        "--strict", action="store_true", help="stop at an unreadable episode instead of skipping it"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", type=Path, help="also write the dataset's info.json here")
    args = parser.parse_args(argv)
    try:
        config = ExportConfig.from_toml(args.config) if args.config else ExportConfig()
        overrides = {
            k: v
            for k, v in (
                ("task", args.task),
                ("vcodec", args.vcodec),
                ("crf", args.crf),
                ("pix_fmt", args.pix_fmt),
            )
            if v is not None
        }
        if overrides:
            config = replace(config, **overrides)
        if args.json is not None and args.json.exists() and not args.force:
            raise ExportError(f"{args.json} exists; pass --force to overwrite")
        from bilateral.signals import graceful_stop

        with graceful_stop() as stop:
            info = export_lerobot(
                args.data, args.out, config, args.force, args.strict, not args.no_progress, stop
            )
    except (ExportError, EpisodeError, DatasetError) as exc:
        print(f"bilateral-export: error: {exc}", file=sys.stderr)
        return 2
    except subprocess.CalledProcessError as exc:
        print(f"bilateral-export: error: ffmpeg failed: {exc}", file=sys.stderr)
        return 2
    except ExportStopped:
        print(f"bilateral-export: stopped by {stop.signal_name}; nothing written", file=sys.stderr)
        return 130
    if args.json is not None:
        _write_json(args.json, info)
    print(
        f"wrote {args.out}: LeRobotDataset {CODEBASE_VERSION}, {info['total_episodes']} episodes, "
        f"{info['total_frames']} frames at {FPS} Hz, splits {info['splits']}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
