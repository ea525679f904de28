"""Video files of an export: one MP4 stream written frame by frame through imageio-ffmpeg's
ffmpeg, and read back, for the LeRobot export and its tests."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from robot_model.timing import CAMERA_RATE_HZ


def codec_name(vcodec: str) -> str:
    return {"libsvtav1": "av1", "libaom-av1": "av1", "libx264": "h264", "libx265": "hevc"}.get(
        vcodec, vcodec
    )


class VideoFile:
    """Frames piped to ffmpeg (imageio-ffmpeg's binary), one file for many episodes."""

    def __init__(self, path: Path, config, shape: tuple[int, int, int]) -> None:
        """``config``: an ExportConfig (vcodec, pix_fmt, crf, gop)."""
        import imageio_ffmpeg

        path.parent.mkdir(parents=True, exist_ok=True)
        h, w, _ = shape
        params = ["-g", str(config.gop), "-crf", str(config.crf)]
        if config.vcodec == "libsvtav1":
            params += ["-preset", "8", "-svtav1-params", "lp=1"]  # one thread: CPU-friendly
        self.path = path
        # SVT-AV1 prints its banner to stderr unless told otherwise; inherited by ffmpeg.
        os.environ.setdefault("SVT_LOG", "1")
        self._gen = imageio_ffmpeg.write_frames(
            str(path),
            (w, h),
            fps=CAMERA_RATE_HZ,
            codec=config.vcodec,
            pix_fmt_in="rgb24",
            pix_fmt_out=config.pix_fmt,
            macro_block_size=1,
            output_params=params,
            ffmpeg_log_level="error",
        )
        self._gen.send(None)
        self.frames = 0

    def add(self, frames: np.ndarray) -> None:
        for frame in frames:
            self._gen.send(np.ascontiguousarray(frame))
        self.frames += len(frames)

    def close(self) -> None:
        self._gen.close()


def read_video(path: str | Path) -> np.ndarray:
    """All frames of an exported video as (T, H, W, 3) uint8 (ffmpeg of imageio-ffmpeg)."""
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb24")
    meta = reader.__next__()
    w, h = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]
    return np.stack(frames)
