"""Ground truth of what the camera sees: visible landmarks and the contrast of their edges.

A landmark is *visible* when it is in the field of view (its column lies in
``[0, width_px]``), within range and not occluded by a wall. *Within range* means a depth
along the optical axis (``range * cos(bearing)``) of at most ``camera.max_range_m``: the
renderer's far plane, so the range test matches what is rendered (``ranges_m`` can
therefore reach ``max_range_m / cos(hfov / 2)`` at the image borders). Occlusion uses
pymunk segment queries with :data:`envs.world.WALL_QUERY_FILTER`; since every landmark lies
on a wall, the wall(s) it lies on are excluded from its own query.

Occlusion is therefore tested against the walls' collision shapes, which reach
:data:`scenarios.wall_geometry.WALL_RADIUS_M` (1 cm) around each wall segment, while the
renderer draws zero-thickness wall planes. So the report is not exactly what is
rendered: a landmark whose sight line passes within 1 cm of another wall (in practice,
just past a nearer wall's end) is reported hidden although it is drawn, beside that
wall's edge in the image (within ``focal_px * 0.01 / d`` pixels for a wall end at
distance ``d`` m: under a pixel beyond about 3 m with the default camera). Everything
else in view, in range and not behind a wall is reported.

The expected contrast of a visible landmark's edge is read off the same zero-thickness wall
planes the renderer draws: two horizontal rays just left and right of the landmark's
column find the wall (and panel) or the background each side. The rays run at camera
height, so the contrast is the step on the wall there: beyond ``mount_height_m /
tan(vfov / 2)`` (6.9 m for the default camera) the strip's lowest rows see the floor
below the wall, and the step of the strip's row mean, which the front-end thresholds,
is smaller: a median 0.88 of it at 7–10 m and 0.76 at 12–14 m over the sightings of
Hall's first 300 frames (seed 0). The front-end recall ``benchmarks/frontend_accuracy.py``
counts against it is unaffected at its figures' precision.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymunk

from envs.camera import CameraModel, wrap_angle
from envs.textures import WorldTextures
from envs.world import WALL_QUERY_FILTER

#: Depth tolerance at the far plane, metres: a wall exactly at ``max_range_m`` (to float
#: precision) is clipped or not by the rasteriser's rounding; count it as out of range.
FAR_PLANE_EPS_M = 1e-3
#: Offset of the two contrast rays from the landmark's column, pixels.
CONTRAST_PROBE_PX = 1.5
_ON_WALL_TOL_M = 1e-6


@dataclass(frozen=True)
class Visible:
    """Visible landmarks of one frame, sorted by landmark id; every array is ``(K,)``.

    Attributes:
        ids: int64 landmark ids.
        bearings_rad: float64 robot-frame bearings, positive left, wrapped.
        columns_px: float64 continuous image columns (``envs.camera`` convention).
        ranges_m: float64 distances from the camera.
        contrast: float64 expected |gray step| across the edge, gray levels.
        polarity: int8, +1 when the image brightens left to right across the edge, -1
            when it darkens, 0 when the two sides are equal.
    """

    ids: np.ndarray
    bearings_rad: np.ndarray
    columns_px: np.ndarray
    ranges_m: np.ndarray
    contrast: np.ndarray
    polarity: np.ndarray


def _walls_under(points: np.ndarray, walls: np.ndarray) -> list[frozenset[int]]:
    """For each point ``(L, 2)``, the indices of the walls ``(W, 4)`` it lies on."""
    a, b = walls[:, :2], walls[:, 2:]
    ab = b - a
    t = np.einsum("lwk,wk->lw", points[:, None, :] - a[None], ab) / np.einsum("wk,wk->w", ab, ab)
    closest = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    on = np.linalg.norm(closest - points[:, None, :], axis=2) < _ON_WALL_TOL_M
    return [frozenset(np.flatnonzero(row).tolist()) for row in on]


def cast_rays(origin: np.ndarray, angles_rad: np.ndarray, max_dist_m: np.ndarray, walls: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest zero-thickness wall hit of horizontal rays; vectorised over rays and walls.

    Args:
        origin: ``(2,)`` world metres.
        angles_rad: ``(R,)`` world-frame ray directions.
        max_dist_m: ``(R,)`` ray lengths.
        walls: ``(W, 4)`` segments.

    Returns:
        ``wall (R,)`` int64 index of the wall hit or -1, and ``s (R,)`` float64 distance of
        the hit along that wall from its first endpoint (NaN where nothing is hit).
    """
    d = np.stack([np.cos(angles_rad), np.sin(angles_rad)], axis=1)  # (R, 2)
    a, e = walls[:, :2], walls[:, 2:] - walls[:, :2]  # (W, 2)
    denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # (R, W)
    w = a[None] - origin  # (1, W, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / denom
        u = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / denom
    ok = (np.abs(denom) > 1e-12) & (t > 0.0) & (u >= 0.0) & (u <= 1.0) & (t <= max_dist_m[:, None])
    t = np.where(ok, t, np.inf)
    nearest = np.argmin(t, axis=1)
    hit = np.isfinite(t[np.arange(t.shape[0]), nearest])
    u_hit = u[np.arange(t.shape[0]), nearest]
    s = u_hit * np.linalg.norm(e[nearest], axis=1)
    return np.where(hit, nearest, -1), np.where(hit, s, np.nan)


class VisibilityOracle:
    """Computes :class:`Visible` for a pose; built once per scenario.

    Args:
        camera: the shared camera model.
        textures: walls' panels and the landmark list.
        walls: ``(W, 4)`` wall segments, world metres.
        background_gray: gray where a ray meets no wall within range.
    """

    def __init__(self, camera: CameraModel, textures: WorldTextures, walls: np.ndarray, background_gray: float) -> None:
        self.camera = camera
        self.textures = textures
        self.walls = np.asarray(walls, dtype=np.float64)
        self.background_gray = float(background_gray)
        self._own_walls = _walls_under(textures.landmark_positions, self.walls)

    def _gray_along(self, origin: np.ndarray, angles: np.ndarray, bearings: np.ndarray) -> np.ndarray:
        # The renderer clips at depth max_range (along the optical axis), hence 1 / cos.
        reach = (self.camera.max_range_m - FAR_PLANE_EPS_M) / np.cos(bearings)
        wall, s = cast_rays(origin, angles, reach, self.walls)
        gray = np.full(angles.shape, self.background_gray)
        for j in np.unique(wall[wall >= 0]):
            sel = wall == j
            gray[sel] = self.textures.walls[j].gray_at(s[sel])
        return gray

    def visible(self, space: pymunk.Space, pose: np.ndarray) -> Visible:
        """Landmarks visible from true ``pose (3,)`` ``[x, y, phi]`` in ``space``."""
        origin = np.asarray(pose[:2], dtype=np.float64)
        rel = self.textures.landmark_positions - origin
        ranges = np.hypot(rel[:, 0], rel[:, 1])
        bearings = wrap_angle(np.arctan2(rel[:, 1], rel[:, 0]) - pose[2])
        candidates = np.flatnonzero(
            self.camera.in_view(bearings) & (ranges * np.cos(bearings) <= self.camera.max_range_m - FAR_PLANE_EPS_M) & (ranges > 1e-9)
        )
        keep = []
        start = (float(origin[0]), float(origin[1]))
        for i in candidates:
            end = (float(self.textures.landmark_positions[i, 0]), float(self.textures.landmark_positions[i, 1]))
            own = self._own_walls[i]
            hits = space.segment_query(start, end, 0.0, WALL_QUERY_FILTER)
            if not any(h.shape.wall_index not in own for h in hits):
                keep.append(i)
        idx = np.asarray(keep, dtype=np.int64)
        b = bearings[idx]
        cols = self.camera.bearing_to_column(b)
        left_b = self.camera.column_to_bearing(cols - CONTRAST_PROBE_PX)
        right_b = self.camera.column_to_bearing(cols + CONTRAST_PROBE_PX)
        left = self._gray_along(origin, pose[2] + left_b, left_b)
        right = self._gray_along(origin, pose[2] + right_b, right_b)
        step = right - left
        return Visible(
            ids=self.textures.landmark_ids[idx],
            bearings_rad=b,
            columns_px=cols,
            ranges_m=ranges[idx],
            contrast=np.abs(step),
            polarity=np.sign(step).astype(np.int8),
        )
