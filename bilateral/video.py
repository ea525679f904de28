"""MP4 videos of episodes (imageio + ffmpeg), written under a temporary name and renamed."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from sim.render import Camera

VIDEO_FPS = 25
VIDEO_SIZE = (360, 480)  # height, width of the side view [px]
INSET = 176  # follower-camera inset [px]; 480 + 176 keeps the width a multiple of 8 for H.264


class EpisodeVideo:
    """Side view of both arms plus the follower camera, one frame every 1/25 s.

    Frames go to ``path`` + ``.partial``; :meth:`finish` renames to ``path`` (never over an
    existing file unless ``overwrite``), :meth:`abort` removes the partial file. The cameras are
    made on the first frame, from the model of the data being filmed.
    """

    def __init__(self, path: str | Path, overwrite: bool = False) -> None:
        import imageio.v2 as imageio

        self.path = Path(path)
        self.overwrite = overwrite
        if self.path.exists() and not overwrite:
            raise FileExistsError(f"{self.path} exists")
        self._partial = self.path.with_name(f".{self.path.name}.partial.mp4")
        height, width = VIDEO_SIZE
        self._side: Camera | None = None
        self._policy: Camera | None = None
        self._frame = np.zeros((height, width + INSET, 3), np.uint8)
        self._writer = imageio.get_writer(
            self._partial, fps=VIDEO_FPS, codec="libx264", macro_block_size=8, quality=6
        )

    def add(self, data) -> None:
        height, width = VIDEO_SIZE
        if self._side is None:
            self._side = Camera(data.model, "side", height, width=width, show_leader=True)
            self._policy = Camera(data.model, "policy", INSET)
        self._frame[:, :width] = self._side.render(data)
        self._frame[:INSET, width:] = self._policy.render(data)
        self._writer.append_data(self._frame)

    def finish(self, path: str | Path | None = None) -> Path:
        self._close()
        final = Path(path) if path is not None else self.path
        if final.exists() and not self.overwrite:
            self._partial.unlink()
            raise FileExistsError(f"{final} exists")
        os.replace(self._partial, final)
        return final

    def abort(self) -> None:
        self._close()
        self._partial.unlink(missing_ok=True)

    def _close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        if self._side is not None:
            self._side.close()
            self._policy.close()
            self._side = self._policy = None
