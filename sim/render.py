"""Offscreen cameras: 64x64 RGB policy frames (50 Hz) and larger frames for videos.

Uses MuJoCo's own renderer. Headless by default (``MUJOCO_GL=egl``, set by :mod:`sim`); when no
GL backend can be created the error names the system packages to install.
"""

from __future__ import annotations

import mujoco
import numpy as np

from sim import GL_HELP

POLICY_SIZE = 64  # pixels, the paper's 64x64x3 image input (Method)


class RenderError(RuntimeError):
    """No OpenGL backend for offscreen rendering."""


class Camera:
    """A fixed camera of the scene rendering RGB frames of ``size`` x ``size`` (uint8)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        camera: str = "policy",
        size: int = POLICY_SIZE,
        width: int | None = None,
        show_leader: bool = False,
    ) -> None:
        if size <= 0 or (width is not None and width <= 0):
            raise ValueError(f"camera size must be positive, got {size}x{width}")
        self.camera = camera
        try:
            self._renderer = mujoco.Renderer(model, height=size, width=width or size)
        except Exception as exc:  # MuJoCo raises a plain Exception subclass per backend
            raise RenderError(f"cannot create an offscreen GL context ({exc}); {GL_HELP}") from exc
        self._option = mujoco.MjvOption()
        self._option.geomgroup[3] = 1 if show_leader else 0

    def render(self, data: mujoco.MjData, out: np.ndarray | None = None) -> np.ndarray:
        """RGB frame (H, W, 3) uint8 of the current state; written into ``out`` when given."""
        self._renderer.update_scene(data, self.camera, scene_option=self._option)
        return self._renderer.render(out=out)

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> Camera:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
