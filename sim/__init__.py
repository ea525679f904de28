"""MuJoCo simulation of the two-arm bilateral workcell.

- :mod:`sim.scene`: the scene (leader in free space, follower at a table with one graspable
  object), object placement on the paper's 11-position grid, encoder readout, success predicates.
- :mod:`sim.render`: offscreen cameras (64x64 policy frames at 50 Hz, larger frames for video).

Rendering is headless by default: ``MUJOCO_GL`` is set to ``egl`` unless the user set it.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from sim.scene import (  # noqa: E402
    GRID_POSITIONS,
    Scene,
    SceneConfig,
    grid_to_xy,
)

__all__ = ["GRID_POSITIONS", "Scene", "SceneConfig", "grid_to_xy"]
