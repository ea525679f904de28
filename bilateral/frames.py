"""Camera frames between processes: one 64 x 64 RGB frame in a shared file, the newest only.

The file is a 16-byte header and the frame: ``b"CXFRAME1"``, a little-endian uint32 sequence
number, a uint32 frame size, then the 64 x 64 x 3 bytes. The writer makes the sequence odd,
writes the frame, then makes it even (a sequence lock): a reader that sees the same even
number before and after copying the frame has a whole one. Any camera process can publish
this way (a file on ``/dev/shm`` costs no disk); the emulator publishes the scene's policy
camera (bilateral.dynamixel.emulator, ``serve --camera FILE``).
"""

from __future__ import annotations

import mmap
import os
import struct
import time
from pathlib import Path

import numpy as np

MAGIC = b"CXFRAME1"
SIZE = 64
FRAME_BYTES = SIZE * SIZE * 3
HEADER = struct.Struct("<8sII")


class FrameError(RuntimeError):
    """No frame can be read: the file is missing, not a frame file, or stalled."""


class FramePublisher:
    """Writes frames into ``path`` (created, or reset when it exists)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        with self.path.open("wb") as f:
            f.write(HEADER.pack(MAGIC, 0, FRAME_BYTES) + bytes(FRAME_BYTES))
        self._fd = os.open(self.path, os.O_RDWR)
        self._map = mmap.mmap(self._fd, HEADER.size + FRAME_BYTES)
        self.sequence = 0

    def publish(self, frame: np.ndarray) -> None:
        frame = np.ascontiguousarray(frame, dtype=np.uint8)
        if frame.shape != (SIZE, SIZE, 3):
            raise ValueError(f"a frame is {SIZE} x {SIZE} x 3 uint8, got {frame.shape}")
        self.sequence += 1  # odd: being written
        struct.pack_into("<I", self._map, 8, self.sequence)
        self._map[HEADER.size :] = frame.tobytes()
        self.sequence += 1  # even: whole
        struct.pack_into("<I", self._map, 8, self.sequence)

    def close(self) -> None:
        self._map.close()
        os.close(self._fd)


class SharedFrameCamera:
    """Reads the newest whole frame from a :class:`FramePublisher`'s file.

    ``read(out)`` returns the frame's sequence number; ``stale_after`` reads in a row without a
    new frame raise FrameError (a stalled camera must not leave the policy acting on an old
    picture)."""

    def __init__(self, path: Path, stale_after: int = 5) -> None:
        self.path = Path(path)
        try:
            self._fd = os.open(self.path, os.O_RDONLY)
        except OSError as exc:
            raise FrameError(f"{self.path}: cannot open ({exc.strerror})") from None
        size = os.fstat(self._fd).st_size
        if size != HEADER.size + FRAME_BYTES:
            os.close(self._fd)
            raise FrameError(f"{self.path}: {size} bytes, not a frame file")
        self._map = mmap.mmap(self._fd, size, prot=mmap.PROT_READ)
        magic, _, frame_bytes = HEADER.unpack_from(self._map, 0)
        if magic != MAGIC or frame_bytes != FRAME_BYTES:
            self.close()
            raise FrameError(f"{self.path}: not a frame file (header {magic!r})")
        self.stale_after = stale_after
        self.last_sequence = -1
        self.repeats = 0

    def read(self, out: np.ndarray) -> int:
        for _ in range(1000):
            before = struct.unpack_from("<I", self._map, 8)[0]
            if before % 2 == 0 and before > 0:
                out[...] = np.frombuffer(self._map, np.uint8, FRAME_BYTES, HEADER.size).reshape(
                    SIZE, SIZE, 3
                )
                if struct.unpack_from("<I", self._map, 8)[0] == before:
                    break
            time.sleep(1e-5)
        else:
            raise FrameError(f"{self.path}: no whole frame (the writer never finishes one)")
        if before == self.last_sequence:
            self.repeats += 1
            if self.repeats >= self.stale_after:
                raise FrameError(f"{self.path}: no new frame for {self.repeats} reads")
        else:
            self.repeats = 0
        self.last_sequence = before
        return before

    def close(self) -> None:
        self._map.close()
        os.close(self._fd)
