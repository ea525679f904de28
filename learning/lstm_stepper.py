"""The each-layer LSTM's run-time step (family ``lstm``): its LSTM state between 50 Hz steps,
the ``image_frames`` mode and the optional run-time image-feature low-pass."""

from __future__ import annotations

import numpy as np
import torch

from controllers.filters import SignalLowPass
from robot_model.timing import CAMERA_RATE_HZ


def check_image_lowpass_hz(hz: float) -> float:
    """The run-time image-feature cutoff [Hz]: 0 (off) or below the policy's Nyquist rate."""
    if not (hz == 0 or 0 < hz < CAMERA_RATE_HZ / 2):
        raise ValueError(
            f"image_lowpass_hz must be 0 (off) or in (0, {CAMERA_RATE_HZ / 2:g}) Hz, got {hz}"
        )
    return float(hz)


class LSTMStepper:
    """The each-layer LSTM's run-time step (family ``lstm``): the LSTM state, the
    ``image_frames`` mode and the optional run-time image-feature low-pass. ``policy`` is a
    :class:`learning.models.Policy` or an :class:`learning.ensemble.EnsemblePolicy` of them."""

    def __init__(self, policy, image_lowpass_hz: float = 0.0) -> None:
        """``image_lowpass_hz`` > 0 low-passes the image features at run time (1st-order
        Butterworth at 50 Hz, primed at the first frame; 0 = off, as in training): a run-time
        guard against a spatial-softmax keypoint that flips between frames
        (results/README.md: run-time image filter). The policy was trained on unfiltered
        features."""
        self.policy = policy
        self.image_lowpass_hz = check_image_lowpass_hz(image_lowpass_hz)
        self._image_lowpass: SignalLowPass | None = None
        #: The filtered image features of the last step (only with ``image_lowpass_hz`` > 0).
        self.image_features: np.ndarray | None = None
        self._lstm = None
        self._held_features = None  # image_frames = "first": the episode's first image encoded

    def reset(self) -> None:
        self._lstm = self.policy.initial_state(1)
        self._held_features = None
        self._image_lowpass = None  # primed by the episode's first frame

    def act(self, features: np.ndarray, frame: np.ndarray) -> np.ndarray:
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
                torch.as_tensor(features, dtype=torch.float32)[None],
                image,
                self._lstm,
                features=held,
            )
        return pred[0].numpy().astype(float)
