"""A policy family defined outside the package: ridge regression, registered as ``linear``.

The worked example of docs/policy_families.md (tests/test_families.py runs it through
``bilateral-train``, ``bilateral-eval`` and the runner). The policy maps the follower's
normalised 24 features and an 8x8 grey thumbnail of the camera frame linearly to the leader's
next normalised (theta, omega, tau^res); its "training" is one least-squares solve. Use::

    PYTHONPATH=docs/examples BILATERAL_POLICY_FAMILIES=linear_family \\
        bilateral-train --family linear --preset default --data DATA --out RUN
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np
import torch
from torch import nn

from learning.checkpoint import save_checkpoint
from learning.config import Config, ConfigError, TrainConfig
from learning.families import PolicyFamily, register_family
from learning.trainer import dataset_fingerprint, normalisation

THUMB = 8  # the frame is averaged down to THUMB x THUMB grey pixels


@dataclass(frozen=True)
class LinearConfig:
    FAMILY: ClassVar[str] = "linear"  # the registry checks that it names the family

    ridge: float = 1e-3  # Tikhonov weight of the least-squares solve

    def validate(self) -> None:
        if not self.ridge >= 0:
            raise ConfigError(f"[model] ridge must be >= 0, got {self.ridge}")


class LinearPolicy(nn.Module):
    def __init__(self, cfg: LinearConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.linear = nn.Linear(24 + THUMB * THUMB, 24)
        for name in ("in_mean", "in_std", "out_mean", "out_std"):  # the buffers every family has
            self.register_buffer(name, (torch.zeros if "mean" in name else torch.ones)(24))

    def thumbnail(self, frames: torch.Tensor) -> torch.Tensor:
        """(N, 64, 64, 3) uint8 -> (N, 64) grey thumbnails in [0, 1]."""
        grey = frames.float().mean(-1) / 255.0
        return (
            grey.reshape(len(frames), THUMB, 64 // THUMB, THUMB, 64 // THUMB)
            .mean((2, 4))
            .flatten(1)
        )

    @torch.no_grad()
    def command(self, features: torch.Tensor, frames: torch.Tensor) -> torch.Tensor:
        x = torch.cat([(features - self.in_mean) / self.in_std, self.thumbnail(frames)], -1)
        return self.linear(x) * self.out_std + self.out_mean


class LinearStepper:
    """The run-time contract (learning.families.PolicyStepper): no state between steps."""

    def __init__(self, policies: list[LinearPolicy]) -> None:
        self.policies = policies

    def reset(self) -> None:
        pass

    def act(self, features: np.ndarray, frame: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(features, dtype=torch.float32)[None]
        image = torch.as_tensor(frame)[None]
        return np.mean([p.command(x, image)[0].numpy() for p in self.policies], axis=0)


class LinearTrainer:
    """``run`` solves the least squares once and writes ``best.pt`` / ``last.pt`` with what the
    runner reads (``seq_len``, ``normalisation``, ``builder``)."""

    def __init__(self, config, data, out, device, dist=None, resume=False) -> None:
        self.config, self.data, self.out = config, data, out
        self.policy = LinearPolicy(config.model)
        self.best_val = math.inf

    def _design(self, split: str):
        rows = self.data.subset(split)
        xs, ys, images = [], [], []
        for r in rows:
            m = min(int(self.data.lengths[r]), self.data.seq_len)
            xs.append(self.data.inputs[r, :m])
            ys.append(self.data.targets[r, :m])
            images.append(self.data.frames[self.data.image_index[r, :m]])
        p = self.policy
        x = (torch.as_tensor(np.concatenate(xs)) - p.in_mean) / p.in_std
        thumbs = p.thumbnail(torch.as_tensor(np.concatenate(images)))
        y = (torch.as_tensor(np.concatenate(ys)) - p.out_mean) / p.out_std
        return torch.cat([x, thumbs, torch.ones(len(x), 1)], -1).double(), y.double()

    def run(self, epochs=None, progress=True, max_minutes=None, stop=None) -> list[dict]:
        norm = normalisation(self.data, self.config.train.std_floor)
        for key, value in norm.items():
            getattr(self.policy, key).copy_(torch.as_tensor(value, dtype=torch.float32))
        a, y = self._design("train")
        reg = self.config.model.ridge * torch.eye(a.shape[1], dtype=a.dtype)
        w = torch.linalg.solve(a.T @ a + reg, a.T @ y)  # (24 + 64 + 1, 24)
        self.policy.linear.weight.data.copy_(w[:-1].T.float())
        self.policy.linear.bias.data.copy_(w[-1].float())
        val_rows = self.data.subset("val")
        a_val, y_val = self._design("val" if len(val_rows) else "train")
        self.best_val = float(((a_val @ w - y_val) ** 2).mean())
        history = [
            {"epoch": 0, "train_loss": float(((a @ w - y) ** 2).mean()), "val_loss": self.best_val}
        ]
        extra = {
            "seq_len": self.data.seq_len,
            "normalisation": {k: v.tolist() for k, v in norm.items()},
            "dataset": dataset_fingerprint(self.data),
            "builder": self.data.config.__dict__,
            "history": history,
        }
        self.out.mkdir(parents=True, exist_ok=True)
        for name in ("best.pt", "last.pt"):
            save_checkpoint(self.out / name, self.policy, None, self.config, 0, extra)
        (self.out / "config.json").write_text(json.dumps(self.config.to_dict(), indent=1))
        return history


def linear_preset(name: str, encoder: str = "mlp", each_layer_input: bool = True) -> Config:
    if name != "default":
        raise ConfigError(f"unknown preset {name!r} for the linear family; expected 'default'")
    return Config(LinearConfig(), replace(TrainConfig(), epochs=1))


register_family(
    PolicyFamily(
        name="linear",
        model_config=LinearConfig,
        train_config=TrainConfig,
        preset=linear_preset,
        presets=("default",),
        build=LinearPolicy,
        prepare=lambda policy: None,
        trainer=LinearTrainer,
        stepper=lambda policies, state, image_lowpass_hz=0.0: LinearStepper(policies),
        label=lambda model: {"encoder": "linear (8x8 thumbnail)", "each_layer_input": "-"},
        description="ridge regression on the features and a thumbnail (an example)",
    ),
    replace=True,  # importing the module twice (a test, then a worker) is allowed
)
