"""The camera model, wrap_angle, the blur kernel and the visibility oracle: the conventions
of ``envs.camera``, ``envs.blur`` and ``envs.visibility`` pinned down with hand values
(no rendering), the oracle's far plane a depth up to the image borders."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from envs import BearingSlamEnv
from envs.blur import add_sensor_noise, blur_length_px, box_kernel, motion_blur, to_uint8
from envs.camera import CameraModel, finite_pose, holds_boolean, is_real_number, wrap_angle
from envs.textures import PANEL_EDGE, build_textures
from envs.visibility import VisibilityOracle
from envs.world import World
from scenarios.schema import parse_scenario


def test_wrap_angle_keeps_plus_pi_and_maps_into_the_half_open_interval() -> None:
    angles = np.array([np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 0.5, -0.5, 2 * np.pi + 0.5, -2 * np.pi - 0.5, 7.0])
    got = wrap_angle(angles)
    assert got.dtype == np.float64 and got.shape == angles.shape
    assert got[0] == np.pi and got[1] == np.pi and got[2] == np.pi and got[3] == np.pi  # (-pi, pi]: +pi kept
    assert np.allclose(got[4:], [0.5, -0.5, 0.5, -0.5, 7.0 - 2 * np.pi])
    assert np.all((got > -np.pi) & (got <= np.pi))
    assert wrap_angle(-np.pi + 1e-12) == pytest.approx(-np.pi + 1e-12)  # just inside stays


def test_is_real_number_accepts_numbers_only() -> None:
    for value in (0, 1.5, -3, np.int64(2), np.float32(0.5), float("nan"), float("inf"), int(sys.float_info.max)):
        assert is_real_number(value), value
    for value in (True, np.bool_(True), "1", None, 1j, [1.0], 10**400, -(10**400)):
        assert not is_real_number(value), value


def test_focal_length_principal_point_and_vertical_fov() -> None:
    cam = CameraModel(width_px=200, height_px=100, hfov_rad=np.pi / 2)
    assert cam.focal_px == pytest.approx(100.0)  # (W / 2) / tan(45 deg)
    assert cam.cx_px == 100.0
    assert cam.vfov_rad == pytest.approx(2.0 * np.arctan(0.5))  # tan(vfov / 2) = tan(hfov / 2) * H / W
    default = CameraModel()
    assert default.focal_px == pytest.approx(160.0 / np.tan(np.deg2rad(30.0)))
    assert default.vfov_rad == pytest.approx(2.0 * np.arctan(np.tan(np.deg2rad(30.0)) * 32 / 320))


def test_bearings_and_columns_follow_the_module_convention() -> None:
    """u = cx - f tan(bearing): straight ahead is the centre, left (positive) is a small column."""
    cam = CameraModel(width_px=200, height_px=10, hfov_rad=np.pi / 2)  # f = 100, cx = 100
    bearings = np.array([0.0, np.pi / 4, -np.pi / 4, 0.3, -1.2])
    cols = cam.bearing_to_column(bearings)
    assert np.allclose(cols, [100.0, 0.0, 200.0, 100.0 - 100.0 * np.tan(0.3), 100.0 + 100.0 * np.tan(1.2)])
    assert np.allclose(cam.column_to_bearing(cols), bearings)
    assert cam.column_to_bearing(0.0) == pytest.approx(np.pi / 4)  # the left border is +hfov / 2
    assert cam.column_to_bearing(np.array([[150.0]])).shape == (1, 1)
    # At or beyond +-pi/2 there is no image: NaN, also exactly at pi/2.
    behind = cam.bearing_to_column(np.array([np.pi / 2, -np.pi / 2, 2.0, -3.0, np.pi]))
    assert np.all(np.isnan(behind))
    assert np.isfinite(cam.bearing_to_column(np.pi / 2 - 1e-6))


def test_bearing_sigma_is_the_first_order_propagation() -> None:
    cam = CameraModel(width_px=200, height_px=10, hfov_rad=np.pi / 2)
    cols = np.array([100.0, 30.0, 170.0, 0.0])
    eps = 1e-5
    slope = np.abs(cam.column_to_bearing(cols + eps) - cam.column_to_bearing(cols - eps)) / (2 * eps)
    assert np.allclose(cam.bearing_sigma(cols, 0.5), 0.5 * slope, rtol=1e-6)
    assert cam.bearing_sigma(100.0, 2.0) == pytest.approx(2.0 / 100.0)  # f / (f^2 + 0) per pixel
    assert cam.bearing_sigma(0.0, 1.0) == pytest.approx(100.0 / (100.0**2 + 100.0**2))
    assert np.allclose(cam.bearing_sigma(cols, np.array([1.0, 2.0, 3.0, 4.0])), slope * [1.0, 2.0, 3.0, 4.0], rtol=1e-6)


def test_sees_and_in_view_include_their_borders() -> None:
    cam = CameraModel(width_px=200, height_px=10, hfov_rad=np.pi / 2, max_range_m=5.0)
    half = 0.5 * cam.hfov_rad
    b = np.array([0.0, half, -half, half + 1e-9, -half - 1e-9, 0.0, 0.0])
    r2 = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 25.0, 25.0 + 1e-9])
    assert cam.sees(b, r2).tolist() == [True, True, True, False, False, True, False]
    assert cam.in_view(np.array([0.0, np.pi / 4, -np.pi / 4, 0.8, -0.8, 2.0])).tolist() == [True, True, True, False, False, False]
    # A margin of 10 px: columns 10 .. 190 are in (bearings within atan(0.9) of the axis).
    edge = np.arctan(0.9)
    assert cam.in_view(np.array([edge - 1e-6, -edge + 1e-6, edge + 1e-6, -edge - 1e-6, 0.0]), margin_px=10.0).tolist() == [
        True, True, False, False, True]
    # The centre column is 100 px from either border: in at that margin, out beyond it.
    assert cam.in_view(0.0, margin_px=100.0) and not cam.in_view(0.0, margin_px=100.5)


@pytest.mark.parametrize(
    ("field", "good", "bad"),
    [
        ("width_px", 8, 7),
        ("height_px", 1, 0),
        ("width_px", 9.0, 8.5),  # an integral float is an integer; 8.5 is not
        ("hfov_rad", np.pi - 1e-9, np.pi),
        ("hfov_rad", 1e-9, 0.0),
        ("mount_height_m", 1e-9, 0.0),
        ("max_range_m", 1e-9, 0.0),
        ("max_range_m", 5.0, -1.0),
        ("max_range_m", 5.0, float("inf")),  # the bounds are finite numbers
        ("mount_height_m", 1.0, np.inf),
        ("width_px", 8, float("inf")),
        ("height_px", 1, float("nan")),
    ],
)
def test_camera_model_bounds_are_where_the_docstring_puts_them(field: str, good: object, bad: object) -> None:
    assert getattr(CameraModel(**{field: good}), field) == good
    with pytest.raises(ValueError, match=rf"camera {field} must"):
        CameraModel(**{field: bad})


def test_camera_model_checks_a_python_int_beyond_int64_as_a_number() -> None:
    # numpy's isfinite raises TypeError on 10**20; the check must read it as the number it is.
    assert CameraModel(max_range_m=10**20).max_range_m == 10**20
    with pytest.raises(ValueError, match="camera hfov_rad must"):
        CameraModel(hfov_rad=10**20)


def test_blur_length_is_turn_rate_times_exposure_times_focal_length() -> None:
    assert blur_length_px(1.5, 0.01, 200.0) == pytest.approx(3.0)
    assert blur_length_px(-1.5, 0.01, 200.0) == pytest.approx(3.0)  # either turn direction
    assert blur_length_px(0.0, 0.01, 200.0) == 0.0


def test_box_kernel_weights_fractional_ends() -> None:
    """A 2.5 px box over taps -1, 0, 1 (each one pixel): 0.75, 1, 0.75, normalised; 4 px:
    taps -2..2 weigh 0.5, 1, 1, 1, 0.5."""
    assert np.allclose(box_kernel(2.5), np.array([0.75, 1.0, 0.75]) / 2.5)
    assert np.allclose(box_kernel(4.0), np.array([0.5, 1.0, 1.0, 1.0, 0.5]) / 4.0)
    assert box_kernel(0.3).tolist() == [1.0] and box_kernel(1.0).tolist() == [1.0]
    # Just past 3 px the box reaches into two more taps, with the sliver it covers there.
    assert np.allclose(box_kernel(3.005), np.array([0.0025, 1.0, 1.0, 1.0, 0.0025]) / 3.005)


def test_motion_blur_averages_rows_with_replicated_borders() -> None:
    strip = np.zeros((2, 9), dtype=np.float32)
    strip[0, 4] = 90.0
    strip[1, :] = np.arange(9, dtype=np.float32) * 10.0
    out = motion_blur(strip, 3.0)
    assert out.dtype == np.float32 and out.shape == strip.shape
    assert np.allclose(out[0], [0, 0, 0, 30, 30, 30, 0, 0, 0])  # rows only: no spill into row 1
    assert np.allclose(out[1, 1:-1], strip[1, 1:-1]) and np.isclose(out[1, 0], 10.0 / 3.0) and np.isclose(out[1, -1], 230.0 / 3.0)
    for source in (strip, strip.astype(np.float64)):  # no blur: a float32 copy, never the input itself
        short = motion_blur(source, 0.9)
        assert short.dtype == np.float32 and np.array_equal(short, strip)
        short[0, 0] = -1.0
        assert source[0, 0] == 0.0


def test_sensor_noise_and_rounding() -> None:
    strip = np.full((4, 8), 100.0)
    rng = np.random.default_rng(0)
    for source in (strip, strip.astype(np.float32)):  # no noise: a float32 copy, never the input itself
        same = add_sensor_noise(source, 0.0, rng)
        assert same.dtype == np.float32 and np.array_equal(same, strip)
        same[0, 0] = -1.0
        assert source[0, 0] == 100.0
    # ... and no draw: a noise-free scenario's generator stream (its odometry noise) is unchanged.
    assert rng.bit_generator.state == np.random.default_rng(0).bit_generator.state
    noisy = add_sensor_noise(np.full((200, 200), 100.0), 3.0, np.random.default_rng(0))
    assert noisy.dtype == np.float32
    assert abs(noisy.std() - 3.0) < 0.1 and abs(noisy.mean() - 100.0) < 0.1
    expected = 100.0 + np.random.default_rng(0).normal(0.0, 3.0, size=(200, 200))
    assert np.allclose(noisy, expected.astype(np.float32))
    faint = add_sensor_noise(np.full((200, 200), 100.0), 0.5, np.random.default_rng(1))  # below one gray level too
    assert abs(faint.std() - 0.5) < 0.02
    assert to_uint8(np.array([-3.0, 0.4, 0.6, 127.5, 254.6, 300.0])).tolist() == [0, 0, 1, 128, 255, 255]
    assert to_uint8(np.array([1.0])).dtype == np.uint8


# --- visibility (envs.visibility): what the ground truth reports -----------------------


def _sight_clearance(p: np.ndarray, q: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """Distances ``(W,)`` between the sight line ``p -> q`` and each wall (0 where they cross)."""

    def point_seg(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        ab = b - a
        t = np.clip(np.einsum("...k,...k->...", x - a, ab) / np.einsum("...k,...k->...", ab, ab), 0.0, 1.0)
        return np.linalg.norm(a + t[..., None] * ab - x, axis=-1)

    a, b = walls[:, :2], walls[:, 2:]

    def cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    crossing = (cross(q - p, a - p) * cross(q - p, b - p) < 0) & (cross(b - a, p - a) * cross(b - a, q - a) < 0)
    d = np.minimum.reduce([point_seg(p, a, b), point_seg(q, a, b), point_seg(a, p, q), point_seg(b, p, q)])
    return np.where(crossing, 0.0, d)


@pytest.mark.parametrize("name", ["Office", "SymmetricRoom"])
def test_visible_landmarks_are_those_in_view_in_range_and_unoccluded(name: str) -> None:
    """Against a brute-force check from 40 random free poses: every landmark in the field of
    view (its column in [0, W]), at depth <= max range (less the far-plane tolerance) whose
    sight line clears every other wall by more than the walls' 1 cm skin is reported, with
    its true bearing, column and range; none whose sight line crosses another wall, or
    that is out of view or range, is."""
    from envs.textures import build_textures
    from envs.visibility import FAR_PLANE_EPS_M, VisibilityOracle
    from envs.world import World
    from scenarios.schema import builtin_scenario
    from scenarios.wall_geometry import WALL_RADIUS_M, point_segment_distance

    s = builtin_scenario(name)
    cam, walls = s.camera_model, s.walls_array
    tex = build_textures(s)
    oracle = VisibilityOracle(cam, tex, walls, s.texture.background_gray)
    lo, hi = walls.reshape(-1, 2).min(axis=0), walls.reshape(-1, 2).max(axis=0)
    rng = np.random.default_rng(11)
    checked = seen = hidden = 0
    while checked < 40:
        pose = np.array([*rng.uniform(lo, hi), rng.uniform(-np.pi, np.pi)])
        if point_segment_distance(pose[:2], walls).min() < 0.2:
            continue
        checked += 1
        vis = oracle.visible(World(s, pose).space, pose)
        rel = tex.landmark_positions - pose[:2]
        bearing = wrap_angle(np.arctan2(rel[:, 1], rel[:, 0]) - pose[2])
        rng_m = np.hypot(rel[:, 0], rel[:, 1])
        col = cam.bearing_to_column(bearing)
        ids = set(vis.ids.tolist())
        assert np.all(np.diff(vis.ids) > 0)
        assert np.allclose(vis.bearings_rad, bearing[vis.ids]) and np.allclose(vis.ranges_m, rng_m[vis.ids])
        assert np.allclose(vis.columns_px, col[vis.ids])
        for i, p in enumerate(tex.landmark_positions):
            own = point_segment_distance(p, walls) < 1e-6
            clearance = _sight_clearance(pose[:2], p, walls[~own]).min()
            in_view = 0.0 <= col[i] <= cam.width_px if np.isfinite(col[i]) else False
            in_range = rng_m[i] * np.cos(bearing[i]) <= cam.max_range_m - FAR_PLANE_EPS_M
            if in_view and in_range and clearance > WALL_RADIUS_M + 1e-6:
                assert i in ids, (pose, i)
                seen += 1
            elif not (in_view and in_range) or clearance == 0.0:
                assert i not in ids, (pose, i)
                hidden += in_view and in_range
    assert seen > 200 and hidden > 50  # the check saw both sides


def test_contrast_and_polarity_are_the_panels_either_side_of_the_edge() -> None:
    """Each visible landmark's contrast is |right - left| of the rendered panel grays 1.5 px
    either side of its column, and its polarity the sign (+1 brighter to the right), up to
    the grain (isolated edges only: no other landmark within 4 px)."""
    env = BearingSlamEnv("Office", motion_blur=False, sensor_noise=False)
    grain = env.scenario.texture.grain_amplitude
    checked = signed = 0
    # Poses down the corridor, into the rooms, and 0.5-0.8 m from a wall (probe rays under 1 m).
    for pose in ([1.0, 4.0, 0.0], [6.0, 4.0, -np.pi / 2], [9.0, 7.0, 2.5], [3.0, 6.5, -1.0], [10.5, 2.0, 1.8],
                 [1.5, 4.5, np.pi / 2], [5.2, 4.2, -np.pi / 2], [11.2, 1.0, 0.3]):
        obs, info = env.reset(seed=0, options={"start_pose": pose})
        row = obs["strip"][env.camera.height_px // 2].astype(np.float64)
        assert np.all(info["visible_contrast"] >= 0.0)
        cols = info["visible_columns_px"]
        for c, k, pol in zip(cols, info["visible_contrast"], info["visible_polarity"]):
            left, right = int(np.floor(c - 1.5)), int(np.floor(c + 1.5))
            if left < 0 or right >= row.size or np.sort(np.abs(cols - c))[1:2].min(initial=99.0) <= 4.0:
                continue  # at the border, or another edge within 4 px
            step = row[right] - row[left]
            checked += 1
            assert abs(abs(step) - k) <= 2 * grain + 1.0, (pose, c)
            if k >= env.scenario.texture.min_contrast:
                assert pol == np.sign(step), (pose, c)
                signed += 1
            assert (pol == 0) == (k == 0.0)
    assert checked > 15 and signed > 10
    env.close()


def test_the_far_plane_tolerance_counts_a_landmark_at_the_range_as_out_of_it() -> None:
    """The corners (6, 0) and (6, 4) of a 6 x 4 m room lie at depth 5 m from (1, 2) facing
    +x: out of range at max_range_m = 5 (and up to FAR_PLANE_EPS_M beyond), in range past that."""
    from envs.textures import build_textures
    from envs.visibility import FAR_PLANE_EPS_M, VisibilityOracle
    from envs.world import World
    from scenarios.schema import parse_scenario

    room = {
        "name": "Room", "dt_s": 0.1, "max_episode_steps": 10,
        "walls": [[0.0, 0.0, 6.0, 0.0], [6.0, 0.0, 6.0, 4.0], [6.0, 4.0, 0.0, 4.0], [0.0, 4.0, 0.0, 0.0]],
        "robot": {"start_xy_m": [1.0, 2.0]}, "route": {"waypoints": [[2.0, 2.0]]},
    }
    pose = np.array([1.0, 2.0, 0.0])
    for max_range_m, visible in ((5.0, False), (5.0 + 0.5 * FAR_PLANE_EPS_M, False), (5.0 + 2 * FAR_PLANE_EPS_M, True)):
        s = parse_scenario({**room, "camera": {"max_range_m": max_range_m}})
        tex = build_textures(s)
        vis = VisibilityOracle(s.camera_model, tex, s.walls_array, 0.0).visible(World(s, pose).space, pose)
        far = [i for i in vis.ids if np.allclose(np.abs(tex.landmark_positions[i] - [6.0, 2.0]), [0.0, 2.0])]
        assert len(far) == (2 if visible else 0), max_range_m


@pytest.mark.parametrize("texture_seed", [0, 1, 2])
def test_contrast_at_the_image_border_reads_walls_up_to_the_far_plane_depth(texture_seed: int) -> None:
    # A 10 m deep room seen from 9.5 m before its far wall: that wall is drawn (depth 9.5 m
    # <= max_range_m = 10) across the whole image, also at the borders, where it is 10.1-
    # 10.9 m away along the ray (bearings 20-29 degrees). Its panel edges there are visible
    # and their contrast is the panel step either side (>= min_contrast), read by probe
    # rays that reach max_range_m / cos(bearing); rays cut at max_range_m would see the
    # background on both sides, contrast 0. Texture seeds 0-2: 3-5 such edges.
    s = parse_scenario({
        "name": "Deep", "dt_s": 0.1, "max_episode_steps": 10,
        "walls": [[-1.0, -8.0, 10.0, -8.0], [10.0, -8.0, 10.0, 8.0], [10.0, 8.0, -1.0, 8.0], [-1.0, 8.0, -1.0, -8.0]],
        "robot": {"start_xy_m": [0.5, 0.0]}, "route": {"waypoints": [[2.0, 0.0]]},
        "texture": {"seed": texture_seed},
    }, "deep")  # fmt: skip
    assert s.camera_model.max_range_m == 10.0
    tex = build_textures(s)
    pose = np.array([0.5, 0.0, 0.0])
    vis = VisibilityOracle(s.camera_model, tex, s.walls_array, s.texture.background_gray).visible(World(s, pose).space, pose)
    rel = tex.landmark_positions - pose[:2]
    bearing = np.abs(wrap_angle(np.arctan2(rel[:, 1], rel[:, 0])))
    far_edges = np.flatnonzero((tex.landmark_kinds == PANEL_EDGE) & np.isclose(tex.landmark_positions[:, 0], 10.0)
                               & (bearing > np.deg2rad(20.0)) & (bearing < np.deg2rad(29.0)))  # fmt: skip
    assert far_edges.size >= 2  # panels are at most 1.4 m wide: some on either side
    row = {int(i): k for k, i in enumerate(vis.ids)}
    for i in far_edges:
        assert int(i) in row, i
        assert vis.ranges_m[row[int(i)]] > s.camera_model.max_range_m
        assert vis.contrast[row[int(i)]] >= s.texture.min_contrast, (texture_seed, i)
        assert vis.polarity[row[int(i)]] != 0


def test_finite_pose_takes_three_real_numbers_and_nothing_else() -> None:
    np.testing.assert_array_equal(finite_pose([1, 2.5, -3]), [1.0, 2.5, -3.0])
    assert finite_pose(np.array([1, 2, 3], np.int8)).dtype == np.float64
    for bad in (["1", "2", "3"], [True, False, True], np.array([1, 2, 3], dtype=object), [1, 2], [[1, 2, 3]],
                [1, 2, np.nan], [1, np.inf, 0], [[1, 2], [3]], None, "abc", [1, 2, 10**400]):
        assert finite_pose(bad) is None, bad


def test_finite_pose_refuses_a_boolean_among_numbers() -> None:
    """numpy casts ``[True, 1, 0]`` to int64 ``[1, 1, 0]``: a boolean mixed in with numbers
    is refused as an all-boolean pose is, not read as 1 or 0."""
    for bad in ([True, 1.5, 0.0], (1.5, 1.5, np.True_), [1.0, np.array(False), 0.0], [1.5, False, 0]):
        assert finite_pose(bad) is None, bad
    for good in ([1, 2.5, -3], (np.int64(1), 2.5, np.float32(-3)), [1.0, np.array(2.0), 3.0]):
        np.testing.assert_array_equal(finite_pose(good), [1.0, 2.5, -3.0] if good[1] == 2.5 else [1.0, 2.0, 3.0])


def test_holds_boolean_sees_a_boolean_alone_in_an_array_or_among_numbers() -> None:
    for value in (True, np.False_, np.array(True), np.array([True, False]), [0.0, True], (1, np.True_, 2.0)):
        assert holds_boolean(value), value
    for value in (0, 1.0, np.array([1.0, 0.0]), np.array(1), [1, 0.0], (np.int64(1), 2.5), "True", None):
        assert not holds_boolean(value), value
