"""The 500 Hz logger: both arms' signals every tick, the policy camera every 10th tick.

All buffers are allocated once for the longest episode; :meth:`EpisodeRecorder.record` only
copies into them (no allocation in the hot loop). Frames are rendered straight into their slot.
"""

from __future__ import annotations

import numpy as np

from bilateral.storage import IMAGE_SIZE, Episode
from robot_model.timing import TICKS_PER_FRAME as _TICKS_PER_FRAME

TICKS_PER_FRAME = _TICKS_PER_FRAME  # 10 (robot_model.timing)


class EpisodeRecorder:
    """Preallocated buffers for up to ``max_ticks`` joint samples."""

    def __init__(self, max_ticks: int) -> None:
        self.max_ticks = int(max_ticks)
        n, m = self.max_ticks, self.max_ticks // TICKS_PER_FRAME + 1
        self.time = np.zeros(n)
        self.theta = np.zeros((n, 2, 8))
        self.omega = np.zeros((n, 2, 8))
        self.tau_res = np.zeros((n, 2, 8))
        self.tau_ref = np.zeros((n, 2, 8))
        self.operator_torque = np.zeros((n, 8))
        self.object_pose = np.zeros((n, 7))
        self.images = np.zeros((m, IMAGE_SIZE, IMAGE_SIZE, 3), np.uint8)
        self.image_time = np.zeros(m)
        self.image_tick = np.zeros(m, np.int64)
        self.n = 0
        self.m = 0

    def reset(self) -> None:
        self.n = self.m = 0

    def frame_due(self) -> bool:
        """True on ticks 0, 10, 20, ...: the camera's 50 Hz instants."""
        return self.n % TICKS_PER_FRAME == 0

    def frame_slot(self) -> np.ndarray:
        """The buffer the next frame is rendered into; call :meth:`frame_taken` after."""
        return self.images[self.m]

    def frame_taken(self, t: float) -> None:
        self.image_time[self.m] = t
        self.image_tick[self.m] = self.n
        self.m += 1

    def record(
        self, t: float, theta, omega, tau_res, tau_ref, operator_torque, object_pose
    ) -> None:
        k = self.n
        if k >= self.max_ticks:
            raise RuntimeError(f"recorder full ({self.max_ticks} ticks)")
        self.time[k] = t
        self.theta[k] = theta
        self.omega[k] = omega
        self.tau_res[k] = tau_res
        self.tau_ref[k] = tau_ref
        self.operator_torque[k] = operator_torque
        self.object_pose[k] = object_pose
        self.n = k + 1

    def episode(self, attrs: dict) -> Episode:
        """The recorded samples as an :class:`Episode` (copies, so the buffers can be reused)."""
        n, m = self.n, self.m
        return Episode(
            self.time[:n].copy(),
            self.theta[:n].copy(),
            self.omega[:n].copy(),
            self.tau_res[:n].copy(),
            self.tau_ref[:n].copy(),
            self.operator_torque[:n].copy(),
            self.object_pose[:n].copy(),
            self.images[:m].copy(),
            self.image_time[:m].copy(),
            self.image_tick[:m].copy(),
            dict(attrs),
        )
