"""Rules of the world's textures and of the route bookkeeping that other tests leave open
(mutation review, round 2): T-junction contrast, panel widths, route progress."""

from __future__ import annotations

import numpy as np
import pytest

from envs.route_progress import RouteProgress
from envs.textures import _panel_widths, _touch_points, build_textures
from scenarios.schema import parse_scenario


def _tee(seed: int):
    """A 6 m x 4 m room split by a stem wall; ``walls[0]``, the stem, ends at (3, 0) in
    the middle of ``walls[1]`` (the south wall), which is listed after it."""
    return parse_scenario({
        "name": "Tee", "dt_s": 0.1, "max_episode_steps": 50,
        "walls": [[3.0, 2.0, 3.0, 0.0], [0.0, 0.0, 6.0, 0.0], [6.0, 0.0, 6.0, 4.0], [6.0, 4.0, 0.0, 4.0],
                  [0.0, 4.0, 0.0, 0.0]],
        "robot": {"start_xy_m": [1.0, 1.0]},
        "texture": {"seed": seed},
        "route": {"waypoints": [[1.0, 3.0], [5.0, 3.0]]},
    }, "tee")  # fmt: skip


def test_a_wall_ending_inside_a_later_wall_is_a_touch_point() -> None:
    # The stem's end (its second endpoint, 2 m along it) lies 3 m along the south wall.
    walls = _tee(0).walls_array
    assert _touch_points(walls, 1, 0) == [(3.0, 2.0)]
    assert _touch_points(walls, 0, 1) == [(2.0, 3.0)]


def test_the_panels_either_side_of_a_t_junction_differ_by_min_contrast() -> None:
    # The module docstring: panels of walls touching at a T-junction differ by at least
    # texture.min_contrast (25). Without the constraint the south wall's panel at the
    # junction is drawn freely and comes within 25 of the stem's end on 4 of these 20
    # seeds (9, 10, 13, 18).
    for seed in range(20):
        s = _tee(seed)
        tex = build_textures(s)
        stem_end = tex.walls[0].gray_at(np.array([tex.walls[0].length_m]))[0]
        bar = tex.walls[1].gray_at(np.array([3.0]))[0]
        assert abs(stem_end - bar) >= s.texture.min_contrast, (seed, stem_end, bar)


@pytest.mark.parametrize("lo, hi", [(0.4, 1.2), (2.0, 4.0), (0.5, 1.0)])
def test_panel_widths_stay_in_the_configured_range_and_fill_the_wall(lo: float, hi: float) -> None:
    # hi >= 2 lo: every wall at least lo long splits into panels of [lo, hi] m exactly
    # (texture.panel_width_m); a shorter wall is one panel.
    rng = np.random.default_rng(3)
    for length in np.linspace(0.3, 25.0, 60):
        widths = np.array(_panel_widths(float(length), lo, hi, rng))
        assert widths.sum() == pytest.approx(length, abs=1e-9)
        if length < lo:
            assert widths.size == 1
        else:
            assert widths.min() >= lo - 1e-12 and widths.max() <= hi + 1e-12, (length, widths)


def test_route_progress_passes_every_waypoint_within_the_radius_at_once() -> None:
    # Waypoints 0 and 1 lie 0.05 m and 0.05 m from (1.05, 0), both inside the 0.2 m radius:
    # one update passes both ("every waypoint (in order) within the arrival radius").
    p = RouteProgress(np.array([[1.0, 0.0], [1.1, 0.0], [3.0, 0.0]]), 0.2)
    assert p.update(np.array([1.05, 0.0])) == 2
    # The last two at once end the route.
    q = RouteProgress(np.array([[1.0, 0.0], [3.0, 0.0], [3.1, 0.0]]), 0.2)
    assert q.update(np.array([1.0, 0.0])) == 1
    assert q.update(np.array([3.05, 0.0])) == 3 and q.done


def test_route_progress_counts_a_waypoint_exactly_at_the_radius_as_reached() -> None:
    # hypot(0.5, 0) is exactly 0.5: "within" is <=, the same rule as the schema's
    # route.arrival_radius_m check ("reach <= arrival_radius_m" counts as done at reset).
    p = RouteProgress(np.array([[1.0, 0.0], [5.0, 0.0]]), 0.5)
    assert p.update(np.array([0.5, 0.0])) == 1
