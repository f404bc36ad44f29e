"""An episode as an MP4: camera strip, top-down world and particle clouds, step by step.

The video is made by *re-running* the episode (``scenarios.runner.run_episode`` with a
per-step observer): the episode is deterministic in its ``EpisodeSpec``, so the replay is
the recorded episode, and ``video_from_results`` checks that by comparing the replay's
score record with the one in ``episodes.jsonl`` (all fields but the wall-time costs).
Per-step particle clouds are never stored; each frame is drawn as the step happens.

Frames are drawn with OpenCV (BGR, ``frame_size``): a header (episode, step, time, ESS/N,
landmark diversity, map size: one line, wrapped onto more in a narrow frame), the camera
strip scaled to the frame's width with the detected edge columns (yellow, above) and the
true visible landmark columns (green, below), and the top-down world: walls, true
landmarks (black x), true path (green) and robot with its field of view (light green),
estimated path (blue), pose particles (orange), landmark particles (purple), landmark
means (red +) with 2-sigma ellipses, and a colour key under the map naming all of these
(and what the ellipses are for the filter: ``scenarios.plots.ellipse_label``). Everything
drawn is in the world frame (metres): the filter's snapshot is mapped out of the filter
frame with the true start pose, as the runner does for its log. With ``--stride K`` every
K-th step is drawn, and always the last step (the episode's final state, the one its
scores describe).

Command line (``bearing-slam video ...``)::

    bearing-slam video DIR --scenario Office --filter modified --seed 0 [--out FILE.mp4]
        [--particles N] [--measurements SOURCE] [--set FIELD=VALUE ...] [--max-steps T] [--root-seed S]
        (these pick among the folder's episodes of that scenario, filter and seed)
    bearing-slam video --scenario Office --filter modified [--particles 500]
        [--measurements frontend[:FIELD=VALUE,...]|oracle[:correlation=RHO]] [--set FIELD=VALUE ...] [--root-seed S]
        [--seed 0] [--max-steps T] --out FILE.mp4
    common: [--fps F] [--stride K] [--width-px W]
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import itertools
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import cv2
import numpy as np

from scenarios.episode_log import create_beside
from scenarios.plots import GENERIC_ELLIPSE_LABEL, covariance_ellipses, ellipse_label as plots_ellipse_label
from scenarios.scoring import COST_FIELDS

#: Default frame width; the height follows from the panels below.
FRAME_WIDTH_PX = 960
#: Widest frame, pixels (4K UHD): the height follows the width, so a frame of 10^5 px
#: would take gigabytes.
MAX_FRAME_WIDTH_PX = 3840
#: Frame rates the MP4 writer takes, frames per second (OpenCV's mp4v fails to open below
#: ~0.002 and above 65 535; this range is far inside).
MIN_FPS, MAX_FPS = 0.01, 1000.0
#: Height of the header's one line; each further line of a wrapped header adds
#: ``HEADER_LINE_PX`` (``header_lines``).
HEADER_PX = 28
HEADER_LINE_PX = 18
STRIP_PX = 96
MAP_PX = 600
#: Height of one row of the colour key under the map; the key takes as many rows as the
#: frame's width needs (``legend_rows``).
LEGEND_ROW_PX = 20
#: Length of the drawn field-of-view rays, metres (the camera's range would clutter the map).
FOV_RAY_M = 1.5
FOURCC = "mp4v"
VIDEOS_DIR = "videos"

# BGR colours.
_BLACK = (0, 0, 0)
_WALL = (60, 60, 60)
_TRUE = (44, 160, 44)
_EST = (180, 119, 31)
_POSE_PARTICLE = (14, 127, 255)
_LANDMARK_PARTICLE = (189, 103, 148)
_MAP = (40, 39, 214)
_DETECTION = (0, 215, 255)
_FOV = (150, 210, 150)


def frame_size(width_px: int = FRAME_WIDTH_PX, *, caption: str = "") -> tuple[int, int]:
    """``(width, height)`` in pixels of every frame of a video of this width (even, >= 320)
    whose header names the episode ``caption`` (its lines: ``header_height_px``)."""
    if int(width_px) != width_px or not 320 <= width_px <= MAX_FRAME_WIDTH_PX or width_px % 2:
        raise ValueError(f"video width_px must be an even integer in [320, {MAX_FRAME_WIDTH_PX}], got {width_px!r}")
    height = (header_height_px(width_px, caption=caption) + STRIP_PX * width_px // FRAME_WIDTH_PX
              + MAP_PX * width_px // FRAME_WIDTH_PX + legend_height_px(width_px))
    return int(width_px), int(height + height % 2)


# --------------------------------------------------------------------------- writing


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


# --------------------------------------------------------------------------- drawing


@dataclass(frozen=True)
class WorldView:
    """The static world and its mapping onto the map panel.

    Attributes:
        walls: ``(W, 4)`` wall segments, world metres.
        true_landmarks: ``(L, 2)`` true landmark positions, world metres.
        lo_m: ``(2,)`` world point drawn at the panel's lower-left inner corner, metres.
        px_per_m: scale, pixels per metre (equal on both axes).
        panel_px: ``(width, height)`` of the map panel.
        margin_px: blank border inside the panel, pixels.
    """

    walls: np.ndarray
    true_landmarks: np.ndarray
    lo_m: np.ndarray
    px_per_m: float
    panel_px: tuple[int, int]
    margin_px: int = 12

    @classmethod
    def fit(cls, walls: np.ndarray, true_landmarks: np.ndarray, panel_px: tuple[int, int]) -> "WorldView":
        """The view that fits the walls and landmarks into the panel, 5 % padded."""
        walls = np.asarray(walls, dtype=np.float64).reshape(-1, 4)
        true_landmarks = np.asarray(true_landmarks, dtype=np.float64).reshape(-1, 2)
        pts = np.concatenate([walls.reshape(-1, 2), true_landmarks])
        if len(pts) == 0 or not np.all(np.isfinite(pts)):
            raise ValueError("the video's world needs finite walls or landmarks to frame")
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = 0.05 * np.maximum(hi - lo, 1.0)
        lo, hi = lo - pad, hi + pad
        margin = cls.margin_px
        scale = min((panel_px[0] - 2 * margin) / (hi[0] - lo[0]), (panel_px[1] - 2 * margin) / (hi[1] - lo[1]))
        # Centre the world in the panel.
        extra = (np.array(panel_px, dtype=np.float64) - 2 * margin) / scale - (hi - lo)
        return cls(walls, true_landmarks, lo - 0.5 * extra, float(scale), (int(panel_px[0]), int(panel_px[1])), margin)

    def to_px(self, xy: np.ndarray) -> np.ndarray:
        """World points ``(..., 2)`` metres -> float pixel coordinates (y down)."""
        xy = np.asarray(xy, dtype=np.float64)
        u = self.margin_px + (xy[..., 0] - self.lo_m[0]) * self.px_per_m
        v = self.panel_px[1] - self.margin_px - (xy[..., 1] - self.lo_m[1]) * self.px_per_m
        return np.stack([u, v], axis=-1)


@dataclass(frozen=True)
class FrameState:
    """What one frame shows, in the world frame (metres, radians).

    Attributes:
        step: env step (0: the reset frame); time_s: ``step * dt_s``.
        strip: ``(H, W)`` uint8 camera strip.
        detection_columns_px: ``(K,)`` columns of the detected edges.
        true_columns_px: ``(V,)`` columns of the truly visible landmarks.
        true_path: ``(t, 2)`` true positions so far; est_path: ``(t, 2)`` estimated.
        true_pose: ``(3,)``; est_pose: ``(3,)``.
        particle_pose: ``(N, 3)``; particle_landmarks: ``(..., 2)`` (any leading shape).
        map_means: ``(M, 2)``; map_covs: ``(M, 2, 2)``.
        ess_ratio, landmark_diversity: the filter's last diagnostics (NaN if none).
    """

    step: int
    time_s: float
    strip: np.ndarray
    detection_columns_px: np.ndarray
    true_columns_px: np.ndarray
    true_path: np.ndarray
    est_path: np.ndarray
    true_pose: np.ndarray
    est_pose: np.ndarray
    particle_pose: np.ndarray
    particle_landmarks: np.ndarray
    map_means: np.ndarray
    map_covs: np.ndarray
    ess_ratio: float
    landmark_diversity: float


def _dots(img: np.ndarray, px: np.ndarray, colour: tuple[int, int, int], radius: int) -> None:
    """Square dots of side ``2 radius + 1`` at float pixel positions ``(P, 2)``; vectorised
    (a mask of the centres, dilated), so tens of thousands of particles stay cheap."""
    px = np.rint(px.reshape(-1, 2)).astype(np.int64)
    h, w = img.shape[:2]
    keep = (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0) & (px[:, 1] < h)
    mask = np.zeros((h, w), dtype=np.uint8)
    mask[px[keep, 1], px[keep, 0]] = 1
    if radius > 0:
        mask = cv2.dilate(mask, np.ones((2 * radius + 1, 2 * radius + 1), np.uint8))
    img[mask.astype(bool)] = colour


def _polyline(img: np.ndarray, px: np.ndarray, colour: tuple[int, int, int], thickness: int) -> None:
    # No anti-aliasing: on a path of thousands of points it costs more than the whole frame.
    if len(px) >= 2:
        cv2.polylines(img, [np.rint(px).astype(np.int32).reshape(-1, 1, 2)], False, colour, thickness)


def _draw_map(view: WorldView, state: FrameState, hfov_rad: float) -> np.ndarray:
    w, h = view.panel_px
    img = np.full((h, w, 3), 255, dtype=np.uint8)
    for x0, y0, x1, y1 in np.rint(view.to_px(view.walls.reshape(-1, 2, 2))).reshape(-1, 4).astype(int):
        cv2.line(img, (x0, y0), (x1, y1), _WALL, 3, lineType=cv2.LINE_AA)
    # Field of view: the two edge rays from the true pose.
    x, y, phi = state.true_pose
    for side in (-0.5, 0.5):
        end = np.array([x, y]) + FOV_RAY_M * np.array([np.cos(phi + side * hfov_rad), np.sin(phi + side * hfov_rad)])
        _polyline(img, view.to_px(np.array([[x, y], end])), _FOV, 1)
    _dots(img, view.to_px(state.particle_landmarks[..., :2]), _LANDMARK_PARTICLE, 1)
    _dots(img, view.to_px(state.particle_pose[:, :2]), _POSE_PARTICLE, 1)
    # The true path thicker, under the estimate, so both show where they agree.
    _polyline(img, view.to_px(state.true_path), _TRUE, 5)
    _polyline(img, view.to_px(state.est_path), _EST, 2)
    for u, v in np.rint(view.to_px(view.true_landmarks)).astype(int):
        cv2.drawMarker(img, (u, v), _BLACK, cv2.MARKER_TILTED_CROSS, 10, 2)
    if len(state.map_means):
        outlines = view.to_px(covariance_ellipses(state.map_means, state.map_covs))
        # An outline wider or taller than the panel (a depth still unknown) would slash
        # across the whole map; the map plot leaves those out too.
        extent = np.ptp(outlines, axis=1)
        fits = np.all(np.isfinite(extent), axis=1) & np.all(extent <= np.asarray(view.panel_px), axis=1)
        if fits.any():
            cv2.polylines(img, list(np.rint(outlines[fits]).astype(np.int32).reshape(int(fits.sum()), -1, 1, 2)),
                          True, _MAP, 1, lineType=cv2.LINE_AA)
        for u, v in np.rint(view.to_px(state.map_means)).astype(int):
            cv2.drawMarker(img, (u, v), _MAP, cv2.MARKER_CROSS, 10, 2)
    for pose, colour in ((state.true_pose, _TRUE), (state.est_pose, _EST)):
        centre = view.to_px(pose[:2])
        nose = view.to_px(pose[:2] + 0.3 * np.array([np.cos(pose[2]), np.sin(pose[2])]))
        c = tuple(int(t) for t in np.rint(centre))
        cv2.circle(img, c, 6, colour, 2, lineType=cv2.LINE_AA)
        cv2.line(img, c, tuple(int(t) for t in np.rint(nose)), colour, 2, lineType=cv2.LINE_AA)
    return img


_LEGEND_FONT, _LEGEND_SCALE = cv2.FONT_HERSHEY_SIMPLEX, 0.38


def legend_entries(ellipse_label: str = GENERIC_ELLIPSE_LABEL) -> tuple[tuple[str, tuple[int, int, int]], ...]:
    """The colour key: ``(label, BGR colour)`` of everything drawn. ``ellipse_label`` says
    what the 2-sigma ellipses are (``scenarios.plots.ellipse_label(filter)``)."""
    ellipses = " ".join(ellipse_label.split()).replace("2-sigma ellipses:", "2-sigma =")
    return (("true path, robot", _TRUE), ("true visible landmarks (ticks under the strip)", _TRUE),
            ("field of view", _FOV), ("estimate", _EST), ("pose particles", _POSE_PARTICLE),
            ("landmark particles", _LANDMARK_PARTICLE), (f"map means, {ellipses}", _MAP),
            ("true landmarks", _BLACK), ("detected edges (ticks over the strip)", _DETECTION))


#: Every colour key a frame may carry (by the filter's ellipse label).
_LEGEND_KEYS = tuple(legend_entries(plots_ellipse_label(name)) for name in ("standard", "fastslam2", "?"))


def _text_px(text: str) -> int:
    """Width of ``text`` in the colour key's type, pixels."""
    return cv2.getTextSize(text, _LEGEND_FONT, _LEGEND_SCALE, 1)[0][0]


def _flow(pieces: Sequence[str], sep: str, max_px: int, text_px: Callable[[str], int]) -> list[str]:
    """``pieces`` joined by ``sep`` into lines at most ``max_px`` wide as ``text_px`` measures
    (filled in order; a piece wider than that keeps its own line)."""
    lines: list[str] = []
    for piece in pieces:
        if lines and text_px(f"{lines[-1]}{sep}{piece}") <= max_px:
            lines[-1] += f"{sep}{piece}"
        else:
            lines.append(piece)
    return lines


def _label_lines(label: str, max_px: int) -> tuple[str, ...]:
    """``label`` broken at spaces into lines at most ``max_px`` wide (a single word wider
    than that keeps its own line)."""
    return tuple(_flow(label.split(" "), " ", max_px, _text_px))


def _legend_layout(entries: Sequence[tuple[str, tuple[int, int, int]]], width_px: int
                   ) -> list[tuple[int, int, tuple[str, ...]]]:
    """``(row, x, lines)`` of each entry: the row and column of its swatch, filling rows
    left to right, and its label's lines. A label wider than the frame (at 320 px the
    ellipses' one was cut off at the edge) is wrapped onto the rows below its swatch,
    which it takes for itself."""
    out, row, x = [], 0, 8
    for label, _ in entries:
        lines = _label_lines(label, width_px - 22)
        advance = 22 + max(_text_px(line) for line in lines)
        if x > 8 and x + advance - 8 > width_px:
            row, x = row + 1, 8
        out.append((row, x, lines))
        if len(lines) > 1:
            row, x = row + len(lines), 8
        else:
            x += advance
    return out


def _rows_used(layout: Sequence[tuple[int, int, tuple[str, ...]]]) -> int:
    """Rows a ``_legend_layout`` fills."""
    return max(row + len(lines) for row, _, lines in layout)


def legend_rows(width_px: int) -> int:
    """Rows of the colour key in a frame of this width (room for every filter's key:
    which one needs the most rows depends on where its labels break)."""
    return max(_rows_used(_legend_layout(key, int(width_px))) for key in _LEGEND_KEYS)


def legend_height_px(width_px: int) -> int:
    """Height of the colour key under the map in a frame of this width."""
    return LEGEND_ROW_PX * legend_rows(width_px) + 2


def _draw_legend(width_px: int, px_per_m: float, ellipse_label: str = GENERIC_ELLIPSE_LABEL) -> np.ndarray:
    """The colour key in rows, and a 1 m scale bar at the right end of the last row."""
    entries = legend_entries(ellipse_label)
    img = np.full((legend_height_px(width_px), width_px, 3), 255, dtype=np.uint8)
    last = legend_rows(width_px) - 1  # the scale bar's row: free when this key is shorter than the longest
    end = 8  # where the text on the last row ends
    for (label, colour), (row, x, lines) in zip(entries, _legend_layout(entries, width_px)):
        cy = LEGEND_ROW_PX * row + LEGEND_ROW_PX // 2 + 1
        cv2.rectangle(img, (x, cy - 5), (x + 10, cy + 5), colour, -1)
        for k, line in enumerate(lines):
            cv2.putText(img, line, (x + 14, cy + 4 + LEGEND_ROW_PX * k), _LEGEND_FONT, _LEGEND_SCALE, _BLACK, 1,
                        cv2.LINE_AA)
        if row + len(lines) - 1 == last:
            end = x + 22 + _text_px(lines[-1])
    bar = int(round(px_per_m))
    cy = LEGEND_ROW_PX * last + LEGEND_ROW_PX // 2 + 1
    if end + 40 + bar < width_px:
        cv2.line(img, (width_px - 10 - bar, cy), (width_px - 10, cy), _BLACK, 2)
        cv2.putText(img, "1 m", (width_px - 40 - bar, cy + 4), _LEGEND_FONT, _LEGEND_SCALE, _BLACK, 1, cv2.LINE_AA)
    return img


_HEADER_FONT, _HEADER_SCALE = cv2.FONT_HERSHEY_SIMPLEX, 0.45
_HEADER_SEP = "   "
#: The header's fields at their widest (``header_fields``), which place its line breaks:
#: five-digit steps (the longest shipped episode has 28 800), thousands of map landmarks.
#: A field past them (a longer episode) shrinks its line's type where it would not fit.
_HEADER_WIDEST = ("step 99999", "t = 9999.9 s", "ESS/N 0.00", "diversity 0.00", "landmarks 9999")


def _header_px(text: str, scale: float = _HEADER_SCALE) -> int:
    """Width of ``text`` in the header's type, pixels."""
    return cv2.getTextSize(text, _HEADER_FONT, scale, 1)[0][0]


def header_fields(state: FrameState) -> tuple[str, ...]:
    """The header's texts after the caption: step, time, ESS/N, diversity, map landmarks."""
    def fmt(x: float) -> str:
        return "n/a" if not np.isfinite(x) else f"{x:.2f}"
    return (f"step {state.step}", f"t = {state.time_s:.1f} s", f"ESS/N {fmt(state.ess_ratio)}",
            f"diversity {fmt(state.landmark_diversity)}", f"landmarks {len(state.map_means)}")


def _field_groups(room_px: int) -> tuple[tuple[int, ...], ...]:
    """Indices of the header fields on each of their lines: as few lines as hold
    ``_HEADER_WIDEST`` within ``room_px``, the widest of them as narrow as can be (evenly
    filled, not full lines over a short last one). Every field fits a line alone at 320 px."""
    widths, sep = [_header_px(text) for text in _HEADER_WIDEST], _header_px(_HEADER_SEP)
    best: tuple[tuple[int, int], tuple[tuple[int, ...], ...]] | None = None
    for breaks in itertools.product((False, True), repeat=len(widths) - 1):
        groups: list[list[int]] = [[0]]
        for k, new_line in enumerate(breaks, start=1):
            if new_line:
                groups.append([])
            groups[-1].append(k)
        widest = max(sum(widths[k] for k in g) + sep * (len(g) - 1) for g in groups)
        key = (len(groups), widest)
        if widest <= room_px and (best is None or key < best[0]):
            best = key, tuple(tuple(g) for g in groups)
    assert best is not None, room_px
    return best[1]


def header_lines(caption: str, fields: Sequence[str], width_px: int) -> tuple[str, ...]:
    """The header's lines in a frame of this width: ``caption`` and ``fields``
    (``header_fields``) on one line when it holds them at their widest; else the caption
    on lines of its own, broken at its `` / `` (then at spaces), over the fields on as
    few lines as hold them. The breaks are placed by the widest fields and the caption,
    not by this frame's fields, so that they stay put and every frame of a video has as
    many lines (``header_height_px``)."""
    room = int(width_px) - 16
    head = [caption] if caption else []
    if _header_px(_HEADER_SEP.join([*head, *_HEADER_WIDEST])) <= room:
        return (_HEADER_SEP.join([*head, *fields]),)
    # A part too wide for a line is broken at its spaces; two of its pieces are never
    # joined again by " / " (wider than by the space that did not fit).
    parts = [piece for part in caption.split(" / ")
             for piece in (_flow(part.split(" "), " ", room, _header_px) if _header_px(part) > room else [part])]
    return (*(_flow(parts, " / ", room, _header_px) if caption else ()),
            *(_HEADER_SEP.join(fields[k] for k in group) for group in _field_groups(room)))


def header_height_px(width_px: int, *, caption: str = "") -> int:
    """Height of the header in every frame of a video of this width with this caption."""
    rows = len(header_lines(caption, _HEADER_WIDEST, width_px))
    return HEADER_PX + HEADER_LINE_PX * (rows - 1)


def _draw_header(frame: np.ndarray, caption: str, state: FrameState) -> None:
    """The header's lines, left-aligned, into the top of ``frame``; a line wider than the
    frame (a word of the caption, a field past ``_HEADER_WIDEST``) in smaller type."""
    room = frame.shape[1] - 16
    for k, line in enumerate(header_lines(caption, header_fields(state), frame.shape[1])):
        scale = _HEADER_SCALE
        while _header_px(line, scale) > room:
            scale *= 0.95
        cv2.putText(frame, line, (8, HEADER_PX - 9 + HEADER_LINE_PX * k), _HEADER_FONT, scale, _BLACK, 1,
                    cv2.LINE_AA)


def _draw_strip(state: FrameState, width_px: int, height_px: int) -> np.ndarray:
    strip = np.asarray(state.strip)
    if strip.dtype != np.uint8 or strip.ndim != 2:
        raise ValueError(f"camera strip must be a 2-D uint8 image, got {strip.dtype} {strip.shape}")
    img = cv2.cvtColor(cv2.resize(strip, (width_px, height_px), interpolation=cv2.INTER_NEAREST),
                       cv2.COLOR_GRAY2BGR)
    scale = width_px / strip.shape[1]
    for columns, colour, (v0, v1) in ((state.detection_columns_px, _DETECTION, (0, height_px // 3)),
                                      (state.true_columns_px, _TRUE, (2 * height_px // 3, height_px))):
        for u in np.rint(np.asarray(columns, dtype=np.float64) * scale).astype(int):
            cv2.line(img, (int(u), v0), (int(u), v1), colour, 2)
    return img


def render_frame(view: WorldView, state: FrameState, caption: str, *, width_px: int = FRAME_WIDTH_PX,
                 hfov_rad: float, ellipse_label: str = GENERIC_ELLIPSE_LABEL) -> np.ndarray:
    """One video frame: header, camera strip, top-down map, legend; ``(height, width, 3)`` BGR uint8.

    ``view`` must have been fitted to the map panel of this width and caption
    (``map_panel_px``); ``ellipse_label`` says in the legend what the 2-sigma ellipses are.
    """
    width, height = frame_size(width_px, caption=caption)
    header_h, strip_h = header_height_px(width, caption=caption), STRIP_PX * width // FRAME_WIDTH_PX
    frame = np.full((height, width, 3), 255, dtype=np.uint8)
    _draw_header(frame, caption, state)
    frame[header_h:header_h + strip_h] = _draw_strip(state, width, strip_h)
    panel = _draw_map(view, state, hfov_rad)
    if (panel.shape[1], panel.shape[0]) != map_panel_px(width, caption=caption):
        raise ValueError(f"world view panel {panel.shape[1]}x{panel.shape[0]} is not the map panel "
                         f"{map_panel_px(width, caption=caption)} of a {width}-wide frame captioned {caption!r}")
    top = header_h + strip_h
    frame[top:top + panel.shape[0]] = panel
    frame[top + panel.shape[0]:] = _draw_legend(width, view.px_per_m, ellipse_label)
    return frame


def map_panel_px(width_px: int = FRAME_WIDTH_PX, *, caption: str = "") -> tuple[int, int]:
    """``(width, height)`` of the top-down panel in a frame of this width and caption."""
    width, height = frame_size(width_px, caption=caption)
    return width, (height - header_height_px(width, caption=caption) - STRIP_PX * width // FRAME_WIDTH_PX
                   - legend_height_px(width))


# --------------------------------------------------------------------------- replay


class EpisodeRecorder:
    """The ``run_episode`` observer that draws and writes one frame per kept step.

    Every ``stride``-th step is drawn as it happens; ``finish()``, called after the
    episode, draws the last step if the stride skipped it (the episode's final state,
    the one its scores describe, is always in the video).

    Args:
        sink: the open video.
        view: the world fitted to the map panel.
        camera: the env's ``CameraModel`` (field of view of the drawn rays).
        dt_s: env step length, seconds.
        caption: header text naming the episode.
        stride: keep every ``stride``-th step (step 0 and the last step always).
        width_px: frame width.
        ellipse_label: what the map's 2-sigma ellipses are, for the legend
            (``scenarios.plots.ellipse_label(filter)``).
    """

    def __init__(self, sink: VideoSink, view: WorldView, camera: Any, dt_s: float, caption: str,
                 stride: int = 1, width_px: int = FRAME_WIDTH_PX,
                 ellipse_label: str = GENERIC_ELLIPSE_LABEL) -> None:
        if int(stride) != stride or stride < 1:
            raise ValueError(f"video stride must be an integer >= 1, got {stride!r}")
        self.sink, self.view, self.camera = sink, view, camera
        self.dt_s, self.caption, self.stride, self.width_px = float(dt_s), caption, int(stride), int(width_px)
        self.ellipse_label = ellipse_label
        self._start: np.ndarray | None = None
        self._true: list[np.ndarray] = []
        self._est: list[np.ndarray] = []
        self._pending: tuple | None = None  # the latest step, when the stride skipped it

    def __call__(self, step: int, obs: Mapping[str, Any], info: Mapping[str, Any], filt: Any, labelled: Any) -> None:
        from scenarios.runner import to_world_poses

        true_pose = np.asarray(info["pose"], dtype=np.float64)
        if self._start is None:
            self._start = true_pose.copy()  # the filter frame's origin (see scenarios.runner)
        est = filt.estimate()
        est_pose = to_world_poses(np.asarray(est.pose_mean, dtype=np.float64), self._start)
        self._true.append(true_pose[:2])
        self._est.append(est_pose[:2])
        latest = (step, obs, info, filt, labelled, est, true_pose, est_pose)
        if step % self.stride:
            # Not drawn, but it may be the episode's last step: ``finish`` then draws it
            # from these same objects (the filter is not updated after its last step).
            self._pending = latest
            return
        self._pending = None
        self._draw(self._state(*latest))

    def finish(self) -> None:
        """Draw the last step if the stride skipped it (call once, after the episode)."""
        if self._pending is not None:
            self._draw(self._state(*self._pending))
            self._pending = None

    def _state(self, step: int, obs: Mapping[str, Any], info: Mapping[str, Any], filt: Any, labelled: Any,
               est: Any, true_pose: np.ndarray, est_pose: np.ndarray) -> FrameState:
        """The frame of the latest step (the paths so far end there)."""
        from scenarios.runner import to_world_covs, to_world_points, to_world_poses

        snap = filt.snapshot()
        diag = filt.diagnostics()
        return FrameState(
            step=int(step),
            time_s=step * self.dt_s,
            strip=np.asarray(obs["strip"]),
            detection_columns_px=np.asarray(labelled.detections.column_px, dtype=np.float64),
            true_columns_px=np.asarray(info["visible_columns_px"], dtype=np.float64).reshape(-1),
            true_path=np.asarray(self._true),
            est_path=np.asarray(self._est),
            true_pose=true_pose,
            est_pose=est_pose,
            particle_pose=to_world_poses(np.asarray(snap.pose, dtype=np.float64), self._start),
            particle_landmarks=to_world_points(np.asarray(snap.landmarks, dtype=np.float64).reshape(-1, 2),
                                               self._start),
            map_means=to_world_points(np.asarray(est.landmark_means, dtype=np.float64).reshape(-1, 2), self._start),
            map_covs=to_world_covs(np.asarray(est.landmark_covs, dtype=np.float64).reshape(-1, 2, 2), self._start),
            ess_ratio=_last(diag.get("ess_ratio")),
            landmark_diversity=_last(diag.get("landmark_diversity")),
        )

    def _draw(self, state: FrameState) -> None:
        self.sink.write(render_frame(self.view, state, self.caption, width_px=self.width_px,
                                     hfov_rad=self.camera.hfov_rad, ellipse_label=self.ellipse_label))


def _last(values: Any) -> float:
    arr = np.asarray([] if values is None else values, dtype=np.float64).reshape(-1)
    return float(arr[-1]) if arr.size else float("nan")


def expected_frames(steps: int, stride: int) -> int:
    """Frames of an episode of ``steps`` env steps (rows ``0..steps``) kept every
    ``stride``, and the last step when the stride does not divide ``steps``."""
    return steps // stride + 1 + (1 if steps % stride else 0)


def write_episode_video(spec: Any, path: Path, *, fps: float | None = None, stride: int = 1,
                        width_px: int = FRAME_WIDTH_PX, caption: str | None = None) -> tuple[VideoInfo, dict[str, Any]]:
    """Re-run one episode and write its MP4.

    Args:
        spec: a ``scenarios.runner.EpisodeSpec``.
        path: the ``.mp4`` to write.
        fps: frames per second, in [MIN_FPS, MAX_FPS]; default real time, ``1 / (dt_s *
            stride)`` (``MIN_FPS`` at the least).
        stride: draw every ``stride``-th step (and step 0 and the last step).
        width_px: frame width (the height follows, see ``frame_size``).
        caption: the episode's name in every frame's header (default ``<scenario> /
            <filter> / seed <k>``).

    Returns:
        ``(info, record)``: the verified video (``info.frames == expected_frames(steps,
        stride)``) and the replay's score record.
    """
    from envs import BearingSlamEnv
    from scenarios.runner import run_episode
    from scenarios.schema import scenario_for

    if isinstance(stride, bool) or int(stride) != stride or stride < 1:  # before the fps it sets
        raise ValueError(f"video stride must be an integer >= 1, got {stride!r}")
    scenario = scenario_for(spec.scenario)
    env = BearingSlamEnv(scenario)
    try:
        base = env.unwrapped
        walls = np.asarray(base.walls, dtype=np.float64)
        landmarks = np.asarray(base.landmark_positions, dtype=np.float64)
        camera, dt_s = base.camera, float(base.dt_s)
    finally:
        env.close()
    if caption is None:
        caption = f"{Path(spec.scenario).stem if spec.scenario.endswith('.toml') else spec.scenario} / " \
                  f"{spec.filter} / seed {spec.seed_index}"
    view = WorldView.fit(walls, landmarks, map_panel_px(width_px, caption=caption))
    # Real time, unless a huge stride would make it slower than the writer takes.
    rate = max(1.0 / (dt_s * stride), MIN_FPS) if fps is None else float(fps)
    with VideoSink(path, rate, frame_size(width_px, caption=caption)) as sink:
        recorder = EpisodeRecorder(sink, view, camera, dt_s, caption, stride, width_px,
                                   ellipse_label=plots_ellipse_label(spec.filter))
        record, _ = run_episode(spec, observer=recorder)
        recorder.finish()
        info = sink.close()
    want = expected_frames(int(record["steps"]), stride)
    if info.frames != want:
        raise RuntimeError(f"video {path} has {info.frames} frames, expected {want} for {record['steps']} steps")
    return info, record


# ------------------------------------------------------------------- results folder

#: Record fields that may differ between a run and its replay (wall times, log path).
_UNREPEATABLE = (*COST_FIELDS, "log")


def spec_from_record(record: Mapping[str, Any]) -> Any:
    """The ``EpisodeSpec`` that reproduces a recorded episode."""
    from scenarios.runner import EpisodeSpec, overrides_from_text

    return EpisodeSpec(
        scenario=record["scenario"], filter=record["filter"], particles=int(record["particles"]),
        source=record.get("source") or "frontend", overrides=overrides_from_text(record.get("overrides")),
        seed=int(record.get("root_seed") or 0), seed_index=int(record.get("seed_index", record["seed"])),
        max_steps=record.get("max_steps"),
    )


#: The option of ``bearing-slam video`` that picks each setting among a folder's episodes.
_SELECTING_OPTIONS = {"particles": "--particles", "source": "--measurements", "overrides": "--set",
                      "max_steps": "--max-steps", "root_seed": "--root-seed"}
#: The record values of an episode run without ``--set`` and ``--max-steps``.
_PLAIN = {"overrides": "", "max_steps": None}


def _what_it_holds(rows: Sequence[Mapping[str, Any]], wanted: Mapping[str, Any]) -> str:
    """``"; it holds filter 'modified', 'standard' (did you mean ...)"``: the values of the
    first of ``wanted``'s fields (in order) that no record of ``rows`` matching the fields
    before it has, with the option that picks them; ``""`` if every field matches."""
    from filter.config import did_you_mean

    options = {"scenario": "--scenario", "filter": "--filter", "seed": "--seed", **_SELECTING_OPTIONS}
    for field, value in wanted.items():
        kept = [r for r in rows if r.get(field) == value]
        if not kept:
            held = sorted({r.get(field) for r in rows}, key=lambda v: (str(type(v)), v if v is not None else 0))
            shown = ", ".join("(none)" if h in ("", None) else repr(h) for h in held[:20])
            if len(held) > 20:
                shown += f", ... ({len(held)} in all)"
            hint = did_you_mean(value, [h for h in held if isinstance(h, str)]) if isinstance(value, str) else ""
            return f"; it holds {options.get(field, field)} {shown}{hint}" if held else ""
        rows = kept
    return ""


def find_record(results_dir: Path, scenario: str, filter_name: str, seed: int,
                select: Mapping[str, Any] | None = None,
                rows: Sequence[Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """The ok record of one episode in a results folder.

    Args:
        select: record fields among ``report.VARIANT_FIELDS`` (``particles``, ``source``,
            ``overrides``, ``max_steps``, ``root_seed``) and the value each must have
            (``source`` and ``overrides`` spelled canonically), to pick among several.
        rows: the folder's records as ``report.load_episodes`` reads them, if the caller
            has them (else they are read here).

    Of several matches, overrides and step cap that ``select`` does not name are taken as
    none (as ``run`` without ``--set`` or ``--max-steps`` runs them), when that leaves one.

    Raises:
        ValueError: no such ok episode (naming, for the first of scenario, filter, seed
            and ``select`` that no record has, the values the folder holds), or several
            match (naming the settings that tell them apart and the options that pick them).
    """
    from scenarios.batch import canonical_scenario
    from scenarios.report import EPISODES_FILE, load_episodes, varying_fields

    scenario = canonical_scenario(scenario)  # as the folder's records are read
    select = dict(select or {})
    every = list(load_episodes(results_dir) if rows is None else rows)
    rows = [r for r in every
            if r["scenario"] == scenario and r["filter"] == filter_name and r["seed"] == seed
            and all(r.get(k) == v for k, v in select.items())]
    where = Path(results_dir) / EPISODES_FILE
    ok = [r for r in rows if r["status"] == "ok"]
    chosen = "".join(f" {k}={v!r}" for k, v in select.items())
    if not ok:
        what = "only a failed episode" if rows else "no episode"
        held = "" if rows else _what_it_holds(every, {"scenario": scenario, "filter": filter_name, "seed": seed,
                                                      **select})
        raise ValueError(f"{where} has {what} for scenario={scenario!r} filter={filter_name!r} seed={seed}{chosen}"
                         f"{held}")
    if len(ok) > 1:
        # As in ``run``, no --set means no overrides and no --max-steps the whole route:
        # the plain episode, when the folder holds it beside its variants.
        plain = [r for r in ok if all(r.get(k) == v for k, v in _PLAIN.items() if k not in select)]
        if len(plain) == 1:
            return plain[0]
        differ = varying_fields(ok)
        apart = "; ".join(f"{f} {sorted({json.dumps(r.get(f)) for r in ok})}: pick with {_SELECTING_OPTIONS[f]}"
                          for f in differ)
        raise ValueError(f"{where} has {len(ok)} ok episodes for scenario={scenario!r} filter={filter_name!r} "
                         f"seed={seed}{chosen} ({apart})")
    return ok[0]


def video_from_results(results_dir: Path, scenario: str, filter_name: str, seed: int, *,
                       out: Path | None = None, select: Mapping[str, Any] | None = None, fps: float | None = None,
                       stride: int = 1, width_px: int = FRAME_WIDTH_PX) -> VideoInfo:
    """Replay a recorded episode of a results folder into an MP4 and check the replay.

    The default file is ``DIR/videos/<scenario>__<filter>__seed<seed>.mp4``; ``select``
    picks among several episodes of that scenario, filter and seed (``find_record``), and
    then the settings that tell them apart are in the file's name and the frames' caption
    (``__source_frontend_merge_ramps_true``; a long one cut, see ``_label_stem``). The
    video is written to a temporary file beside ``out`` and moved there once the replay
    checks, so a file already there is kept if it does not.

    Raises:
        ValueError: the episode is not in the folder, its scenario file is not found from
            here or was edited since the run, or ``out`` is not a ``.mp4`` file.
        RuntimeError: the replay's scores differ from the recorded ones (naming the fields);
            no video is then written.
    """
    from scenarios.batch import check_scenario_file_here, check_scenario_file_unchanged
    from scenarios.report import display_name, file_stems, load_episodes

    if out is not None and (Path(out).suffix.lower() != ".mp4" or Path(out).is_dir()):
        raise ValueError(f"video file must be a file ending in .mp4, got {out}")
    rows = load_episodes(results_dir)  # once: it rescores records older than a score from their logs
    record = find_record(results_dir, scenario, filter_name, seed, select, rows)
    check_scenario_file_here(record["scenario"], results_dir)
    check_scenario_file_unchanged(record["scenario"], results_dir)
    variant = _variant_label(rows, record)
    if out is None:
        stem = f"{file_stems([scenario], shorten=True)[scenario]}__{file_stems([filter_name])[filter_name]}__seed{seed}"
        if variant:
            stem += f"__{_label_stem(variant)}"
        out = Path(results_dir) / VIDEOS_DIR / f"{stem}.mp4"
    out = Path(out)
    caption = f"{display_name(scenario)} / {filter_name} / seed {seed}" + (f" [{variant}]" if variant else "")
    out.parent.mkdir(parents=True, exist_ok=True)
    handle, partial = create_beside(out, ".partial.mp4")  # the video's name, as the folder's other files
    os.close(handle)
    try:
        info, replay = write_episode_video(spec_from_record(record), partial, fps=fps, stride=stride,
                                           width_px=width_px, caption=caption)
        stored = _stored_fields(results_dir, record)
        differ = [k for k in stored if k not in _UNREPEATABLE and k in replay and not _same(record[k], replay[k])]
        if differ:
            # Not a video of the recorded episode: not written rather than mislabelled.
            raise RuntimeError(
                f"replay of {display_name(scenario)} / {filter_name} / seed {seed} differs from the recorded "
                f"episode in {', '.join(differ)}: the code or the scenario changed since the run "
                "(without DIR, bearing-slam video films the episode as the code runs it now)"
            )
        partial.replace(out)
    finally:
        partial.unlink(missing_ok=True)
    return dataclasses.replace(info, path=out)


def _label_stem(label: str) -> str:
    """``label`` as a file-name-safe stem of at most 80 characters (a longer one is cut
    and ends in 8 hex digits of its hash, so that different labels stay apart)."""
    from scenarios.report import file_stems

    stem = file_stems([label])[label]
    if len(stem) <= 80:
        return stem
    return f"{stem[:71]}_{hashlib.sha256(label.encode()).hexdigest()[:8]}"


def _variant_label(rows: Sequence[Mapping[str, Any]], record: Mapping[str, Any]) -> str:
    """The settings (``report.VARIANT_FIELDS``) in which ``record`` differs from the
    other ok episodes of its scenario, filter and seed among a folder's ``rows``, as
    ``field=value`` pairs (``""`` when it is the only one)."""
    from scenarios.report import settings_label, varying_fields

    same = [r for r in rows
            if r["status"] == "ok" and all(r[k] == record[k] for k in ("scenario", "filter", "seed"))]
    return settings_label(record, varying_fields(same))


def _stored_fields(results_dir: Path, record: Mapping[str, Any]) -> set[str]:
    """The fields ``record`` carries in the folder's ``episodes.jsonl`` itself (its last
    line for that episode): a score added since the run is recomputed from the episode's
    log when the folder is read, and an older log may lack what it needs (it is then
    null), so only what the run recorded is held against the replay."""
    from scenarios.batch import canonical_settings
    from scenarios.report import EPISODES_FILE, VARIANT_FIELDS

    identity = ("scenario", "filter", "seed", *VARIANT_FIELDS)
    fields: set[str] = set(record)
    for line in (Path(results_dir) / EPISODES_FILE).read_text(encoding="utf-8").splitlines():
        try:
            row = canonical_settings(json.loads(line))
        except (json.JSONDecodeError, TypeError, AttributeError):
            continue  # load_episodes, which found the record, has judged the file
        if all(row.get(k) == record.get(k) for k in identity):
            fields = set(row)
    return fields


def _same(a: Any, b: Any) -> bool:
    """Equal as recorded in JSON (floats to round-trip precision)."""
    return json.dumps(a) == json.dumps(b)


# ---------------------------------------------------------------------- command line


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        # The CLI prints a ValueError as one line with exit status 2.
        raise ValueError(f"video: {message}")


def add_video_arguments(p: argparse.ArgumentParser) -> None:
    """The ``video`` options, for a parser or a subcommand parser (then call ``run_video``)."""
    from scenarios.cli import _assignment, non_negative_int, positive_int, measurement_source

    p.add_argument("dir", type=Path, nargs="?", help="results folder holding the episode (else --out is required)")
    p.add_argument("--scenario", required=True,
                   help="built-in name, shipped variant (e.g. Office-images-x8) or .toml file")
    p.add_argument("--filter", default="modified", help="filter name (default %(default)s)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed index of the episode (default 0)")
    p.add_argument("--particles", type=int, default=None, help="N (default 500 without DIR; picks among several in DIR)")
    p.add_argument("--measurements", type=measurement_source, default=None,
                   help="frontend, frontend:FIELD=VALUE,..., oracle or oracle:correlation=RHO (default frontend; "
                        "with DIR, like --particles, --set, --max-steps and --root-seed, it picks among the "
                        "folder's episodes)")
    p.add_argument("--set", dest="overrides", type=_assignment, action="append", default=[], metavar="FIELD=VALUE",
                   help="filter-config override (repeatable; with DIR it picks among the folder's episodes)")
    p.add_argument("--root-seed", type=non_negative_int, default=None, help="root seed (default 0)")
    p.add_argument("--max-steps", type=positive_int, default=None,
                   help="cap on env steps (default none: the whole route)")
    p.add_argument("--out", type=Path, default=None, help="the .mp4 (default DIR/videos/...)")
    p.add_argument("--fps", type=float, default=None, help="frames per second (default real time)")
    p.add_argument("--stride", type=positive_int, default=1, help="draw every K-th step, and the last (default 1)")
    p.add_argument("--width-px", type=int, default=FRAME_WIDTH_PX, help="frame width (default %(default)s)")


def build_parser() -> argparse.ArgumentParser:
    """The ``bearing-slam video`` parser."""
    p = _Parser(prog="bearing-slam video", description="Export one episode as an MP4 (strip, world, particles).")
    add_video_arguments(p)
    return p


def main_video(argv: Sequence[str]) -> int:
    """``bearing-slam video ARGS``: parse ``argv`` and ``run_video``."""
    return run_video(video_arguments(argv))


def video_arguments(argv: Sequence[str]) -> argparse.Namespace:
    """Parse ``bearing-slam video``'s arguments and check them before any episode runs:
    DIR or ``--out``, the scenario, and without DIR the filter and its ``--set``
    overrides (beside DIR the settings given pick among its records: ``find_record``).

    Raises:
        ValueError: a bad or contradictory argument (``UsageError`` for a filter).
    """
    from scenarios.cli import check_factories, validate_filters
    from scenarios.schema import scenario_for

    args = build_parser().parse_args(list(argv))
    if args.dir is not None:
        return args  # the settings given pick among the folder's records (run_video)
    if args.out is None:
        raise ValueError("video: give a results folder DIR or --out FILE.mp4")
    scenario_for(args.scenario)
    particles = 500 if args.particles is None else args.particles
    validate_filters([args.filter], particles, args.overrides)
    check_factories([args.filter], args.scenario, particles, args.overrides)
    return args


def _selection(args: argparse.Namespace) -> dict[str, Any]:
    """The record fields the settings given beside DIR pick (those not given pick none)."""
    from scenarios.batch import canonical_overrides
    from scenarios.runner import EpisodeSpec

    select: dict[str, Any] = {"particles": args.particles, "source": args.measurements,
                              "max_steps": args.max_steps, "root_seed": args.root_seed}
    if args.overrides:
        spec = EpisodeSpec(scenario=args.scenario, filter=args.filter,
                           overrides=canonical_overrides(args.filter, tuple(args.overrides)))
        select["overrides"] = spec.overrides_text
    return {k: v for k, v in select.items() if v is not None}


def run_video(args: argparse.Namespace) -> int:
    """Write the video ``video_arguments`` parsed; print its path and frame count; return 0.

    Raises:
        ValueError: an episode not in the results folder.
    """
    if args.dir is not None:
        info = video_from_results(args.dir, args.scenario, args.filter, args.seed, out=args.out,
                                  select=_selection(args), fps=args.fps, stride=args.stride,
                                  width_px=args.width_px)
    else:
        from scenarios.runner import EpisodeSpec

        spec = EpisodeSpec(scenario=args.scenario, filter=args.filter,
                           particles=500 if args.particles is None else args.particles,
                           source=args.measurements or "frontend", overrides=tuple(args.overrides),
                           seed=args.root_seed or 0, seed_index=args.seed, max_steps=args.max_steps)
        info, _ = write_episode_video(spec, args.out, fps=args.fps, stride=args.stride, width_px=args.width_px)
    print(f"{info.path} ({info.frames} frames, {info.width_px}x{info.height_px}, {info.fps:g} fps)")
    return 0
