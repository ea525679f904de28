"""Policy families: the one registry from a family's name to what the stack needs of it.

A *family* is a policy architecture. Everything outside the family's own modules reaches it
through :class:`PolicyFamily`: ``bilateral-train`` (presets, configuration, the trainer and its
loss of a batch), checkpoints (the ``family`` key; absent means ``lstm``, so every checkpoint
written before families existed loads as the each-layer LSTM), ``bilateral-run``, ``-eval``,
``-select`` and ensembles (the run-time :class:`PolicyStepper`), and the table's row label.

Built in:

- ``lstm``: the paper's each-layer-input LSTM (learning.models, learning.train).
- ``chunked``: a Bi-ACT-style chunked transformer (learning.chunked, learning.chunked_train).

A family from outside the package registers itself before the commands run (docs/policy_families.md
has the worked example; tests/test_families.py runs it)::

    from learning.families import PolicyFamily, register_family
    register_family(PolicyFamily(name="mine", ...))

The run-time contract every family implements (:class:`PolicyStepper`): ``reset()`` at the
start of an episode, then one ``act(features, frame)`` per 50 Hz step, from the follower's 24
filtered features (theta, omega, tau^res; learning.dataset's layout) and the 64x64x3 uint8
camera frame to the leader's next (theta, omega, tau^res) (24,) in rad, rad/s and Nm. The
filter and the feature layout stay in :class:`learning.runner.PolicyRunner`, shared by every
family.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from learning.config import DEFAULT_FAMILY, Config, ConfigError


class PolicyStepper(Protocol):
    """One episode of a trained policy, stepped at 50 Hz (see module docstring)."""

    def reset(self) -> None: ...

    def act(self, features: np.ndarray, frame: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class PolicyFamily:
    """Everything the stack needs of one policy architecture.

    - ``model_config`` / ``train_config``: frozen dataclasses with ``validate()`` (raising
      :class:`learning.config.ConfigError`); ``model_config.FAMILY`` must equal ``name``.
    - ``preset(name, encoder, each_layer_input) -> Config`` and the names in ``presets``.
    - ``build(model_config) -> torch.nn.Module``: an untrained policy whose state dict holds the
      weights and the normalisation buffers ``in_mean``, ``in_std``, ``out_mean``, ``out_std``.
    - ``prepare(module)``: called once after the weights are loaded (eval mode is set already).
    - ``trainer``: a class taking ``(config, data, out, device, dist=None, resume=False)`` with
      ``run(epochs=, progress=, max_minutes=, stop=) -> history``, ``best_val`` and ``policy``;
      learning.train.Trainer is the base that saves, logs and resumes, so a family's trainer
      mostly supplies its batches and its loss.
    - ``stepper(policies, state, image_lowpass_hz) -> PolicyStepper``: ``policies`` is the list
      of loaded members (one for a checkpoint, several for an ensemble: the family decides how
      members combine), ``state`` the first member's checkpoint contents.
    - ``label(model_config) -> {"encoder": str, "each_layer_input": str}``: Table I's row header.
    - ``attribution``: whether ``bilateral-attribution`` applies (it reads LSTM layers).
    """

    name: str
    model_config: type
    train_config: type
    preset: Callable[[str, str, bool], Any]
    presets: tuple[str, ...]
    build: Callable[[Any], Any]
    prepare: Callable[[Any], None]
    trainer: Callable[..., Any]
    stepper: Callable[[list, dict, float], PolicyStepper]
    label: Callable[[Any], dict]
    attribution: bool = False
    description: str = ""


#: Modules to import (comma-separated) before the first lookup; each registers its families
#: at import. Set it for the command-line tools and evaluation workers (new processes) to see
#: a family defined outside the package: ``BILATERAL_POLICY_FAMILIES=mylab.policies``.
PLUGIN_ENV = "BILATERAL_POLICY_FAMILIES"

_FAMILIES: dict[str, PolicyFamily] = {}
_PLUGINS_LOADED = False


def register_family(family: PolicyFamily, replace: bool = False) -> PolicyFamily:
    """Add ``family`` to the registry (``replace`` allows a new definition under a used name)."""
    if getattr(family.model_config, "FAMILY", None) != family.name:
        raise ValueError(
            f"family {family.name!r}: its model_config {family.model_config.__name__} must have "
            f"the class attribute FAMILY = {family.name!r}"
        )
    _builtins()
    if family.name in _FAMILIES and not replace:
        raise ValueError(f"family {family.name!r} is already registered")
    _FAMILIES[family.name] = family
    return family


def _registry() -> dict[str, PolicyFamily]:
    """The built-ins, then once per process the modules ``PLUGIN_ENV`` names."""
    global _PLUGINS_LOADED
    _builtins()
    if not _PLUGINS_LOADED:
        _PLUGINS_LOADED = True
        import importlib
        import os

        for module in filter(None, (m.strip() for m in os.environ.get(PLUGIN_ENV, "").split(","))):
            try:
                importlib.import_module(module)
            except ImportError as exc:
                raise ImportError(
                    f"{PLUGIN_ENV}: cannot import policy-family module {module!r} ({exc})"
                ) from exc
    return _FAMILIES


def get_family(name: str) -> PolicyFamily:
    """The registered family ``name``; KeyError naming the known ones otherwise."""
    families = _registry()
    if name not in families:
        raise KeyError(
            f"unknown policy family {name!r}; registered: {sorted(families)} (a family from "
            f"outside the package: set {PLUGIN_ENV} to the module that registers it)"
        )
    return families[name]


def family_names() -> list[str]:
    return sorted(_registry())


def family_of_state(state: dict) -> PolicyFamily:
    """The family of a checkpoint's contents (its ``family`` key; absent: ``lstm``)."""
    return get_family(state.get("family", DEFAULT_FAMILY))


def config_from_dict(data: dict, source: str = "config") -> Config:
    """A configuration of any family: its top-level ``family`` (absent: ``lstm``) picks the
    dataclasses from the registry (:class:`ConfigError` naming ``source`` otherwise)."""
    name = data.get("family", DEFAULT_FAMILY)
    try:
        family = get_family(name)
    except KeyError as exc:
        raise ConfigError(f"{source}: family: {exc.args[0]}") from None
    return Config.from_dict(data, source, family.model_config, family.train_config)


def resolve_config(
    family: str,
    preset: str,
    encoder: str,
    each_layer_input: bool,
    config_path: str | Path | None = None,
    *,
    epochs: int | None = None,
    seed: int | None = None,
    max_minutes: float | None = None,
) -> Config:
    """The configuration ``bilateral-train`` trains with: the family's preset for the encoder
    and image input, the ``--config`` TOML over it, then ``--epochs``, ``--seed`` and
    ``--max-minutes`` (each where given). The one resolution chain, shared by every caller that
    must predict a training's configuration. :class:`ConfigError` names a bad field."""
    from dataclasses import replace

    config = get_family(family).preset(preset, encoder, each_layer_input)
    if config_path is not None:
        config = config.overridden(config_path)
    given = {"epochs": epochs, "seed": seed, "max_minutes": max_minutes}
    overrides = {k: v for k, v in given.items() if v is not None}
    if overrides:
        config = Config(config.model, replace(config.train, **overrides))
        config.validate()
    return config


# ----------------------------------------------------------------------------- built-ins
def _builtins() -> None:
    if "lstm" not in _FAMILIES:
        _FAMILIES["lstm"] = _lstm_family()
    if "chunked" not in _FAMILIES:
        _FAMILIES["chunked"] = _chunked_family()


def _lstm_label(model) -> dict:
    encoder = "CNN + MLP" if model.encoder == "mlp" else "CNN + spatial softmax"
    mask = model.mask()
    if all(mask):
        each = "w/"
    elif not any(mask[1:]):
        each = "w/o"
    else:  # a partial mask: which layers (LSTM 1..L, then the output layer) get the image
        each = "layers " + "".join("1" if m else "0" for m in mask)
    return {"encoder": encoder, "each_layer_input": each}


def _lstm_trainer(*args, **kwargs):
    from learning.trainer import Trainer

    return Trainer(*args, **kwargs)


def _lstm_stepper(policies: list, state: dict, image_lowpass_hz: float = 0.0):
    from learning.ensemble import EnsemblePolicy
    from learning.lstm_stepper import LSTMStepper

    policy = policies[0] if len(policies) == 1 else EnsemblePolicy(policies)
    return LSTMStepper(policy, image_lowpass_hz)


def _lstm_build(model):
    from learning.models import Policy

    return Policy(model)


def _lstm_family() -> PolicyFamily:
    from learning.config import PRESETS, ModelConfig, TrainConfig, preset

    return PolicyFamily(
        name="lstm",
        model_config=ModelConfig,
        train_config=TrainConfig,
        preset=preset,
        presets=PRESETS,
        build=_lstm_build,
        prepare=lambda policy: policy.fuse(),
        trainer=_lstm_trainer,
        stepper=_lstm_stepper,
        label=_lstm_label,
        attribution=True,
        description="the paper's each-layer-input LSTM (next-step target)",
    )


def _chunked_trainer(*args, **kwargs):
    from learning.chunked_train import ChunkTrainer

    return ChunkTrainer(*args, **kwargs)


def _chunked_family() -> PolicyFamily:
    from learning import chunked

    return PolicyFamily(
        name="chunked",
        model_config=chunked.ChunkedConfig,
        train_config=chunked.ChunkedTrainConfig,
        preset=chunked.chunked_preset,
        presets=chunked.CHUNKED_PRESETS,
        build=chunked.ChunkedTransformer,
        prepare=lambda policy: None,
        trainer=_chunked_trainer,
        stepper=chunked.chunked_stepper,
        label=chunked.chunked_label,
        attribution=False,
        description="Bi-ACT-style chunked transformer with temporal ensembling",
    )
