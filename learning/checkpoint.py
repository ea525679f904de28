"""Checkpoints: weights, optimiser, normalisation, configuration and the data they came from."""

from __future__ import annotations

from pathlib import Path

import torch

from learning.config import Config, ConfigError
from learning.models import Policy

CHECKPOINT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint is missing, unreadable, or does not match the model or data."""


def save_checkpoint(
    path: Path, policy: Policy, optimizer, config: Config, epoch: int, extra: dict
) -> None:
    """Write atomically (temporary file, then rename)."""
    state = {
        "version": CHECKPOINT_VERSION,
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
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save(state, tmp)
    tmp.replace(path)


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


def policy_from_checkpoint(path: str | Path, map_location="cpu") -> tuple[Policy, dict]:
    """The trained policy (eval mode, fused for stepping) and the checkpoint's contents."""
    state = load_checkpoint(path, map_location)
    return policy_from_state(state, path), state


def policy_from_state(state: dict, path: str | Path) -> Policy:
    """The trained policy (eval mode, fused) from a checkpoint's loaded contents; ``path``
    names it in errors."""
    try:
        config = Config.from_dict(state["config"], f"{path}: config")
    except (ConfigError, TypeError) as exc:
        raise CheckpointError(str(exc)) from None
    policy = Policy(config.model)
    try:
        policy.load_state_dict(state["model"])
    except RuntimeError as exc:
        raise CheckpointError(
            f"{path}: weights do not match the model in its config ({str(exc).splitlines()[0]})"
        ) from None
    policy.eval()
    policy.fuse()
    return policy
