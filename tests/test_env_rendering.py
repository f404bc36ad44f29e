"""The camera strip agrees with the camera model (its vertical principal point, its far
plane); blur and noise do what they say."""

from __future__ import annotations

import numpy as np
import pytest

from envs import BearingSlamEnv
from envs.blur import blur_length_px, box_kernel, motion_blur
from envs.camera import CameraModel, wrap_angle
from scenarios.route import RouteController
from scenarios.schema import BUILTIN_NAMES

SEARCH_PX = 3  # look for the intensity step this far either side of the predicted column
ISOLATION_PX = 4  # only landmarks with no other landmark's projection this close


def _step_column(row: np.ndarray, column: float) -> int:
    """Boundary (between pixels u-1 and u) of the largest intensity step near ``column``."""
    d = np.abs(np.diff(row))
    lo = max(int(np.floor(column)) - SEARCH_PX, 0)
    hi = min(int(np.floor(column)) + SEARCH_PX, d.size)
    return lo + int(np.argmax(d[lo:hi])) + 1


@pytest.mark.parametrize("name", BUILTIN_NAMES)
def test_landmark_edges_render_where_the_camera_model_says(name: str) -> None:
    """Over the whole route, >= 95 % of visible, unoccluded, isolated landmarks with an edge
    show their intensity step within 1 px of the camera model's column (blur-free strip)."""
    env = BearingSlamEnv(name, motion_blur=False, sensor_noise=False)
    obs, info = env.reset(seed=0)
    ctrl = RouteController(env.scenario)
    cam = env.camera
    h = cam.height_px
    ok = total = 0
    done = False
    while not done:
        cols, contrast = info["visible_columns_px"], info["visible_contrast"]
        pose = info["pose"]
        rel = env.landmark_positions - pose[:2]
        every = cam.bearing_to_column(wrap_angle(np.arctan2(rel[:, 1], rel[:, 0]) - pose[2]))
        every = every[np.isfinite(every)]
        for c, k in zip(cols, contrast):
            gaps = np.sort(np.abs(every - c))
            if k < 0.5 * env.scenario.texture.min_contrast or gaps[1] <= ISOLATION_PX:
                continue
            if not SEARCH_PX <= c <= cam.width_px - SEARCH_PX:
                continue
            row = obs["strip"][h // 2 - 1 : h // 2 + 1].astype(np.float64).mean(axis=0)
            total += 1
            ok += abs(_step_column(row, c) - c) <= 1.0
        obs, _, terminated, truncated, info = env.step(ctrl.action(pose))
        done = terminated or truncated
    env.close()
    assert terminated
    assert total > 500, f"{name}: only {total} landmark sightings checked"
    assert ok / total >= 0.95, f"{name}: {ok}/{total} edges within 1 px"


def test_panel_grays_render_exactly() -> None:
    """Facing a wall up close, the strip's middle rows are the panel gray +- the grain."""
    env = BearingSlamEnv("Office", motion_blur=False, sensor_noise=False)
    _, info = env.reset(seed=0, options={"start_pose": [1.5, 1.5, -np.pi / 2]})  # 1.5 m from y = 0
    strip = env.strip_without_effects().astype(np.float64)
    wall = env.textures.walls[0]  # (0, 0) -> (12, 0)
    cam = env.camera
    b = cam.column_to_bearing(np.arange(cam.width_px) + 0.5)
    # Facing -y from (1.5, 1.5), the ray at bearing b (positive left = +x) meets y = 0 here:
    expected = wall.gray_at(1.5 + 1.5 * np.tan(b))
    boundary = np.flatnonzero(np.diff(expected)) + 1  # pixel columns where the panel changes
    near_edge = np.zeros(cam.width_px, dtype=bool)
    for c in boundary:
        near_edge[max(c - 2, 0) : c + 2] = True
    mid = strip[cam.height_px // 2]
    err = np.abs(mid - expected)[~near_edge]
    assert (~near_edge).sum() > 250 and err.max() <= env.scenario.texture.grain_amplitude
    env.close()


def test_floor_renders_its_gray_below_distant_walls() -> None:
    """Beyond ~7 m the strip's lowest rows look past the wall's foot onto the floor."""
    env = BearingSlamEnv("Hall", motion_blur=False, sensor_noise=False)
    env.reset(seed=0, options={"start_pose": [10.0, 3.0, 0.0]})  # 10 m from the east wall
    strip = env.strip_without_effects()
    assert np.all(strip[-1, 100:220] == env.scenario.texture.floor_gray)  # the side walls are nearer
    assert np.any(strip[env.camera.height_px // 2] != env.scenario.texture.floor_gray)
    env.close()


def test_box_kernel_is_centred_and_normalised() -> None:
    for length in (0.0, 0.7, 1.0, 1.5, 2.0, 3.3, 8.0):
        k = box_kernel(length)
        offsets = np.arange(k.size) - k.size // 2
        assert k.dtype == np.float32 and k.size % 2 == 1
        assert np.isclose(k.sum(), 1.0) and np.allclose(k, k[::-1])
        # The support is the box's length: taps reach at most length / 2 + 1/2 from the centre.
        assert np.abs(offsets[k > 0]).max() <= 0.5 * max(length, 1.0) + 0.5
    assert np.allclose(box_kernel(3.0), [1 / 3] * 3) and np.allclose(box_kernel(2.0), [0.25, 0.5, 0.25])


def test_motion_blur_spreads_but_does_not_shift_an_edge() -> None:
    strip = np.zeros((4, 64), dtype=np.float32)
    strip[:, 32:] = 100.0
    blurred = motion_blur(strip, 5.0)
    grad = np.diff(blurred[0])
    centre = (grad * (np.arange(grad.size) + 1)).sum() / grad.sum()
    assert np.isclose(centre, 32.0, atol=1e-4)
    assert (grad > 1e-6).sum() == 5  # a 5 px ramp
    assert np.array_equal(motion_blur(strip, 0.5), strip)


def test_blur_grows_with_turn_rate() -> None:
    env = BearingSlamEnv("Office", sensor_noise=False)
    env.reset(seed=0, options={"start_pose": [9.0, 1.5, 0.0]})
    clean = env.strip_without_effects().astype(np.float64)
    assert env.step(np.array([0.0, 0.0]))[4]["blur_px"] == 0.0
    blur_slow = env.step(np.array([0.0, 0.3]))[4]["blur_px"]
    obs, _, _, _, info = env.step(np.array([0.0, 1.5]))
    assert info["blur_px"] > blur_slow > 0.0
    assert np.isclose(info["blur_px"], blur_length_px(info["true_odometry"][1], env.scenario.noise.exposure_s, env.camera.focal_px))
    sharp = env.strip_without_effects().astype(np.float64)
    blurred = obs["strip"].astype(np.float64)
    assert np.abs(np.diff(blurred, axis=1)).sum() < 0.9 * np.abs(np.diff(sharp, axis=1)).sum()
    assert np.isclose(blurred.mean(), sharp.mean(), atol=1.0)
    assert clean.shape == sharp.shape
    env.close()


def test_sensor_noise_has_the_configured_std_and_options_switch_effects_off() -> None:
    noisy = BearingSlamEnv("Office", motion_blur=False)
    clean = BearingSlamEnv("Office", motion_blur=False, sensor_noise=False)
    o1, _ = noisy.reset(seed=3)
    o2, _ = clean.reset(seed=3)
    assert np.array_equal(o2["strip"], noisy.strip_without_effects())
    diff = o1["strip"].astype(np.float64) - o2["strip"]
    interior = (o2["strip"] > 10) & (o2["strip"] < 245)  # away from clipping at 0 / 255
    assert abs(diff[interior].std() - noisy.scenario.noise.pixel_std) < 0.2
    assert abs(diff[interior].mean()) < 0.2
    noisy.close()
    clean.close()


def test_top_down_render_shows_the_robot_moving() -> None:
    env = BearingSlamEnv("Office", render_mode="rgb_array")
    env.reset(seed=0)
    f0 = env.render()
    for _ in range(20):
        env.step(np.array([1.0, 0.0]))
    f1 = env.render()
    assert f0.shape == f1.shape and f0.dtype == np.uint8
    h = f0.shape[0] - 4 - 48  # top-down part above the gap and the 48 px strip
    assert not np.array_equal(f0[:h], f1[:h])
    env.close()


def test_lighting_gain_scales_the_whole_frame() -> None:
    base = BearingSlamEnv("Office", motion_blur=False).scenario
    noisy = base.model_copy(update={"noise": base.noise.model_copy(update={"gain_std": 0.2, "pixel_std": 0.0})})
    env = BearingSlamEnv(noisy, motion_blur=False)
    ratios = []
    for seed in range(6):
        obs, _ = env.reset(seed=seed)
        clean = env.strip_without_effects().astype(np.float64)
        ok = (clean > 20) & (clean < 200)  # no clipping at either end for gains in ~[0.4, 1.3]
        ratios.append(np.median(obs["strip"][ok] / clean[ok]))
    assert np.std(ratios) > 0.05 and all(0.3 < r < 1.8 for r in ratios)
    env.close()


def test_lighting_gain_never_blacks_the_frame_out() -> None:
    """gain_std = 0.5 draws a negative gain on ~2 % of frames; the gain is floored at 0.1."""
    base = BearingSlamEnv("Office", motion_blur=False).scenario
    noisy = base.model_copy(update={"noise": base.noise.model_copy(update={"gain_std": 0.5, "pixel_std": 0.0})})
    env = BearingSlamEnv(noisy, motion_blur=False)
    clean = None
    ratios = []
    for seed in range(150):
        obs, _ = env.reset(seed=seed)
        if clean is None:
            clean = env.strip_without_effects().astype(np.float64)
            bright = clean > 100  # the floor's 0.1 leaves them above 10, clear of rounding
        ratios.append(np.median(obs["strip"][bright] / clean[bright]))
    floored = np.isclose(ratios, 0.1, atol=0.01)
    assert min(ratios) > 0.09 and 1 <= floored.sum() <= 10
    env.close()


@pytest.mark.parametrize(
    ("field", "value", "rule"),
    [
        ("width_px", float("inf"), "an integer >= 8"),
        ("width_px", float("nan"), "an integer >= 8"),
        ("width_px", "abc", "an integer >= 8"),
        ("height_px", None, "an integer >= 1"),
        ("height_px", True, "an integer >= 1"),
        ("hfov_rad", "1", r"lie in \(0, pi\)"),
        ("hfov_rad", None, r"lie in \(0, pi\)"),
        ("mount_height_m", float("inf"), "a finite number > 0"),
        ("max_range_m", float("inf"), "a finite number > 0"),
        ("max_range_m", "10", "a finite number > 0"),
        ("max_range_m", 10**400, "a finite number > 0"),  # beyond float64: was a TypeError from numpy
        ("width_px", 10**400, "an integer >= 8"),
    ],
)
def test_camera_model_refuses_bad_fields_with_a_value_error(field: str, value: object, rule: str) -> None:
    with pytest.raises(ValueError, match=rf"camera {field} must (be )?{rule}, got"):
        CameraModel(**{field: value})


def test_a_gl_context_that_will_not_open_is_a_dependency_error_saying_what_to_set(monkeypatch) -> None:
    """A ``DISPLAY`` with no X server behind it (containers, ssh) sent pyglet after it and
    failed 17 frames deep with 'Cannot connect to "None"'; the error now says what to set."""
    from gymnasium.error import DependencyNotInstalled

    import envs.renderer as renderer

    class NoDisplay(Exception):
        pass

    def refusing(pyrender):
        def open_context(width_px, height_px):
            raise NoDisplay('Cannot connect to "None"')
        return open_context

    monkeypatch.setattr(renderer, "_safe_offscreen_class", refusing)
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    env = BearingSlamEnv("Corridor")
    with pytest.raises(DependencyNotInstalled, match=r"no OpenGL context for the camera \(NoDisplay: Cannot connect "
                                                     r"to \"None\"\); pyglet was used, as DISPLAY is ':99': .*set "
                                                     r"PYOPENGL_PLATFORM=egl"):
        env.reset(seed=0)
    env.close()
    # Already on EGL: the advice is about EGL's library, not to set what is set.
    monkeypatch.setenv("PYOPENGL_PLATFORM", "egl")
    env = BearingSlamEnv("Corridor")
    with pytest.raises(DependencyNotInstalled, match=r"PYOPENGL_PLATFORM is 'egl': check that its library loads"):
        env.reset(seed=0)
    env.close()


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


def _office_moved_by(offset_m: float) -> BearingSlamEnv:
    """Office with every wall, the start and the route moved by ``(offset_m, offset_m)``."""
    from scenarios.schema import builtin_scenario, parse_scenario

    d = builtin_scenario("Office").model_dump()
    d["walls"] = [tuple(np.add(w, offset_m).tolist()) for w in d["walls"]]
    d["route"]["waypoints"] = [tuple(np.add(w, offset_m).tolist()) for w in d["route"]["waypoints"]]
    d["robot"]["start_xy_m"] = tuple(np.add(d["robot"]["start_xy_m"], offset_m).tolist())
    return BearingSlamEnv(parse_scenario(d, "Office moved"), motion_blur=False, sensor_noise=False)


def test_a_world_far_from_the_origin_renders_as_it_does_at_the_origin() -> None:
    """The schema takes coordinates out to 1e6 m, where float32 (the GPU's) keeps 6 cm:
    rendered in world coordinates, Office moved 409 600 m away showed its edges off by over
    a pixel in most sightings. The renderer works relative to a nearby origin, so the
    strips along the route are the ones at the origin, to a few boundary pixels."""
    near, far = BearingSlamEnv("Office", motion_blur=False, sensor_noise=False), _office_moved_by(400 * 1024.0)
    (obs_a, info_a), (obs_b, _) = near.reset(seed=0), far.reset(seed=0)
    ctrl = RouteController(near.scenario)  # one controller: the two poses agree to ~1e-9 m
    differ = []
    for _ in range(120):
        differ.append(np.mean(obs_a["strip"] != obs_b["strip"]))
        action = ctrl.action(info_a["pose"])
        obs_a, _, _, _, info_a = near.step(action)
        obs_b, _, _, _, _ = far.step(action)
    near.close()
    far.close()
    assert max(differ) < 0.01, f"up to {max(differ):.1%} of a strip's pixels differ"
