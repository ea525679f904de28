"""MuJoCo simulation of the two-arm bilateral workcell.

- :mod:`sim.scene`: the scene (leader in free space, follower at a table with one graspable
  object), object placement on the paper's 11-position grid, encoder readout, success predicates.
- :mod:`sim.render`: offscreen cameras (64x64 policy frames at 50 Hz, larger frames for videos).

Rendering is headless by default: ``MUJOCO_GL`` is set to ``egl`` unless the user set it. MuJoCo
picks its GL backend when it is first imported, so a missing backend is reported here, naming
what to install.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
# Mesa's software rasteriser spawns its own threads by default; on small machines they compete
# with the control loop (and with the camera thread), and a 64x64 frame is faster without them.
os.environ.setdefault("LP_NUM_THREADS", "0")

GL_HELP = (
    "install the EGL/Mesa libraries (Debian: apt-get install libegl1 libgl1-mesa-dri libgles2), "
    "or set MUJOCO_GL=osmesa with libosmesa6 installed; MUJOCO_GL must be set before mujoco is "
    "first imported (import sim first, or export MUJOCO_GL=egl)"
)

try:
    import mujoco  # noqa: E402, F401
except (ImportError, AttributeError, OSError, RuntimeError) as _exc:
    raise ImportError(
        f"MuJoCo could not load its OpenGL backend (MUJOCO_GL={os.environ['MUJOCO_GL']!r}): "
        f"{_exc}; {GL_HELP}"
    ) from _exc

from sim.scene import (  # noqa: E402
    GRID_POSITIONS,
    Scene,
    SceneConfig,
    grid_to_xy,
    object_xy,
)

__all__ = ["GRID_POSITIONS", "GL_HELP", "Scene", "SceneConfig", "grid_to_xy", "object_xy"]
