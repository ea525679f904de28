"""Checkpoints: weights, optimiser, normalisation, configuration and the data they came from.

Writing and reading the file only; turning a checkpoint into a policy goes through its family
(learning.runner.policy_from_checkpoint, the one door)."""

from __future__ import annotations

import os
import secrets
from pathlib import Path

import torch

from bilateral.storage import fsync_dir
from learning.config import DEFAULT_FAMILY, Config

CHECKPOINT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint is missing, unreadable, or does not match the model or data."""


def save_checkpoint(
    path: Path, policy: torch.nn.Module, optimizer, config: Config, epoch: int, extra: dict
) -> None:
    """Write atomically (temporary file, then rename). ``family`` names the policy family
    (learning.families); a checkpoint without it is of the each-layer LSTM."""
    state = {
        "version": CHECKPOINT_VERSION,
        "family": config.family,
        "config": config.to_dict(),
        "model": policy.state_dict(),
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
        "epoch": epoch,
        **extra,
    }
    save_checkpoint_state(path, state)


def save_checkpoint_state(path: Path, state: dict) -> None:
    """Write a checkpoint's contents atomically (temporary file, then rename), so a reader or
    a killed writer never leaves a half-written file under ``path``."""
    path = Path(path)
    # One temporary name per writer: two processes saving beside each other never share one.
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        with tmp.open("wb") as f:
            torch.save(state, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    fsync_dir(path.parent)


def load_checkpoint(path: str | Path, map_location="cpu") -> dict:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint")
    try:
        state = torch.load(path, map_location=map_location, weights_only=False)
    except Exception as exc:  # torch raises many types for a corrupt file
        raise CheckpointError(f"{path}: not a readable checkpoint ({exc})") from None
    if not isinstance(state, dict) or state.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(
            f"{path}: not a checkpoint of this project (version "
            f"{state.get('version') if isinstance(state, dict) else None})"
        )
    for key in ("config", "model", "seq_len", "normalisation"):
        if key not in state:
            raise CheckpointError(f"{path}: missing {key!r}")
    return state


def runner_settings(state: dict) -> dict:
    """What a checkpoint's contents set in the runner (learning.runner.PolicyRunner): the
    policy family, the episode length [50 Hz steps], the training-set builder's low-pass
    filter (defaults: the builder's) and the image input. Ensemble members must agree on it."""
    builder = state.get("builder", {})
    return {
        "family": state.get("family", DEFAULT_FAMILY),
        "seq_len": int(state["seq_len"]),
        "lowpass_hz": float(builder.get("lowpass_hz", 10.0)),
        "lowpass_order": int(builder.get("lowpass_order", 2)),
        "image_frames": state.get("config", {}).get("model", {}).get("image_frames", "live"),
    }


def training_seed(state: dict) -> int | None:
    """The training seed recorded in a checkpoint's config, or None."""
    seed = state.get("config", {}).get("train", {}).get("seed")
    return None if seed is None else int(seed)
