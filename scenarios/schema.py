"""Scenario files: TOML validated into frozen, typed objects before any world is built.

A scenario is one TOML file (read with the standard library's ``tomllib``; ``tomli`` on
Python 3.10). Layout, with units in every name (world frame: metres, x right, y up,
headings counter-clockwise from +x)::

    name = "Office"                      # required
    description = "..."                  # optional
    dt_s = 0.1                           # required, control period, seconds
    max_episode_steps = 1500             # required, truncation
    wall_height_m = 2.5                  # optional
    walls = [[x0, y0, x1, y1], ...]      # required, line segments, metres

    [robot]                              # required
    start_xy_m = [1.0, 1.0]
    start_heading_deg = 0.0
    radius_m = 0.15

    [camera]                             # optional, defaults of envs.camera.CameraModel;
                                         # mount_height_m below wall_height_m (the ceiling)
    width_px = 320, height_px = 32, hfov_deg = 60.0, mount_height_m = 0.4, max_range_m = 10.0

    [texture]                            # optional
    seed = 0                             # fixes the world's panels (the map) per scenario
    panel_width_m = [0.4, 1.4]           # range of panel widths
    gray_levels = [30, 225]              # range of panel gray levels
    min_contrast = 25.0                  # minimum gray step between neighbouring panels
    grain_amplitude = 3.0                # fine grain, gray levels, <= min_contrast / 4
    texels_per_m = 50.0
    floor_gray = 80, ceiling_gray = 200, background_gray = 0

    [noise]                              # optional; odometry std = prop * |value| + const
    speed_prop = 0.05, speed_mps = 0.005, turn_prop = 0.05, turn_radps = 0.005
    pixel_std = 2.0                      # additive sensor noise, gray levels
    exposure_s = 0.01                    # motion blur exposure time, <= dt_s
    gain_std = 0.0                       # per-frame lighting/exposure gain ~ N(1, gain_std^2)

    [actions]                            # optional; action box is +-max
    max_speed_mps = 1.0, max_turn_rate_radps = 1.5

    [route]                              # required
    waypoints = [[x, y], ...]            # metres, visited in order, at least one
    speed_mps = 0.5, arrival_radius_m = 0.25, lookahead_m = 0.6

A variant of another scenario names it and gives only what differs::

    extends = "Office"                   # a built-in name, or a .toml path relative to this file
    name = "Office-odometry-x4"
    [noise]                              # merged into Office's [noise] field by field
    speed_prop = 0.2, speed_mps = 0.02, turn_prop = 0.2, turn_radps = 0.02

Numbers have finite upper bounds (``MAX_*`` below: ``max_episode_steps <= 200000``,
``wall_height_m <= 100``, ``|start_heading_deg| <= 360``, ``camera.max_range_m <= 1000``
(and beyond the renderer's near plane, ``envs.renderer.ZNEAR_M``),
``noise.pixel_std <= 255``, the odometry noise, ``route.lookahead_m`` in [0.01, 10], at
most 4096 walls and 10 000 waypoints), far past any shipped scenario, so that no absurd
value hangs a run or fills its memory.

Every problem raises :class:`ScenarioError` whose message names the file and the field,
e.g. ``Office.toml: walls[3]: zero-length wall``. Beyond types and ranges, the geometry
is checked: wall coordinates within +-1e6 m; no zero-length, duplicate or collinear
overlapping walls (they z-fight and make landmarks without contrast); the start and every
waypoint clear of the walls and inside their extent; the start *enclosed* (every path
from it crossing no wall stays inside the walls: no wall missing, no start outside the
rooms); every leg of the route clear of the walls by the robot's radius (so the robot
reaches every waypoint from the start: a waypoint inside a closed pillar or room, in the
open, or behind gaps narrower than the robot, is named as such: ``scenarios.wall_geometry``);
and ``route.arrival_radius_m`` short of some waypoint from the start (else the route
counts as done before the robot moves; a tour may list the start as its first
waypoint).
"""

from __future__ import annotations

import hashlib
import json
import re
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError, model_validator

from scenarios.wall_geometry import (
    MIN_ROBOT_RADIUS_M,
    WALL_RADIUS_M,
    free_space_unbounded,
    outside_walls_extent,
    point_segment_distance,
    robot_can_reach,
    same_free_region,
    segment_segment_distance,
)

if TYPE_CHECKING:
    from envs.camera import CameraModel

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "BUILTIN_DIR",
    "BUILTIN_NAMES",
    "SCENARIO_NAMES",
    "VARIANTS_DIR",
    "VARIANT_NAMES",
    "ScenarioError",
    "Scenario",
    "RobotSpec",
    "CameraSpec",
    "TextureSpec",
    "NoiseSpec",
    "ActionLimits",
    "RouteSpec",
    "load_scenario",
    "parse_scenario",
    "scenario_file_digest",
    "builtin_scenario",
    "scenario_for",
    "scenario_file",
]

BUILTIN_DIR = Path(__file__).resolve().parent / "builtin"
BUILTIN_NAMES = ("Corridor", "Office", "Loop", "Hall", "SymmetricRoom")
VARIANTS_DIR = Path(__file__).resolve().parent / "variants"
#: Shipped variants of the built-in scenarios, ``variants/<variant>/<Base>.toml``, each
#: named ``<Base>-<variant>`` (``"Office-images-x8"``), so that runs name them portably.
_VARIANT_PATHS = {f"{p.stem}-{p.parent.name}": p for p in sorted(VARIANTS_DIR.glob("*/*.toml"))}
VARIANT_NAMES = tuple(_VARIANT_PATHS)
#: Every scenario that can be given by name: the built-ins, then their variants.
SCENARIO_NAMES = BUILTIN_NAMES + VARIANT_NAMES

#: Largest |coordinate| of a wall end, metres.
MAX_COORDINATE_M = 1e6
#: Walls whose ends lie this close to another wall's line count as on it, metres.
_COLLINEAR_TOL_M = 1e-6
#: Extra free space demanded around the start pose and the route, metres.
CLEARANCE_M = 0.02
#: Largest texture the renderer builds per wall (a safe OpenGL texture size), texels,
#: along the wall and up it; also the largest camera strip side, pixels.
MAX_TEXTURE_TEXELS = 8192
# Upper bounds on numbers that are otherwise only required positive: generous (far past
# the shipped scenarios), but finite, so that no absurd value hangs a run or fills memory.
#: Longest episode, steps: ~7x the longest shipped (Loop-long-x16, 28 800). The runner
#: keeps every step's poses, estimate and detections (~2 kB a step) until the end.
MAX_EPISODE_STEPS = 200_000
#: Tallest wall, metres (the shipped are 2.5-4 m); also bounded by its texture's rows,
#: ``wall_height_m * texture.texels_per_m <= MAX_TEXTURE_TEXELS``.
MAX_WALL_HEIGHT_M = 100.0
#: Start heading, degrees either way: one turn. Far beyond, radians lose a step's turn to
#: rounding (at 1e20 degrees the robot cannot turn at all).
MAX_START_HEADING_DEG = 360.0
#: Farthest camera range, metres (the shipped 10-14 m). From ~1e6 m the renderer's
#: float32 floor, ceiling and depth give a wrong strip.
MAX_CAMERA_RANGE_M = 1000.0
#: Largest proportional odometry noise (std per unit of speed or turn rate) and constant
#: one (m/s, rad/s: the action box's largest limits); the shipped reach 0.2 and 0.02.
#: Huge values make the odometry inf, and every episode fail.
MAX_ODOMETRY_NOISE_PROP = 10.0
MAX_ODOMETRY_NOISE_MPS = 5.0
MAX_ODOMETRY_NOISE_RADPS = 10.0
#: Largest sensor noise, gray levels: the whole gray scale (beyond it every pixel is
#: clipped noise); the shipped reach 16.
MAX_PIXEL_STD = 255.0
#: Route look-ahead range, metres (the shipped 0.6-0.8 m). The controller turns with
#: gain ``2 speed_mps / lookahead_m`` per second: beyond the maximum it hardly turns (at
#: 1e300 m never, and drives into the route's first corner until the episode ends);
#: below 1e-300 m the gain overflows and the turn is NaN.
MIN_LOOKAHEAD_M = 0.01
MAX_LOOKAHEAD_M = 10.0
#: Most walls: the env builds a texture and a mesh per wall (~13 s per 1000 walls here;
#: the shipped worlds have at most 21).
MAX_WALLS = 4096
#: Most route waypoints (the shipped routes have at most 97).
MAX_WAYPOINTS = 10_000

F = Annotated[float, Strict()]
I = Annotated[int, Strict()]
S = Annotated[str, Strict()]


class ScenarioError(ValueError):
    """A scenario file or object is malformed; the message names the file and field."""


class _Frozen(BaseModel):
    # NaN passes every bound (each comparison is False) and inf most; both are refused.
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class RobotSpec(_Frozen):
    """Robot start pose (world frame) and collision radius."""

    start_xy_m: tuple[F, F]
    #: Degrees, counter-clockwise from +x, within +-MAX_START_HEADING_DEG.
    start_heading_deg: F = Field(0.0, ge=-MAX_START_HEADING_DEG, le=MAX_START_HEADING_DEG)
    radius_m: F = Field(0.15, ge=MIN_ROBOT_RADIUS_M, le=2.0)

    @property
    def start_pose(self) -> np.ndarray:
        """``(3,)`` float64 ``[x_m, y_m, heading_rad]``."""
        return np.array([*self.start_xy_m, np.deg2rad(self.start_heading_deg)], dtype=np.float64)


#: Degrees. Narrower, a pixel's bearing spread falls below what the measurements accept
#: (``filter.measurements.MIN_SIGMA_RAD``: 2.7e-14 rad at the border at 1e-9 degrees), and
#: every episode would fail at run time rather than the file be refused.
MIN_HFOV_DEG = 1.0


class CameraSpec(_Frozen):
    """The camera section; :attr:`model` is the shared :class:`envs.camera.CameraModel`."""

    width_px: I = 320
    height_px: I = 32
    hfov_deg: F = 60.0
    mount_height_m: F = 0.4
    #: Metres, at most MAX_CAMERA_RANGE_M.
    max_range_m: F = Field(10.0, le=MAX_CAMERA_RANGE_M)

    @model_validator(mode="after")
    def _check(self) -> "CameraSpec":
        from envs.camera import CameraModel  # lazy: importing envs imports this module

        from envs.renderer import ZNEAR_M  # envs is imported by CameraModel's import anyway

        if not MIN_HFOV_DEG <= self.hfov_deg < 180.0:
            raise ValueError(f"hfov_deg: must lie in [{MIN_HFOV_DEG:g}, 180), got {self.hfov_deg}")
        if 0.0 < self.max_range_m <= ZNEAR_M:
            # The renderer's far plane is the range: at or before its near plane nothing
            # is drawn and pyrender refuses the camera.
            raise ValueError(
                f"max_range_m: must be beyond the renderer's near plane, {ZNEAR_M} m, got {self.max_range_m}"
            )
        for name in ("width_px", "height_px"):  # the offscreen framebuffer's size
            if getattr(self, name) > MAX_TEXTURE_TEXELS:
                raise ValueError(f"{name}: at most {MAX_TEXTURE_TEXELS} px, got {getattr(self, name)}")
        for name in ("width_px", "height_px", "mount_height_m", "max_range_m"):
            try:
                CameraModel(**{name: getattr(self, name)})
            except ValueError as err:
                raise ValueError(f"{name}: {err}") from None
        return self

    @property
    def model(self) -> CameraModel:
        """This spec as an ``envs.camera.CameraModel`` (``hfov_deg`` converted to ``hfov_rad``)."""
        from envs.camera import CameraModel

        return CameraModel(
            width_px=self.width_px,
            height_px=self.height_px,
            hfov_rad=float(np.deg2rad(self.hfov_deg)),
            mount_height_m=self.mount_height_m,
            max_range_m=self.max_range_m,
        )


class TextureSpec(_Frozen):
    """Procedural wall panels: widths in metres, gray levels on the 0..255 scale."""

    seed: I = Field(0, ge=0)
    panel_width_m: tuple[F, F] = (0.4, 1.4)
    gray_levels: tuple[F, F] = (30.0, 225.0)
    min_contrast: F = Field(25.0, gt=0.0)
    grain_amplitude: F = Field(3.0, ge=0.0)
    texels_per_m: F = Field(50.0, gt=0.0, le=400.0)
    floor_gray: F = Field(80.0, ge=0.0, le=255.0)
    ceiling_gray: F = Field(200.0, ge=0.0, le=255.0)
    background_gray: F = Field(0.0, ge=0.0, le=255.0)

    @model_validator(mode="after")
    def _check(self) -> "TextureSpec":
        lo_w, hi_w = self.panel_width_m
        if not 0.0 < lo_w <= hi_w:
            raise ValueError(f"panel_width_m: need 0 < min <= max, got {list(self.panel_width_m)}")
        lo, hi = self.gray_levels
        if not 0.0 <= lo < hi <= 255.0:
            raise ValueError(f"gray_levels: need 0 <= low < high <= 255, got {list(self.gray_levels)}")
        if hi - lo < 3.0 * self.min_contrast:
            raise ValueError(
                f"min_contrast: {self.min_contrast} too large for gray_levels {list(self.gray_levels)} "
                "(the range must span at least 3 * min_contrast)"
            )
        if self.grain_amplitude > 0.25 * self.min_contrast:
            raise ValueError(
                f"grain_amplitude: {self.grain_amplitude} must be <= min_contrast / 4 = "
                f"{0.25 * self.min_contrast} so panel edges dominate the grain"
            )
        if lo_w * self.texels_per_m < 2.0:
            raise ValueError("texels_per_m: the narrowest panel must span at least 2 texels")
        return self


class NoiseSpec(_Frozen):
    """Odometry noise std ``prop * |value| + const``; sensor noise, blur exposure, and a
    per-frame multiplicative lighting gain (``gain_std = 0`` keeps the lighting constant).
    The odometry noise is bounded by ``MAX_ODOMETRY_NOISE_PROP`` (per unit),
    ``MAX_ODOMETRY_NOISE_MPS`` and ``MAX_ODOMETRY_NOISE_RADPS``."""

    speed_prop: F = Field(0.05, ge=0.0, le=MAX_ODOMETRY_NOISE_PROP)
    speed_mps: F = Field(0.005, ge=0.0, le=MAX_ODOMETRY_NOISE_MPS)
    turn_prop: F = Field(0.05, ge=0.0, le=MAX_ODOMETRY_NOISE_PROP)
    turn_radps: F = Field(0.005, ge=0.0, le=MAX_ODOMETRY_NOISE_RADPS)
    #: Gray levels, at most MAX_PIXEL_STD.
    pixel_std: F = Field(2.0, ge=0.0, le=MAX_PIXEL_STD)
    exposure_s: F = Field(0.01, ge=0.0)
    gain_std: F = Field(0.0, ge=0.0, le=0.5)


class ActionLimits(_Frozen):
    """The action box is ``[-max_speed_mps, max_speed_mps] x [-max_turn, max_turn]``."""

    max_speed_mps: F = Field(1.0, gt=0.0, le=5.0)
    max_turn_rate_radps: F = Field(1.5, gt=0.0, le=10.0)


class RouteSpec(_Frozen):
    """Waypoints (world metres) visited in order by :class:`scenarios.route.RouteController`."""

    #: At most MAX_WAYPOINTS.
    waypoints: tuple[tuple[F, F], ...] = Field(max_length=MAX_WAYPOINTS)
    speed_mps: F = Field(0.5, gt=0.0)
    arrival_radius_m: F = Field(0.25, gt=0.0)
    #: Metres, in [MIN_LOOKAHEAD_M, MAX_LOOKAHEAD_M].
    lookahead_m: F = Field(0.6, ge=MIN_LOOKAHEAD_M, le=MAX_LOOKAHEAD_M)


class Scenario(_Frozen):
    """A validated scenario. See the module docstring for the file layout and units."""

    name: S = Field(min_length=1)
    description: S = ""
    dt_s: F = Field(gt=0.0, le=1.0)
    #: Steps, at most MAX_EPISODE_STEPS.
    max_episode_steps: I = Field(gt=0, le=MAX_EPISODE_STEPS)
    #: Metres, at most MAX_WALL_HEIGHT_M.
    wall_height_m: F = Field(2.5, gt=0.0, le=MAX_WALL_HEIGHT_M)
    #: At most MAX_WALLS.
    walls: tuple[tuple[F, F, F, F], ...] = Field(max_length=MAX_WALLS)
    robot: RobotSpec
    camera: CameraSpec = Field(default_factory=CameraSpec)
    texture: TextureSpec = Field(default_factory=TextureSpec)
    noise: NoiseSpec = Field(default_factory=NoiseSpec)
    actions: ActionLimits = Field(default_factory=ActionLimits)
    route: RouteSpec

    @model_validator(mode="after")
    def _check_geometry(self) -> "Scenario":
        with np.errstate(over="ignore"):  # distances to a point at 1e300: inf, then refused
            problem = _geometry_problem(self)
        if problem is not None:
            raise ValueError(problem)
        return self

    @property
    def walls_array(self) -> np.ndarray:
        """``(W, 4)`` float64 wall segments ``[x0, y0, x1, y1]``, world metres."""
        return np.asarray(self.walls, dtype=np.float64).reshape(-1, 4)

    @property
    def camera_model(self) -> CameraModel:
        """The scenario's :class:`envs.camera.CameraModel`."""
        return self.camera.model

    @property
    def waypoints_array(self) -> np.ndarray:
        """``(P, 2)`` float64 route waypoints, world metres."""
        return np.asarray(self.route.waypoints, dtype=np.float64).reshape(-1, 2)


def _num(x: float, spec: str = ".3f") -> str:
    """``x`` formatted with ``spec``, or with ``.6g`` when that would be absurdly long
    (a coordinate of 1e300 in a message stays one short number)."""
    return format(x, spec) if abs(x) < 1e9 else format(x, ".6g")


def _overlapping_walls(walls: np.ndarray) -> tuple[int, int, float] | None:
    """The first pair ``(i, j, overlap_m)``, ``i < j`` (smallest ``j``, then ``i``), of
    walls that lie on one line and share a stretch of positive length (duplicates
    included), or None."""
    a, d = walls[:, :2], walls[:, 2:] - walls[:, :2]
    length = np.hypot(d[:, 0], d[:, 1])
    unit = d / length[:, None]
    found: list[tuple[int, int, float]] = []
    for i in range(walls.shape[0] - 1):
        rel = walls[i + 1 :].reshape(-1, 2, 2) - a[i]  # later walls' ends from wall i's first end
        off_line = np.abs(unit[i, 0] * rel[..., 1] - unit[i, 1] * rel[..., 0])
        along = rel @ unit[i]
        overlap = np.minimum(length[i], along.max(axis=1)) - np.maximum(0.0, along.min(axis=1))
        hit = np.flatnonzero(np.all(off_line < _COLLINEAR_TOL_M, axis=1) & (overlap > _COLLINEAR_TOL_M))
        if hit.size:
            found.append((i, i + 1 + int(hit[0]), float(overlap[hit[0]])))
    return min(found, key=lambda f: (f[1], f[0])) if found else None


def _geometry_problem(s: Scenario) -> str | None:
    """The first geometric inconsistency as ``"field: message"``, or None."""
    walls = s.walls_array
    if walls.shape[0] == 0:
        return "walls: no walls given"
    for i, row in enumerate(walls):
        if np.abs(row).max() > MAX_COORDINATE_M:
            # Products of such coordinates overflow the geometry below (and the physics).
            return (
                f"walls[{i}]: coordinate {_num(float(row[np.abs(row).argmax()]))} m is beyond "
                f"+-{MAX_COORDINATE_M:g} m"
            )
    lengths = np.hypot(walls[:, 2] - walls[:, 0], walls[:, 3] - walls[:, 1])
    for i, length in enumerate(lengths):
        if length < 1e-6:
            return f"walls[{i}]: zero-length wall"
        if length * s.texture.texels_per_m > MAX_TEXTURE_TEXELS:
            return (
                f"walls[{i}]: wall of {_num(length, '.1f')} m needs more than {MAX_TEXTURE_TEXELS} texels at "
                f"texture.texels_per_m = {s.texture.texels_per_m}; split it"
            )
    if s.wall_height_m * s.texture.texels_per_m > MAX_TEXTURE_TEXELS:
        # Every wall's texture has this many rows (envs.textures).
        return (
            f"wall_height_m: walls of {_num(s.wall_height_m, 'g')} m need more than {MAX_TEXTURE_TEXELS} texel rows "
            f"at texture.texels_per_m = {s.texture.texels_per_m}"
        )
    overlap = _overlapping_walls(walls)
    if overlap is not None:
        i, j, length = overlap
        # Both copies' panels z-fight in the image, and the landmarks of one are reported
        # visible with no contrast.
        return (
            f"walls[{j}]: lies on the same line as walls[{i}] and overlaps it by {_num(length)} m "
            "(a duplicate or overlapping wall); merge them into one wall"
        )
    if s.camera.mount_height_m >= s.wall_height_m:
        # The ceiling is at wall_height_m: from on or above it the strip shows no wall,
        # while the env still reports the landmarks as visible.
        return (
            f"camera.mount_height_m: {s.camera.mount_height_m} m is not below wall_height_m = "
            f"{s.wall_height_m} m (the ceiling); the camera would see no wall"
        )
    if s.noise.exposure_s > s.dt_s:
        # A frame cannot expose for longer than the step between frames (and the blur
        # kernel grows with the exposure).
        return f"noise.exposure_s: {s.noise.exposure_s} s is longer than a step, dt_s = {s.dt_s} s"
    if s.actions.max_turn_rate_radps * s.dt_s >= np.pi:
        # The env reads the turn off the wrapped heading change.
        return (
            f"actions.max_turn_rate_radps: {s.actions.max_turn_rate_radps} rad/s turns "
            f"{s.actions.max_turn_rate_radps * s.dt_s:.3f} rad in one step of dt_s = {s.dt_s}; "
            "it must be below pi"
        )
    need = s.robot.radius_m + WALL_RADIUS_M + CLEARANCE_M
    start = np.asarray(s.robot.start_xy_m, dtype=np.float64)
    # Too near a wall first: a start on the outer wall lies on the walls' extent's edge.
    dist = point_segment_distance(start, walls)
    i = int(np.argmin(dist))
    if dist[i] < need:
        return (
            f"robot.start_xy_m: start pose {start.tolist()} is {_num(dist[i])} m from walls[{i}]; "
            f"it must be at least radius + {need - s.robot.radius_m:.3f} = {need:.3f} m away"
        )
    if outside_walls_extent(start, walls):
        return f"robot.start_xy_m: start {start.tolist()} lies outside the walls' extent"
    if free_space_unbounded(start, walls):
        return (
            f"robot.start_xy_m: start {start.tolist()} is not enclosed by the walls: a path from it "
            "crossing no wall leaves the world (a wall missing, or the start outside the rooms)"
        )
    if s.route.speed_mps > s.actions.max_speed_mps:
        return (
            f"route.speed_mps: {s.route.speed_mps} exceeds actions.max_speed_mps = {s.actions.max_speed_mps}"
        )
    waypoints = s.waypoints_array
    if waypoints.shape[0] == 0:
        return "route.waypoints: empty route, give at least one waypoint"
    for k, w in enumerate(waypoints):
        dist = point_segment_distance(w, walls)
        i = int(np.argmin(dist))
        if dist[i] < need:
            return (
                f"route.waypoints[{k}]: waypoint {w.tolist()} lies inside or {_num(dist[i])} m from "
                f"walls[{i}]; it must be at least {need:.3f} m away"
            )
    for k, w in enumerate(waypoints):
        if outside_walls_extent(w, walls):
            return f"route.waypoints[{k}]: waypoint {w.tolist()} lies outside the walls' extent"
    previous = start
    for k, w in enumerate(waypoints):
        dist = segment_segment_distance(previous, w, walls)
        i = int(np.argmin(dist))
        if dist[i] < s.robot.radius_m + WALL_RADIUS_M:
            # Legs clear of the walls join every waypoint to the start, so only a waypoint
            # behind a blocked leg can lie outside the start's region: say so if it does.
            if free_space_unbounded(w, walls):
                return (
                    f"route.waypoints[{k}]: waypoint {w.tolist()} is not enclosed by the walls: a path "
                    "from it crossing no wall leaves the world"
                )
            if not same_free_region(start, w, walls):
                return (
                    f"route.waypoints[{k}]: waypoint {w.tolist()} lies in another enclosed region than "
                    f"the start {start.tolist()} (inside a pillar or a closed room); no path reaches it"
                )
            if not robot_can_reach(start, w, walls, s.robot.radius_m):
                # Rerouting the leg would not help: say so, rather than name the wall.
                return (
                    f"route.waypoints[{k}]: waypoint {w.tolist()} cannot be reached from the start "
                    f"{start.tolist()} by the robot (robot.radius_m = {_num(s.robot.radius_m, 'g')} m): every "
                    f"path passes a gap narrower than the {_num(2.0 * (s.robot.radius_m + WALL_RADIUS_M))} m it needs"
                )
            return (
                f"route.waypoints[{k}]: the leg to this waypoint passes {_num(dist[i])} m from walls[{i}]; "
                f"the robot needs {s.robot.radius_m + WALL_RADIUS_M:.3f} m"
            )
        previous = w
    reach = np.hypot(*(waypoints - start).T)
    if np.all(reach <= s.route.arrival_radius_m):
        # The env's route progress passes every waypoint within the radius at reset: the
        # episode would end on its first step.
        return (
            f"route.arrival_radius_m: {_num(s.route.arrival_radius_m, 'g')} m reaches every waypoint from "
            f"the start (the farthest is {_num(float(reach.max()))} m away): the route would count as done "
            "before the robot moves; it must be below that distance"
        )
    return None


def _format_loc(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


_SUB_LOC = re.compile(r"^([A-Za-z_][\w.\[\]]*): (.*)$", re.S)


def _numbers(value: Any) -> bool:
    """A list (or tuple) of numbers only, as the fixed-length fields take."""
    return isinstance(value, (list, tuple)) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)


def _missing_items(errors: list[dict[str, Any]]) -> dict[tuple[Any, ...], int]:
    """``{location of a list: the length its tuple field wants}`` for every list given
    too short (``walls[0] = [0, 0, 1]``: pydantic reports each absent position as a
    missing field of its own; the last one says how many the field has)."""
    wanted: dict[tuple[Any, ...], int] = {}
    for e in errors:
        loc = tuple(e["loc"])
        if e["type"] == "missing" and loc and isinstance(loc[-1], int) and isinstance(e.get("input"), (list, tuple)):
            wanted[loc[:-1]] = max(wanted.get(loc[:-1], 0), loc[-1] + 1)
    return wanted


#: Most problems an error lists, one a line; the rest are counted.
MAX_ERROR_LINES = 10
#: Longest echo of a wrong value in an error, characters: a list or string given where
#: a number was meant (a route pasted into ``walls``) was printed whole, a line of megabytes.
MAX_SHOWN_CHARS = 200


def _shown(value: Any) -> str:
    """``repr(value)``, cut to :data:`MAX_SHOWN_CHARS` with its length said when longer."""
    text = repr(value)
    if len(text) <= MAX_SHOWN_CHARS:
        return text
    size = f"{len(value)} {'characters' if isinstance(value, str) else 'items'}" if hasattr(value, "__len__") else ""
    return f"{text[:MAX_SHOWN_CHARS]}... ({size or f'{len(text)} characters'})"


def _format_errors(source: str, err: ValidationError) -> str:
    lines = []
    errors = err.errors(include_url=False)
    too_short = _missing_items(errors)
    for e in errors:
        parent = tuple(e["loc"])[:-1]
        if e["type"] == "missing" and parent in too_short:
            if too_short[parent]:  # one line per list, not one per absent item
                lines.append(f"{source}: {_format_loc(parent)}: expected {too_short[parent]} numbers, got "
                             f"{len(e['input'])}: {_shown(list(e['input']))}")
                too_short[parent] = 0
            continue
        msg = str(e["msg"])
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, ") :]
        loc = _format_loc(tuple(e["loc"]))
        sub = _SUB_LOC.match(msg)
        if sub is not None:  # a model validator naming the field inside its model
            loc = f"{loc}.{sub.group(1)}" if loc else sub.group(1)
            msg = sub.group(2)
        if e["type"] == "missing":
            msg = "missing required field"
        elif e["type"] == "extra_forbidden":
            msg = "unknown field"
        elif e["type"] == "too_long" and _numbers(e["input"]) and e.get("ctx", {}).get("field_type") == "Tuple":
            msg = f"expected {e['ctx']['max_length']} numbers, got {len(e['input'])}: {_shown(list(e['input']))}"
        elif "input" in e and e["type"].endswith("_type"):
            msg = f"{msg}, got {type(e['input']).__name__} {_shown(e['input'])}"
        lines.append(f"{source}: {loc}: {msg}" if loc else f"{source}: {msg}")
    if len(lines) > MAX_ERROR_LINES:
        # One mistake repeated (every waypoint given as [x, y, heading]) made a line per item:
        # 96 for Loop-long-x16's route, thousands for a long one.
        rest = len(lines) - MAX_ERROR_LINES
        lines = [*lines[:MAX_ERROR_LINES], f"{source}: and {rest} more problem{'s' if rest > 1 else ''}"]
    return "\n".join(lines)


def parse_scenario(data: dict[str, Any], source: str = "<scenario>") -> Scenario:
    """Validate a parsed TOML mapping; raise :class:`ScenarioError` naming ``source`` and field."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario must be a table, got {type(data).__name__}")
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(_format_errors(source, err)) from None


def _read_toml(path: Path) -> dict[str, Any]:
    source = str(path)
    try:
        # utf-8-sig: a byte-order mark (some Windows editors write one) is not TOML, and
        # the parser would refuse the first line for it.
        text = path.read_text(encoding="utf-8-sig")
    except OSError as err:
        raise ScenarioError(f"{source}: cannot read scenario file: {err.strerror or err}") from None
    except UnicodeDecodeError as err:  # TOML is UTF-8
        raise ScenarioError(
            f"{source}: invalid TOML: not UTF-8 text (byte {err.object[err.start]:#04x} at offset {err.start})"
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{source}: invalid TOML: {err}") from None
    except RecursionError:
        # tomllib parses nested arrays and inline tables recursively: ~500 levels (``[[[[...``)
        # exhaust Python's stack, a bare RecursionError that named no file.
        raise ScenarioError(f"{source}: invalid TOML: arrays or inline tables nested too deeply") from None


def _merged(base: dict[str, Any], change: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``change`` laid over it: tables merge key by key, anything else
    (numbers, strings, arrays such as ``walls``) replaces."""
    out = dict(base)
    for key, value in change.items():
        out[key] = _merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def _resolved(path: Path, chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The TOML mapping of ``path`` with its ``extends`` chain applied (``extends`` removed)."""
    data = _read_toml(path)
    if "extends" not in data:
        return data
    base_ref = data.pop("extends")
    if not isinstance(base_ref, str) or not base_ref:
        raise ScenarioError(f"{path}: extends: expected a scenario name or a .toml path, got {_shown(base_ref)}")
    base_path = _named_path(base_ref)
    if base_path is None:
        try:
            base_path = (path.parent / base_ref).resolve()
            is_dir, is_file = base_path.is_dir(), base_path.is_file()
        except (OSError, ValueError) as err:
            # A NUL byte or a name too long for the file system: a bare "embedded null byte"
            # (or "File name too long") that named neither this file nor the field.
            reason = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
            raise ScenarioError(f"{path}: extends: {_shown(base_ref)} is not a usable path ({reason})") from None
        if is_dir:
            raise ScenarioError(f"{path}: extends: {base_ref!r} is a folder, not a scenario file")
        if not base_ref.endswith(".toml"):
            raise ScenarioError(f"{path}: extends: unknown built-in scenario {_shown(base_ref)}; choose {names_hint()} "
                                "or give a .toml path")
        if not is_file:
            raise ScenarioError(f"{path}: extends: {base_ref!r}: no scenario file {base_path}")
    chain = (*chain, path.resolve())
    if base_path.resolve() in chain:
        raise ScenarioError(f"{path}: extends: {base_ref!r} extends this file again (a cycle)")
    return _merged(_resolved(base_path, chain), data)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate one scenario TOML file; raise :class:`ScenarioError` on any problem.

    A file with ``extends = "Office"`` (a name of :data:`SCENARIO_NAMES`, or a ``.toml``
    path relative to the file) is that scenario with the file's fields laid over it: tables merge field by
    field, other values replace. Errors name the file that extends.
    """
    path = Path(path)
    return parse_scenario(_resolved(path), str(path))


def scenario_file_digest(path: str | Path) -> str:
    """SHA-256 (hex) of a scenario file's content with its ``extends`` chain applied,
    ``name`` and ``description`` left out: what the file makes of an episode. Raises
    :class:`ScenarioError` for an unreadable file."""
    data = {k: v for k, v in _resolved(Path(path)).items() if k not in ("name", "description")}
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode("utf-8")).hexdigest()


def builtin_scenario(name: str) -> Scenario:
    """A scenario of :data:`SCENARIO_NAMES` by name: a built-in (``"Office"``, from
    ``scenarios/builtin``) or a shipped variant (``"Office-images-x8"``, from
    ``scenarios/variants/images-x8/Office.toml``)."""
    path = _named_path(name)
    if path is None:
        raise ScenarioError(f"unknown built-in scenario {name!r}; choose {names_hint()}")
    return load_scenario(path)


def _named_path(name: str) -> Path | None:
    """The file of a name in :data:`SCENARIO_NAMES`, None for any other string."""
    if name in BUILTIN_NAMES:
        return BUILTIN_DIR / f"{name}.toml"
    return _VARIANT_PATHS.get(name)


def names_hint() -> str:
    """The scenario names an error message offers: the built-ins and the variant kinds."""
    kinds = sorted({p.parent.name for p in _VARIANT_PATHS.values()})
    return f"one of {list(BUILTIN_NAMES)} or a variant <name>-<kind>, kind one of {kinds}"


def scenario_for(name_or_path: str | Path) -> Scenario:
    """The ``Scenario`` of a name of :data:`SCENARIO_NAMES` or of a TOML file (a path
    ending in ``.toml``, or any existing file).

    Raises:
        ScenarioError: an empty name, an unknown name (saying which worlds a variant
            kind exists for, when the kind is known), a missing file, a folder, or a
            malformed scenario.
    """
    name = str(name_or_path)
    if isinstance(name_or_path, str) and not name.strip():
        # Path("") is the current folder.
        raise ScenarioError(f"scenario must not be empty, got {name!r}: give a scenario name or a .toml file")
    if isinstance(name_or_path, str) and name in SCENARIO_NAMES:
        return builtin_scenario(name)
    path = Path(name_or_path)
    if path.is_dir():
        raise ScenarioError(f"{path} is a folder, not a scenario file: give a scenario name or a .toml file")
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ScenarioError(f"scenario file {path} does not exist")
        return load_scenario(path)
    if name in SCENARIO_NAMES:  # a Path: "did you mean 'Office'?" would name itself
        raise ScenarioError(f"no scenario file {name!r} here; the built-in scenario {name!r} is named by a str, "
                            f"not a Path")
    world, _, kind = name.partition("-")
    worlds = [w for w in BUILTIN_NAMES if f"{w}-{kind}" in _VARIANT_PATHS]
    if world in BUILTIN_NAMES and worlds:
        raise ScenarioError(f"unknown scenario {name!r}: no {kind} variant of {world} "
                            f"({kind} is shipped for {', '.join(worlds)})")
    from filter.config import did_you_mean

    raise ScenarioError(f"unknown scenario {name!r}{did_you_mean(name, SCENARIO_NAMES)}; "
                        f"choose {names_hint()}, or a .toml file")


def scenario_file(name_or_path: str | Path) -> Path | None:
    """The TOML file :func:`scenario_for` reads for a name of :data:`SCENARIO_NAMES` or a
    scenario file path; None for anything else. What an error found after loading (the
    textures, ``envs.textures.build_textures``) names, as the schema's own errors do."""
    if isinstance(name_or_path, str) and name_or_path in SCENARIO_NAMES:
        return _named_path(name_or_path)
    path = Path(name_or_path)
    return path if path.suffix == ".toml" or path.is_file() else None
