"""Environment rules other tests leave open (mutation review, round 5): the strip's
vertical principal point and far plane, an action clipped to the box, the start pose's
clearance from the walls' own radius, neighbouring panels exactly min_contrast apart,
and the panel a point on a panel boundary belongs to."""

from __future__ import annotations

import numpy as np
import pytest

from envs import BearingSlamEnv
from envs.textures import build_textures
from scenarios.schema import builtin_scenario, parse_scenario
from scenarios.wall_geometry import WALL_RADIUS_M


def test_a_walls_foot_renders_at_the_row_the_vertical_principal_point_puts_it() -> None:
    # StripRenderer: the principal point is the strip's centre in both axes (cy = H / 2).
    # Facing Hall's east wall (x = 20) head-on from 10 m, its foot (z = 0, the camera
    # 0.4 m up) is f * 0.4 / 10 = 11.09 px below the centre: row boundary 27.09 (f =
    # 160 / tan 30 deg = 277.1 px). Rows 27..31 (centres 27.5 and lower) show the floor,
    # rows up to 26 (centre 26.5) the wall: 0.41 px of margin either side, so a principal
    # point off by a pixel or more moves a row across.
    env = BearingSlamEnv("Hall", motion_blur=False, sensor_noise=False)
    try:
        env.reset(seed=0, options={"start_pose": [10.0, 3.0, 0.0]})
        cam = env.camera
        foot = 0.5 * cam.height_px + cam.focal_px * cam.mount_height_m / 10.0
        assert foot == pytest.approx(27.09, abs=0.01)
        centre = env.strip_without_effects()[:, 150:170]  # all on the east wall, at depth 10 m
        floor = centre == env.scenario.texture.floor_gray
        assert floor[27:].all()
        assert floor[:27].mean(axis=1).max() < 0.5  # a wall texel may share the floor's gray
    finally:
        env.close()


def test_an_action_past_the_box_by_float32_rounding_drives_at_the_bound() -> None:
    # Action Space: one "beyond the box by no more than float32 rounding (a relative
    # 1e-6) is clipped to it". In free space the robot achieves the command exactly (eq.
    # 2; pymunk to ~1e-12 here), so the achieved speed and turn rate are the bounds to
    # 1e-9 relative: unclipped they would be 5e-7 relative beyond them.
    env = BearingSlamEnv("Hall", motion_blur=False, sensor_noise=False)  # open floor at the start
    try:
        env.reset(seed=0)
        high = env.action_space.high.astype(np.float64)
        _, _, _, _, info = env.step(np.array([high[0] * (1 + 5e-7), -high[1] * (1 + 5e-7)]))
        assert not info["collision"]
        np.testing.assert_allclose(info["true_odometry"], [high[0], -high[1]], rtol=1e-9)
    finally:
        env.close()


def test_a_start_pose_nearer_a_wall_than_the_robot_radius_plus_the_walls_is_refused() -> None:
    # _start_pose: the robot needs radius_m + WALL_RADIUS_M (the walls are segments of
    # that radius) from every wall. Half a wall radius short of it, the robot's circle
    # already overlaps the wall's, and the start is refused, naming the wall.
    env = BearingSlamEnv("Office")  # walls[3] is x = 0
    try:
        need = env.scenario.robot.radius_m + WALL_RADIUS_M
        with pytest.raises(ValueError, match=r"from walls\[3\]; the robot needs"):
            env.reset(seed=0, options={"start_pose": [need - 0.5 * WALL_RADIUS_M, 4.0, 0.0]})
    finally:
        env.close()


def test_a_wall_beyond_the_cameras_range_is_not_drawn() -> None:
    # The renderer's far plane is camera.max_range_m (14 m in Hall), where the visibility
    # oracle stops reporting landmarks too: a wall beyond it must show the background,
    # or its panel edges would be detected as edges no landmark explains. From Hall's
    # start (3, 3) facing east, the east wall (x = 20) is 17 m away along the middle row;
    # the lowest row meets the floor at ~7 m, well inside the range.
    env = BearingSlamEnv("Hall", motion_blur=False, sensor_noise=False)
    try:
        _, info = env.reset(seed=0)
        assert info["pose"].tolist() == [3.0, 3.0, 0.0] and env.camera.max_range_m == 14.0
        strip = env.strip_without_effects()
        tex = env.scenario.texture
        assert np.all(strip[env.camera.height_px // 2, 150:170] == tex.background_gray)
        assert np.all(strip[-1, 150:170] == tex.floor_gray)
    finally:
        env.close()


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
