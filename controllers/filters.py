"""Discrete first-order filters shared by the observers and the pseudo-differentiator.

The continuous filter is Q(s) = g / (s + g); its discretisation at Ts is
x[k+1] = x[k] + b (u[k] - x[k]) with

- ``euler``: b = g Ts               (forward Euler, the lab's code),
- ``zoh``:   b = 1 - exp(-g Ts)      (exact for inputs held over Ts),

and output y[k] = x[k]: the output at tick k depends only on inputs up to k - 1, which is what
lets the DOB use tau^ref of the previous tick. The pseudo-derivative is
g s / (s + g) u = g (u - Q u), i.e. g (u[k] - x[k]) with x the same recursion.

:class:`FilterBank` advances many such filters (rows of one array) in three numpy operations,
which is how the controller runs all its filters of both arms each tick; tests/test_controllers.py
checks the controller's recursions against scipy.signal.cont2discrete to 1e-9.
:class:`SignalLowPass` is the causal low-pass of the data pipeline and the autonomous mode.
"""

from __future__ import annotations

import numpy as np

from robot_model.timing import CONTROL_RATE_HZ


def lowpass_gain(g: np.ndarray, ts: float, method: str) -> np.ndarray:
    """b of x[k+1] = x[k] + b (u[k] - x[k]) for Q(s) = g / (s + g)."""
    g = np.asarray(g, dtype=float)
    if method == "zoh":
        return 1.0 - np.exp(-g * ts)
    if method == "euler":
        return g * ts
    raise ValueError(f"unknown discretisation {method!r}; expected 'zoh' or 'euler'")


class FilterBank:
    """First-order low-pass states ``state`` (shape ``shape``), all with the gain ``b``.

    ``update(u)`` advances every row by one tick with the inputs ``u`` (same shape), in place.
    """

    def __init__(self, g: np.ndarray, ts: float, method: str, shape) -> None:
        self.g = np.asarray(g, dtype=float)
        self.b = lowpass_gain(g, ts, method)
        self.state = np.zeros(shape)
        self._tmp = np.zeros(shape)

    def update(self, u: np.ndarray) -> None:
        np.subtract(u, self.state, out=self._tmp)
        self._tmp *= self.b
        self.state += self._tmp


class SignalLowPass:
    """Causal Butterworth low-pass for recorded and live joint signals (500 Hz, C channels).

    One implementation serves the training-set builder (whole episodes, :meth:`filter`) and the
    autonomous mode (one sample per tick, :meth:`step`): both run scipy's ``sosfilt`` with the
    carried state, so a signal filtered live equals the same signal filtered offline. The paper
    low-pass filters before decimating to 50 Hz (Dataset); the default 10 Hz, 2nd order keeps
    the task's motion and removes content above the 25 Hz Nyquist rate of the 50 Hz sequences.
    """

    def __init__(
        self,
        channels: int,
        cutoff_hz: float = 10.0,
        order: int = 2,
        rate_hz: float = CONTROL_RATE_HZ,
    ) -> None:
        from scipy import signal

        if not 0 < cutoff_hz < rate_hz / 2:
            raise ValueError(f"cutoff {cutoff_hz} Hz must be within (0, {rate_hz / 2}) Hz")
        if order < 1:
            raise ValueError(f"filter order must be >= 1, got {order}")
        self.cutoff_hz, self.order, self.rate_hz = float(cutoff_hz), int(order), float(rate_hz)
        self.sos = signal.butter(order, cutoff_hz, fs=rate_hz, output="sos")
        self._zi_unit = signal.sosfilt_zi(self.sos)  # (sections, 2) for a unit step
        self.channels = channels
        self.state = np.zeros((self.sos.shape[0], 2, channels))
        self._sosfilt = signal.sosfilt
        self._sections = [tuple(float(v) for v in row) for row in self.sos]

    def reset(self, initial: np.ndarray) -> None:
        """Start in steady state at ``initial`` (C,): no start-up transient."""
        self.state = self._zi_unit[:, :, None] * np.asarray(initial, float)[None, None, :]

    def filter(self, x: np.ndarray) -> np.ndarray:
        """Filter a block (N, C), continuing from the current state."""
        y, self.state = self._sosfilt(self.sos, x, axis=0, zi=self.state)
        return y

    def step(self, x: np.ndarray) -> np.ndarray:
        """Filter one sample (C,): the transposed direct form II recursion that ``sosfilt``
        runs, on the same state array, written out so a 500 Hz tick does not pay scipy's call
        overhead (tests check both paths give the same output to 1e-12)."""
        y = np.asarray(x, float)
        state = self.state
        for k, (b0, b1, b2, _, a1, a2) in enumerate(self._sections):
            s = state[k]
            out = b0 * y + s[0]
            s[0] = b1 * y - a1 * out + s[1]
            s[1] = b2 * y - a2 * out
            y = out
        return y
