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


class AsyncCamera:
    """A :class:`Camera` that renders in a worker thread, overlapping with the physics.

    MuJoCo releases the GIL while it renders, so on a multi-core machine the frame is drawn
    while the control loop runs the next ticks. :meth:`request` snapshots the joint state
    (``qpos``) and queues a frame into ``out``; :meth:`wait` blocks until every queued frame is
    written. The worker owns its own MjData and GL context (contexts are per thread).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        camera: str = "policy",
        size: int = POLICY_SIZE,
        show_leader: bool = False,
    ) -> None:
        import queue
        import threading

        self._model = model
        self._data = mujoco.MjData(model)
        self._queue: queue.Queue = queue.Queue()
        self._error: BaseException | None = None
        self._ready = threading.Event()
        self._thread = threading.Thread(
            target=self._run, args=(camera, size, show_leader), name="camera", daemon=True
        )
        self._thread.start()
        self._ready.wait()
        if self._error is not None:
            raise self._error

    def _run(self, camera: str, size: int, show_leader: bool) -> None:
        try:
            cam = Camera(self._model, camera, size, show_leader=show_leader)
        except BaseException as exc:  # reported to the constructor
            self._error = exc
            self._ready.set()
            return
        self._ready.set()
        while True:
            job = self._queue.get()
            if job is None:
                cam.close()
                self._queue.task_done()
                return
            qpos, out = job
            try:
                self._data.qpos[:] = qpos
                mujoco.mj_kinematics(self._model, self._data)
                mujoco.mj_camlight(self._model, self._data)
                cam.render(self._data, out=out)
            except BaseException as exc:
                self._error = exc
            finally:
                self._queue.task_done()

    def request(self, data: mujoco.MjData, out: np.ndarray) -> None:
        """Queue a frame of the current state into ``out`` (H, W, 3) uint8."""
        self._queue.put((data.qpos.copy(), out))

    def wait(self) -> None:
        """Block until all queued frames are rendered; re-raise a worker error."""
        self._queue.join()
        if self._error is not None:
            raise RenderError(f"camera worker failed: {self._error}") from self._error

    def close(self) -> None:
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
