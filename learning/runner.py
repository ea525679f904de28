"""The policy's run-time contract, in one place: what a trained checkpoint needs to act.

:class:`PolicyRunner` owns the live low-pass filter with the checkpoint's builder settings (the
filter the training-set builder applied, primed at the first sample as the builder does), the
24-value feature layout (theta, omega, tau^res of the follower), the LSTM state and the episode
length the policy was trained for; normalisation and denormalisation live in the policy's
buffers. Autonomous mode, evaluation and the demo go through it::

    runner = PolicyRunner.load("runs/x/best.pt")
    runner.reset()
    every 2 ms:   features = runner.observe(theta, omega, tau_res)    # (24,) filtered
    every 20 ms:  command = runner.act(frame)                         # (24,) leader's next
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from controllers.filters import SignalLowPass
from learning.dataset import N_FEATURES, joint_features
from robot_model.timing import CAMERA_RATE_HZ


def check_image_lowpass_hz(hz: float) -> float:
    """The run-time image-feature cutoff [Hz]: 0 (off) or below the policy's Nyquist rate."""
    if not (hz == 0 or 0 < hz < CAMERA_RATE_HZ / 2):
        raise ValueError(
            f"image_lowpass_hz must be 0 (off) or in (0, {CAMERA_RATE_HZ / 2:g}) Hz, got {hz}"
        )
    return float(hz)


def runner_settings(state: dict) -> dict:
    """What a checkpoint's contents set in the runner: the episode length [50 Hz steps], the
    training-set builder's low-pass filter (defaults: the builder's) and the image input."""
    builder = state.get("builder", {})
    return {
        "seq_len": int(state["seq_len"]),
        "lowpass_hz": float(builder.get("lowpass_hz", 10.0)),
        "lowpass_order": int(builder.get("lowpass_order", 2)),
        "image_frames": state.get("config", {}).get("model", {}).get("image_frames", "live"),
    }


class PolicyRunner:
    """A trained policy stepping at 50 Hz on features observed at 500 Hz."""

    def __init__(self, policy, state: dict, image_lowpass_hz: float = 0.0) -> None:
        """``image_lowpass_hz`` > 0 low-passes the image features at run time (1st-order
        Butterworth at 50 Hz, primed at the first frame; 0 = off, as in training): a run-time
        guard against a spatial-softmax keypoint that flips between frames
        (results/table1_flow/analysis.md). The policy was trained on unfiltered features."""
        settings = runner_settings(state)
        self.image_lowpass_hz = check_image_lowpass_hz(image_lowpass_hz)
        self._image_lowpass: SignalLowPass | None = None
        #: The filtered image features of the last step (only with ``image_lowpass_hz`` > 0).
        self.image_features: np.ndarray | None = None
        self.policy, self.state = policy, state
        #: Filter settings the training data was built with (defaults: the builder's).
        self.lowpass_hz = settings["lowpass_hz"]
        self.lowpass_order = settings["lowpass_order"]
        #: 50 Hz steps of an episode: the padded length of the training sequences.
        self.steps = settings["seq_len"]
        self._lowpass = SignalLowPass(N_FEATURES, self.lowpass_hz, self.lowpass_order)
        self.features = np.zeros(N_FEATURES)
        self._primed = False
        self._lstm = None
        self._held_features = None  # image_frames = "first": the episode's first image encoded

    @classmethod
    def load(cls, path: str | Path) -> PolicyRunner:
        """From a checkpoint file (:class:`learning.checkpoint.CheckpointError` if unusable)."""
        from learning.checkpoint import policy_from_checkpoint

        return cls(*policy_from_checkpoint(path))

    def reset(self) -> None:
        """A new episode: the filter is primed by the next observation, the LSTM starts at 0."""
        self._primed = False
        self._lstm = self.policy.initial_state(1)
        self._held_features = None
        self._image_lowpass = None  # primed by the episode's first frame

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
        if self._lstm is None:
            self.reset()
        image, held = torch.as_tensor(frame)[None], None
        if self.policy.cfg.image_frames == "first":
            if self._held_features is None:
                with torch.no_grad():
                    self._held_features = self.policy.encode(image)
            image, held = None, self._held_features
        elif self.image_lowpass_hz > 0:
            with torch.no_grad():
                z = self.policy.encode(image)[0].numpy().astype(float)
            if self._image_lowpass is None:
                self._image_lowpass = SignalLowPass(
                    z.size, self.image_lowpass_hz, 1, CAMERA_RATE_HZ
                )
                self._image_lowpass.reset(z)
            z = self.image_features = self._image_lowpass.step(z)
            image, held = None, torch.as_tensor(z, dtype=torch.float32)[None]
        with torch.no_grad():
            pred, self._lstm = self.policy.step(
                torch.as_tensor(self.features, dtype=torch.float32)[None],
                image,
                self._lstm,
                features=held,
            )
        return pred[0].numpy().astype(float)
