"""Procedural wall textures and the landmarks they define.

Every wall is cut into vertical panels of one gray level each, plus a fine grain far
below the contrast between panels. Neighbouring panels (along a wall, and across walls
that touch at a corner or T-junction) differ by at least ``texture.min_contrast`` gray
levels, but for one case: a wall ending on another exactly at a panel boundary of it is
held to the panel on one side of that boundary only (``gray_at`` there), so the panel on
its other side may come closer. Office has one: its divider ends on the south wall at
(6, 0), 20 gray levels from the panel west of it (172 against 192), not 25. It is kept
because holding both sides changes the draws, and so Office's textures and every figure
measured on them. Each interior panel boundary and each wall endpoint is a landmark with an id and
a world position ``(x, y)`` in metres. Everything is a deterministic function of the
scenario (``texture.seed``), so the map is fixed per scenario.

Panel boundaries lie exactly on texel boundaries, so the rendered step between two
panels is where the landmark is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenarios.schema import Scenario, ScenarioError

#: Landmark kinds in :attr:`WorldTextures.landmark_kinds`.
CORNER = 0
PANEL_EDGE = 1

_TOUCH_TOL_M = 1e-6
_MAX_GRAY_TRIES = 500


@dataclass(frozen=True)
class WallTexture:
    """The panels of one wall, along it from its first endpoint ``(x0, y0)``.

    Attributes:
        length_m: wall length, metres.
        boundaries_texel: ``(P + 1,)`` int, panel boundaries in texel columns, from 0 to
            ``image.shape[1]``.
        grays: ``(P,)`` float64 integer-valued panel gray levels (0..255), grain excluded.
        image: ``(rows, columns)`` uint8 texture; column 0 at the first endpoint, row 0 at
            the floor.
    """

    length_m: float
    boundaries_texel: np.ndarray
    grays: np.ndarray
    image: np.ndarray

    @property
    def boundaries_m(self) -> np.ndarray:
        """``(P + 1,)`` panel boundaries as distances along the wall, metres."""
        return self.boundaries_texel * (self.length_m / self.image.shape[1])

    def gray_at(self, s_m: np.ndarray) -> np.ndarray:
        """Panel gray (no grain) at distances ``s_m`` (any shape, metres) along the wall."""
        k = np.searchsorted(self.boundaries_m, np.asarray(s_m, dtype=np.float64), side="right") - 1
        return self.grays[np.clip(k, 0, self.grays.size - 1)]


@dataclass(frozen=True)
class WorldTextures:
    """Textures of every wall and the landmark list.

    Attributes:
        walls: one :class:`WallTexture` per scenario wall, same order.
        landmark_ids: ``(L,)`` int64, ``0 .. L-1``.
        landmark_positions: ``(L, 2)`` float64 world metres.
        landmark_kinds: ``(L,)`` int8, :data:`CORNER` or :data:`PANEL_EDGE`.
    """

    walls: tuple[WallTexture, ...]
    landmark_ids: np.ndarray
    landmark_positions: np.ndarray
    landmark_kinds: np.ndarray


def _panel_widths(length_m: float, lo: float, hi: float, rng: np.random.Generator) -> list[float]:
    """Widths summing to ``length_m``, each in [lo, hi] when ``hi >= 2 lo``; one panel if the
    wall cannot be split (shorter than ``2 lo``, or no longer than ``hi``). With a narrower
    range the last panel takes what is left, up to ``2 lo``: at ``[1, 1]`` (SymmetricRoom's)
    an 8.5 m wall is seven 1 m panels and one of 1.5 m."""
    widths: list[float] = []
    remaining = length_m
    while remaining > hi and remaining >= 2.0 * lo:
        widths.append(float(rng.uniform(lo, min(hi, remaining - lo))))
        remaining -= widths[-1]
    widths.append(remaining)
    return widths


def _touch_points(walls: np.ndarray, j: int, i: int) -> list[tuple[float, float]]:
    """Points where wall ``j`` and wall ``i`` touch, as ``(s_j, s_i)`` metres along each."""
    out = []
    for a, b in ((j, i), (i, j)):
        seg = walls[b]
        p0, d = seg[:2], seg[2:] - seg[:2]
        length = float(np.hypot(*d))
        for end in (walls[a, :2], walls[a, 2:]):
            t = float(np.dot(end - p0, d)) / (length * length)
            if -1e-9 <= t <= 1.0 + 1e-9 and np.hypot(*(p0 + t * d - end)) < _TOUCH_TOL_M:
                s_b = min(max(t, 0.0), 1.0) * length
                s_a = float(np.hypot(*(end - walls[a, :2])))
                out.append((s_a, s_b) if a == j else (s_b, s_a))
    return out


def build_textures(scenario: Scenario, source: str | None = None) -> WorldTextures:
    """Textures and landmarks of ``scenario``; deterministic in ``scenario.texture.seed``.

    Args:
        scenario: the validated scenario.
        source: what the error message names, as the schema's errors do: the scenario's
            file when it came from one (``scenarios.schema.scenario_file``); the
            scenario's name when None.

    Raises:
        ScenarioError: when the gray range cannot honour ``min_contrast`` at some panel.
    """
    tex = scenario.texture
    rng = np.random.default_rng(tex.seed)
    walls = scenario.walls_array
    lo_g, hi_g = tex.gray_levels
    rows = max(2, int(round(scenario.wall_height_m * tex.texels_per_m)))
    textures: list[WallTexture] = []
    for j, seg in enumerate(walls):
        length = float(np.hypot(seg[2] - seg[0], seg[3] - seg[1]))
        # A multiple of 4 texels: OpenGL's default 4-byte row alignment would otherwise
        # shear a single-channel texture into diagonal panel edges.
        n_texels = 4 * max(1, int(round(length * tex.texels_per_m / 4.0)))
        widths = _panel_widths(length, *tex.panel_width_m, rng)
        cuts = np.round(np.cumsum(widths)[:-1] * n_texels / length).astype(np.int64)
        boundaries = np.unique(np.concatenate([[0], np.clip(cuts, 1, n_texels - 1), [n_texels]]))
        bounds_m = boundaries * (length / n_texels)
        # Grays already fixed that a panel of this wall must differ from.
        constraints: list[list[float]] = [[] for _ in range(boundaries.size - 1)]
        for i, other in enumerate(textures):
            for s_j, s_i in _touch_points(walls, j, i):
                k = int(np.clip(np.searchsorted(bounds_m, s_j, side="right") - 1, 0, len(constraints) - 1))
                constraints[k].append(float(other.gray_at(s_i)))
        grays = np.empty(boundaries.size - 1)
        for k in range(grays.size):
            avoid = constraints[k] + ([grays[k - 1]] if k > 0 else [])
            for _ in range(_MAX_GRAY_TRIES):
                g = float(np.round(rng.uniform(lo_g, hi_g)))
                if all(abs(g - a) >= tex.min_contrast for a in avoid):
                    break
            else:
                raise ScenarioError(
                    f"{source or scenario.name}: texture.min_contrast: cannot give walls[{j}] panel {k} a gray in "
                    f"{list(tex.gray_levels)} at least {tex.min_contrast} from its neighbours {avoid}"
                )
            grays[k] = g
        panel_of_column = np.searchsorted(boundaries, np.arange(n_texels), side="right") - 1
        amp = int(np.floor(tex.grain_amplitude))
        grain = rng.integers(-amp, amp + 1, size=(rows, n_texels)) if amp > 0 else 0
        image = np.clip(grays[panel_of_column][None, :] + grain, 0, 255).astype(np.uint8)
        textures.append(WallTexture(length, boundaries, grays, image))

    corners: list[np.ndarray] = []
    for seg in walls:
        for end in (seg[:2], seg[2:]):
            if not any(np.hypot(*(end - c)) < _TOUCH_TOL_M for c in corners):
                corners.append(end.copy())
    edges = []
    for seg, wt in zip(walls, textures):
        t = wt.boundaries_texel[1:-1] / wt.image.shape[1]
        edges.extend(seg[:2] + t[:, None] * (seg[2:] - seg[:2]))
    positions = np.array(corners + edges, dtype=np.float64).reshape(-1, 2)
    kinds = np.array([CORNER] * len(corners) + [PANEL_EDGE] * len(edges), dtype=np.int8)
    return WorldTextures(
        walls=tuple(textures),
        landmark_ids=np.arange(positions.shape[0], dtype=np.int64),
        landmark_positions=positions,
        landmark_kinds=kinds,
    )
