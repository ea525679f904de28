"""Discrete first-order filters shared by the observers and the pseudo-differentiator.

All act elementwise on arrays (an arm's 8 joints, or both arms' (2, 8)). The continuous filter
is Q(s) = g / (s + g); its discretisation at Ts is either

- ``euler``: x[k+1] = (1 - g Ts) x[k] + g Ts u[k]             (forward Euler, the lab's code),
- ``zoh``:   x[k+1] = a x[k] + (1 - a) u[k],  a = exp(-g Ts)   (exact for inputs held over Ts),

with output y[k] = x[k]: the output at tick k depends only on inputs up to k - 1, which is what
lets the DOB use tau^ref of the previous tick. tests/test_filters.py checks both against
scipy.signal.cont2discrete to 1e-9.
"""

from __future__ import annotations

import numpy as np


def lowpass_coefficients(g: np.ndarray, ts: float, method: str) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) of x[k+1] = a x[k] + b u[k] for Q(s) = g / (s + g)."""
    g = np.asarray(g, dtype=float)
    if method == "zoh":
        a = np.exp(-g * ts)
        return a, 1.0 - a
    if method == "euler":
        return 1.0 - g * ts, g * ts
    raise ValueError(f"unknown discretisation {method!r}; expected 'zoh' or 'euler'")


class LowPass:
    """Q(s) = g / (s + g): ``output`` is the state, ``update(u)`` advances one tick."""

    def __init__(self, g: np.ndarray, ts: float, method: str = "euler", shape=None) -> None:
        self.a, self.b = lowpass_coefficients(g, ts, method)
        self.state = np.zeros(shape if shape is not None else np.shape(self.a))

    def reset(self, value=0.0) -> None:
        self.state[...] = value

    @property
    def output(self) -> np.ndarray:
        return self.state

    def update(self, u: np.ndarray) -> None:
        # In place: x <- a x + b u
        np.multiply(self.state, self.a, out=self.state)
        self.state += self.b * u


class PseudoDifferentiator:
    """omega = g s / (s + g) theta = g (theta - Q theta): a velocity estimate with cutoff g."""

    def __init__(self, g: np.ndarray, ts: float, method: str = "euler", shape=None) -> None:
        self.g = np.asarray(g, dtype=float)
        self._filtered = LowPass(g, ts, method, shape)
        self.output = np.zeros_like(self._filtered.state)

    def reset(self, theta: np.ndarray) -> None:
        """Start at rest at ``theta`` (no velocity transient)."""
        self._filtered.reset(theta)
        self.output[...] = 0.0

    def step(self, theta: np.ndarray) -> np.ndarray:
        """The velocity estimate at this tick [rad/s], then advance the filter state."""
        np.subtract(theta, self._filtered.state, out=self.output)
        self.output *= self.g
        self._filtered.update(theta)
        return self.output
