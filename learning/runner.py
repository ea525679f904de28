"""The policy's run-time contract, in one place: what a trained checkpoint needs to act.

:class:`PolicyRunner` owns the live low-pass filter with the checkpoint's builder settings (the
filter the training-set builder applied, primed at the first sample as the builder does), the
24-value feature layout (theta, omega, tau^res of the follower) and the episode length the
policy was trained for, for every policy family; what a family keeps between steps (the LSTM
state, the chunk history) lives in its stepper (learning.families.PolicyStepper), and
normalisation and denormalisation in the policy's buffers. Autonomous mode, evaluation and the
demo go through it::

    runner = PolicyRunner.load("runs/x/best.pt")
    runner.reset()
    every 2 ms:   features = runner.observe(theta, omega, tau_res)    # (24,) filtered
    every 20 ms:  command = runner.act(frame)                         # (24,) leader's next
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from bilateral.recorder import TICKS_PER_FRAME
from controllers.filters import SignalLowPass
from controllers.params import ControllerParams
from controllers.safety import CommandGuard
from learning.checkpoint import CheckpointError, load_checkpoint, runner_settings
from learning.config import Config, ConfigError
from learning.dataset import N_FEATURES, joint_features
from learning.families import config_from_dict, family_of_state, get_family
from learning.lstm_stepper import LSTMStepper, check_image_lowpass_hz
from robot_model import spec

__all__ = [
    "LSTMStepper",
    "PolicyRunner",
    "check_image_lowpass_hz",
    "checkpoint_config",
    "load_policy",
    "policy_from_checkpoint",
    "policy_from_state",
    "runner_settings",
]


def checkpoint_config(state: dict, path: str | Path) -> Config:
    """The configuration a checkpoint's contents hold, of the family its ``family`` key names
    (absent: ``lstm``); :class:`CheckpointError` naming ``path`` when unusable."""
    try:
        return config_from_dict(
            {**state["config"], "family": state.get("family", "lstm")}, f"{path}: config"
        )
    except ConfigError as exc:
        raise CheckpointError(str(exc)) from None


def policy_from_state(state: dict, path: str | Path) -> torch.nn.Module:
    """The trained policy (eval mode, prepared by its family) from a checkpoint's loaded
    contents; ``path`` names it in errors. The family's builder makes the module."""
    config = checkpoint_config(state, path)
    family = get_family(config.family)
    policy = family.build(config.model)
    try:
        policy.load_state_dict(state["model"])
    except RuntimeError as exc:
        raise CheckpointError(
            f"{path}: weights do not match the model in its config ({str(exc).splitlines()[0]})"
        ) from None
    policy.eval()
    family.prepare(policy)
    return policy


def policy_from_checkpoint(path: str | Path, map_location="cpu") -> tuple[torch.nn.Module, dict]:
    """The trained policy (eval mode, prepared for stepping) and the checkpoint's contents."""
    state = load_checkpoint(path, map_location)
    return policy_from_state(state, path), state


def load_policy(path: str | Path) -> tuple:
    """A checkpoint (``*.pt``) or an ensemble file (``*.toml``) -> (policy, state), each file
    read once: the one door through which ``bilateral-run``, ``-eval``, ``-select`` and the
    demo load a policy of any family (:class:`PolicyRunner` takes the pair)."""
    from learning.ensemble import EnsemblePolicy, is_ensemble_file, member_states, stand_in

    if not is_ensemble_file(path):
        return policy_from_checkpoint(path)
    members, states = member_states(path)
    policy = EnsemblePolicy([policy_from_state(s, m) for m, s in zip(members, states, strict=True)])
    return policy, stand_in(members, states)


class PolicyRunner:
    """A trained policy of any family stepping at 50 Hz on features observed at 500 Hz."""

    def __init__(
        self, policy, state: dict, image_lowpass_hz: float = 0.0, members: list | None = None
    ) -> None:
        """``policy`` is the loaded module (or ensemble) and ``state`` its checkpoint contents
        (an ensemble's stand-in); ``members`` the ensemble's member modules (default: the
        ensemble's ``members``, or ``[policy]``). ``image_lowpass_hz``: see
        :class:`LSTMStepper` (the ``lstm`` family only)."""
        settings = runner_settings(state)
        self.policy, self.state = policy, state
        self.family = family_of_state(state)
        if members is None:
            members = list(getattr(policy, "members", [policy]))
        self.stepper = self.family.stepper(members, state, image_lowpass_hz)
        #: Filter settings the training data was built with (defaults: the builder's).
        self.lowpass_hz = settings["lowpass_hz"]
        self.lowpass_order = settings["lowpass_order"]
        #: 50 Hz steps of an episode: the padded length of the training sequences.
        self.steps = settings["seq_len"]
        self._lowpass = SignalLowPass(N_FEATURES, self.lowpass_hz, self.lowpass_order)
        self.features = np.zeros(N_FEATURES)
        self._primed = False

    @property
    def image_features(self) -> np.ndarray | None:
        return getattr(self.stepper, "image_features", None)

    @classmethod
    def load(cls, path: str | Path) -> PolicyRunner:
        """From a checkpoint or ensemble file (:class:`learning.checkpoint.CheckpointError`
        if unusable)."""
        return cls(*load_policy(path))

    def reset(self) -> None:
        """A new episode: the filter is primed by the next observation, the policy's own
        episode state (LSTM state, chunk history) starts afresh."""
        self._primed = False
        self.stepper.reset()

    def observe(self, theta: np.ndarray, omega: np.ndarray, tau_res: np.ndarray) -> np.ndarray:
        """One 500 Hz sample of the follower's response -> the filtered features (24,)."""
        raw = joint_features(theta, omega, tau_res)
        if not self._primed:
            self._lowpass.reset(raw)  # steady state at the first sample, as the builder does
            self._primed = True
        self.features = self._lowpass.step(raw)
        return self.features

    def act(self, frame: np.ndarray) -> np.ndarray:
        """One 50 Hz policy step on the latest filtered features and the 64x64x3 uint8 frame
        -> the predicted leader (theta, omega, tau^res) (24,), denormalised [rad, rad/s, Nm]."""
        return self.stepper.act(self.features, frame)


def command_guard(params: ControllerParams) -> CommandGuard:
    """The guard between a policy and the follower's controller: joint limits, the controller's
    velocity and torque limits, one policy step (10 ticks) between commands."""
    return CommandGuard(
        spec.LOWER_LIMIT,
        spec.UPPER_LIMIT,
        params.velocity_limit,
        params.torque_clip,
        period_s=TICKS_PER_FRAME * params.Ts,
    )
