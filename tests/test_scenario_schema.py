"""Scenario files: the built-ins load; every malformed file fails naming the file and field;
the wall geometry the checks rely on (closed rooms, diagonal ones too; reachability)."""

from __future__ import annotations

import copy
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from scenarios.schema import (
    BUILTIN_DIR,
    BUILTIN_NAMES,
    CLEARANCE_M,
    SCENARIO_NAMES,
    VARIANT_NAMES,
    VARIANTS_DIR,
    Scenario,
    ScenarioError,
    builtin_scenario,
    load_scenario,
    parse_scenario,
    scenario_file,
    scenario_file_digest,
    scenario_for,
)
from scenarios.wall_geometry import WALL_RADIUS_M

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

OFFICE = BUILTIN_DIR / "Office.toml"


def _office() -> dict:
    return tomllib.loads(OFFICE.read_text())


def _write(tmp_path: Path, data: dict, name: str = "Office.toml") -> Path:
    """Serialise the small subset of TOML our scenario files use."""

    def value(v: object) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace('"', '\\"') + '"'
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    lines = [f"{k} = {value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"[{k}]")
            lines.extend(f"{kk} = {value(vv)}" for kk, vv in v.items())
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("name", BUILTIN_NAMES)
def test_builtin_scenarios_load(name: str) -> None:
    s = builtin_scenario(name)
    assert isinstance(s, Scenario) and s.name == name
    assert s.walls_array.shape[1] == 4 and s.waypoints_array.shape[0] >= 1
    assert s.camera_model.width_px == s.camera.width_px
    assert np.isclose(s.camera_model.hfov_rad, np.deg2rad(s.camera.hfov_deg))
    assert s.dt_s == pytest.approx(0.1)


def test_builtin_scenarios_are_distinct() -> None:
    walls = {n: builtin_scenario(n).walls for n in BUILTIN_NAMES}
    assert len(set(walls.values())) == len(BUILTIN_NAMES)


def test_scenario_objects_are_frozen() -> None:
    s = builtin_scenario("Office")
    with pytest.raises(Exception):
        s.dt_s = 0.2  # type: ignore[misc]


def test_written_copy_round_trips(tmp_path: Path) -> None:
    path = _write(tmp_path, _office())
    assert load_scenario(path) == builtin_scenario("Office")
    assert load_scenario(str(path)) == builtin_scenario("Office")  # a path given as text
    assert scenario_for(path) == scenario_for(str(path)) == builtin_scenario("Office")


def test_scenario_file_names_the_toml_a_name_or_path_reads(tmp_path: Path) -> None:
    path = _write(tmp_path, _office())
    assert scenario_file("Office") == BUILTIN_DIR / "Office.toml"
    assert scenario_file("Office-images-x8") == VARIANTS_DIR / "images-x8" / "Office.toml"
    assert scenario_file(path) == path and scenario_file(str(path)) == path
    assert scenario_file(tmp_path / "gone.toml") == tmp_path / "gone.toml"  # a .toml path, read or not
    assert scenario_file("Mars") is None and scenario_file(tmp_path) is None  # a directory is no file


def test_the_file_digest_is_what_the_file_makes_of_an_episode(tmp_path: Path) -> None:
    """Equal for the same world, route and noise however written or named; changed by any of them."""
    office = _office()
    digest = scenario_file_digest(OFFICE)
    assert len(digest) == 64 and int(digest, 16) >= 0
    renamed = dict(reversed(list({**office, "name": "Other", "description": "another"}.items())))  # keys reordered
    assert scenario_file_digest(_write(tmp_path, renamed, "Renamed.toml")) == digest
    (tmp_path / "Same.toml").write_text('extends = "Office"\nname = "Same"\n')
    assert scenario_file_digest(str(tmp_path / "Same.toml")) == digest
    (tmp_path / "Noisy.toml").write_text('extends = "Office"\n[noise]\nspeed_prop = 0.2\n')
    assert scenario_file_digest(tmp_path / "Noisy.toml") != digest
    assert scenario_file_digest(BUILTIN_DIR / "Loop.toml") != digest


def _mutations() -> list[tuple[str, object, str]]:
    def set_(path: tuple, v: object):
        def f(d: dict) -> None:
            t = d
            for p in path[:-1]:
                t = t[p]
            t[path[-1]] = v

        return f

    def both(first, second):
        def f(d: dict) -> None:
            first(d)
            second(d)

        return f

    def drop(path: tuple):
        def f(d: dict) -> None:
            t = d
            for p in path[:-1]:
                t = t[p]
            del t[path[-1]]

        return f

    return [
        ("zero-length wall", set_(("walls", 3), [1.0, 1.0, 1.0, 1.0]), "Office.toml: walls[3]: zero-length wall"),
        ("missing section", drop(("robot",)), "Office.toml: robot: missing required field"),
        ("missing field", drop(("dt_s",)), "Office.toml: dt_s: missing required field"),
        ("mistyped field", set_(("robot", "radius_m"), "big"), "Office.toml: robot.radius_m: Input should be a valid number, got str 'big'"),
        ("mistyped int", set_(("max_episode_steps",), 10.5),
         "Office.toml: max_episode_steps: Input should be a valid integer, got float 10.5"),
        ("short wall", set_(("walls", 0), [0.0, 0.0, 12.0]), "Office.toml: walls[0]: expected 4 numbers, got 3: [0.0, 0.0, 12.0]"),
        ("wall of two numbers", set_(("walls", 2), [0.0, 0.0]), "Office.toml: walls[2]: expected 4 numbers, got 2: [0.0, 0.0]"),
        ("start of one number", set_(("robot", "start_xy_m"), [1.0]), "Office.toml: robot.start_xy_m: expected 2 numbers, got 1: [1.0]"),
        ("long wall", set_(("walls", 0), [0.0, 0.0, 1.0, 2.0, 3.0]),
         "Office.toml: walls[0]: expected 4 numbers, got 5: [0.0, 0.0, 1.0, 2.0, 3.0]"),
        ("unknown field", set_(("texture", "bogus"), 1), "Office.toml: texture.bogus: unknown field"),
        ("empty name", set_(("name",), ""), "Office.toml: name: String should have at least 1 character"),
        ("no walls", set_(("walls",), []), "Office.toml: walls: no walls given"),
        ("start inside wall", set_(("robot", "start_xy_m"), [6.0, 1.0]), "Office.toml: robot.start_xy_m: start pose [6.0, 1.0] is 0.000 m from walls[10]"),
        ("start too close", set_(("robot", "start_xy_m"), [0.1, 4.0]), "Office.toml: robot.start_xy_m: start pose [0.1, 4.0] is 0.100 m from walls[3]"),
        ("start outside", set_(("robot", "start_xy_m"), [20.0, 4.0]), "Office.toml: robot.start_xy_m: start [20.0, 4.0] lies outside"),
        ("empty route", set_(("route", "waypoints"), []), "Office.toml: route.waypoints: empty route"),
        ("waypoint in wall", set_(("route", "waypoints"), [[3.0, 4.0], [5.0, 3.0]]), "Office.toml: route.waypoints[1]: waypoint [5.0, 3.0] lies inside"),
        ("leg through wall", set_(("route", "waypoints"), [[3.0, 4.0], [5.0, 1.0]]), "Office.toml: route.waypoints[1]: the leg to this waypoint passes 0.000 m from walls[5]"),
        ("bad fov", set_(("camera", "hfov_deg"), 200.0), "Office.toml: camera.hfov_deg: must lie in [1, 180)"),
        ("bad width", set_(("camera", "width_px"), 4), "Office.toml: camera.width_px:"),
        ("grain too strong", set_(("texture", "grain_amplitude"), 20.0), "Office.toml: texture.grain_amplitude:"),
        ("gray range too small", set_(("texture", "gray_levels"), [100.0, 120.0]), "Office.toml: texture.min_contrast: 25.0 too large for gray_levels"),
        ("route too fast", set_(("route", "speed_mps"), 3.0), "Office.toml: route.speed_mps: 3.0 exceeds actions.max_speed_mps"),
        ("NaN start", set_(("robot", "start_xy_m"), [float("nan"), 4.0]), "Office.toml: robot.start_xy_m[0]: Input should be a finite number"),
        ("infinite range", set_(("camera", "max_range_m"), float("inf")), "Office.toml: camera.max_range_m: Input should be a finite number"),
        ("huge strip", set_(("camera", "width_px"), 100000), "Office.toml: camera.width_px: at most 8192 px, got 100000"),
        ("robot too small", set_(("robot", "radius_m"), 0.05), "Office.toml: robot.radius_m: Input should be greater than or equal to 0.1"),
        ("camera above the ceiling", set_(("camera", "mount_height_m"), 3.0),
         "Office.toml: camera.mount_height_m: 3.0 m is not below wall_height_m = 2.5 m (the ceiling)"),
        ("ceiling at the camera", set_(("wall_height_m",), 0.4),
         "Office.toml: camera.mount_height_m: 0.4 m is not below wall_height_m = 0.4 m (the ceiling)"),
        ("exposure longer than a step", set_(("noise", "exposure_s"), 0.2),
         "Office.toml: noise.exposure_s: 0.2 s is longer than a step, dt_s = 0.1 s"),
        ("turn past pi in a step", both(set_(("dt_s",), 0.4), set_(("actions", "max_turn_rate_radps"), 8.0)),
         "Office.toml: actions.max_turn_rate_radps: 8.0 rad/s turns 3.200 rad in one step of dt_s = 0.4; it must be below pi"),
        ("start on the outer wall", set_(("robot", "start_xy_m"), [1.0, 0.0]),
         "Office.toml: robot.start_xy_m: start pose [1.0, 0.0] is 0.000 m from walls[0]"),
        ("duplicate wall", lambda d: d["walls"].append(list(d["walls"][1])),
         "Office.toml: walls[12]: lies on the same line as walls[1] and overlaps it by 8.000 m"),
        ("collinear overlapping wall", lambda d: d["walls"].append([5.0, 0.0, 2.0, 0.0]),
         "Office.toml: walls[12]: lies on the same line as walls[0] and overlaps it by 3.000 m"),
        ("duplicate of the last wall", lambda d: d["walls"].append(list(d["walls"][11])),
         "Office.toml: walls[12]: lies on the same line as walls[11] and overlaps it by 3.000 m"),
        ("overlapping slanted walls", lambda d: d["walls"].extend([[10.5, 6.5, 11.5, 7.5], [11.0, 7.0, 11.8, 7.8]]),
         "Office.toml: walls[13]: lies on the same line as walls[12] and overlaps it by 0.707 m"),
        # Two overlapping pairs: the one with the smaller later wall is named, whatever the
        # earlier wall's index or the overlap's length.
        ("two overlaps, the earlier of a later wall first", lambda d: d["walls"].extend([list(d["walls"][5]), list(d["walls"][1])]),
         "Office.toml: walls[12]: lies on the same line as walls[5] and overlaps it by 5.000 m"),
        ("two overlaps, the longer first", lambda d: d["walls"].extend([list(d["walls"][1]), list(d["walls"][5])]),
         "Office.toml: walls[12]: lies on the same line as walls[1] and overlaps it by 8.000 m"),
        ("missing outer wall", drop(("walls", 3)),
         "Office.toml: robot.start_xy_m: start [1.0, 4.0] is not enclosed by the walls"),
        ("waypoint outside the walls", set_(("route", "waypoints"), [[3.0, 4.0], [20.0, 4.0]]),
         "Office.toml: route.waypoints[1]: waypoint [20.0, 4.0] lies outside the walls' extent"),
        ("absurd coordinate", set_(("walls", 0), [0.0, 0.0, 1e300, 0.0]),
         "Office.toml: walls[0]: coordinate 1e+300 m is beyond +-1e+06 m"),
        ("absurd waypoint", set_(("route", "waypoints"), [[3.0, 4.0], [1e300, 4.0]]),
         "Office.toml: route.waypoints[1]: waypoint [1e+300, 4.0] lies outside the walls' extent"),
        ("arrival radius reaching every waypoint", set_(("route", "arrival_radius_m"), 20.0),
         "Office.toml: route.arrival_radius_m: 20 m reaches every waypoint from the start (the farthest is 10.096 m away)"),
        ("absurd arrival radius", set_(("route", "arrival_radius_m"), 1e300),
         "Office.toml: route.arrival_radius_m: 1e+300 m reaches every waypoint"),
        # Absurd magnitudes that used to pass and hang a run or fill its memory.
        ("huge episode", set_(("max_episode_steps",), 10**12),
         "Office.toml: max_episode_steps: Input should be less than or equal to 200000"),
        ("huge walls", set_(("wall_height_m",), 1e300), "Office.toml: wall_height_m: Input should be less than or equal to 100"),
        ("walls taller than a texture", both(set_(("wall_height_m",), 90.0), set_(("texture", "texels_per_m"), 100.0)),
         "Office.toml: wall_height_m: walls of 90 m need more than 8192 texel rows at texture.texels_per_m = 100.0"),
        ("huge heading", set_(("robot", "start_heading_deg"), 1e20),
         "Office.toml: robot.start_heading_deg: Input should be less than or equal to 360"),
        ("huge negative heading", set_(("robot", "start_heading_deg"), -400.0),
         "Office.toml: robot.start_heading_deg: Input should be greater than or equal to -360"),
        ("huge camera range", set_(("camera", "max_range_m"), 1e300),
         "Office.toml: camera.max_range_m: Input should be less than or equal to 1000"),
        # Was accepted, and pyrender's "zfar must be >0 and >znear" at the env's first reset.
        ("camera range inside the near plane", set_(("camera", "max_range_m"), 1e-300),
         "Office.toml: camera.max_range_m: must be beyond the renderer's near plane, 0.02 m, got 1e-300"),
        ("huge pixel noise", set_(("noise", "pixel_std"), 1e6), "Office.toml: noise.pixel_std: Input should be less than or equal to 255"),
        ("too many walls", lambda d: d["walls"].extend([[0.1 * k, 7.99, 0.1 * k, 7.95] for k in range(1, 4100)]),
         "Office.toml: walls: Tuple should have at most 4096 items"),
        ("too many waypoints", set_(("route", "waypoints"), [[3.0, 4.0]] * 10_001),
         "Office.toml: route.waypoints: Tuple should have at most 10000 items"),
        ("huge odometry noise", set_(("noise", "speed_prop"), 1e300),
         "Office.toml: noise.speed_prop: Input should be less than or equal to 10"),
        ("huge turn noise", set_(("noise", "turn_radps"), 1e9),
         "Office.toml: noise.turn_radps: Input should be less than or equal to 10"),
        # A wrong value was echoed whole: a line of megabytes for a pasted list or string.
        ("a long list where a number goes", set_(("dt_s",), [0.1] * 100_000),
         "Office.toml: dt_s: Input should be a valid number, got list [0.1, 0.1,"),
        ("a long string where a number goes", set_(("dt_s",), "x" * 1_000_000), "xxx... (1000000 characters)"),
        ("a wall of many numbers", set_(("walls", 0), [0.5] * 100_000),
         "Office.toml: walls[0]: expected 4 numbers, got 100000: [0.5, 0.5,"),
        ("a start of many numbers", set_(("robot", "start_xy_m"), [0.5] * 100_000),
         "Office.toml: robot.start_xy_m: expected 2 numbers, got 100000: [0.5, 0.5,"),
        ("huge look-ahead", set_(("route", "lookahead_m"), 1e300),
         "Office.toml: route.lookahead_m: Input should be less than or equal to 10"),
        ("vanishing look-ahead", set_(("route", "lookahead_m"), 1e-320),
         "Office.toml: route.lookahead_m: Input should be greater than or equal to 0.01"),
        ("start in a closed box", lambda d: d["walls"].extend(_box(0.5, 3.5, 1.5, 4.5)),
         "Office.toml: route.waypoints[0]: waypoint [3.0, 4.0] lies in another enclosed region than the start "
         "[1.0, 4.0] (inside a pillar or a closed room); no path reaches it"),
        ("waypoint in a closed box",
         both(lambda d: d["walls"].extend(_box(4.0, 3.5, 5.0, 4.5)), set_(("route", "waypoints"), [[3.0, 4.0], [4.5, 4.0]])),
         "Office.toml: route.waypoints[1]: waypoint [4.5, 4.0] lies in another enclosed region than the start [1.0, 4.0]"),
        ("start behind a gap narrower than the robot", lambda d: d["walls"].extend(_box(0.5, 3.5, 1.5, 4.5, gap_m=0.1)),
         "Office.toml: route.waypoints[0]: waypoint [3.0, 4.0] cannot be reached from the start [1.0, 4.0] by the "
         "robot (robot.radius_m = 0.15 m): every path passes a gap narrower than the 0.320 m it needs"),
        ("waypoint behind a gap narrower than the robot",
         both(lambda d: d["walls"].extend(_box(4.0, 3.5, 5.0, 4.5, gap_m=0.1, side="west")),
              set_(("route", "waypoints"), [[3.0, 4.0], [4.5, 4.0]])),
         "Office.toml: route.waypoints[1]: waypoint [4.5, 4.0] cannot be reached from the start [1.0, 4.0] by the robot"),
    ]


def _box(x0: float, y0: float, x1: float, y1: float, gap_m: float = 0.0, side: str = "east") -> list[list[float]]:
    """The four walls of the box ``[x0, x1] x [y0, y1]`` (metres), its east (or west)
    side open by a centred gap of ``gap_m``."""
    x = x1 if side == "east" else x0
    mid = 0.5 * (y0 + y1)
    upright = [[x, y0, x, y1]] if gap_m == 0.0 else [[x, y0, x, mid - gap_m / 2], [x, mid + gap_m / 2, x, y1]]
    other = x0 if side == "east" else x1
    return [[x0, y0, x1, y0], *upright, [x1, y1, x0, y1], [other, y1, other, y0]]


@pytest.mark.parametrize("case", _mutations(), ids=lambda c: c[0])
def test_malformed_scenario_names_file_and_field(case: tuple, tmp_path: Path) -> None:
    _, mutate, expected = case
    data = copy.deepcopy(_office())
    mutate(data)
    with pytest.raises(ScenarioError) as err:
        load_scenario(_write(tmp_path, data))
    assert expected in str(err.value)
    assert str(tmp_path / "Office.toml") in str(err.value)
    assert len(str(err.value)) < 400  # readable, even for absurd magnitudes


#: An L-shaped room (6 m east, then 6 m north along x = 0..2) with a closed 0.6 m pillar
#: in its north leg; its bounding box is 6 x 6 m, most of it outside the room.
L_ROOM = """
name = "LRoom"
dt_s = 0.1
max_episode_steps = 100
walls = [[0.0, 0.0, 6.0, 0.0], [6.0, 0.0, 6.0, 2.0], [6.0, 2.0, 2.0, 2.0], [2.0, 2.0, 2.0, 6.0],
         [2.0, 6.0, 0.0, 6.0], [0.0, 6.0, 0.0, 0.0],
         [0.7, 4.0, 1.3, 4.0], [1.3, 4.0, 1.3, 4.6], [1.3, 4.6, 0.7, 4.6], [0.7, 4.6, 0.7, 4.0]]
[robot]
start_xy_m = START
[route]
waypoints = WAYPOINTS
"""


def _l_room(tmp_path: Path, start: str = "[1.0, 1.0]", waypoints: str = "[[5.0, 1.0], [1.0, 1.2], [1.0, 3.0]]") -> Path:
    path = tmp_path / "LRoom.toml"
    path.write_text(L_ROOM.replace("START", start).replace("WAYPOINTS", waypoints))
    return path


def test_the_l_room_itself_loads(tmp_path: Path) -> None:
    assert load_scenario(_l_room(tmp_path)).name == "LRoom"


@pytest.mark.parametrize(
    ("start", "waypoints", "expected"),
    [
        # inside the bounding box but outside the L: the robot would drive off the world
        ("[4.0, 4.0]", "[[4.5, 4.5]]", "robot.start_xy_m: start [4.0, 4.0] is not enclosed by the walls"),
        ("[1.0, 1.0]", "[[5.0, 1.0], [4.0, 4.0]]", "route.waypoints[1]: waypoint [4.0, 4.0] is not enclosed by the walls"),
        ("[1.0, 1.0]", "[[1.0, 3.0], [1.0, 4.3]]",
         "route.waypoints[1]: waypoint [1.0, 4.3] lies in another enclosed region than the start [1.0, 1.0]"),
    ],
    ids=["start outside the L", "waypoint outside the L", "waypoint in the pillar"],
)
def test_a_start_or_waypoint_outside_the_room_names_the_file_and_field(
    tmp_path: Path, start: str, waypoints: str, expected: str
) -> None:
    path = _l_room(tmp_path, start, waypoints)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert f"{path}: {expected}" in str(err.value)


@pytest.mark.parametrize(("gap_m", "reachable"), [(0.1, False), (0.2, False), (0.32, True), (0.4, True), (1.0, True)])
def test_the_robot_reaches_through_a_gap_only_as_wide_as_it_needs(gap_m: float, reachable: bool) -> None:
    """A 0.15 m robot needs 2 * (0.15 + 0.01) = 0.32 m between the walls' lines; a gap
    it fits through always counts (a slightly narrower one may too: the raster's slack)."""
    from scenarios.wall_geometry import robot_can_reach

    walls = np.array(_office()["walls"] + _box(0.5, 3.3, 1.5, 4.7, gap_m=gap_m), dtype=np.float64)
    assert robot_can_reach([1.0, 4.0], [3.0, 4.0], walls, 0.15) is reachable
    assert robot_can_reach([1.0, 4.0], [1.2, 4.2], walls, 0.15)  # inside the box
    if gap_m >= 0.22:  # what the smallest robot, 0.1 m, needs
        assert robot_can_reach([1.0, 4.0], [3.0, 4.0], walls, 0.1)


def test_the_largest_bounded_values_are_accepted(tmp_path: Path) -> None:
    """The bounds are generous: each at its limit still makes a valid scenario."""
    from scenarios.schema import (MAX_CAMERA_RANGE_M, MAX_EPISODE_STEPS, MAX_LOOKAHEAD_M, MAX_PIXEL_STD,
                                  MAX_START_HEADING_DEG, MAX_WALL_HEIGHT_M, MIN_LOOKAHEAD_M)

    data = _office()
    data["max_episode_steps"] = MAX_EPISODE_STEPS
    data["wall_height_m"] = MAX_WALL_HEIGHT_M  # 5000 texel rows at 50 texels per metre
    data["robot"]["start_heading_deg"] = -MAX_START_HEADING_DEG
    data["camera"]["max_range_m"] = MAX_CAMERA_RANGE_M
    data["noise"].update(pixel_std=MAX_PIXEL_STD, speed_prop=10.0, speed_mps=5.0, turn_prop=10.0, turn_radps=10.0)
    data["route"]["lookahead_m"] = MAX_LOOKAHEAD_M
    s = load_scenario(_write(tmp_path, data))
    assert (s.max_episode_steps, s.camera.max_range_m, s.route.lookahead_m) == (200_000, 1000.0, 10.0)
    data["route"]["lookahead_m"] = MIN_LOOKAHEAD_M
    assert load_scenario(_write(tmp_path, data)).route.lookahead_m == 0.01


@pytest.mark.parametrize(("field", "value"), [("lookahead_m", 1e300), ("start_heading_deg", 1e20)])
def test_what_the_bounds_refuse_would_stall_the_route(field: str, value: float) -> None:
    """Why the bounds: past them the controller no longer turns the robot (a look-ahead
    of 1e300 m makes its turn gain vanish; at 1e20 degrees a step's turn is lost to the
    heading's rounding), and the episode would run to its last step at the first corner."""
    from envs.world import World
    from scenarios.route import RouteController

    office = builtin_scenario("Office")
    section = "route" if field == "lookahead_m" else "robot"
    absurd = office.model_copy(update={section: getattr(office, section).model_copy(update={field: value})})
    world, controller = World(absurd), RouteController(absurd)
    for _ in range(300):  # 30 s: Office's first two waypoints are 2 m apart at 0.5 m/s
        pose = world.pose
        v, omega = controller.action(pose)
        world.step(float(v), float(omega))
    assert controller.waypoint_index <= 1  # stuck at the first corner
    world, controller = World(office), RouteController(office)
    for _ in range(300):
        v, omega = controller.action(world.pose)
        world.step(float(v), float(omega))
    assert controller.waypoint_index >= 2


@pytest.mark.parametrize(
    ("replaced", "walls"),
    [
        (slice(0, 1), [[0.0, 0.0, 6.0, 0.0], [6.0, 0.0, 12.0, 0.0]]),  # the south wall in two
        (slice(12, 12), [[12.0, 1.0, 11.5, 1.5]]),  # a slanted stub off the east wall, one end on its line
    ],
    ids=["end to end on one line", "one end on another's line"],
)
def test_walls_meeting_end_to_end_on_one_line_are_accepted(tmp_path: Path, replaced: slice, walls: list) -> None:
    data = _office()
    data["walls"][replaced] = walls
    assert load_scenario(_write(tmp_path, data)).walls_array.shape[0] == 13


@pytest.mark.parametrize(("shift_m", "problem"), [
    (1e6 - 12.0, None),  # the east wall at x = +1e6 m exactly
    (1e6 - 11.5, "walls[0]: coordinate 1000000.500 m is beyond +-1e+06 m"),
    (-1e6, None),  # the west wall at x = -1e6 m exactly
    (-1e6 - 0.5, "walls[0]: coordinate -1000000.500 m is beyond +-1e+06 m"),
])
def test_wall_coordinates_hold_at_one_million_metres_either_way(shift_m: float, problem: str | None) -> None:
    """Office moved east or west along x: its walls may reach +-MAX_COORDINATE_M, not past it."""
    data = _office()
    data["walls"] = [[x0 + shift_m, y0, x1 + shift_m, y1] for x0, y0, x1, y1 in data["walls"]]
    data["robot"]["start_xy_m"][0] += shift_m
    data["route"]["waypoints"] = [[x + shift_m, y] for x, y in data["route"]["waypoints"]]
    if problem is None:
        assert parse_scenario(data, "Office.toml").walls_array[:, 0].min() == shift_m
    else:
        with pytest.raises(ScenarioError, match=re.escape(f"Office.toml: {problem}")):
            parse_scenario(data, "Office.toml")


def test_omitted_optional_fields_take_the_documented_defaults() -> None:
    """Only the required fields given: the rest are the module docstring's defaults, the
    camera's those of envs.camera.CameraModel."""
    from envs.camera import CameraModel

    office = _office()
    data = {key: office[key] for key in ("name", "dt_s", "max_episode_steps", "walls")}
    data["robot"] = {"start_xy_m": office["robot"]["start_xy_m"]}
    data["route"] = {"waypoints": office["route"]["waypoints"]}
    s = parse_scenario(data, "Minimal.toml")
    assert (s.description, s.wall_height_m) == ("", 2.5)
    assert s.robot.model_dump(exclude={"start_xy_m"}) == {"start_heading_deg": 0.0, "radius_m": 0.15}
    assert s.camera.model_dump() == {"width_px": 320, "height_px": 32, "hfov_deg": 60.0, "mount_height_m": 0.4,
                                     "max_range_m": 10.0}
    assert s.camera_model == CameraModel()
    assert s.texture.model_dump() == {
        "seed": 0, "panel_width_m": (0.4, 1.4), "gray_levels": (30.0, 225.0), "min_contrast": 25.0,
        "grain_amplitude": 3.0, "texels_per_m": 50.0, "floor_gray": 80.0, "ceiling_gray": 200.0, "background_gray": 0.0,
    }
    assert s.noise.model_dump() == {"speed_prop": 0.05, "speed_mps": 0.005, "turn_prop": 0.05, "turn_radps": 0.005,
                                    "pixel_std": 2.0, "exposure_s": 0.01, "gain_std": 0.0}
    assert s.actions.model_dump() == {"max_speed_mps": 1.0, "max_turn_rate_radps": 1.5}
    assert s.route.model_dump(exclude={"waypoints"}) == {"speed_mps": 0.5, "arrival_radius_m": 0.25, "lookahead_m": 0.6}


def test_an_arrival_radius_short_of_some_waypoint_is_accepted(tmp_path: Path) -> None:
    data = _office()
    data["route"]["arrival_radius_m"] = 2.0  # reaches waypoints[0], 2 m from the start, not the rest
    assert load_scenario(_write(tmp_path, data)).route.arrival_radius_m == 2.0
    # A closed tour listing the start first: that waypoint is passed at reset, the rest is driven.
    tour = _office()
    tour["route"]["waypoints"] = [list(tour["robot"]["start_xy_m"]), *tour["route"]["waypoints"]]
    assert load_scenario(_write(tmp_path, tour)).route.waypoints[0] == tuple(tour["robot"]["start_xy_m"])


@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_every_shipped_scenario_passes_the_geometry_checks(name: str) -> None:
    from scenarios.wall_geometry import free_space_unbounded, robot_can_reach, same_free_region

    s = scenario_for(name)
    walls = s.walls_array
    assert not free_space_unbounded(np.asarray(s.robot.start_xy_m), walls)
    for w in s.waypoints_array:
        assert same_free_region(np.asarray(s.robot.start_xy_m), w, walls)
        assert robot_can_reach(np.asarray(s.robot.start_xy_m), w, walls, s.robot.radius_m)
    assert s.route.arrival_radius_m < np.hypot(*(s.waypoints_array - s.robot.start_xy_m).T).max()


def test_bad_toml_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "Broken.toml"
    path.write_text('name = "x"\nwalls = [[0, 0, 1, 1]\n')
    with pytest.raises(ScenarioError, match=r"Broken\.toml: invalid TOML"):
        load_scenario(path)


def test_deeply_nested_toml_names_the_file(tmp_path: Path) -> None:
    # tomllib recurses per nesting level: was a bare RecursionError naming no file (and
    # "bearing-slam: error: maximum recursion depth exceeded" from the command line).
    path = tmp_path / "Deep.toml"
    path.write_text((BUILTIN_DIR / "Office.toml").read_text() + "\nextra = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ScenarioError, match=r"Deep\.toml: invalid TOML: arrays or inline tables nested too deeply"):
        load_scenario(path)
    with pytest.raises(ScenarioError, match=r"Deep\.toml: invalid TOML"):
        scenario_file_digest(path)


def test_non_utf8_file_names_the_file(tmp_path: Path) -> None:
    # A Latin-1 name in a scenario file: was a bare UnicodeDecodeError naming no file.
    path = tmp_path / "Latin.toml"
    path.write_bytes('name = "Caf\xe9"\n'.encode("latin-1"))
    with pytest.raises(ScenarioError, match=r"Latin\.toml: invalid TOML: not UTF-8 text \(byte 0xe9 at offset 11\)"):
        load_scenario(path)


def test_a_byte_order_mark_at_the_start_of_a_file_is_read_past(tmp_path: Path) -> None:
    # What some Windows editors write: was "invalid TOML: Invalid statement (at line 1, column 1)".
    plain = BUILTIN_DIR / "Office.toml"
    marked = tmp_path / "Bom.toml"
    marked.write_bytes(b"\xef\xbb\xbf" + plain.read_bytes())
    assert load_scenario(marked) == load_scenario(plain)
    assert scenario_file_digest(marked) == scenario_file_digest(plain)


def test_a_folder_or_an_empty_name_given_as_a_scenario_is_named_as_such(tmp_path: Path) -> None:
    """A folder was 'does not exist' (it does) or 'unknown built-in scenario'; an empty
    name was the current folder, 'scenario file . does not exist'."""
    (tmp_path / "worlds.toml").mkdir()
    for folder in (str(tmp_path), tmp_path, str(tmp_path / "worlds.toml")):
        with pytest.raises(ScenarioError, match=rf"^{re.escape(str(folder))} is a folder, not a scenario file"):
            scenario_for(folder)
    for ref in (str(tmp_path), "..", "worlds.toml"):
        variant = tmp_path / "Variant.toml"
        variant.write_text(f'extends = "{ref}"\n')
        with pytest.raises(ScenarioError, match=rf"^\S*Variant\.toml: extends: {re.escape(repr(ref))} is a folder, "
                                                r"not a scenario file$"):
            load_scenario(variant)
    for empty in ("", "  "):
        with pytest.raises(ScenarioError, match=rf"^scenario must not be empty, got {empty!r}"):
            scenario_for(empty)


def test_missing_file_names_the_file(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"Nowhere\.toml: cannot read scenario file"):
        load_scenario(tmp_path / "Nowhere.toml")


def test_parse_scenario_rejects_non_table() -> None:
    with pytest.raises(ScenarioError, match="mine.toml: a scenario must be a table"):
        parse_scenario([1, 2], "mine.toml")  # type: ignore[arg-type]


def test_one_mistake_repeated_over_a_long_route_is_ten_lines_and_a_count(tmp_path: Path) -> None:
    # Every waypoint given as [x, y, heading]: one line per waypoint, 10 000 for the longest
    # route (and as many file names on the command line's one line).
    data = copy.deepcopy(_office())
    data["route"]["waypoints"] = [[3.0, 4.0, 0.0]] * 10_000
    path = _write(tmp_path, data)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    lines = str(err.value).splitlines()
    assert lines[:2] == [f"{path}: route.waypoints[{k}]: expected 2 numbers, got 3: [3.0, 4.0, 0.0]" for k in range(2)]
    assert len(lines) == 11 and lines[-1] == f"{path}: and 9990 more problems"


@pytest.mark.parametrize("count, last", [(10, None), (11, "and 1 more problem"), (12, "and 2 more problems")])
def test_ten_problems_are_listed_whole_and_an_eleventh_is_counted(tmp_path: Path, count: int, last: str | None) -> None:
    data = copy.deepcopy(_office())
    data["route"]["waypoints"] = [[3.0, 4.0, 0.0]] * count
    path = _write(tmp_path, data)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    lines = str(err.value).splitlines()
    listed = [f"{path}: route.waypoints[{k}]: expected 2 numbers, got 3: [3.0, 4.0, 0.0]" for k in range(min(count, 10))]
    assert lines == listed + ([f"{path}: {last}"] if last else [])


def test_a_list_given_too_short_echoes_a_long_entry_cut(tmp_path: Path) -> None:
    # Its line of "expected 4 numbers, got 3: [...]" printed the list whole.
    data = copy.deepcopy(_office())
    data["walls"][0] = ["x" * 1000, 0.0, 1.0]
    path = _write(tmp_path, data)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    lines = str(err.value).splitlines()
    assert any(line.startswith(f"{path}: walls[0]: expected 4 numbers, got 3: ['xxx") for line in lines), lines
    assert max(map(len, lines)) < len(str(path)) + 300


def test_a_wrong_value_of_up_to_200_characters_is_echoed_whole(tmp_path: Path) -> None:
    for size, echo in ((198, "'" + "x" * 198 + "'"), (199, "'" + "x" * 199 + "... (199 characters)")):
        data = copy.deepcopy(_office())
        data["dt_s"] = "x" * size  # its repr: 200 and 201 characters
        with pytest.raises(ScenarioError) as err:
            load_scenario(_write(tmp_path, data))
        assert str(err.value).endswith(f"dt_s: Input should be a valid number, got str {echo}"), size


def test_each_list_given_too_short_is_one_line_however_many_numbers_it_lacks(tmp_path: Path) -> None:
    # pydantic reports each absent number on its own; the message has one line per list.
    data = copy.deepcopy(_office())
    data["walls"][0], data["walls"][1] = [0.0], [1.0, 2.0]
    data["route"]["waypoints"] = [[3.0, 4.0], [5.0]]
    path = _write(tmp_path, data)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert str(err.value).splitlines() == [
        f"{path}: walls[0]: expected 4 numbers, got 1: [0.0]",
        f"{path}: walls[1]: expected 4 numbers, got 2: [1.0, 2.0]",
        f"{path}: route.waypoints[1]: expected 2 numbers, got 1: [5.0]",
    ]


def test_unknown_builtin_name() -> None:
    with pytest.raises(ScenarioError, match="unknown built-in scenario 'Mars'"):
        builtin_scenario("Mars")


def test_scenario_error_is_a_value_error() -> None:
    assert issubclass(ScenarioError, ValueError)


def test_a_variant_extends_a_builtin_field_by_field(tmp_path: Path) -> None:
    path = tmp_path / "Noisy.toml"
    path.write_text('extends = "Office"\nname = "Noisy"\n[noise]\nspeed_prop = 0.2\n[route]\nspeed_mps = 0.4\n')
    variant, office = load_scenario(path), builtin_scenario("Office")
    assert variant.name == "Noisy"
    assert variant.noise.speed_prop == 0.2
    assert variant.noise.turn_prop == office.noise.turn_prop  # the rest of [noise] is Office's
    assert variant.route.speed_mps == 0.4 and variant.route.waypoints == office.route.waypoints
    assert variant.walls == office.walls and variant.texture == office.texture


def test_a_variant_of_a_variant_by_relative_path(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "Base.toml").write_text('extends = "Loop"\nname = "Base"\n[noise]\nturn_prop = 0.3\n')
    path = tmp_path / "sub" / "Top.toml"
    path.write_text('extends = "../Base.toml"\nname = "Top"\n[noise]\nspeed_prop = 0.1\n')
    top = load_scenario(path)
    assert (top.noise.speed_prop, top.noise.turn_prop) == (0.1, 0.3)
    assert top.walls == builtin_scenario("Loop").walls


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('extends = "Mars"\n', "extends: unknown built-in scenario 'Mars'"),
        ("extends = 3\n", "extends: expected a scenario name or a .toml path, got 3"),
        ('extends = "Missing.toml"\n', "Variant.toml: extends: 'Missing.toml': no scenario file"),
        ('extends = "Variant.toml"\n', "extends: 'Variant.toml' extends this file again (a cycle)"),
        ('extends = "Office"\n[noise]\nspeed_prop = -1.0\n', "Variant.toml: noise.speed_prop: Input should be greater than or equal to 0"),
        ('extends = "Office"\n[noise]\nspeed_pro = 0.1\n', "Variant.toml: noise.speed_pro: unknown field"),
        # A value laid over a table replaces it, and is refused as no table.
        ('extends = "Office"\nrobot = 3\n', "Variant.toml: robot: Input should be a valid dictionary or instance of RobotSpec, got int 3"),
        # No path at all: were a bare "embedded null byte" and "[Errno 36] File name too long: '...'".
        ('extends = "Off\\u0000ice.toml"\n', "Variant.toml: extends: 'Off\\x00ice.toml' is not a usable path (embedded null byte)"),
        (f'extends = "{"x" * 300}.toml"\n', "Variant.toml: extends: 'xxxxx"),
        (f'extends = "{"x" * 300}.toml"\n', "... (305 characters) is not a usable path (File name too long)"),
        # Other wrong values are cut as well: a pasted list, a long name that is no built-in one.
        (f'extends = [{", ".join(["1"] * 300)}]\n', "Variant.toml: extends: expected a scenario name or a .toml path, got [1, 1,"),
        (f'extends = [{", ".join(["1"] * 300)}]\n', ", 1... (300 items)"),
        (f'extends = "{"x" * 250}"\n', "Variant.toml: extends: unknown built-in scenario 'xxx"),
        (f'extends = "{"x" * 250}"\n', "xxx... (250 characters); choose "),
    ],
)
def test_a_bad_variant_names_the_file_and_field(tmp_path: Path, text: str, expected: str) -> None:
    path = tmp_path / "Variant.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert expected in str(err.value)


@pytest.mark.parametrize("name", VARIANT_NAMES)
def test_shipped_variants_load_by_name_and_change_only_what_they_say(name: str) -> None:
    base_name, kind = name.split("-", 1)
    what, scale_text = kind.rsplit("-x", 1)
    scale = int(scale_text)
    base, variant = builtin_scenario(base_name), builtin_scenario(name)
    assert variant.name == name and scenario_for(name) == variant
    if what == "long":  # the same world and noise over a route `scale` times as long
        same = {"name", "description", "route", "max_episode_steps"}
        assert variant.model_dump(exclude=same) == base.model_dump(exclude=same)
        assert variant.max_episode_steps == scale * base.max_episode_steps

        def route_length(s: Scenario) -> float:
            points = np.vstack([s.robot.start_xy_m, s.waypoints_array])
            return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())

        assert route_length(variant) == pytest.approx(scale * route_length(base), rel=0.1)
        assert variant.route.model_dump(exclude={"waypoints"}) == base.route.model_dump(exclude={"waypoints"})
        return
    assert variant.model_dump(exclude={"name", "description", "noise"}) == base.model_dump(exclude={"name", "description", "noise"})
    odometry = ("speed_prop", "speed_mps", "turn_prop", "turn_radps")
    images = ("pixel_std", "exposure_s", "gain_std")
    if what == "odometry":
        scaled, kept = odometry, images
    else:
        assert what == "images"
        scaled, kept = ("pixel_std", "exposure_s"), odometry
        assert base.noise.gain_std == 0.0 and variant.noise.gain_std == pytest.approx(0.025 * scale)
    for field in scaled:
        assert getattr(variant.noise, field) == pytest.approx(scale * getattr(base.noise, field)), field
    for field in kept:
        assert getattr(variant.noise, field) == getattr(base.noise, field), field


def test_every_variant_file_is_named_after_its_folder() -> None:
    files = sorted(VARIANTS_DIR.glob("*/*.toml"))
    assert len(files) == len(VARIANT_NAMES) >= 23
    assert set(SCENARIO_NAMES) == set(BUILTIN_NAMES) | set(VARIANT_NAMES)
    for path in files:
        assert load_scenario(path).name == f"{path.stem}-{path.parent.name}"
        assert path.stem in BUILTIN_NAMES


def test_a_variant_name_can_be_extended(tmp_path: Path) -> None:
    path = tmp_path / "Darker.toml"
    path.write_text('extends = "Office-images-x4"\nname = "Darker"\n[noise]\ngain_std = 0.3\n')
    darker, x4 = load_scenario(path), builtin_scenario("Office-images-x4")
    assert darker.noise.gain_std == 0.3 and darker.noise.pixel_std == x4.noise.pixel_std


def test_an_unknown_name_lists_the_variant_kinds() -> None:
    with pytest.raises(ValueError, match=r"unknown scenario 'Office-images-x3'.*images-x4.*odometry-x2"):
        scenario_for("Office-images-x3")


@pytest.mark.parametrize("name, suggestion", [("office", "Office"), ("Corridr", "Corridor"),
                                              ("Ofice-images-x8", "Office-images-x8"), ("Nowhere", None)])
def test_an_unknown_name_suggests_the_closest_one(name, suggestion) -> None:
    with pytest.raises(ScenarioError) as info:
        scenario_for(name)
    hint = f"unknown scenario {name!r} (did you mean {suggestion!r}?); choose one of"
    assert (hint in str(info.value)) if suggestion else ("did you mean" not in str(info.value))


def test_a_variant_kind_not_shipped_for_that_world_names_the_worlds_that_have_it() -> None:
    with pytest.raises(ScenarioError, match=r"^unknown scenario 'Hall-long-x4': no long-x4 variant of Hall "
                                            r"\(long-x4 is shipped for Corridor, Office, Loop\)$"):
        scenario_for("Hall-long-x4")


def test_the_env_resolves_names_and_files_as_the_command_line_does(tmp_path: Path) -> None:
    import gymnasium as gym

    import envs  # noqa: F401

    for bad, message in (("Office-images-x3", "unknown scenario 'Office-images-x3'"),
                         ("Hall-long-x4", "no long-x4 variant of Hall"),
                         (str(tmp_path / "gone.toml"), "gone.toml does not exist")):
        with pytest.raises(ScenarioError, match=message):
            gym.make("BearingSlam/Custom-v0", scenario=bad)
    with pytest.raises(ScenarioError, match="does not exist"):
        scenario_for(tmp_path / "gone.toml")


def test_the_start_needs_radius_wall_and_clearance_from_every_wall(tmp_path: Path) -> None:
    """The start must be at least radius + WALL_RADIUS_M + CLEARANCE_M (0.15 + 0.01 + 0.02 m)
    from every wall: 0.1 mm more is accepted, 0.1 mm less names the wall."""
    data = _office()
    data["robot"]["start_xy_m"] = [0.1801, 4.0]  # walls[3] is x = 0
    assert load_scenario(_write(tmp_path, data)).robot.start_xy_m == (0.1801, 4.0)
    exactly = 0.15 + WALL_RADIUS_M + CLEARANCE_M  # "at least": the clearance itself is enough
    data["robot"]["start_xy_m"] = [exactly, 4.0]
    assert load_scenario(_write(tmp_path, data)).robot.start_xy_m == (exactly, 4.0)
    data["robot"]["start_xy_m"] = [0.1799, 4.0]
    with pytest.raises(ScenarioError, match=r"robot\.start_xy_m: start pose \[0\.1799, 4\.0\] is 0\.180 m from walls\[3\]; "
                                            r"it must be at least radius \+ 0\.030 = 0\.180 m away"):
        load_scenario(_write(tmp_path, data))


def test_a_waypoint_needs_the_same_clearance_and_a_leg_the_radius_and_wall(tmp_path: Path) -> None:
    """A waypoint needs radius + WALL_RADIUS_M + CLEARANCE_M (0.18 m) from every wall, a leg
    only radius + WALL_RADIUS_M (0.16 m)."""
    data = _office()
    data["route"]["waypoints"] = [[5.0, 4.0], [5.0, 3.1801]]  # above walls[5], y = 3 from x 3.5 to 8.5
    assert load_scenario(_write(tmp_path, data)).waypoints_array.shape == (2, 2)
    exactly = 0.15 + WALL_RADIUS_M + CLEARANCE_M  # "at least": exactly that far from walls[3], x = 0
    data["route"]["waypoints"] = [[exactly, 4.0], [3.0, 4.0]]
    assert load_scenario(_write(tmp_path, data)).route.waypoints[0] == (exactly, 4.0)
    data["route"]["waypoints"] = [[5.0, 4.0], [5.0, 3.1799]]
    with pytest.raises(ScenarioError, match=r"route\.waypoints\[1\]: waypoint \[5\.0, 3\.1799\] lies inside or 0\.180 m "
                                            r"from walls\[5\]; it must be at least 0\.180 m away"):
        load_scenario(_write(tmp_path, data))
    # A leg north through the door x 2.5 .. 3.5 in the y = 5 wall, passing its east jamb (3.5, 5).
    for x, ok in ((3.5 - 0.1601, True), (3.5 - 0.1599, False)):
        data["route"]["waypoints"] = [[x, 4.0], [x, 6.0]]
        if ok:
            assert load_scenario(_write(tmp_path, data)).waypoints_array[1, 0] == x
        else:
            with pytest.raises(ScenarioError, match=r"route\.waypoints\[1\]: the leg to this waypoint passes 0\.160 m from "
                                                    r"walls\[8\]; the robot needs 0\.160 m"):
                load_scenario(_write(tmp_path, data))
    # Exactly radius + WALL_RADIUS_M from the jamb is enough (0.24 + 0.01 = 0.25 m, exact in binary).
    data["robot"]["radius_m"] = 0.24
    data["route"]["waypoints"] = [[3.25, 4.0], [3.25, 6.0]]
    assert load_scenario(_write(tmp_path, data)).robot.radius_m == 0.24


def test_an_arrival_radius_reaching_the_only_waypoint_exactly_is_refused(tmp_path: Path) -> None:
    """At exactly the arrival radius a waypoint counts as reached (envs.route_progress), so
    the schema refuses a route whose waypoints all lie within it, also at the radius."""
    from envs.route_progress import RouteProgress

    data = _office()
    data["route"]["waypoints"] = [[3.0, 4.0]]  # 2 m east of the start (1, 4)
    data["route"]["arrival_radius_m"] = 2.0
    with pytest.raises(ScenarioError, match=r"route\.arrival_radius_m: 2 m reaches every waypoint from the start"):
        load_scenario(_write(tmp_path, data))
    progress = RouteProgress(np.array([[3.0, 4.0]]), 2.0)
    assert progress.update(np.array([1.0, 4.0])) == 1 and progress.done
    data["route"]["arrival_radius_m"] = 1.999
    assert load_scenario(_write(tmp_path, data)).route.arrival_radius_m == 1.999


def test_geometry_helpers_by_hand() -> None:
    from scenarios.wall_geometry import outside_walls_extent, point_segment_distance

    seg = np.array([[0.0, 0.0, 2.0, 0.0], [1.0, 1.0, 1.0, 3.0]])
    assert np.allclose(point_segment_distance(np.array([1.0, 0.5]), seg), [0.5, 0.5])
    assert np.allclose(point_segment_distance(np.array([3.0, 4.0]), seg), [np.hypot(1.0, 4.0), np.hypot(2.0, 1.0)])
    assert np.allclose(point_segment_distance(np.array([-3.0, 0.0]), seg), [3.0, np.hypot(4.0, 1.0)])
    # Several points at once: one row per point, each as the point alone gives it.
    points = np.array([[1.0, 0.5], [3.0, 4.0], [-3.0, 0.0]])
    assert np.array_equal(point_segment_distance(points, seg), np.stack([point_segment_distance(q, seg) for q in points]))
    # On or outside the walls' bounding box (x 0..2, y 0..3), on either side and axis.
    for p, out in (([1.0, 1.5], False), ([0.0, 1.5], True), ([2.0, 1.5], True), ([1.0, 0.0], True), ([1.0, 3.0], True),
                   ([-0.1, 1.5], True), ([1.0, 3.1], True), ([1e-9, 1e-9], False)):
        assert outside_walls_extent(np.array(p), seg) is out, p


@pytest.mark.parametrize(
    "box",
    [(0.0, 0.0, 12.0, 8.0), (0.0, 0.0, 4000.0, 2.0), (-5e5, -10.0, 5e5, 10.0)],
    ids=["office-sized", "long and thin", "a million metres long"],
)
def test_the_free_space_raster_stays_within_its_cell_budget(box: tuple) -> None:
    """However long and thin the world, the raster holds at most FREE_SPACE_MAX_CELLS cells
    (the margins included); the inside of a closed box stays enclosed, a point beyond the
    raster counts as outside."""
    from scenarios.wall_geometry import FREE_SPACE_MAX_CELLS, _free_space, _walls_key, free_space_unbounded

    walls = np.array(_box(*box), dtype=np.float64)
    assert _free_space(_walls_key(walls)).labels.size <= FREE_SPACE_MAX_CELLS
    x0, y0, x1, y1 = box
    assert not free_space_unbounded(np.array([0.5 * (x0 + x1) + 0.3, 0.5 * (y0 + y1)]), walls)
    for far in ([x1 + 1e3, y1 + 1e3], [x0 - 1e3, y0 - 1e3]):
        assert free_space_unbounded(np.array(far), walls)


@pytest.mark.parametrize(
    ("path", "ok", "bad", "rule"),
    [
        (("dt_s",), 1.0, 1.0001, "less than or equal to 1"),
        (("dt_s",), 1e-9, 0.0, "greater than 0"),  # any positive value
        (("max_episode_steps",), 1, 0, "greater than 0"),
        (("max_episode_steps",), 200_000, 200_001, "less than or equal to 200000"),
        (("wall_height_m",), 100.0, 100.5, "less than or equal to 100"),
        (("wall_height_m",), 1e-9, 0.0, "greater than 0"),
        (("robot", "radius_m"), 0.1, 0.0999, "greater than or equal to 0.1"),
        (("robot", "radius_m"), 2.0, 2.001, "less than or equal to 2"),
        (("robot", "start_heading_deg"), 360.0, 360.5, "less than or equal to 360"),
        (("robot", "start_heading_deg"), -360.0, -360.5, "greater than or equal to -360"),
        (("camera", "max_range_m"), 1000.0, 1000.5, "less than or equal to 1000"),
        (("texture", "seed"), 0, -1, "greater than or equal to 0"),
        (("texture", "min_contrast"), 1e-9, 0.0, "greater than 0"),
        (("texture", "grain_amplitude"), 0.0, -0.01, "greater than or equal to 0"),
        (("texture", "texels_per_m"), 400.0, 400.5, "less than or equal to 400"),
        (("texture", "texels_per_m"), 1e-9, 0.0, "greater than 0"),
        (("texture", "floor_gray"), 255.0, 255.5, "less than or equal to 255"),
        (("texture", "floor_gray"), 0.0, -0.5, "greater than or equal to 0"),
        (("texture", "ceiling_gray"), 255.0, 255.5, "less than or equal to 255"),
        (("texture", "ceiling_gray"), 0.0, -0.5, "greater than or equal to 0"),
        (("texture", "background_gray"), 255.0, 255.5, "less than or equal to 255"),
        (("texture", "background_gray"), 0.0, -0.5, "greater than or equal to 0"),
        (("noise", "speed_prop"), 10.0, 10.05, "less than or equal to 10"),
        (("noise", "speed_prop"), 0.0, -0.001, "greater than or equal to 0"),
        (("noise", "speed_mps"), 5.0, 5.01, "less than or equal to 5"),
        (("noise", "speed_mps"), 0.0, -0.001, "greater than or equal to 0"),
        (("noise", "turn_prop"), 10.0, 10.05, "less than or equal to 10"),
        (("noise", "turn_prop"), 0.0, -0.001, "greater than or equal to 0"),
        (("noise", "turn_radps"), 10.0, 10.05, "less than or equal to 10"),
        (("noise", "turn_radps"), 0.0, -0.001, "greater than or equal to 0"),
        (("noise", "pixel_std"), 255.0, 255.5, "less than or equal to 255"),
        (("noise", "pixel_std"), 0.0, -0.001, "greater than or equal to 0"),
        (("noise", "exposure_s"), 0.0, -0.001, "greater than or equal to 0"),
        (("noise", "gain_std"), 0.5, 0.501, "less than or equal to 0.5"),
        (("noise", "gain_std"), 0.0, -0.001, "greater than or equal to 0"),
        (("actions", "max_speed_mps"), 5.0, 5.01, "less than or equal to 5"),
        (("actions", "max_speed_mps"), 1e-9, 0.0, "greater than 0"),
        (("actions", "max_turn_rate_radps"), 10.0, 10.05, "less than or equal to 10"),
        (("actions", "max_turn_rate_radps"), 1e-9, 0.0, "greater than 0"),
        (("route", "speed_mps"), 1e-9, 0.0, "greater than 0"),
        (("route", "arrival_radius_m"), 1e-9, 0.0, "greater than 0"),
        (("route", "lookahead_m"), 10.0, 10.05, "less than or equal to 10"),
        (("route", "lookahead_m"), 0.01, 0.0099, "greater than or equal to 0.01"),
    ],
    ids=lambda v: ".".join(v) if isinstance(v, tuple) else None,
)
def test_each_bound_holds_at_its_value_and_refuses_just_past_it(path: tuple, ok: object, bad: object, rule: str) -> None:
    """The documented bounds, exactly: the bound itself passes the field's check (the scenario
    may still fail a geometry check for its own reason), a hair past it names the field."""
    field = ".".join(path)

    def load(value: object) -> str | None:
        data = copy.deepcopy(_office())
        data["texture"]["grain_amplitude"] = min(data["texture"]["grain_amplitude"], 0.1)  # a small min_contrast
        table = data
        for key in path[:-1]:
            table = table[key]
        table[path[-1]] = value
        try:
            parse_scenario(data, "Office.toml")
        except ScenarioError as err:
            return str(err)
        return None

    accepted = load(ok)
    assert accepted is None or f"{field}: Input should be" not in accepted, accepted
    assert f"Office.toml: {field}: Input should be {rule}" in (load(bad) or "")


@pytest.mark.parametrize(
    ("changes", "error"),
    [
        ({"texture.panel_width_m": [0.5, 0.5]}, None),  # 0 < min <= max
        ({"texture.panel_width_m": [0.6, 0.5]}, "texture.panel_width_m: need 0 < min <= max"),
        ({"texture.panel_width_m": [0.0, 1.4]}, "texture.panel_width_m: need 0 < min <= max"),
        ({"texture.panel_width_m": [0.04, 1.4]}, None),  # the narrowest panel at exactly 2 texels
        ({"texture.panel_width_m": [0.039, 1.4]}, "texture.texels_per_m: the narrowest panel must span at least 2 texels"),
        ({"texture.gray_levels": [0.0, 255.0]}, None),
        ({"texture.gray_levels": [100.0, 100.0]}, "texture.gray_levels: need 0 <= low < high <= 255"),
        ({"texture.gray_levels": [0.0, 255.5]}, "texture.gray_levels: need 0 <= low < high <= 255"),
        ({"texture.gray_levels": [30.0, 105.0], "texture.min_contrast": 25.0}, None),  # exactly 3 * min_contrast
        ({"texture.gray_levels": [30.0, 104.9], "texture.min_contrast": 25.0}, "texture.min_contrast: 25.0 too large"),
        ({"texture.grain_amplitude": 6.25, "texture.min_contrast": 25.0}, None),  # exactly min_contrast / 4
        ({"texture.grain_amplitude": 6.26, "texture.min_contrast": 25.0}, "texture.grain_amplitude: 6.26 must be <= min_contrast / 4"),
        ({"camera.hfov_deg": 179.9}, None),
        ({"camera.hfov_deg": 180.0}, "camera.hfov_deg: must lie in [1, 180)"),
        ({"camera.hfov_deg": 1.0}, None),
        ({"camera.hfov_deg": 0.99}, "camera.hfov_deg: must lie in [1, 180), got 0.99"),
        ({"camera.hfov_deg": 1e-9}, "camera.hfov_deg: must lie in [1, 180)"),  # an oracle run failed every episode
        ({"camera.hfov_deg": 0.0}, "camera.hfov_deg: must lie in [1, 180)"),
        ({"camera.max_range_m": 0.0201}, None),
        ({"camera.max_range_m": 0.02}, "camera.max_range_m: must be beyond the renderer's near plane"),
        ({"camera.max_range_m": 0.0}, "camera.max_range_m: camera max_range_m must be a finite number > 0, got 0.0"),
        ({"camera.width_px": 8192}, None),
        ({"camera.height_px": 8193}, "camera.height_px: at most 8192 px, got 8193"),
        ({"camera.height_px": 1}, None),
        ({"camera.height_px": 0}, "camera.height_px: camera height_px must be an integer >= 1"),
        ({"camera.mount_height_m": 2.49}, None),
        ({"noise.exposure_s": 0.1}, None),  # exactly one step
        ({"noise.exposure_s": 0.1001}, "noise.exposure_s: 0.1001 s is longer than a step"),
        ({"dt_s": 0.4, "actions.max_turn_rate_radps": 7.85}, None),  # 3.14 rad a step, below pi
        ({"dt_s": 0.4, "actions.max_turn_rate_radps": 7.854}, "actions.max_turn_rate_radps: 7.854 rad/s turns 3.142 rad"),
        ({"route.speed_mps": 1.0}, None),  # exactly actions.max_speed_mps
        ({"route.speed_mps": 1.001}, "route.speed_mps: 1.001 exceeds actions.max_speed_mps = 1.0"),
        ({"dt_s": 1.0, "actions.max_turn_rate_radps": math.pi},  # exactly pi a step
         "actions.max_turn_rate_radps: 3.141592653589793 rad/s turns 3.142 rad in one step of dt_s = 1.0; it must be below pi"),
        ({"name": "O"}, None),
        ({"name": ""}, "name: String should have at least 1 character"),
        ({"wall_height_m": 64.0, "texture.texels_per_m": 128.0}, None),  # exactly 8192 texel rows
        ({"wall_height_m": 64.5, "texture.texels_per_m": 128.0},
         "wall_height_m: walls of 64.5 m need more than 8192 texel rows at texture.texels_per_m = 128.0"),
        # A 32 m x 4 m room: its long walls at 256 texels per metre are exactly 8192 texels.
        ({"walls": _box(0.0, 0.0, 32.0, 4.0), "robot.start_xy_m": [1.0, 2.0], "route.waypoints": [[5.0, 2.0]],
          "texture.texels_per_m": 256.0}, None),
        ({"walls": _box(0.0, 0.0, 32.01, 4.0), "robot.start_xy_m": [1.0, 2.0], "route.waypoints": [[5.0, 2.0]],
          "texture.texels_per_m": 256.0},
         "walls[0]: wall of 32.0 m needs more than 8192 texels at texture.texels_per_m = 256.0; split it"),
    ],
)
def test_the_cross_field_rules_hold_at_equality(changes: dict, error: str | None) -> None:
    data = copy.deepcopy(_office())
    for dotted, value in changes.items():
        table = data
        *sections, key = dotted.split(".")
        for section in sections:
            table = table[section]
        table[key] = value
    if error is None:
        parse_scenario(data, "Office.toml")
    else:
        with pytest.raises(ScenarioError) as err:
            parse_scenario(data, "Office.toml")
        assert f"Office.toml: {error}" in str(err.value)


DIAMOND = np.array([[0.0, -2.0, 2.0, 0.0], [2.0, 0.0, 0.0, 2.0], [0.0, 2.0, -2.0, 0.0], [-2.0, 0.0, 0.0, -2.0]])


def test_a_room_of_diagonal_walls_is_closed() -> None:
    """Diagonal walls are drawn as 8-connected cell lines, which part only 4-connected
    free regions: a room turned 45 degrees encloses its inside like any other room."""
    from scenarios.wall_geometry import free_space_unbounded, robot_can_reach, same_free_region

    inside, also_inside, outside = np.array([0.0, 0.0]), np.array([0.5, 0.7]), np.array([1.8, 1.8])
    assert not free_space_unbounded(inside, DIAMOND)
    assert free_space_unbounded(outside, DIAMOND)
    assert same_free_region(inside, also_inside, DIAMOND)
    assert not same_free_region(inside, outside, DIAMOND)
    assert not robot_can_reach(inside, outside, DIAMOND, 0.1)
    assert robot_can_reach(inside, also_inside, DIAMOND, 0.1)


def test_robot_can_reach_answers_true_for_a_point_without_the_clearance() -> None:
    """``robot_can_reach`` leaves a point too close to a wall to the callers (which refuse
    it first, naming the wall): True, not "no path"."""
    from scenarios.wall_geometry import robot_can_reach

    room = np.array([[0.0, 0.0, 4.0, 0.0], [4.0, 0.0, 4.0, 4.0], [4.0, 4.0, 0.0, 4.0], [0.0, 4.0, 0.0, 0.0]])
    assert robot_can_reach(np.array([1.0, 1.0]), np.array([3.0, 3.0]), room, 0.2)
    assert robot_can_reach(np.array([0.05, 2.0]), np.array([3.0, 3.0]), room, 0.2)  # 5 cm from a wall
    assert robot_can_reach(np.array([3.0, 3.0]), np.array([2.0, 3.97]), room, 0.2)
