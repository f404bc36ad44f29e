"""Procedural textures: deterministic, contrasted neighbours (at a T-junction too, and as
little as exactly min_contrast apart), panel widths in range, the panel a boundary point
belongs to, landmarks where the panels change."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from envs import BearingSlamEnv
from envs.textures import CORNER, PANEL_EDGE, _panel_widths, _touch_points, build_textures
from envs.visibility import cast_rays
from scenarios.schema import BUILTIN_NAMES, ScenarioError, builtin_scenario, load_scenario, parse_scenario


@pytest.mark.parametrize("name", BUILTIN_NAMES)
def test_textures_contrast_and_landmarks(name: str) -> None:
    s = builtin_scenario(name)
    tex = build_textures(s)
    walls = s.walls_array
    min_c = s.texture.min_contrast
    lo, hi = s.texture.gray_levels
    for seg, wt in zip(walls, tex.walls):
        assert np.all(np.abs(np.diff(wt.grays)) >= min_c)
        assert np.all((wt.grays >= lo) & (wt.grays <= hi))
        assert wt.image.shape[1] % 4 == 0 and wt.boundaries_texel[0] == 0
        assert wt.boundaries_texel[-1] == wt.image.shape[1]
        widths = np.diff(wt.boundaries_m)
        if wt.grays.size > 1:
            assert widths.min() >= s.texture.panel_width_m[0] - 2.0 / s.texture.texels_per_m
        panel = np.searchsorted(wt.boundaries_texel, np.arange(wt.image.shape[1]), side="right") - 1
        grain = wt.image.astype(np.float64) - wt.grays[panel][None, :]
        assert np.abs(grain).max() <= s.texture.grain_amplitude
        assert grain.std() > 0.5  # the grain is there
    # Landmarks: every wall endpoint once, every interior panel boundary once.
    ends = np.unique(np.round(walls.reshape(-1, 2), 9), axis=0)
    assert (tex.landmark_kinds == CORNER).sum() == ends.shape[0]
    assert (tex.landmark_kinds == PANEL_EDGE).sum() == sum(wt.grays.size - 1 for wt in tex.walls)
    assert np.array_equal(tex.landmark_ids, np.arange(tex.landmark_positions.shape[0]))
    # Walls meeting at a corner differ there too: probe just either side of each corner.
    for p in tex.landmark_positions[tex.landmark_kinds == CORNER]:
        touching = [j for j, seg in enumerate(walls) if min(np.hypot(*(seg[:2] - p)), np.hypot(*(seg[2:] - p))) < 1e-9]
        grays = []
        for j in touching:
            seg = walls[j]
            s_at = 0.0 if np.hypot(*(seg[:2] - p)) < 1e-9 else tex.walls[j].length_m
            grays.append(float(tex.walls[j].gray_at(np.array([s_at]))[0]))
        for a in range(len(grays)):
            for b in range(a + 1, len(grays)):
                assert abs(grays[a] - grays[b]) >= min_c, f"{name}: corner {p}"


def test_textures_are_deterministic_per_scenario_and_seed_dependent() -> None:
    s = builtin_scenario("Office")
    a, b = build_textures(s), build_textures(s)
    assert all(np.array_equal(x.image, y.image) for x, y in zip(a.walls, b.walls))
    assert np.array_equal(a.landmark_positions, b.landmark_positions)
    other = build_textures(s.model_copy(update={"texture": s.texture.model_copy(update={"seed": 99})}))
    assert not np.array_equal(a.landmark_positions, other.landmark_positions)


def test_cast_rays_hits_the_nearest_wall() -> None:
    walls = np.array([[2.0, -1.0, 2.0, 1.0], [4.0, -1.0, 4.0, 1.0]])
    wall, s = cast_rays(np.zeros(2), np.array([0.0, np.pi, 0.3, 0.0]), np.array([10.0, 10.0, 10.0, 1.0]), walls)
    assert wall.tolist() == [0, -1, 0, -1]
    assert np.isclose(s[0], 1.0) and np.isnan(s[1]) and np.isclose(s[2], 1.0 + 2.0 * np.tan(0.3))


def test_a_texture_failure_names_the_scenario_file(tmp_path: Path) -> None:
    """Five walls meet at (2, 2); five grays pairwise 25 apart do not fit in [30, 105]."""
    path = tmp_path / "star.toml"
    path.write_text(
        'name = "Star"\ndt_s = 0.1\nmax_episode_steps = 50\n'
        "walls = [[0.0, 0.0, 6.0, 0.0], [6.0, 0.0, 6.0, 4.0], [6.0, 4.0, 0.0, 4.0], [0.0, 4.0, 0.0, 0.0],\n"
        "         [2.0, 2.0, 2.5, 2.0], [2.0, 2.0, 2.2, 2.5], [2.0, 2.0, 1.6, 2.3], [2.0, 2.0, 1.6, 1.7],\n"
        "         [2.0, 2.0, 2.2, 1.5]]\n"
        "[robot]\nstart_xy_m = [4.5, 1.0]\n"
        "[texture]\ngray_levels = [30.0, 105.0]\nmin_contrast = 25.0\n"
        "[route]\nwaypoints = [[4.5, 3.0]]\n"
    )
    # Which wall and panel fail first depends on the gray draws before them (walls[3]
    # panel 3 on another stream): only the message's form is fixed.
    with pytest.raises(ScenarioError, match=rf"^{path}: texture\.min_contrast: cannot give walls\[\d+\] panel \d+ a gray"):
        BearingSlamEnv(str(path))
    with pytest.raises(ScenarioError, match=r"^Star: texture\.min_contrast:"):  # an object: its name
        build_textures(load_scenario(path))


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


def _narrow_room(seed: int):
    """A 6 m x 4 m room whose panel grays may only span 30 levels at a contrast of 10:
    the narrowest range the schema allows (3 * min_contrast)."""
    return parse_scenario({
        "name": "Narrow", "dt_s": 0.1, "max_episode_steps": 50,
        "walls": [[0.0, 0.0, 6.0, 0.0], [6.0, 0.0, 6.0, 4.0], [6.0, 4.0, 0.0, 4.0], [0.0, 4.0, 0.0, 0.0]],
        "robot": {"start_xy_m": [1.0, 1.0]},
        "texture": {"seed": seed, "gray_levels": [100.0, 130.0], "min_contrast": 10.0, "grain_amplitude": 2.0},
        "route": {"waypoints": [[5.0, 3.0]]},
    }, "narrow")  # fmt: skip


def test_neighbouring_panels_may_differ_by_exactly_min_contrast() -> None:
    # The module docstring: neighbours "differ by at least texture.min_contrast". With
    # integer grays in [100, 130] and a contrast of 10, a gray exactly 10 from its
    # neighbour is one of the few allowed draws (and at a corner between two fixed
    # grays 20 apart the only one); refusing it leaves some panels with no gray
    # to draw (ScenarioError; measured: 2 of these 20 seeds, and none of the other 18 has
    # a step of exactly 10). Every seed builds, and its neighbours exactly 10 apart occur
    # (33 times over these seeds).
    exactly = 0
    for seed in range(20):
        tex = build_textures(_narrow_room(seed))
        steps = np.concatenate([np.abs(np.diff(wt.grays)) for wt in tex.walls])
        assert steps.min() >= 10.0, seed
        exactly += int(np.sum(steps == 10.0))
    assert exactly > 0


def test_a_point_on_a_panel_boundary_has_the_gray_of_the_panel_it_starts() -> None:
    # WallTexture.gray_at: the panel of s is the one with boundaries_m[k] <= s <
    # boundaries_m[k + 1], as the texture image's columns are assigned (a texel column at
    # a boundary is the next panel's, envs.textures.build_textures); the far end is the
    # last panel's. Office's walls have 3-17 panels each.
    tex = build_textures(builtin_scenario("Office"))
    for wt in tex.walls:
        np.testing.assert_array_equal(wt.gray_at(wt.boundaries_m[:-1]), wt.grays)
        assert wt.gray_at(np.array([wt.length_m]))[0] == wt.grays[-1]
