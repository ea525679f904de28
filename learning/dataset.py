"""The training-set builder: 500 Hz episodes -> 50 Hz sequences for the network (paper, Dataset).

For every demonstration:

1. the joint signals of both arms are low-pass filtered causally at 500 Hz
   (:class:`controllers.filters.SignalLowPass`, the filter the autonomous mode applies live);
2. they are decimated to 50 Hz with each of the 10 phase offsets o = 0..9 (ticks o, o+10, ...),
   giving 10 sequences per demonstration (the paper's 10x data);
3. each 50 Hz sample is paired with the newest camera frame available at that instant (frame
   tick <= sample tick);
4. input x_i = the follower's (theta, omega, tau^res) at sample i, target y_i = the leader's at
   sample i + 1 (the next step, 20 ms later);
5. sequences are padded by repeating their last value to L = round(mean + 2 std) of the training
   sequences' lengths; longer sequences are cut, and the number cut is reported;
6. of a demonstration whose approach detoured (bilateral.task.Detour), the number of leading
   steps whose target lies on the way to the decoy is kept (``decoy_steps``), so the trainer
   can leave them out of the loss (TrainConfig.skip_decoy_leg).

An episode that cannot be read (corrupt, unfinished, off-schema) is skipped with a warning that
names it and why (``TrainingSet.skipped``); ``strict=True`` (``bilateral-train --strict``) makes
it an error instead.

Feature order of the 24 joint features: [theta_0..theta_7, omega_0..omega_7, tau_0..tau_7].
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bilateral.recorder import TICKS_PER_FRAME
from bilateral.storage import EpisodeError, list_episodes, read_episode
from controllers.filters import SignalLowPass
from controllers.hybrid import RESPONSE_SIZE, pack_response

N_FEATURES = RESPONSE_SIZE  # the follower's response: controllers.hybrid's layout


class DatasetError(ValueError):
    """The dataset directory is missing, empty, or inconsistent."""


class SkippedEpisodeWarning(UserWarning):
    """An unreadable episode was left out of the training set."""


@dataclass(frozen=True)
class BuilderConfig:
    decimation: int = TICKS_PER_FRAME  # 500 Hz -> 50 Hz (paper: every 10 steps)
    lowpass_hz: float = 10.0
    lowpass_order: int = 2
    offsets: tuple[int, ...] | None = None  # None: all `decimation` offsets


@dataclass
class TrainingSet:
    """Padded 50 Hz sequences. S sequences of length L (= ``seq_len``)."""

    inputs: np.ndarray  # (S, L, 24) float32, follower features at step i
    targets: np.ndarray  # (S, L, 24) float32, leader features at step i + 1
    image_index: np.ndarray  # (S, L) int64 into ``frames``
    frames: np.ndarray  # (F, 64, 64, 3) uint8, all demonstrations' frames
    lengths: np.ndarray  # (S,) length before padding / cutting
    split: np.ndarray  # (S,) "train" or "val"
    episode: np.ndarray  # (S,) index into ``files``
    offset: np.ndarray  # (S,) phase offset 0..9
    files: list[str] = field(default_factory=list)
    seq_len: int = 0
    n_cut: int = 0
    config: BuilderConfig = BuilderConfig()
    #: (file, reason) of every episode left out because it could not be read.
    skipped: list[tuple[str, str]] = field(default_factory=list)
    #: (S,) leading steps of each sequence whose target (the leader at i + 1) comes before the
    #: hand is above the decoy of a detoured demonstration; 0 for straight ones. None: zeros.
    decoy_steps: np.ndarray | None = None

    def subset(self, split: str) -> np.ndarray:
        return np.flatnonzero(self.split == split)


def joint_features(theta: np.ndarray, omega: np.ndarray, tau_res: np.ndarray) -> np.ndarray:
    """(..., 8) x 3 -> (..., 24) in the response layout (controllers.hybrid.pack_response)."""
    return pack_response(theta, omega, tau_res)


def filter_episode(ep, config: BuilderConfig) -> tuple[np.ndarray, np.ndarray]:
    """Low-pass filtered 500 Hz features (N, 24) of the leader and the follower."""
    out = []
    for arm in (0, 1):
        x = joint_features(ep.theta[:, arm], ep.omega[:, arm], ep.tau_res[:, arm])
        lp = SignalLowPass(N_FEATURES, config.lowpass_hz, config.lowpass_order)
        lp.reset(x[0])
        out.append(lp.filter(x))
    return out[0], out[1]


def episode_sequences(ep, config: BuilderConfig, frame_base: int = 0):
    """(inputs, targets, image_index, offset, decoy_steps) for every phase offset of one
    episode (decoy_steps: see TrainingSet.decoy_steps)."""
    leader, follower = filter_episode(ep, config)
    offsets = config.offsets if config.offsets is not None else range(config.decimation)
    detour_until_s = float(ep.attrs.get("detour_until_s", 0.0))
    sequences = []
    for o in offsets:
        ticks = np.arange(o, ep.n_samples, config.decimation)
        if ticks.size < 2:
            continue
        # Newest frame taken at or before each sample tick.
        frame = np.searchsorted(ep.image_tick, ticks[:-1], side="right") - 1
        decoy = int(np.sum(ep.time[ticks[1:]] < detour_until_s))
        sequences.append((follower[ticks[:-1]], leader[ticks[1:]], frame + frame_base, o, decoy))
    return sequences


def padded_length(lengths: np.ndarray) -> int:
    """The paper's padding length: mean + 2 std of the sequence lengths, rounded."""
    return int(round(float(np.mean(lengths) + 2.0 * np.std(lengths))))


def build_training_set(
    source: str | Path | list,
    config: BuilderConfig = BuilderConfig(),
    seq_len: int | None = None,
    strict: bool = False,
) -> TrainingSet:
    """Build from a dataset directory (its ``episodes/``), an episode directory, or a list of
    episode files. ``seq_len`` overrides the padding length (e.g. a checkpoint's). Unreadable
    episodes are skipped with a :class:`SkippedEpisodeWarning` (``strict``: the
    :class:`EpisodeError` is raised)."""
    files = episode_files(source)
    episodes, skipped = read_readable(files, read_episode, strict)
    files = [f for f in files if str(f) not in {s for s, _ in skipped}]
    if not files:
        raise DatasetError(
            f"{source}: no readable episodes; skipped: " + "; ".join(r for _, r in skipped)
        )
    per_seq, frames, frame_base = [], [], 0
    for e, ep in enumerate(episodes):
        frames.append(ep.images)
        for x, y, idx, o, decoy in episode_sequences(ep, config, frame_base):
            per_seq.append((x, y, idx, o, e, ep.attrs["split"], decoy))
        frame_base += ep.images.shape[0]
    if not per_seq:
        raise DatasetError(f"{source}: the episodes hold no sequences")
    lengths = np.array([len(s[0]) for s in per_seq])
    split = np.array([s[5] for s in per_seq])
    if seq_len is None:
        train = lengths[split == "train"]
        if train.size == 0:
            raise DatasetError(f"{source}: no training episodes (split 'train')")
        seq_len = padded_length(train)
    n = len(per_seq)
    inputs = np.zeros((n, seq_len, N_FEATURES), np.float32)
    targets = np.zeros((n, seq_len, N_FEATURES), np.float32)
    image_index = np.zeros((n, seq_len), np.int64)
    for k, (x, y, idx, *_) in enumerate(per_seq):
        m = min(len(x), seq_len)
        for dst, src in ((inputs, x), (targets, y), (image_index, idx)):
            dst[k, :m] = src[:m]
            dst[k, m:] = src[m - 1]  # pad by repeating the last value
    return TrainingSet(
        inputs,
        targets,
        image_index,
        np.concatenate(frames),
        lengths,
        split,
        np.array([s[4] for s in per_seq]),
        np.array([s[3] for s in per_seq]),
        [str(f) for f in files],
        seq_len,
        int(np.sum(lengths > seq_len)),
        config,
        skipped,
        np.array([min(s[6], seq_len) for s in per_seq]),
    )


def read_readable(files, read, strict: bool = False) -> tuple[list, list[tuple[str, str]]]:
    """``read(path)`` of every file; one that raises :class:`EpisodeError` is skipped with a
    :class:`SkippedEpisodeWarning` (``strict``: the error is raised). Returns the results and
    the (file, reason) of every skipped one."""
    results, skipped = [], []
    for path in files:
        try:
            results.append(read(path))
        except EpisodeError as exc:
            if strict:
                raise
            skipped.append((str(path), str(exc)))
            warnings.warn(f"skipped {exc}", SkippedEpisodeWarning, stacklevel=3)
    return results, skipped


def episode_files(source) -> list[Path]:
    """The episode files of a dataset directory (its ``episodes/``), an episode directory, one
    episode file, or a list of files; :class:`DatasetError` when there are none."""
    if isinstance(source, (list, tuple)):
        files = [Path(p) for p in source]
    else:
        source = Path(source)
        if not source.exists():
            raise DatasetError(f"{source}: no such dataset directory")
        if source.is_file():
            files = [source]
        else:
            directory = source / "episodes" if (source / "episodes").is_dir() else source
            files = list_episodes(directory)
            if not files:
                raise DatasetError(f"{source}: no episode files (episodes/episode_*.h5)")
    return files


__all__ = [
    "BuilderConfig",
    "DatasetError",
    "EpisodeError",
    "SkippedEpisodeWarning",
    "TrainingSet",
    "build_training_set",
    "padded_length",
]
