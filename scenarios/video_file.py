"""An MP4 file written frame by frame, and verified by reading it back.

OpenCV's writer (``cv2.VideoWriter``, ``mp4v`` fourcc) does not raise: a frame it cannot
take is dropped without a word. So a frame of the wrong shape is refused before it is
written (``ValueError``), and every video is read back with ``cv2.VideoCapture`` when it
is closed: a frame count or size other than written raises ``RuntimeError`` naming the file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import cv2
import numpy as np

#: Frame rates the MP4 writer takes, frames per second (OpenCV's mp4v fails to open below
#: ~0.002 and above 65 535; this range is far inside).
MIN_FPS, MAX_FPS = 0.01, 1000.0
FOURCC = "mp4v"


@dataclass(frozen=True)
class VideoInfo:
    """A written and re-read video file.

    Attributes:
        path: the MP4 file.
        frames: number of frames, as counted by reading the file back with OpenCV.
        width_px, height_px: frame size.
        fps: frames per second.
    """

    path: Path
    frames: int
    width_px: int
    height_px: int
    fps: float


class VideoSink:
    """An MP4 file being written frame by frame (``cv2.VideoWriter``, ``mp4v`` fourcc).

    ``close()`` releases the writer, reads the file back with ``cv2.VideoCapture`` and
    raises ``RuntimeError`` unless it opens with the written frame count and size.

    Args:
        path: the ``.mp4`` to write (parent folders are created).
        fps: frames per second, in [MIN_FPS, MAX_FPS].
        size_px: ``(width, height)`` of every frame.
    """

    def __init__(self, path: Path, fps: float, size_px: tuple[int, int]) -> None:
        if not MIN_FPS <= fps <= MAX_FPS:  # NaN fails too
            raise ValueError(f"video fps must be in [{MIN_FPS:g}, {MAX_FPS:g}], got {fps!r}")
        self.path = Path(path)
        if self.path.suffix.lower() != ".mp4":
            raise ValueError(f"video file must end in .mp4, got {self.path}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fps = float(fps)
        self.size_px = (int(size_px[0]), int(size_px[1]))
        self.frames = 0
        self._writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*FOURCC), self.fps, self.size_px)
        if not self._writer.isOpened():
            raise RuntimeError(f"OpenCV cannot open {self.path} for writing with fourcc {FOURCC!r}")

    def write(self, frame: np.ndarray) -> None:
        """Append one ``(height, width, 3)`` uint8 BGR frame."""
        want = (self.size_px[1], self.size_px[0], 3)
        if frame.dtype != np.uint8 or frame.shape != want:
            raise ValueError(f"video frame must be uint8 of shape {want}, got {frame.dtype} {frame.shape}")
        self._writer.write(frame)
        self.frames += 1

    def close(self) -> VideoInfo:
        """Finish the file and verify it; returns what was read back."""
        self._writer.release()
        return verify_video(self.path, self.frames, self.size_px)

    def __enter__(self) -> "VideoSink":
        return self

    def __exit__(self, exc_type: object, *rest: object) -> None:
        self._writer.release()
        if exc_type is not None:
            self.path.unlink(missing_ok=True)  # no half-written video left behind


def verify_video(path: Path, frames: int, size_px: tuple[int, int]) -> VideoInfo:
    """Open ``path`` with ``cv2.VideoCapture``, count its frames by decoding them all, and
    raise ``RuntimeError`` naming the file unless the count and size are as expected."""
    capture = cv2.VideoCapture(str(path))
    try:
        if not capture.isOpened():
            raise RuntimeError(f"OpenCV cannot open the written video {path}")
        size = (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        fps = float(capture.get(cv2.CAP_PROP_FPS))
        count = 0
        while capture.grab():
            count += 1
    finally:
        capture.release()
    if count != frames or size != tuple(size_px):
        raise RuntimeError(
            f"video {path} reads back as {count} frames of {size[0]}x{size[1]}, "
            f"expected {frames} of {size_px[0]}x{size_px[1]}"
        )
    return VideoInfo(Path(path), count, size[0], size[1], fps)


def write_video(frames: Iterable[np.ndarray], path: Path, fps: float) -> VideoInfo:
    """Write BGR uint8 frames (all one size) to an MP4 and verify it (see ``VideoSink``)."""
    frames = iter(frames)
    first = next(frames, None)
    if first is None:
        raise ValueError(f"no frames to write to {path}")
    first = np.asarray(first)
    if first.ndim != 3:
        raise ValueError(f"video frame must be (height, width, 3), got shape {first.shape}")
    with VideoSink(path, fps, (first.shape[1], first.shape[0])) as sink:
        sink.write(first)
        for frame in frames:
            sink.write(np.asarray(frame))
        return sink.close()

