"""One video frame of an episode, drawn with OpenCV: header, camera strip, top-down map, colour key.

A frame (``render_frame``, BGR uint8, ``frame_size``) holds: a header (episode, step,
time, ESS/N, landmark diversity, map size: one line, wrapped onto more in a narrow frame),
the camera strip scaled to the frame's width with the detected edge columns (yellow,
above) and the true visible landmark columns (green, below), and the top-down world:
walls, true landmarks (black x), true path (green) and robot with its field of view
(light green), estimated path (blue), pose particles (orange), landmark particles
(purple), landmark means (red +) with 2-sigma ellipses, and a colour key under the map
naming all of these (and what the ellipses are for the filter:
``scenarios.plots.ellipse_label``). Everything drawn is in the world frame (metres).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Callable, Sequence

import cv2
import numpy as np

from scenarios.plots import GENERIC_ELLIPSE_LABEL, covariance_ellipses, ellipse_label as plots_ellipse_label

#: Default frame width; the height follows from the panels below.
FRAME_WIDTH_PX = 960
#: Widest frame, pixels (4K UHD): the height follows the width, so a frame of 10^5 px
#: would take gigabytes.
MAX_FRAME_WIDTH_PX = 3840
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

