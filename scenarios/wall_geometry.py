"""Wall geometry in the plane: distances to wall segments, and the regions the walls leave free.

Walls are line segments ``(W, 4)`` ``[x0, y0, x1, y1]`` in the world frame, metres, each
``WALL_RADIUS_M`` thick on either side for collisions. The scenario checks
(``scenarios.schema``) and the env's reset (a pose given in ``options``) ask the same
questions of them: how far a point or a straight leg is from every wall, whether a point
is enclosed, whether two points lie in one free region, and whether a robot of a given
radius fits through every gap on some path between them (``robot_can_reach``).
"""

from __future__ import annotations

import functools

import numpy as np

#: Collision half-thickness of every wall segment, metres (the rendered wall is a plane).
WALL_RADIUS_M = 0.01
#: Smallest robot radius, metres. Pushed into a wall at the top speed (5 m/s) the robot
#: sinks ~5 cm into it within a physics sub-step; a smaller robot can pass through thin
#: walls, or bring the camera's near plane (2 cm) inside one.
MIN_ROBOT_RADIUS_M = 0.1


def point_segment_distance(p: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Distances ``(..., W)`` from points ``p (..., 2)`` to segments ``seg (W, 4)``:
    ``(W,)`` for one point ``(2,)``, ``(L, W)`` for ``(L, 2)`` points."""
    a, b = seg[:, :2], seg[:, 2:]
    ab = b - a
    p = np.asarray(p)[..., None, :]
    denom = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    t = np.clip(np.einsum("...ij,ij->...i", p - a, ab) / denom, 0.0, 1.0)
    return np.linalg.norm(a + t[..., None] * ab - p, axis=-1)


def segment_segment_distance(p: np.ndarray, q: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Distances ``(W,)`` between segment ``p -> q`` and segments ``seg (W, 4)`` (0 if crossing)."""
    a, b = seg[:, :2], seg[:, 2:]
    pq = np.concatenate([p, q])[None, :]  # the one segment p -> q, (1, 4)
    d = np.minimum.reduce(
        [
            point_segment_distance(p, seg),
            point_segment_distance(q, seg),
            point_segment_distance(a, pq)[:, 0],
            point_segment_distance(b, pq)[:, 0],
        ]
    )

    def cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    crossing = (cross(q - p, a - p) * cross(q - p, b - p) < 0.0) & (
        cross(b - a, p - a) * cross(b - a, q - a) < 0.0
    )
    return np.where(crossing, 0.0, d)


#: Cell of the free-space raster, metres; larger worlds get coarser cells so that the
#: raster holds at most ``FREE_SPACE_MAX_CELLS``.
FREE_SPACE_CELL_M = 0.02
FREE_SPACE_MAX_CELLS = 4_000_000
#: Free cells around the walls' extent: the outside region.
_MARGIN_CELLS = 2
#: The narrowest gap any robot passes, metres (the smallest robot between two walls).
_NARROWEST_PASSAGE_M = 2.0 * (MIN_ROBOT_RADIUS_M + WALL_RADIUS_M)
#: Slack of the robot-size regions, cells: a wall's cells lie up to ~1.2 cells from the
#: wall (its ends rounded to cells, then the line drawn between them) and a point up to
#: 0.71 cells from its cell's centre, so a cell whose centre is this much short of the
#: clearance may still hold a pose that has it; counting it free never parts a region a
#: robot can cross (instead a gap up to ~5 cells, 0.1 m at the default cell, narrower
#: than the robot may count as passable).
_ROBOT_SLACK_CELLS = 2.0


class _FreeSpace:
    """The connected regions of the plane the walls leave free, on a raster.

    The walls are drawn as one-cell 8-connected lines on a grid of ``FREE_SPACE_CELL_M``
    cells (coarser where the world is too large for ``FREE_SPACE_MAX_CELLS``) with a free
    margin around their extent; the 4-connected components of the free cells are the
    regions (an 8-connected line parts 4-connected regions, and a wall ending on another
    rounds to a cell touching it), and the one holding the margin is the outside. A
    raster handles dangling walls (door jambs, stubs), T-junctions, pillars and rooms in
    rooms alike, which a crossing-parity test does not, at a cost linear in the walls and
    the cells (OpenCV). A gap narrower than about two cells (4 cm at the default cell)
    counts as closed; where two cells reach ``_NARROWEST_PASSAGE_M`` (worlds beyond
    ~200 m across) a closed gap might be a passable door, and ``same_region`` answers
    True (undecidable) instead.

    ``robot_region`` answers the same for a robot: the regions of the cells at least a
    clearance (its radius plus the walls' half-thickness) from every wall cell, which a
    gap narrower than the robot parts.
    """

    def __init__(self, walls: np.ndarray) -> None:
        import cv2

        ends = np.asarray(walls, dtype=np.float64).reshape(-1, 2)
        lo, hi = ends.min(axis=0), ends.max(axis=0)
        extent = np.maximum(hi - lo, 1e-3)
        cell = max(FREE_SPACE_CELL_M, float(np.sqrt(extent[0] * extent[1] / FREE_SPACE_MAX_CELLS)))
        while np.prod(np.ceil(extent / cell) + 2 * _MARGIN_CELLS + 1) > FREE_SPACE_MAX_CELLS:
            cell *= 1.25  # a long thin world: the margins count too
        self.cell = cell
        self.decidable = 2.0 * cell < _NARROWEST_PASSAGE_M
        self.origin = lo - _MARGIN_CELLS * cell
        cols, rows = (np.ceil(extent / cell) + 2 * _MARGIN_CELLS + 1).astype(int)
        free = np.ones((rows, cols), dtype=np.uint8)
        for a, b in self._cells(ends).reshape(-1, 2, 2):
            cv2.line(free, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), 0, 1, lineType=cv2.LINE_8)
        # Label 0 marks the walls' cells; the free cells get labels >= 1.
        self.labels = cv2.connectedComponents(free, connectivity=4)[1]
        self.outside = int(self.labels[0, 0])
        self._free = free
        self._robot_labels: dict[float, np.ndarray] = {}

    def _cells(self, points: np.ndarray) -> np.ndarray:
        """``(..., 2)`` integer ``(column, row)`` of world points ``(..., 2)``."""
        return np.rint((np.asarray(points, dtype=np.float64) - self.origin) / self.cell).astype(np.int64)

    def region_of(self, point: np.ndarray) -> int | None:
        """The label of ``point``'s region (world metres); the outside's beyond the
        raster, None on a wall's cell (undecidable at this cell size)."""
        col, row = self._cells(point)
        if not (0 <= row < self.labels.shape[0] and 0 <= col < self.labels.shape[1]):
            return self.outside
        label = int(self.labels[row, col])
        return label or None

    def unbounded(self, point: np.ndarray) -> bool:
        """The free region around ``point`` reaches outside every wall."""
        return self.region_of(point) == self.outside

    def same_region(self, p: np.ndarray, q: np.ndarray) -> bool:
        """A path from ``p`` to ``q`` crosses no wall (True too when undecidable)."""
        rp, rq = self.region_of(p), self.region_of(q)
        return not self.decidable or rp is None or rq is None or rp == rq

    def _robot_labels_for(self, clearance_m: float) -> np.ndarray:
        """Region labels of the cells ``clearance_m`` (metres, less the slack) from every
        wall cell; 0 for the others. Computed once per clearance."""
        labels = self._robot_labels.get(clearance_m)
        if labels is None:
            import cv2

            # Exact Euclidean distance from each free cell's centre to the nearest wall cell's, cells.
            dist = cv2.distanceTransform(self._free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
            room = (dist >= clearance_m / self.cell - _ROBOT_SLACK_CELLS).astype(np.uint8)
            labels = self._robot_labels[clearance_m] = cv2.connectedComponents(room, connectivity=4)[1]
        return labels

    def robot_region(self, p: np.ndarray, q: np.ndarray, clearance_m: float) -> bool:
        """A disc that needs ``clearance_m`` (metres) from every wall's line can move from
        ``p`` to ``q`` (True too when undecidable, or when either point lacks the
        clearance: the callers refuse that first, naming the wall)."""
        if not self.decidable:
            return True
        labels = self._robot_labels_for(float(clearance_m))
        found = []
        for point in (p, q):
            col, row = self._cells(point)
            if not (0 <= row < labels.shape[0] and 0 <= col < labels.shape[1]):
                return True
            found.append(int(labels[row, col]))
        return 0 in found or found[0] == found[1]


@functools.lru_cache(maxsize=8)
def _free_space(walls: tuple[tuple[float, float, float, float], ...]) -> _FreeSpace:
    return _FreeSpace(np.asarray(walls, dtype=np.float64))


def free_space_unbounded(point: np.ndarray, walls: np.ndarray) -> bool:
    """The walls ``(W, 4)`` do not enclose ``point`` ``(2,)``: a path from it crossing no
    wall leaves the walls' extent (a wall missing, or the point outside the rooms)."""
    return _free_space(_walls_key(walls)).unbounded(np.asarray(point, dtype=np.float64))


def same_free_region(p: np.ndarray, q: np.ndarray, walls: np.ndarray) -> bool:
    """Points ``p`` and ``q`` ``(2,)`` are joined by a path crossing none of ``walls (W, 4)``
    (False for, e.g., a point in a closed pillar or room and one outside it)."""
    return _free_space(_walls_key(walls)).same_region(np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64))


def robot_can_reach(p: np.ndarray, q: np.ndarray, walls: np.ndarray, radius_m: float) -> bool:
    """A robot of ``radius_m`` (metres) can drive from ``p`` to ``q`` ``(2,)`` among
    ``walls (W, 4)`` without touching one (each ``WALL_RADIUS_M`` thick on either side):
    False when every path between them passes a gap narrower than ``2 * (radius_m +
    WALL_RADIUS_M)`` (a door the robot does not fit through) or crosses a wall. A gap up
    to ~5 raster cells too narrow may count as passable (the raster's slack; never the
    other way: a gap the robot fits through always counts): ~0.1 m at the default
    ``FREE_SPACE_CELL_M``, more in a world large enough to coarsen the cells (~0.3 m at
    0.062 m cells, a 100 m world); True when the raster cannot tell."""
    return _free_space(_walls_key(walls)).robot_region(
        np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64), float(radius_m) + WALL_RADIUS_M
    )


def _walls_key(walls: np.ndarray) -> tuple[tuple[float, float, float, float], ...]:
    return tuple(tuple(float(x) for x in row) for row in np.asarray(walls, dtype=np.float64).reshape(-1, 4))


def outside_walls_extent(point: np.ndarray, walls: np.ndarray) -> bool:
    """``point`` ``(2,)`` lies on or outside the bounding box of ``walls`` ``(W, 4)``, metres."""
    ends = walls.reshape(-1, 2)
    return bool(np.any(point <= ends.min(axis=0)) or np.any(point >= ends.max(axis=0)))
