"""The GTSAM batch smoother on scripted bearing-only worlds, and the odometry its
reweighting passes read back (solved increments, covariance floor)."""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest

from envs.camera import CameraModel, wrap_angle
from filter.smoother import (
    BearingObservations,
    SmootherConfig,
    SmootherUnavailable,
    dead_reckon,
    smooth,
    triangulate,
)
from tests.optional_extras import needs_gtsam


DT_S = 0.1
SIGMA_RAD = 0.005


def scripted_episode(seed: int, *, noisy: bool, steps: int = 300):
    """16 landmarks on a 4 m circle, the robot on a 2.5 m circle inside (0.5 m/s,
    0.2 rad/s). Odometry noise 5 % + const, bearings 0.005 rad, when ``noisy``."""
    rng = np.random.default_rng(seed)
    cam = CameraModel()
    ang = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
    landmarks = np.stack([4.0 * np.cos(ang), 4.0 * np.sin(ang) + 2.5], axis=1)
    pose = np.zeros(3)
    truth, odometry = [pose.copy()], []
    index, ids, bearings = [], [], []
    v, om = 0.5, 0.2
    for t in range(1, steps + 1):
        h = pose[2] + om * DT_S
        pose = np.array([pose[0] + v * DT_S * np.cos(h), pose[1] + v * DT_S * np.sin(h), float(wrap_angle(h))])
        truth.append(pose.copy())
        noise = rng.normal(size=2) * [0.05 * v + 0.01, 0.05 * om + 0.02] if noisy else np.zeros(2)
        odometry.append([v + noise[0], om + noise[1]])
        d = landmarks - pose[:2]
        b = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - pose[2])
        seen = np.flatnonzero(cam.in_view(b) & (np.hypot(d[:, 0], d[:, 1]) < cam.max_range_m))
        index += [t] * seen.size
        ids += seen.tolist()
        bearings += (wrap_angle(b[seen] + (rng.normal(size=seen.size) * SIGMA_RAD if noisy else 0.0))).tolist()
    obs = BearingObservations(
        pose_index=np.array(index),
        landmark_id=np.array(ids),
        bearing_rad=np.array(bearings),
        sigma_rad=np.full(len(bearings), SIGMA_RAD),
    )
    return landmarks, np.array(truth), np.array(odometry), obs


def position_rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((a[:, :2] - b[:, :2]) ** 2, axis=1))))


@needs_gtsam
def test_noise_free_episode_is_recovered_exactly() -> None:
    landmarks, truth, odometry, obs = scripted_episode(0, noisy=False)
    res = smooth(odometry, DT_S, obs)
    assert res.converged, res.message
    assert np.max(np.abs(res.trajectory[:, :2] - truth[:, :2])) < 1e-6
    assert np.max(np.abs(wrap_angle(res.trajectory[:, 2] - truth[:, 2]))) < 1e-6
    np.testing.assert_allclose(res.landmark_positions, landmarks[res.landmark_ids], atol=1e-6)
    assert res.excluded_ids.size == 0 and res.final_error < 1e-9


@needs_gtsam
@pytest.mark.parametrize("optimizer", ["lm", "dogleg"])
@pytest.mark.parametrize("seed", [1, 2])
def test_noisy_episode_beats_dead_reckoning(seed: int, optimizer: str) -> None:
    # Measured: smoother position RMSE 0.02-0.04 m against dead reckoning 0.18-0.21 m.
    landmarks, truth, odometry, obs = scripted_episode(seed, noisy=True)
    res = smooth(odometry, DT_S, obs, SmootherConfig(optimizer=optimizer))
    assert res.converged, res.message
    dr = position_rmse(dead_reckon(odometry, DT_S), truth)
    sm = position_rmse(res.trajectory, truth)
    assert sm < 0.5 * dr
    lm_err = np.hypot(*(res.landmark_positions - landmarks[res.landmark_ids]).T)
    assert np.sqrt(np.mean(lm_err**2)) < 0.3
    assert res.pose_covs is not None and res.pose_covs.shape == (truth.shape[0], 3, 3)
    assert res.landmark_covs is not None and res.landmark_covs.shape == (res.landmark_ids.size, 2, 2)
    assert np.all(np.linalg.eigvalsh(res.pose_covs[1:]) > 0)
    # The smoother's pose NEES is near its 3 dof: its covariances are honest.
    e = np.concatenate([res.trajectory[:, :2] - truth[:, :2], wrap_angle(res.trajectory[:, 2:] - truth[:, 2:])], axis=1)
    nees = np.einsum("ti,tij,tj->t", e[1:], np.linalg.inv(res.pose_covs[1:]), e[1:])
    assert 0.5 < nees.mean() < 10.0


@needs_gtsam
def test_landmarks_without_parallax_or_enough_bearings_are_left_out() -> None:
    landmarks, truth, odometry, obs = scripted_episode(1, noisy=True, steps=120)
    # Landmark 99: seen once. Landmark 98: three bearings from one pose (no parallax).
    extra = BearingObservations(
        pose_index=np.concatenate([obs.pose_index, [5, 7, 7, 7]]),
        landmark_id=np.concatenate([obs.landmark_id, [99, 98, 98, 98]]),
        bearing_rad=np.concatenate([obs.bearing_rad, [0.1, 0.2, 0.2, 0.2]]),
        sigma_rad=np.concatenate([obs.sigma_rad, np.full(4, SIGMA_RAD)]),
    )
    res = smooth(odometry, DT_S, extra)
    assert res.converged, res.message
    assert {98, 99} <= set(res.excluded_ids.tolist())
    assert not ({98, 99} & set(res.landmark_ids.tolist()))


@needs_gtsam
def test_iteration_cap_is_not_convergence() -> None:
    _, _, odometry, obs = scripted_episode(2, noisy=True, steps=120)
    res = smooth(odometry, DT_S, obs, SmootherConfig(max_iterations=1, marginals=False))
    assert not res.converged and "iteration cap" in res.message


def test_triangulate_meets_rays() -> None:
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.5], [2.0, 0.0, 1.0]])
    target = np.array([1.5, 3.0])
    bearing = np.arctan2(target[1] - poses[:, 1], target[0] - poses[:, 0]) - poses[:, 2]
    point, parallax, ahead = triangulate(poses, bearing)
    np.testing.assert_allclose(point, target, atol=1e-12)
    assert ahead and parallax > 0.3


def test_bad_input_is_rejected() -> None:
    _, _, odometry, obs = scripted_episode(0, noisy=False, steps=20)
    with pytest.raises(ValueError, match="odometry"):
        smooth(odometry[:, :1], DT_S, obs)
    with pytest.raises(ValueError, match="pose_index"):
        smooth(odometry[:5], DT_S, obs)
    with pytest.raises(ValueError, match="sigma_rad"):
        BearingObservations(np.array([1]), np.array([0]), np.array([0.1]), np.array([0.0]))
    for bad_id in (-1, 2**56, 2**63 - 1):  # GTSAM's own "Symbol index is too large" at 2**56
        with pytest.raises(ValueError, match=r"landmark_id must lie in \[0, 72057594037927935\]"):
            BearingObservations(np.array([1]), np.array([bad_id]), np.array([0.1]), np.array([0.01]))
    with pytest.raises(ValueError, match="optimizer"):
        SmootherConfig(optimizer="gauss-newton")


@pytest.mark.parametrize(
    "field, value, match",
    [
        # Each used to pass, or fail deep inside numpy or GTSAM naming no field.
        ("speed_noise_frac", "0.1", "speed_noise_frac must be float"),  # TypeError from np.isfinite
        ("speed_noise_frac", True, "speed_noise_frac must be float"),  # accepted as 1.0
        ("min_parallax_rad", "0", "min_parallax_rad must be float"),  # TypeError from <=
        ("min_bearings", float("nan"), "min_bearings must be int"),  # "cannot convert float NaN to integer"
        ("max_iterations", float("inf"), "max_iterations must be int"),  # OverflowError
        ("max_iterations", 2**40, r"max_iterations must be an integer in \[1, 2147483647\]"),  # TypeError in smooth
        ("marginals", "no", "marginals must be bool"),  # a non-empty string is true
        ("relative_error_tol", float("nan"), "relative_error_tol must be a number, not NaN"),  # never stops
        ("relative_error_tol", -1.0, "relative_error_tol must be finite and >= 0"),  # never stops
        ("absolute_error_tol", float("inf"), "absolute_error_tol must be finite and >= 0"),  # "converged" at once
        # As FastSlam2Config's and FilterConfig's: 1e200 m/s gave inf and NaN odometry covariances.
        ("speed_noise_mps", 1e200, r"speed_noise_mps must lie in \[0, 1e\+06\]"),
        ("turn_noise_frac", 1e7, r"turn_noise_frac must lie in \[0, 1e\+06\]"),
        ("reweight_passes", 11, r"reweight_passes must be an integer in \[0, 10\]"),
        ("reweight_passes", -1, r"reweight_passes must be an integer in \[0, 10\]"),
        ("reweight_passes", 1.0, "reweight_passes must be int"),
    ],
)
def test_bad_config_is_rejected_naming_the_field(field: str, value: object, match: str) -> None:
    with pytest.raises(ValueError, match=f"SmootherConfig.{match}"):
        SmootherConfig(**{field: value})


@needs_gtsam
def test_odometry_noise_and_pose_covariances_are_in_the_right_frames() -> None:
    """Turn 90 degrees in place, then drive 9 m along the new heading (world +y) with speed
    noise only. The increment's error is measured in its end pose's frame, so a quarter
    turn in one step must not swap the speed and lateral variances; and the final pose's
    covariance, in the start frame, must lie along world y (Monte Carlo of eq. 2:
    var x ~ 0, var y = 9 x 0.1^2 = 0.09 m^2, plus the odometry floor)."""
    import gtsam

    from filter.smoother import _odometry_covariances, odometry_increments

    cfg = SmootherConfig(speed_noise_frac=0.0, speed_noise_mps=0.1, turn_noise_frac=0.0, turn_noise_radps=1e-4)
    quarter = np.array([[1.0, np.pi / 2]])
    cov = _odometry_covariances(quarter, 1.0, cfg)[0]
    inc = gtsam.Pose2(*odometry_increments(quarter, 1.0)[0])
    rng = np.random.default_rng(0)
    samples = []
    for v, w in zip(1.0 + 0.1 * rng.standard_normal(4000), np.pi / 2 + 1e-4 * rng.standard_normal(4000)):
        samples.append(gtsam.Pose2.Logmap(inc.between(gtsam.Pose2(v * np.cos(w), v * np.sin(w), w))))
    np.testing.assert_allclose(np.diag(cov)[:2], np.diag(np.cov(np.array(samples).T))[:2], rtol=0.1, atol=2e-4)

    odometry = np.array([[0.0, np.pi / 2]] + [[1.0, 0.0]] * 9)
    none = BearingObservations(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0))
    res = smooth(odometry, 1.0, none, cfg)
    assert res.converged, res.message
    final = res.pose_covs[-1]
    assert final[0, 0] < 0.01 and final[1, 1] == pytest.approx(0.09, rel=0.2)


def _ring_circle_episode(seed: int) -> tuple[np.ndarray, float, BearingObservations]:
    """``(odometry (T, 2), dt_s, observations)`` of 80 steps on a circle among 8 ring
    landmarks with noisy odometry (std 0.3), the true associations: an episode on which
    the optimizers can be driven to fail."""
    from tests.filter_sim import circle_run, ring_landmarks

    frames = list(circle_run(ring_landmarks(8), 80, seed=seed, odo_sigma=0.3))
    pose_index, landmark_id, bearing, sigma = [], [], [], []
    for t, f in enumerate(frames):
        pose_index += [t + 1] * len(f.visible)
        landmark_id += [int(j) for j in f.visible]
        bearing += list(f.detections.bearing_rad)
        sigma += list(f.detections.sigma_rad)
    obs = BearingObservations(np.array(pose_index), np.array(landmark_id), np.array(bearing), np.array(sigma))
    return np.array([f.odometry for f in frames]), frames[0].dt_s, obs


@needs_gtsam
def test_levenberg_marquardt_giving_up_is_not_converged() -> None:
    """LM returns normally when its damping passes the upper bound; with the bound set
    low it gives up after 4 iterations far from the minimum (error 108 against 22 at the
    iteration cap; measured on this episode), and that is no convergence."""
    odometry, dt_s, obs = _ring_circle_episode(seed=3)
    cfg = SmootherConfig(speed_noise_frac=0.0, speed_noise_mps=0.3, turn_noise_frac=0.0, turn_noise_radps=0.3,
                         lambda_upper_bound=0.005)
    res = smooth(odometry, dt_s, obs, cfg)
    assert not res.converged and res.message.startswith("Levenberg-Marquardt gave up")
    with pytest.raises(ValueError, match="pose_index must be integers"):
        BearingObservations(np.array([1.7]), np.array([0]), np.array([0.1]), np.array([0.01]))


def test_dead_reckoning_composes_eq2_from_the_start_pose() -> None:
    rng = np.random.default_rng(31)
    odometry = np.stack([rng.uniform(-0.5, 1.0, 30), rng.uniform(-1.0, 1.0, 30)], axis=1)
    start = np.array([1.0, -2.0, 3.0])
    pose, expected = start.copy(), [start.copy()]
    for v, om in odometry:
        h = pose[2] + om * DT_S  # the translation follows the new heading
        pose = np.array([pose[0] + v * DT_S * np.cos(h), pose[1] + v * DT_S * np.sin(h), h])
        expected.append(pose.copy())
    expected = np.array(expected)
    dr = dead_reckon(odometry, DT_S, start)
    np.testing.assert_allclose(dr[:, :2], expected[:, :2], atol=1e-12)
    np.testing.assert_allclose(dr[:, 2], wrap_angle(expected[:, 2]), atol=1e-12)
    np.testing.assert_allclose(dead_reckon(odometry, DT_S)[1], [odometry[0, 0] * DT_S * np.cos(odometry[0, 1] * DT_S),
                               odometry[0, 0] * DT_S * np.sin(odometry[0, 1] * DT_S), odometry[0, 1] * DT_S])


def test_triangulate_parallax_across_pi_rays_behind_and_parallel_rays() -> None:
    # Two rays whose world directions straddle +-pi (pi - 0.05 and -pi + 0.05): 0.1 rad.
    target = np.array([-5.0, 0.0])
    poses = np.array([[0.0, -0.25, 0.0], [0.0, 0.25, 0.0]])
    bearing = np.arctan2(target[1] - poses[:, 1], target[0] - poses[:, 0])
    point, parallax, ahead = triangulate(poses, bearing)
    np.testing.assert_allclose(point, target, atol=1e-9)
    assert ahead and parallax == pytest.approx(2 * np.arctan2(0.25, 5.0), rel=1e-9)
    # A third ray through the same point but pointing away from it: not ahead of every ray.
    poses3 = np.concatenate([poses, [[-2.0, 3.0, 0.0]]])
    away = np.arctan2(poses3[2, 1] - target[1], poses3[2, 0] - target[0])
    point, _, ahead = triangulate(poses3, np.append(bearing, away))
    np.testing.assert_allclose(point, target, atol=1e-9)
    assert not ahead
    # Parallel rays do not meet.
    point, parallax, ahead = triangulate(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), np.array([0.5, 0.5]))
    assert np.all(np.isnan(point)) and parallax == pytest.approx(0.0, abs=1e-12) and not ahead


def test_initial_point_comes_from_the_sighting_with_the_widest_parallax() -> None:
    # Poses along x (0.5 m apart). Sighting A (poses 0-4) sees the landmark at (2, 3) with
    # ~34 degrees of parallax; sighting B (poses 20-22) has rays drifted to (3, 3), ~5
    # degrees. The initial point is A's intersection, not B's nor a blend of all rays.
    from filter.smoother import _initial_point

    dr = np.zeros((31, 3))
    dr[:, 0] = 0.5 * np.arange(31)
    idx = np.array([20, 0, 21, 1, 2, 22, 3, 4])
    aim = np.where(idx >= 20, 3.0, 2.0)
    bearing = np.arctan2(3.0 - dr[idx, 1], aim - dr[idx, 0])
    point = _initial_point(dr, idx, bearing, np.deg2rad(2.0))
    np.testing.assert_allclose(point, [2.0, 3.0], atol=1e-9)


@needs_gtsam
def test_smoother_keeps_exactly_min_bearings_and_leaves_out_far_or_behind_landmarks() -> None:
    landmarks, truth, odometry, obs = scripted_episode(1, noisy=True, steps=120)

    def towards(point: np.ndarray, t: np.ndarray, flip: bool = False) -> np.ndarray:
        b = np.arctan2(point[1] - truth[t, 1], point[0] - truth[t, 0]) - truth[t, 2]
        return wrap_angle(b + (np.pi if flip else 0.0))

    # 97: exactly min_bearings = 3 bearings, wide parallax. 96: 40 m away from three
    # neighbouring poses (parallax ~0.2 degrees). 95: four rays pointing away from a point
    # 1.5 m to the side (it lies behind them; ~6 degrees of parallax).
    t97, t96, t95 = np.array([10, 30, 50]), np.array([20, 21, 22]), np.array([40, 41, 42, 43])
    p97 = landmarks[3] * 0.5 + truth[30, :2] * 0.5
    p96 = truth[21, :2] + 40.0 * np.array([np.cos(truth[21, 2]), np.sin(truth[21, 2])])
    p95 = truth[41, :2] + 1.5 * np.array([-np.sin(truth[41, 2]), np.cos(truth[41, 2])])
    rng = np.random.default_rng(32)
    extra_b = np.concatenate([towards(p97, t97), towards(p96, t96), towards(p95, t95, flip=True)])
    extra = BearingObservations(
        pose_index=np.concatenate([obs.pose_index, t97, t96, t95]),
        landmark_id=np.concatenate([obs.landmark_id, [97] * 3, [96] * 3, [95] * 4]),
        bearing_rad=np.concatenate([obs.bearing_rad, extra_b + rng.normal(size=10) * SIGMA_RAD]),
        sigma_rad=np.concatenate([obs.sigma_rad, np.full(10, SIGMA_RAD)]),
    )
    res = smooth(odometry, DT_S, extra)
    assert res.converged, res.message
    assert 97 in res.landmark_ids and {95, 96} <= set(res.excluded_ids.tolist())
    assert res.n_bearings == obs.pose_index.size + 3  # the left-out landmarks' bearings are not used
    np.testing.assert_allclose(res.landmark_positions[res.landmark_ids == 97][0], p97, atol=0.3)


@needs_gtsam
def test_flung_landmark_check_uses_the_nearest_pose_that_saw_it() -> None:
    landmarks, _, odometry, obs = scripted_episode(1, noisy=True, steps=120)
    res = smooth(odometry, DT_S, obs, SmootherConfig(marginals=False))
    assert res.converged, res.message
    near, far = [], []
    for lid, p in zip(res.landmark_ids, res.landmark_positions):
        dist = np.hypot(*(res.trajectory[obs.pose_index[obs.landmark_id == lid], :2] - p).T)
        near.append(dist.min())
        far.append(dist.max())
    limit = max(near) + 0.2
    assert max(far) > limit  # some pose that saw a landmark is farther than the limit
    assert smooth(odometry, DT_S, obs, SmootherConfig(marginals=False, max_landmark_distance_m=limit)).converged
    low = smooth(odometry, DT_S, obs, SmootherConfig(marginals=False, max_landmark_distance_m=0.5 * min(near)))
    assert not low.converged and low.message.startswith("local minimum")


@needs_gtsam
def test_pose_covariance_off_diagonal_is_rotated_into_the_start_frame() -> None:
    # Turn 45 degrees in place, drive 9 m with speed noise only: the final position's
    # uncertainty lies along (1, 1) / sqrt 2, so cov_xy = 0.09 / 2 > 0 in the start frame.
    cfg = SmootherConfig(speed_noise_frac=0.0, speed_noise_mps=0.1, turn_noise_frac=0.0, turn_noise_radps=1e-4)
    odometry = np.array([[0.0, np.pi / 4]] + [[1.0, 0.0]] * 9)
    none = BearingObservations(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0))
    res = smooth(odometry, 1.0, none, cfg)
    assert res.converged, res.message
    final = res.pose_covs[-1]
    assert final[0, 1] == pytest.approx(0.045, rel=0.2) and final[0, 0] == pytest.approx(0.045, rel=0.2)


@needs_gtsam
def test_odometry_covariance_turn_term_scales_with_dt_squared_and_speed_noise_with_abs_v() -> None:
    import gtsam

    from filter.smoother import _odometry_covariances, odometry_increments

    # dt = 0.5: a turn-rate error moves the end pose sideways by v dt^2 per rad/s.
    cfg = SmootherConfig(speed_noise_frac=0.0, speed_noise_mps=0.01, turn_noise_frac=0.0, turn_noise_radps=0.1,
                         floor_sigma_m=1e-6, floor_sigma_rad=1e-6)  # fmt: skip
    u, dt = np.array([[1.0, 0.4]]), 0.5
    cov = _odometry_covariances(u, dt, cfg)[0]
    inc = gtsam.Pose2(*odometry_increments(u, dt)[0])
    rng = np.random.default_rng(33)
    samples = []
    for v, w in zip(1.0 + 0.01 * rng.standard_normal(4000), 0.4 + 0.1 * rng.standard_normal(4000)):
        samples.append(gtsam.Pose2.Logmap(inc.between(gtsam.Pose2(*odometry_increments(np.array([[v, w]]), dt)[0]))))
    np.testing.assert_allclose(np.diag(cov), np.diag(np.cov(np.array(samples).T)), rtol=0.1)
    # The speed noise std is frac * |v| + const: reversing does not shrink it.
    frac = SmootherConfig(speed_noise_frac=0.05)
    fwd, back = _odometry_covariances(np.array([[0.5, 0.0], [-0.5, 0.0]]), DT_S, frac)
    assert back[0, 0] == pytest.approx(fwd[0, 0], rel=1e-12)


@needs_gtsam
def test_more_bad_input_and_no_marginals_without_convergence() -> None:
    _, _, odometry, obs = scripted_episode(2, noisy=True, steps=120)
    capped = smooth(odometry, DT_S, obs, SmootherConfig(max_iterations=1))
    assert not capped.converged and capped.pose_covs is None and capped.landmark_covs is None
    with pytest.raises(ValueError, match="dt_s"):
        smooth(odometry, 0.0, obs)
    bad_index = BearingObservations(np.array([-1, 2, 3]), np.zeros(3, np.int64), np.zeros(3), np.full(3, 0.01))
    with pytest.raises(ValueError, match="pose_index must lie in"):
        smooth(odometry, DT_S, bad_index)
    with pytest.raises(ValueError, match="bearing_rad contains NaN"):
        BearingObservations(np.array([1]), np.array([0]), np.array([np.nan]), np.array([0.01]))
    with pytest.raises(ValueError, match="bearing_rad must have shape"):
        BearingObservations(np.array([1, 2]), np.array([0, 0]), np.array([0.1]), np.array([0.01, 0.01]))


def straight_drive(seed: int, steps: int = 400, frac: float = 0.2, const: float = 0.02):
    """0.5 m/s straight along x past posts 1.5 m either side (one a metre), speed and
    turn noise ``frac * |value| + const`` (4x the built-in worlds'), bearings 0.0016 rad."""
    rng = np.random.default_rng(seed)
    cam = CameraModel()
    xs = np.arange(-2.0, 0.05 * steps + 8.0, 1.0)
    posts = np.concatenate([np.stack([xs, np.full_like(xs, 1.5)], 1), np.stack([xs + 0.5, np.full_like(xs, -1.5)], 1)])
    truth = np.zeros((steps + 1, 3))
    truth[:, 0] = 0.05 * np.arange(steps + 1)
    odometry = np.stack([0.5 + (frac * 0.5 + const) * rng.standard_normal(steps), const * rng.standard_normal(steps)], 1)
    index, ids, bearings = [], [], []
    for t in range(1, steps + 1):
        d = posts - truth[t, :2]
        b = np.arctan2(d[:, 1], d[:, 0])
        seen = np.flatnonzero(cam.in_view(b) & (np.hypot(d[:, 0], d[:, 1]) < cam.max_range_m))
        index += [t] * seen.size
        ids += seen.tolist()
        bearings += wrap_angle(b[seen] + 0.0016 * rng.standard_normal(seen.size)).tolist()
    obs = BearingObservations(np.array(index), np.array(ids), np.array(bearings), np.full(len(bearings), 0.0016))
    return truth, odometry, obs


@needs_gtsam
def test_odometry_noise_taken_at_the_solved_speed_does_not_shrink_the_trajectory() -> None:
    """With the odometry std taken at the *measured* speed, readings that came out high
    weigh less than those that came out low, and the solution is shrunk: 0.92-0.94 of the
    true 20 m here (measured), as on the 4x-noise variants of the built-in worlds. Taken
    at the solved speed (one reweighting pass, the default) the length is unbiased
    (0.98-1.01 measured; its own std is ~1 %)."""
    cfg = SmootherConfig(speed_noise_frac=0.2, speed_noise_mps=0.02, turn_noise_frac=0.2, turn_noise_radps=0.02,
                         marginals=False)  # fmt: skip
    episodes = [straight_drive(seed) for seed in range(3)]
    ratio = []
    for truth, odometry, obs in episodes:
        res = smooth(odometry, DT_S, obs, cfg)
        assert res.converged, res.message
        ratio.append(res.trajectory[-1, 0] / truth[-1, 0])
    assert abs(np.mean(ratio) - 1.0) < 0.02, ratio
    at_measured = dataclasses.replace(cfg, reweight_passes=0)
    shrunk = [smooth(o, DT_S, b, at_measured).trajectory[-1, 0] / t[-1, 0] for t, o, b in episodes]
    assert np.mean(shrunk) < 0.95, shrunk


@pytest.mark.parametrize(
    "call, error, match",
    [
        # Each used to end in a NaN-error "Levenberg-Marquardt gave up" or a numpy/Python
        # error naming no argument.
        (lambda o, b: smooth(np.array([[1e200, 0.0]]), DT_S, b), ValueError, r"odometry exceeds 1e\+06"),
        (lambda o, b: smooth(np.array([["a", "b"]]), DT_S, b), ValueError, "odometry must be real numbers"),
        (lambda o, b: smooth(o, 1e300, b), ValueError, r"dt_s must be finite, > 0 and <= 1e\+06"),
        (lambda o, b: smooth(o, None, b), ValueError, "dt_s must be a number"),
        (lambda o, b: smooth(o, np.array([DT_S]), b), ValueError, "dt_s must be a number"),
        (lambda o, b: smooth(o, DT_S, b, {"optimizer": "lm"}), TypeError, "config must be SmootherConfig"),
        (lambda o, b: BearingObservations(np.array([1]), np.array([0]), np.array([0.1]), np.array([1e-300])),
         ValueError, r"sigma_rad must lie in \[1e-12, 6.28319\]"),
        (lambda o, b: BearingObservations(np.array([1]), np.array([0]), np.array([0.1]), np.array([1e300])),
         ValueError, r"sigma_rad must lie in \[1e-12, 6.28319\]"),
        (lambda o, b: BearingObservations(np.array([1]), np.array([0]), np.array(["x"]), np.array([0.01])),
         ValueError, "bearing_rad must be real numbers"),
    ],
)
def test_bad_input_is_a_value_error_naming_it(call, error, match) -> None:
    _, _, odometry, obs = scripted_episode(0, noisy=False, steps=20)
    with pytest.raises(error, match=match):
        call(odometry, obs)


def test_bad_input_is_named_before_the_missing_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "gtsam", None)  # import gtsam raises ImportError
    _, _, odometry, obs = scripted_episode(0, noisy=False, steps=20)
    with pytest.raises(ValueError, match="dt_s must be a number"):
        smooth(odometry, None, obs)
    with pytest.raises(SmootherUnavailable, match=r"pip install 'bearing-slam\[gtsam\]'"):
        smooth(odometry, DT_S, obs)


@needs_gtsam
def test_a_numpy_scalar_time_step_is_a_number() -> None:
    _, _, odometry, obs = scripted_episode(0, noisy=False, steps=20)
    assert smooth(odometry, np.float64(DT_S), obs).converged


@needs_gtsam
def test_solved_odometry_inverts_eq2_also_reversing_and_turning() -> None:
    # The reweighting passes take the odometry stds at the (v, omega) that eq. 2 turns into
    # each solved increment: v from the displacement along the new heading (negative when
    # reversing), omega = heading change / dt.
    import gtsam
    from gtsam.symbol_shorthand import X

    from filter.smoother import _solved_odometry

    dt = 0.1
    odometry = np.array([[0.5, 0.3], [-0.4, 0.0], [0.0, -1.2], [1.5, 2.0], [-0.7, -0.6]])
    poses = dead_reckon(odometry, dt, start=np.array([1.0, -2.0, 2.5]))
    values = gtsam.Values()
    for t, pose in enumerate(poses):
        values.insert(X(t), gtsam.Pose2(*pose))
    np.testing.assert_allclose(_solved_odometry(values, odometry.shape[0], dt), odometry, atol=1e-9)


def test_the_odometry_floor_is_metres_on_x_and_y_and_radians_on_the_heading() -> None:
    # Without control noise an increment's covariance is the floor alone:
    # diag(floor_sigma_m^2, floor_sigma_m^2, floor_sigma_rad^2).
    from filter.smoother import _odometry_covariances

    cfg = SmootherConfig(speed_noise_frac=0.0, speed_noise_mps=0.0, turn_noise_frac=0.0, turn_noise_radps=0.0,
                         floor_sigma_m=0.1, floor_sigma_rad=0.01)  # fmt: skip
    cov = _odometry_covariances(np.array([[0.5, 0.2], [-1.0, 0.0]]), 0.1, cfg)
    np.testing.assert_allclose(cov, np.broadcast_to(np.diag([0.01, 0.01, 1e-4]), (2, 3, 3)), rtol=1e-12, atol=0)


@needs_gtsam
def test_an_optimizer_failure_is_one_line_naming_the_variable() -> None:
    """GTSAM's IndeterminateSystemException text runs to eleven lines with a blank one
    (an essay and a link); as the message it broke compare.md's list of unconverged
    episodes into paragraphs. Dogleg on this episode (measured) fails near landmark 2."""
    odometry, dt_s, obs = _ring_circle_episode(seed=4)
    cfg = SmootherConfig(speed_noise_frac=0.0, speed_noise_mps=0.3, turn_noise_frac=0.0, turn_noise_radps=0.3,
                         optimizer="dogleg", marginals=False)
    res = smooth(odometry, dt_s, obs, cfg)
    assert not res.converged
    assert res.message.startswith("optimizer failed: Indeterminate linear system")
    assert "\n" not in res.message and "(Symbol: l2)" in res.message
