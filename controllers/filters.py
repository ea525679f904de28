"""Discrete first-order filters shared by the observers and the pseudo-differentiator.

The continuous filter is Q(s) = g / (s + g); its discretisation at Ts is
x[k+1] = x[k] + b (u[k] - x[k]) with

- ``euler``: b = g Ts               (forward Euler, the lab's code),
- ``zoh``:   b = 1 - exp(-g Ts)      (exact for inputs held over Ts),

and output y[k] = x[k]: the output at tick k depends only on inputs up to k - 1, which is what
lets the DOB use tau^ref of the previous tick. The pseudo-derivative is
g s / (s + g) u = g (u - Q u), i.e. g (u[k] - x[k]) with x the same recursion.

:class:`FilterBank` advances many such filters (rows of one array) in three numpy operations,
which is how the controller runs all its filters of both arms each tick. tests/test_controllers.py
checks the recursions against scipy.signal.cont2discrete to 1e-9.
"""

from __future__ import annotations

import numpy as np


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


class LowPass(FilterBank):
    """One bank row read as Q(s) = g / (s + g): ``output`` is the state."""

    def __init__(self, g: np.ndarray, ts: float, method: str = "euler", shape=None) -> None:
        g = np.asarray(g, dtype=float)
        super().__init__(g, ts, method, shape if shape is not None else g.shape)

    @property
    def output(self) -> np.ndarray:
        return self.state


class PseudoDifferentiator(FilterBank):
    """omega = g s / (s + g) theta = g (theta - Q theta): a derivative with cutoff g [rad/s]."""

    def __init__(self, g: np.ndarray, ts: float, method: str = "euler", shape=None) -> None:
        g = np.asarray(g, dtype=float)
        super().__init__(g, ts, method, shape if shape is not None else g.shape)
        self.output = np.zeros_like(self.state)

    def reset(self, theta) -> None:
        """Start at rest at ``theta`` (no velocity transient)."""
        self.state[...] = theta
        self.output[...] = 0.0

    def step(self, theta: np.ndarray) -> np.ndarray:
        np.subtract(theta, self.state, out=self.output)
        self.output *= self.g
        self.update(theta)
        return self.output
