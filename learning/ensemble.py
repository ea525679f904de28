"""Prediction ensembles: several trained policies acting as one.

An ensemble file (TOML) names member checkpoints, paths relative to the file::

    # an ensemble of two seeds of one recipe
    members = [
      "../../table1_long/models/mlp-w-s4-e600.pt",
      "../../table1_long/models/mlp-w-s5-e600.pt",
    ]

At each 50 Hz step every member gets the same filtered joint features and camera frame and
keeps its own LSTM state; the command is the uniform mean of the members' denormalised
predictions (theta, omega, tau^res). Members must be of one policy family; a chunked
ensemble averages the members' chunks before temporal ensembling
(learning.chunked.ChunkStepper). Seeds of one configuration land in different basins, so
their weights cannot be averaged (``bilateral-average`` averages epochs of *one* run); their
predictions can. Each member normalises and denormalises with its own buffers, so members
trained on different data are allowed; what the runner needs must agree: the episode length,
the training-set builder's low-pass filter and the image input mode.

:func:`learning.runner.load_policy` loads either a checkpoint or an ensemble file;
``bilateral-eval`` and ``bilateral-run`` take both.
"""

from __future__ import annotations

import hashlib
import os
import tomllib
from pathlib import Path

import torch

from learning.checkpoint import CheckpointError, load_checkpoint, runner_settings
from learning.config import IMAGE_FEATURES

ENSEMBLE_SUFFIX = ".toml"


class EnsemblePolicy:
    """The members of an ensemble file. For the ``lstm`` family it is also the members' mean
    prediction, with the :class:`learning.models.Policy` step interface that
    :class:`learning.runner.LSTMStepper` uses (``encode``, ``initial_state``, ``step``); other
    families combine ``members`` in their own stepper (learning.families)."""

    def __init__(self, members: list) -> None:
        if not members:
            raise ValueError("an ensemble needs at least one member")
        self.members = list(members)
        self.cfg = members[0].cfg  # the runner reads cfg.image_frames; members agree on it

    def eval(self) -> EnsemblePolicy:
        for m in self.members:
            m.eval()
        return self

    @torch.no_grad()
    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """(..., 64, 64, 3) uint8 -> the members' image features side by side
        (..., members x IMAGE_FEATURES)."""
        return torch.cat([m.encode(images) for m in self.members], dim=-1)

    def initial_state(self, batch: int = 1, device=None) -> list:
        return [m.initial_state(batch, device) for m in self.members]

    @torch.no_grad()
    def step(self, joints_raw: torch.Tensor, image, state: list, features=None):
        """One 50 Hz step of every member -> (B, 24) mean denormalised prediction, new states.
        ``features`` (from :meth:`encode`) replaces the frame, split back per member."""
        if features is not None:
            split = torch.split(features, IMAGE_FEATURES, dim=-1)
        preds, states = [], []
        for k, (member, member_state) in enumerate(zip(self.members, state, strict=True)):
            pred, new = member.step(
                joints_raw,
                image,
                member_state,
                features=None if features is None else split[k],
            )
            preds.append(pred)
            states.append(new)
        return torch.stack(preds).mean(dim=0), states


def is_ensemble_file(path: str | Path) -> bool:
    return Path(path).suffix == ENSEMBLE_SUFFIX


def ensemble_text(path: str | Path, members: list[Path], comment: str = "") -> str:
    """The TOML of an ensemble file at ``path`` naming ``members`` relative to its folder
    (so a folder of checkpoints and its ensemble files can be moved together); ``comment``
    lines go above, each prefixed with ``#``."""
    folder = Path(path).resolve().parent
    lines = [f"# {line}".rstrip() for line in comment.splitlines()]
    lines.append("members = [")
    for m in members:
        rel = Path(os.path.relpath(Path(m).resolve(), folder)).as_posix()
        lines.append(f"  {_toml_string(rel)},")
    return "\n".join(lines + ["]", ""])


def _toml_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def ensemble_members(path: str | Path) -> list[Path]:
    """The member checkpoints an ensemble file names (resolved against the file's folder);
    :class:`CheckpointError` naming the file and field when it is unusable."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such ensemble file")
    try:
        doc = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"{path}: not a TOML ensemble file ({exc})") from None
    unknown = sorted(set(doc) - {"members"})
    if unknown:
        raise CheckpointError(f"{path}: unknown key(s) {unknown}; an ensemble file has 'members'")
    members = doc.get("members")
    if not isinstance(members, list) or not members or not all(isinstance(m, str) for m in members):
        raise CheckpointError(
            f"{path}: 'members' must be a non-empty list of checkpoint paths, got {members!r}"
        )
    resolved = [(path.parent / m) for m in members]
    for m, r in zip(members, resolved, strict=True):
        if is_ensemble_file(r):
            raise CheckpointError(f"{path}: member {m!r} is an ensemble file; name checkpoints")
    return resolved


def member_states(path: str | Path) -> tuple[list[Path], list[dict]]:
    """The members' paths and loaded contents; :class:`CheckpointError` naming the ensemble
    file and the member when one is unusable or disagrees with the first on what the runner
    reads (:func:`learning.runner.runner_settings`)."""
    members = ensemble_members(path)
    states = []
    for m in members:
        try:
            states.append(load_checkpoint(m))
        except CheckpointError as exc:
            raise CheckpointError(f"{path}: member {exc}") from None
    first = runner_settings(states[0])
    for m, s in zip(members[1:], states[1:], strict=True):
        for key, value in runner_settings(s).items():
            if value != first[key]:
                raise CheckpointError(
                    f"{path}: member {m} has {key} = {value!r}, the first member "
                    f"{members[0]} has {first[key]!r}; members must agree on it"
                )
    return members, states


def stand_in(members: list[Path], states: list[dict]) -> dict:
    # The first member's contents label the row; ``ensemble`` lists the members.
    return {**states[0], "model": None, "ensemble": [str(m) for m in members]}


def ensemble_state(path: str | Path) -> dict:
    """An ensemble's stand-in for a checkpoint's contents: the first member's (its config
    labels the row), with ``ensemble`` = the member paths (see :func:`member_states`)."""
    return stand_in(*member_states(path))


def policy_state(path: str | Path) -> dict:
    """The checkpoint's contents, or an ensemble's stand-in (:func:`ensemble_state`)."""
    return ensemble_state(path) if is_ensemble_file(path) else load_checkpoint(path)


def policy_digest(path: str | Path) -> str:
    """SHA-256 that changes when the policy changes: a checkpoint's bytes, or an ensemble
    file's bytes followed by each member's."""
    h = hashlib.sha256(Path(path).read_bytes())
    if is_ensemble_file(path):
        for m in ensemble_members(path):
            h.update(m.read_bytes())
    return h.hexdigest()
