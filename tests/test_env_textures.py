"""Procedural textures: deterministic, contrasted neighbours, landmarks where the panels change."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from envs import BearingSlamEnv
from envs.textures import CORNER, PANEL_EDGE, build_textures
from envs.visibility import cast_rays
from scenarios.schema import BUILTIN_NAMES, ScenarioError, builtin_scenario, load_scenario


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
