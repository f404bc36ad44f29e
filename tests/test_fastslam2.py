"""FastSLAM 2.0 on a scripted bearing-only world, its interface and its input checks, and
on hand-set landmarks: the proposal's localisation rule on ``|rho|``, resampling on the
update's own weights, an unknown-depth landmark's clamped point and spread."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from envs.camera import CameraModel, wrap_angle
from filter.fastslam2 import FastSlam2, FastSlam2Config
from filter.interface import AMBIGUOUS, APPEARANCE_REJECTED, NEW_LANDMARK
from filter.measurements import Detections
from filter.resampling import effective_sample_size, normalise_log_weights

DT_S = 0.1
SIGMA_RAD = 0.005
DIAG_KEYS = {
    "ess_ratio",
    "unique_ancestor_ratio",
    "landmark_diversity",
    "position_spread_m",
    "heading_spread_rad",
    "n_landmarks",
    "resampled",
    "weight_underflow",
}


def scripted_world(seed: int, steps: int = 400):
    """16 landmarks on a 4 m circle; the robot drives a 2.5 m circle inside it (one loop
    and a quarter) at 0.5 m/s, 0.2 rad/s; odometry noise 5 % + const, bearings 0.005 rad."""
    rng = np.random.default_rng(seed)
    cam = CameraModel()
    ang = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
    landmarks = np.stack([4.0 * np.cos(ang), 4.0 * np.sin(ang) + 2.5], axis=1)
    pose = np.zeros(3)
    truth, odometry, frames = [pose.copy()], [], []
    v, om = 0.5, 0.2
    for _ in range(steps):
        h = pose[2] + om * DT_S
        pose = np.array([pose[0] + v * DT_S * np.cos(h), pose[1] + v * DT_S * np.sin(h), float(wrap_angle(h))])
        truth.append(pose.copy())
        odometry.append([v + rng.normal() * (0.05 * v + 0.01), om + rng.normal() * (0.05 * om + 0.02)])
        d = landmarks - pose[:2]
        bearing = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - pose[2])
        ids = np.flatnonzero(cam.in_view(bearing) & (np.hypot(d[:, 0], d[:, 1]) < cam.max_range_m))
        frames.append((ids, wrap_angle(bearing[ids] + rng.normal(size=ids.size) * SIGMA_RAD)))
    return cam, landmarks, np.array(truth), np.array(odometry), frames


def detections(bearing: np.ndarray) -> Detections:
    k = bearing.size
    return Detections(
        bearing_rad=bearing,
        sigma_rad=np.full(k, SIGMA_RAD),
        column_px=np.full(k, np.nan),
        contrast=np.zeros(k),
        polarity=np.ones(k, dtype=np.int8),
        templates=np.zeros((k, 2, 3), dtype=np.float32),
    )


def dead_reckoning_rmse(truth: np.ndarray, odometry: np.ndarray) -> float:
    pose, err = np.zeros(3), []
    for t, (v, om) in enumerate(odometry):
        h = pose[2] + om * DT_S
        pose = np.array([pose[0] + v * DT_S * np.cos(h), pose[1] + v * DT_S * np.sin(h), h])
        err.append(np.hypot(*(pose[:2] - truth[t + 1, :2])))
    return float(np.sqrt(np.mean(np.square(err))))


def run(seed: int, config: FastSlam2Config):
    cam, landmarks, truth, odometry, frames = scripted_world(seed)
    slam = FastSlam2(config, cam, np.random.default_rng(100 + seed))
    err, votes = [], {}
    for t, (ids, bearing) in enumerate(frames):
        slam.predict(odometry[t], DT_S)
        result = slam.update(detections(bearing))
        for true_id, est_id in zip(ids, result.associations):
            if est_id >= 0:
                votes.setdefault(int(est_id), []).append(int(true_id))
        est = slam.estimate()
        assert np.all(np.isfinite(est.pose_mean))
        err.append(np.hypot(*(est.pose_mean[:2] - truth[t + 1, :2])))
    return slam, landmarks, truth, odometry, np.array(err), votes


@pytest.mark.parametrize("seed", [0, 1])
def test_converges_on_scripted_world(seed: int) -> None:
    # Measured (N=100) over worlds 0-3 x filter seeds 0-3: position RMSE / dead-reckoning
    # RMSE 0.36 on average, 0.66 at worst; here (filter seeds 100, 101) 0.028 / 0.044 m
    # against dead reckoning 0.223 / 0.186 m; all 16 landmarks mapped.
    slam, landmarks, truth, odometry, err, votes = run(seed, FastSlam2Config(n_particles=100, appearance_gate=False))
    rmse = float(np.sqrt(np.mean(err**2)))
    assert rmse < 0.15
    assert rmse < 0.7 * dead_reckoning_rmse(truth, odometry)
    est = slam.estimate()
    matched = {}
    for lid, mean in zip(est.landmark_ids, est.landmark_means):
        if int(lid) in votes:
            true_id = int(np.bincount(votes[int(lid)]).argmax())
            matched.setdefault(true_id, []).append(np.hypot(*(mean - landmarks[true_id])))
    assert len(matched) == len(landmarks)  # every true landmark is in the map
    best = np.array([min(errs) for errs in matched.values()])
    assert float(np.sqrt(np.mean(best**2))) < 0.5
    assert np.all(np.linalg.eigvalsh(est.landmark_covs) > 0)


def test_interface_outputs_and_determinism() -> None:
    cfg = FastSlam2Config(n_particles=50, appearance_gate=False)
    outs = []
    for _ in range(2):
        cam, _, _, odometry, frames = scripted_world(3, steps=60)
        slam = FastSlam2(cfg, cam, np.random.default_rng(7))
        codes = []
        for t, (_, bearing) in enumerate(frames):
            slam.predict(odometry[t], DT_S)
            res = slam.update(detections(bearing))
            assert res.associations.shape == bearing.shape and res.quality.shape == bearing.shape
            codes.append(res.associations)
        outs.append((slam.estimate(), slam.snapshot(), slam.diagnostics(), np.concatenate(codes)))
    (e1, s1, d1, c1), (e2, s2, d2, c2) = outs
    np.testing.assert_array_equal(e1.pose_mean, e2.pose_mean)
    np.testing.assert_array_equal(c1, c2)
    assert set(d1) == DIAG_KEYS and all(v.shape == (60,) for v in d1.values())
    assert np.all(np.isfinite(d1["ess_ratio"])) and np.all(d1["weight_underflow"] == 0)
    assert NEW_LANDMARK in c1 and np.any(c1 >= 0)
    assert s1.pose.shape == (50, 3)
    assert s1.landmarks.shape == (50, e1.landmark_ids.size, 2)
    assert s1.weights.sum() == pytest.approx(1.0)
    assert e1.landmark_means.shape == (e1.landmark_ids.size, 2)
    assert e1.landmark_covs.shape == (e1.landmark_ids.size, 2, 2)


def test_association_gates() -> None:
    cam = CameraModel()
    slam = FastSlam2(
        FastSlam2Config(n_particles=30, map_management="none", appearance_gate=False), cam, np.random.default_rng(0)
    )
    slam.update(detections(np.array([0.3])))  # a new landmark along 0.3 rad
    for _ in range(3):  # some motion so the landmark's depth is known a little
        slam.predict(np.array([0.3, 0.0]), DT_S)
        slam.update(detections(np.array([0.3])))
    lid = int(slam.estimate().landmark_ids[0])
    slam.predict(np.array([0.0, 0.0]), DT_S)
    probe = copy.deepcopy(slam)
    res = probe.update(detections(np.array([0.301, -0.5])))
    assert res.associations[0] == lid  # at the landmark's bearing: associated
    assert res.associations[1] == NEW_LANDMARK  # far from every landmark: new
    # Moving a bearing away from the landmark: associated, then the hysteresis band
    # (3.8 <= eta <= 10.8: ambiguous, used for nothing), then a new landmark.
    codes = [
        int(copy.deepcopy(slam).update(detections(np.array([0.301 + off]))).associations[0])
        for off in np.linspace(0.0, 0.2, 201)
    ]
    first_amb, first_new = codes.index(AMBIGUOUS), codes.index(NEW_LANDMARK)
    assert set(codes[:first_amb]) == {lid}
    assert first_amb < first_new and set(codes[first_amb:first_new]) == {AMBIGUOUS}
    assert set(codes[first_new:]) == {NEW_LANDMARK}


def test_appearance_gate_rejects_a_different_patch() -> None:
    cam = CameraModel()
    rng = np.random.default_rng(5)
    patch = rng.uniform(0, 255, size=(1, cam.height_px, 9)).astype(np.float32)
    other = rng.uniform(0, 255, size=(1, cam.height_px, 9)).astype(np.float32)

    def frame(bearing: float, templates: np.ndarray) -> Detections:
        d = detections(np.array([bearing]))
        return Detections(d.bearing_rad, d.sigma_rad, d.column_px, d.contrast, d.polarity, templates)

    slam = FastSlam2(FastSlam2Config(n_particles=20), cam, rng)
    lid = int(slam.update(frame(0.2, patch)).created_ids[0])
    slam.predict(np.array([0.2, 0.0]), DT_S)
    same = copy.deepcopy(slam).update(frame(0.2, patch))
    assert same.associations[0] == lid and same.quality[0] == pytest.approx(1.0)
    assert copy.deepcopy(slam).update(frame(0.2, other)).associations[0] == APPEARANCE_REJECTED
    with pytest.raises(ValueError, match="templates"):
        slam.update(detections(np.array([0.2])))  # (H, T) = (2, 3): not the camera's strip


def test_bad_input_is_rejected() -> None:
    cam = CameraModel()
    slam = FastSlam2(FastSlam2Config(n_particles=10, appearance_gate=False), cam, np.random.default_rng(0))
    with pytest.raises(ValueError, match="odometry"):
        slam.predict(np.array([1.0, np.nan]), DT_S)
    with pytest.raises(ValueError, match="odometry"):
        slam.predict(np.zeros(3), DT_S)
    with pytest.raises(ValueError, match="dt_s"):
        slam.predict(np.zeros(2), 0.0)
    with pytest.raises(TypeError, match="Detections"):
        slam.update(np.zeros(3))
    with pytest.raises(TypeError, match="rng"):
        FastSlam2(FastSlam2Config(), cam, 0)
    with pytest.raises(TypeError, match="camera must be a CameraModel"):
        FastSlam2(FastSlam2Config(), None, np.random.default_rng(0))
    with pytest.raises(TypeError, match="config must be a FastSlam2Config"):
        FastSlam2({"n_particles": 10}, cam, np.random.default_rng(0))
    with pytest.raises(ValueError, match="n_particles"):
        FastSlam2Config(n_particles=0)
    with pytest.raises(ValueError, match="map_management"):
        FastSlam2Config(map_management="gamblers")
    for field, value, match in (
        ("n_particles", True, "n_particles must be int, got True"),
        ("n_particles", float("nan"), "n_particles must be int"),
        ("hit_initial", 2.5, "hit_initial must be int"),  # not truncated to 2
        ("visibility_margin_px", float("nan"), "visibility_margin_px must be a number, not NaN"),
        ("visibility_margin_px", float("inf"), "visibility_margin_px must be finite and >= 0"),
        ("particle_gate", "16", "particle_gate must be float"),
        ("gate_new", 10**400, "gate_new must be float"),  # beyond float64: was an OverflowError
        ("hit_confirm", 2**63, "hit_confirm must be an int within int64"),  # beyond int64 (the scores' dtype)
        # Finite but huge: an OverflowError in predict, or an inf pose covariance.
        ("pose_jitter_m", 1e200, r"pose_jitter_m must be in \[0, 1e\+06\]"),
        ("bearing_sigma_scale", 1e300, r"bearing_sigma_scale must be in \(0, 1000\]"),  # NaN landmark means
        ("bearing_sigma_scale", 0.0, r"bearing_sigma_scale must be in \(0, 1000\]"),
        ("speed_noise_mps", 1e300, r"speed_noise_mps must be in \[0, 1e\+06\]"),
        ("turn_noise_frac", -1.0, r"turn_noise_frac must be in \[0, 1e\+06\]"),
    ):
        with pytest.raises(ValueError, match=match):
            FastSlam2Config(**{field: value})
    assert FastSlam2Config(localise_depth_ratio=float("inf")).localise_depth_ratio == float("inf")
    assert FastSlam2Config(n_particles=np.int64(100), hit_initial=np.int32(3)).n_particles == 100  # numpy ints are ints
    # The particle filter's rule: a bearing the camera cannot see is refused, not mapped.
    with pytest.raises(ValueError, match="outside the camera's field of view"):
        slam.update(Detections(np.array([1.2]), np.array([0.003]), np.array([np.nan]), np.array([10.0]),
                               np.ones(1, np.int8), np.zeros((1, cam.height_px, 9), np.float32)))


def test_with_overrides_parses_strings_and_rejects_unknown_fields() -> None:
    cfg = FastSlam2Config().with_overrides({"n_particles": "500", "resample_threshold": "1", "map_management": "none"})
    assert cfg.n_particles == 500 and cfg.resample_threshold == 1.0 and cfg.map_management == "none"
    with pytest.raises(ValueError, match="unknown FastSlam2Config field 'crossover'"):
        FastSlam2Config().with_overrides({"crossover": "false"})
    with pytest.raises(ValueError, match="n_particles"):
        FastSlam2Config().with_overrides({"n_particles": "many"})


def test_inverse_depth_jacobians_match_finite_differences() -> None:
    from filter.ekf_landmarks import inverse_depth_bearing, inverse_depth_to_point

    rng = np.random.default_rng(2)
    pose, anchor, lm = rng.normal(size=3), rng.normal(size=2), np.array([0.7, 0.4])
    bearing, h_pose, h_lm = inverse_depth_bearing(pose, anchor, lm)
    point, _ = inverse_depth_to_point(anchor, lm, np.eye(2), 1e-3)
    np.testing.assert_allclose(point, anchor + np.array([np.cos(0.7), np.sin(0.7)]) / 0.4)
    assert bearing == pytest.approx(float(wrap_angle(np.arctan2(*(point - pose[:2])[::-1]) - pose[2])))
    eps = 1e-7
    for i in range(3):
        step = np.eye(3)[i] * eps
        assert (inverse_depth_bearing(pose + step, anchor, lm)[0] - bearing) / eps == pytest.approx(h_pose[i], abs=1e-6)
    for i in range(2):
        step = np.eye(2)[i] * eps
        assert (inverse_depth_bearing(pose, anchor, lm + step)[0] - bearing) / eps == pytest.approx(h_lm[i], abs=1e-6)


def test_inverse_depth_jacobians_match_central_differences_at_random_states() -> None:
    # 4000 random poses, anchors and [theta, rho] (rho from -0.5 to 2 1/m), a quarter with
    # the bearing within 1e-4 rad of +-pi (the wrap between the two sides of a central
    # difference), a quarter with theta there; and the point conversion's Jacobian.
    from filter.ekf_landmarks import inverse_depth_bearing, inverse_depth_point, inverse_depth_to_point

    rng = np.random.default_rng(31)
    n, k = 4000, 1000
    pose = np.concatenate([rng.uniform(-5, 5, (n, 2)), rng.uniform(-np.pi, np.pi, (n, 1))], axis=1)
    anchor = rng.uniform(-5, 5, (n, 2))
    lm = np.stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-0.5, 2.0, n)], axis=1)
    side = rng.choice([-1.0, 1.0], n)
    pose[:k, 2] += inverse_depth_bearing(pose[:k], anchor[:k], lm[:k])[0] - np.pi + side[:k] * rng.uniform(1e-9, 1e-4, k)
    lm[k : 2 * k, 0] = np.pi - side[k : 2 * k] * rng.uniform(0.0, 1e-5, k)
    u = lm[:, 1:] * (anchor - pose[:, :2]) + np.stack([np.cos(lm[:, 0]), np.sin(lm[:, 0])], axis=1)
    keep = np.sum(u * u, axis=1) > 1e-2  # not on top of the robot (the clamp)
    bearing, h_pose, h_lm = inverse_depth_bearing(pose, anchor, lm)
    assert np.sum(np.abs(bearing[:k]) > np.pi - 2e-4) == k
    eps = 1e-6

    def central(f, x):
        steps = np.eye(x.shape[1]) * eps
        return np.stack([wrap_angle(f(x + e) - f(x - e)) / (2 * eps) for e in steps], axis=-1)

    fd_pose = central(lambda p: inverse_depth_bearing(p, anchor, lm)[0], pose)
    fd_lm = central(lambda m: inverse_depth_bearing(pose, anchor, m)[0], lm)
    for analytic, numeric in ((h_pose, fd_pose), (h_lm, fd_lm)):
        err = np.abs(analytic - numeric) / np.maximum(1.0, np.abs(analytic))
        assert err[keep].max() < 1e-6  # measured 1.1e-9
    far = lm[:, 1] > 0.05
    _, cov = inverse_depth_to_point(anchor[far], lm[far], np.broadcast_to(np.eye(2), (int(far.sum()), 2, 2)), 1e-3)
    jac = np.stack(
        [(inverse_depth_point(anchor[far], lm[far] + e, 1e-3) - inverse_depth_point(anchor[far], lm[far] - e, 1e-3)) / (2 * eps)
         for e in np.eye(2) * eps],
        axis=-1,
    )  # fmt: skip
    expected = jac @ np.swapaxes(jac, 1, 2)
    assert np.max(np.abs(cov - expected) / np.maximum(1.0, np.abs(expected))) < 1e-5  # measured 1.1e-7


def test_proposal_over_several_bearings_is_the_textbook_stacked_form() -> None:
    # Three mature landmarks, 40 particles with different maps and motion priors, headings
    # next to +-pi. With a prior small enough (std ~3 mm, 3 mrad) that the bearings are
    # nearly linear over its spread, yet large enough that H_x P H_x^T is as large as the
    # bearing noise, the sequential fold (relinearised after each bearing) must give
    # Probabilistic Robotics' Table 13.3 for stacked measurements, linearised at the
    # predicted pose x_hat: Sigma = [G^T Q^-1 G + P^-1]^-1,
    # mu = x_hat + Sigma G^T Q^-1 (z - z_hat), Q = diag(R + G_m Sigma_m G_m^T), and the
    # weight N(z; z_hat, G P G^T + Q). The particle gate is off (some innovations here
    # are beyond 4 sigma: the filter's outlier rule, not the textbook's).
    from filter.ekf_landmarks import inverse_depth_bearing

    rng = np.random.default_rng(32)
    n, a_count = 40, 3
    cfg = FastSlam2Config(n_particles=n, map_management="none", appearance_gate=False, particle_gate=1e6)
    slam = FastSlam2(cfg, CameraModel(), np.random.default_rng(0))
    slots = np.arange(a_count)
    slam.active[slots] = True
    phi = np.pi - 0.01
    x_hat = np.concatenate([rng.normal(size=(n, 2)) * 0.1, wrap_angle(phi + rng.normal(size=(n, 1)) * 0.02)], axis=1)
    ray = phi + np.array([-0.3, 0.0, 0.35])
    points = x_hat[:, None, :2] + np.stack([np.cos(ray), np.sin(ray)], -1) * np.array([3.0, 5.0, 6.0])[:, None]
    slam.anchor[:, slots] = rng.normal(size=(n, a_count, 2))
    d = points + rng.normal(size=(n, a_count, 2)) * 0.05 - slam.anchor[:, slots]
    slam.lm_mean[:, slots] = np.stack([np.arctan2(d[..., 1], d[..., 0]), 1.0 / np.hypot(d[..., 0], d[..., 1])], -1)
    b = rng.normal(size=(n, a_count, 2, 2)) * 0.01
    slam.lm_cov[:, slots] = b @ np.swapaxes(b, -1, -2) + 1e-5 * np.eye(2)
    c = rng.normal(size=(n, 3, 3)) * 2e-3
    p = c @ np.swapaxes(c, 1, 2) + 1e-12 * np.eye(3)
    d = points.mean(axis=0)
    z = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - phi + rng.normal(size=a_count) * 0.003)
    r = np.full(a_count, 0.003**2)

    class Draws:  # the proposal's only draw: zeros, then the unit vectors (mean, then root)
        def __init__(self, column):
            self.column = column

        def standard_normal(self, shape):
            out = np.zeros(shape)
            if self.column is not None:
                out[:, self.column] = 1.0
            return out

    runs = []
    for column in (None, 0, 1, 2):
        trial = copy.deepcopy(slam)
        trial._rng = Draws(column)
        trial._proposal_and_weights(z, r, slots, x_hat.copy(), p.copy())
        runs.append((trial.pose.copy(), trial.log_weights - slam.log_weights))
    mean, log_w = runs[0]
    root = np.stack([wrap_angle(pose - mean) for pose, _ in runs[1:]], axis=-1)
    cov = root @ np.swapaxes(root, 1, 2)

    for i in range(n):
        g, q, nu = np.zeros((a_count, 3)), np.zeros(a_count), np.zeros(a_count)
        for a in range(a_count):
            z_hat, g[a], g_m = inverse_depth_bearing(x_hat[i], slam.anchor[i, a], slam.lm_mean[i, a])
            q[a], nu[a] = r[a] + g_m @ slam.lm_cov[i, a] @ g_m, wrap_angle(z[a] - z_hat)
        sigma = np.linalg.inv(g.T @ np.diag(1.0 / q) @ g + np.linalg.inv(p[i]))
        mu = x_hat[i] + sigma @ g.T @ (nu / q)
        s = g @ p[i] @ g.T + np.diag(q)
        weight = -0.5 * (nu @ np.linalg.solve(s, nu) + np.linalg.slogdet(2.0 * np.pi * s)[1])
        sd = np.sqrt(np.diag(sigma))
        err = mean[i] - mu
        err[2] = wrap_angle(err[2])
        assert np.all(np.abs(err) < 2e-2 * sd)  # measured 5e-3 (the relinearisation)
        np.testing.assert_allclose(cov[i], sigma, rtol=0, atol=3e-3 * np.max(np.abs(sigma)))  # measured 6e-4
        # measured 0.036 nats, over a spread of 23; S_k from the prior's P instead of the
        # running one: 0.20
        assert log_w[i] == pytest.approx(weight, abs=0.1)


def test_bearings_held_back_from_the_proposal_still_weigh_the_particles() -> None:
    # localise_depth_ratio tiny: no landmark moves the pose, yet every associated bearing
    # must weigh every particle alike -- a particle whose map disagrees loses weight.
    cam = CameraModel()
    config = FastSlam2Config(
        n_particles=20, map_management="none", appearance_gate=False, localise_depth_ratio=1e-9, resample_threshold=0.0
    )
    slam = FastSlam2(config, cam, np.random.default_rng(3))
    slam.update(detections(np.array([0.3])))
    for _ in range(3):
        slam.predict(np.array([0.3, 0.0]), DT_S)
        slam.update(detections(np.array([0.3])))
    slot = int(np.flatnonzero(slam.active)[0])
    slam.lm_mean[0, slot, 0] += 0.05  # particle 0's landmark 10 sigma off the bearing
    before = np.log(slam.snapshot().weights)
    slam.predict(np.array([0.3, 0.0]), DT_S)
    res = slam.update(detections(np.array([0.3])))
    assert res.associations[0] == slam.ids[slot]
    gain = np.log(slam.snapshot().weights) - before
    assert gain[0] < np.median(gain[1:]) - 5.0


def straight_corridor(seed: int, steps: int = 120):
    """Two rows of landmarks 1.2 m either side of a straight 6 m drive along +x at 0.5
    m/s, every 0.7 m from x = 1 to 16 m (most 3-10 m ahead); odometry noise 20 % +
    const (4x the scripted world's), bearings 0.005 rad. Returns the camera, the
    true poses ``(T + 1, 3)``, the odometry ``(T, 2)`` and per step the visible ids and
    their bearings."""
    rng = np.random.default_rng(seed)
    cam = CameraModel()
    xs = np.arange(1.0, 16.0, 0.7)
    landmarks = np.concatenate([np.stack([xs, np.full(xs.size, 1.2)], 1), np.stack([xs + 0.35, np.full(xs.size, -1.2)], 1)])
    v = 0.5
    truth = np.zeros((steps + 1, 3))
    truth[:, 0] = v * DT_S * np.arange(steps + 1)
    odometry = np.stack([v + rng.normal(size=steps) * (0.2 * v + 0.01), rng.normal(size=steps) * 0.02], axis=1)
    frames = []
    for pose in truth[1:]:
        d = landmarks - pose[:2]
        bearing = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - pose[2])
        ids = np.flatnonzero(cam.in_view(bearing) & (np.hypot(d[:, 0], d[:, 1]) < cam.max_range_m))
        frames.append((ids, wrap_angle(bearing[ids] + rng.normal(size=ids.size) * SIGMA_RAD)))
    return cam, truth, odometry, frames


def distance_travelled(seed: int, filter_seed: int, **overrides) -> float:
    """The estimated x at the end of ``straight_corridor(seed)`` (true: 6 m), known
    association, the filter drawing from ``filter_seed``."""
    cam, truth, odometry, frames = straight_corridor(seed)
    config = FastSlam2Config(
        n_particles=100, appearance_gate=False, association="known", map_management="none",
        speed_noise_frac=0.2, turn_noise_frac=0.2, **overrides,
    )  # fmt: skip
    slam = FastSlam2(config, cam, np.random.default_rng(filter_seed))
    for (ids, bearing), odo in zip(frames, odometry):
        slam.predict(odo, DT_S)
        slam.update(detections(bearing), true_ids=ids.astype(np.int64))
    return float(slam.estimate().pose_mean[0])


def test_delayed_use_stops_the_depth_prior_dragging_the_pose() -> None:
    # Undelayed, new landmarks start at ~1 m mean range (the inverse-depth prior) while
    # they are 3-10 m away, and their bearings shrink the estimated forward motion.
    # Delayed until sigma_rho / rho < 0.3 they do not weigh or move the pose before their
    # depth is known. Measured over 12 other filter seeds on each of corridors 0 and 1: x
    # at the end 2.76-4.58 m of 6 undelayed (mean 3.5), 5.03-6.13 delayed (mean 5.75); on
    # the four episodes here 3.37 and 5.44 on average. One episode can miss the second
    # bound (delayed 5.03 against undelayed 4.48), so the bounds are on the mean of four:
    # two corridors, two filter seeds each.
    episodes = [(seed, 50 + seed + 10 * k) for seed in (0, 1) for k in range(2)]
    undelayed = np.mean([distance_travelled(s, f) for s, f in episodes])
    delayed = np.mean([distance_travelled(s, f, delay_depth_ratio=0.3) for s, f in episodes])
    assert undelayed < 6.0 - 1.2
    assert abs(delayed - 6.0) < 0.5 * abs(undelayed - 6.0)


def test_landmarks_not_yet_mature_neither_move_nor_weigh_the_particles() -> None:
    # delay_depth_ratio tiny: no landmark ever matures. The poses stay the motion model's
    # draws and the weights stay equal, but each landmark's own EKF still learns.
    cam = CameraModel()
    config = FastSlam2Config(
        n_particles=20, map_management="none", appearance_gate=False, delay_depth_ratio=1e-9, resample_threshold=0.0
    )
    landmarks = np.array([[4.0, 1.5], [5.0, -1.0]])

    def bearings(x_m: float) -> np.ndarray:
        return np.arctan2(landmarks[:, 1], landmarks[:, 0] - x_m)

    slam = FastSlam2(config, cam, np.random.default_rng(4))
    slam.update(detections(bearings(0.0)))
    slots = np.flatnonzero(slam.active)
    depth_var = slam.lm_cov[:, slots, 1, 1].copy()
    for step in range(1, 6):
        slam.predict(np.array([0.5, 0.0]), DT_S)
        drawn = slam.pose.copy()
        res = slam.update(detections(bearings(0.05 * step)))
        assert np.all(res.associations >= 0)
        np.testing.assert_array_equal(slam.pose, drawn)
        assert np.ptp(slam.log_weights) == 0.0
    assert np.all(slam.lm_cov[:, slots, 1, 1] < depth_var)


def test_gaussian_log_pdf_is_the_normal_log_density() -> None:
    from scipy.stats import norm

    from filter.ekf_landmarks import gaussian_log_pdf

    rng = np.random.default_rng(11)
    nu, var = rng.normal(size=20) * 0.01, rng.uniform(1e-6, 1e-3, size=20)
    np.testing.assert_allclose(gaussian_log_pdf(nu, var), norm.logpdf(nu, scale=np.sqrt(var)), rtol=1e-12)


def test_ekf_bearing_update_is_the_information_form_and_exactly_symmetric() -> None:
    # The scalar Kalman update must equal the information form P'^-1 = P^-1 + h^T h / R,
    # m' = m + P' h^T nu / R (for 2-D landmarks and 3-D poses alike), and its covariance
    # must be symmetric to the last bit (Cholesky of the proposal reads one triangle).
    from filter.ekf_landmarks import ekf_bearing_update

    rng = np.random.default_rng(12)
    for d in (2, 3):
        a = rng.normal(size=(50, d, d))
        cov = a @ np.swapaxes(a, 1, 2) + 0.1 * np.eye(d)
        mean, h = rng.normal(size=(50, d)), rng.normal(size=(50, d))
        nu, r = rng.normal(size=50) * 0.1, rng.uniform(0.01, 1.0, size=50)
        new_mean, new_cov = ekf_bearing_update(mean, cov, nu, h, r)
        info = np.linalg.inv(cov) + h[:, :, None] * h[:, None, :] / r[:, None, None]
        expected_cov = np.linalg.inv(info)
        np.testing.assert_allclose(new_cov, expected_cov, rtol=1e-8, atol=1e-12)
        expected_mean = mean + np.einsum("nij,nj->ni", expected_cov, h) * (nu / r)[:, None]
        np.testing.assert_allclose(new_mean, expected_mean, rtol=1e-8, atol=1e-12)
        np.testing.assert_array_equal(new_cov, np.swapaxes(new_cov, 1, 2))


def test_ekf_bearing_update_keeps_the_covariance_positive_under_a_near_exact_bearing() -> None:
    # sigma = 1e-12 rad against a prior of ~0.1 rad: P - P h^T h P / s cancels to
    # round-off; the relative noise floor keeps every posterior positive definite.
    from filter.ekf_landmarks import REL_NOISE_FLOOR, ekf_bearing_update

    rng = np.random.default_rng(3)
    a = rng.normal(size=(2000, 2, 2))
    cov = a @ np.swapaxes(a, 1, 2) * 0.01 + 1e-4 * np.eye(2)
    h = rng.normal(size=(2000, 2)) * 10.0
    _, new_cov = ekf_bearing_update(rng.normal(size=(2000, 2)), cov, np.zeros(2000), h, np.full(2000, 1e-24))
    assert np.all(np.linalg.eigvalsh(new_cov)[:, 0] > 0.0)
    # Above the floor the update is the plain one, to the last bit.
    r = np.full(2000, 1e-4)
    hph = np.einsum("ni,nij,nj->n", h, cov, h)
    assert np.all(r >= REL_NOISE_FLOOR * hph)
    ph = np.einsum("nij,nj->ni", cov, h)
    plain = cov - ph[:, :, None] * ph[:, None, :] / (hph + r)[:, None, None]
    np.testing.assert_allclose(ekf_bearing_update(np.zeros((2000, 2)), cov, np.zeros(2000), h, r)[1], plain, rtol=1e-10, atol=1e-18)


def test_inverse_depth_point_covariance_is_the_first_order_propagation() -> None:
    from filter.ekf_landmarks import inverse_depth_point, inverse_depth_to_point

    rng = np.random.default_rng(13)
    anchor, lm = rng.normal(size=2), np.array([2.2, 0.3])
    a = rng.normal(size=(2, 2))
    cov = a @ a.T + 0.01 * np.eye(2)  # correlated theta / rho
    point, point_cov = inverse_depth_to_point(anchor, lm, cov, 1e-3)
    eps = 1e-7
    jac = np.stack(
        [(inverse_depth_point(anchor, lm + np.eye(2)[i] * eps, 1e-3) - point) / eps for i in range(2)], axis=1
    )
    np.testing.assert_allclose(point_cov, jac @ cov @ jac.T, rtol=1e-5)
    # A depth not yet known (rho <= 0) is clamped to min_rho: far along the ray, not behind.
    for rho in (0.0, -0.2):
        far, _ = inverse_depth_to_point(anchor, np.array([0.4, rho]), cov, 0.01)
        np.testing.assert_allclose(far, anchor + 100.0 * np.array([np.cos(0.4), np.sin(0.4)]))
        np.testing.assert_allclose(inverse_depth_point(anchor, np.array([0.4, rho]), 0.01), far)


def test_inverse_depth_bearing_is_wrapped_and_finite_on_top_of_the_robot() -> None:
    from filter.ekf_landmarks import inverse_depth_bearing

    # Heading 3.0, landmark along world direction -3.0: the raw difference is -6.0 rad.
    pose, anchor = np.array([0.0, 0.0, 3.0]), np.zeros(2)
    bearing, _, _ = inverse_depth_bearing(pose, anchor, np.array([-3.0, 0.5]))
    assert bearing == pytest.approx(2.0 * np.pi - 6.0, abs=1e-12)
    # The landmark's point exactly at the robot: a large but finite Jacobian.
    pose = np.array([2.0, 0.0, 0.0])  # anchor + (cos 0, sin 0) / 0.5
    bearing, h_pose, h_lm = inverse_depth_bearing(pose, anchor, np.array([0.0, 0.5]))
    assert np.isfinite(bearing) and np.all(np.isfinite(h_pose)) and np.all(np.isfinite(h_lm))


def _one_landmark(n: int, bearing: float = 0.3, **overrides) -> tuple[FastSlam2, int]:
    """A filter whose particles all sit at the origin (no predict yet) with one landmark
    created along ``bearing``; map management, appearance and resampling off."""
    settings = dict(n_particles=n, map_management="none", appearance_gate=False, resample_threshold=0.0)
    slam = FastSlam2(FastSlam2Config(**{**settings, **overrides}), CameraModel(), np.random.default_rng(21))
    slam.update(detections(np.array([bearing])))
    return slam, int(np.flatnonzero(slam.active)[0])


def test_association_prefers_the_likelier_landmark_over_the_smaller_eta() -> None:
    # A tight landmark at 0.0 and a wide one (theta std 0.1) at 0.02; a detection at 0.004
    # has eta 0.32 to the tight one and 0.03 to the wide one, but is far likelier under
    # the tight one (eta + log sigma^2: -9.6 against -4.6): the tight one takes it.
    slam = FastSlam2(
        FastSlam2Config(n_particles=20, map_management="none", appearance_gate=False), CameraModel(),
        np.random.default_rng(0),
    )  # fmt: skip
    created = slam.update(detections(np.array([0.0, 0.02]))).created_ids
    wide = int(np.flatnonzero(slam.ids == created[1])[0])
    slam.lm_cov[:, wide, 0, 0] = 0.01
    assert slam.update(detections(np.array([0.004]))).associations[0] == created[0]


def test_association_is_one_to_one_and_a_loser_is_ambiguous_not_new() -> None:
    # Two detections 0.002 rad apart inside one landmark's gate: the closer takes it; the
    # other is left ambiguous (used for nothing, no new landmark) although it is beyond
    # gate_new of the second, distant landmark.
    slam = FastSlam2(
        FastSlam2Config(n_particles=20, map_management="none", appearance_gate=False), CameraModel(),
        np.random.default_rng(0),
    )  # fmt: skip
    created = slam.update(detections(np.array([0.3, -0.4]))).created_ids
    res = slam.update(detections(np.array([0.3025, 0.3005])))
    assert res.associations.tolist() == [AMBIGUOUS, int(created[0])]
    assert res.created_ids.size == 0


def test_association_variance_includes_the_spread_of_the_predicted_bearings() -> None:
    # The particles disagree on the landmark's direction (std 0.05 rad, each EKF tight):
    # a detection one mixture sigma from the centre (eta = 1) is that landmark. Without
    # the spread, sigma^2 would be the 5e-5 rad^2 of one EKF plus the bearing: eta ~ 50.
    slam, slot = _one_landmark(50, bearing=0.0)
    rng = np.random.default_rng(22)
    theta = rng.normal(size=50) * 0.05
    slam.lm_mean[:, slot, 0] = theta
    centre = np.arctan2(np.sin(theta).mean(), np.cos(theta).mean())
    sigma2 = SIGMA_RAD**2 + slam.lm_cov[0, slot, 0, 0] + np.mean(wrap_angle(theta - centre) ** 2)
    res = slam.update(detections(np.array([centre + np.sqrt(sigma2)])))
    assert res.associations[0] == slam.ids[slot]


def test_a_landmark_predicted_outside_the_view_takes_no_detection() -> None:
    # The landmark's direction moved to 5 sigma past the 30 degree half field of view:
    # beyond it plus 3 sigma. A (spurious) detection right there, still within the 6 sigma
    # a detection may lie past the border, is not associated with it, and not new either
    # (it matches a known landmark): ambiguous.
    edge = 0.5 * CameraModel().hfov_rad + 5.0 * SIGMA_RAD
    slam, slot = _one_landmark(20, bearing=0.0)
    slam.lm_mean[:, slot, 0] = edge
    res = slam.update(detections(np.array([edge])))
    assert res.associations[0] == AMBIGUOUS and res.created_ids.size == 0


def test_accepted_pairing_reports_its_image_quality() -> None:
    from filter.vision.quality import uiqi_pairs

    cam = CameraModel()
    rng = np.random.default_rng(23)
    patch = rng.uniform(0, 255, size=(1, cam.height_px, 9)).astype(np.float32)
    noisy = np.clip(patch + rng.normal(size=patch.shape) * 40.0, 0, 255).astype(np.float32)
    expected = float(uiqi_pairs(patch, noisy)[0])
    assert 0.3 < expected < 0.95  # above the gate, below a perfect match

    def frame(templates: np.ndarray) -> Detections:
        d = detections(np.array([0.2]))
        return Detections(d.bearing_rad, d.sigma_rad, d.column_px, d.contrast, d.polarity, templates)

    slam = FastSlam2(FastSlam2Config(n_particles=20, map_management="none"), cam, rng)
    lid = int(slam.update(frame(patch)).created_ids[0])
    res = slam.update(frame(noisy))
    assert res.associations[0] == lid and res.quality[0] == pytest.approx(expected, rel=1e-9)


def _known_landmark(n: int, anchor: np.ndarray, point: np.ndarray, cov: np.ndarray, **overrides):
    """``_one_landmark`` with that landmark's EKFs set to ``point`` seen from ``anchor``
    (inverse depth, covariance ``cov``), then one predict with broad motion noise."""
    slam, slot = _one_landmark(n, speed_noise_mps=0.1, turn_noise_radps=0.2, **overrides)
    d = point - anchor
    slam.anchor[:, slot] = anchor
    slam.lm_mean[:, slot] = [np.arctan2(d[1], d[0]), 1.0 / np.hypot(*d)]
    slam.lm_cov[:, slot] = cov
    slam.predict(np.array([0.5, 0.2]), DT_S)
    return slam, slot


def test_proposal_is_the_ekf_posterior_and_outlier_particles_keep_their_prior() -> None:
    # 4000 particles share one motion prior N(m, P) and a well-known landmark 4 m away;
    # in the odd half the landmark's direction is 0.2 rad off: the bearing is a 9-sigma
    # outlier of their map. Even particles: the pose is drawn from the EKF posterior
    # (innovation variance R + H_m Sigma H_m^T + H_x P H_x^T), weighed by N(nu; 0, S).
    # Odd particles: the pose is drawn from the prior, weighed by the density at the 4-sigma
    # gate, and their landmark is left alone.
    from filter.ekf_landmarks import gaussian_log_pdf, inverse_depth_bearing

    n = 4000
    point = np.array([4.0 * np.cos(0.3), 4.0 * np.sin(0.3)])
    slam, slot = _known_landmark(n, np.zeros(2), point, np.diag([1e-6, 1e-6]))
    odd = np.arange(n) % 2 == 1
    slam.lm_mean[odd, slot, 0] += 0.2
    m, p = slam._prior_mean[0].copy(), slam._prior_cov[0].copy()
    lm_before, lm_cov_before = slam.lm_mean[:, slot].copy(), slam.lm_cov[:, slot].copy()
    r = SIGMA_RAD**2
    pred, h_pose, h_lm = inverse_depth_bearing(m, np.zeros(2), lm_before[0])
    z = float(pred) + 0.01
    s = {}
    for group, lm in (("in", lm_before[0]), ("out", lm_before[1])):
        _, hx, hm = inverse_depth_bearing(m, np.zeros(2), lm)
        s[group] = r + hm @ lm_cov_before[0] @ hm + hx @ p @ hx
    gain = p @ h_pose / s["in"]
    post_mean, post_cov = m + gain * 0.01, p - np.outer(gain, h_pose @ p)

    res = slam.update(detections(np.array([z])))
    assert res.associations[0] == slam.ids[slot]

    def assert_drawn_from(poses: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> None:
        # Tolerances in units of the target's std: sampling error ~ 1 / sqrt(2000) = 0.02.
        sd = np.sqrt(np.diag(cov))
        assert np.all(np.abs(poses.mean(axis=0) - mean) < 0.1 * sd)
        assert np.all(np.abs(np.cov(poses.T) - cov) < 0.1 * np.outer(sd, sd))

    assert_drawn_from(slam.pose[~odd], post_mean, post_cov)
    assert_drawn_from(slam.pose[odd], m, p)
    # Weights (equal before): inliers N(0.01; 0, S), outliers the density at the gate.
    gap = slam.log_weights[~odd][0] - slam.log_weights[odd][0]
    expected = gaussian_log_pdf(0.01, s["in"]) - gaussian_log_pdf(np.sqrt(16.0 * s["out"]), s["out"])
    assert gap == pytest.approx(float(expected), rel=1e-9)
    assert np.ptp(slam.log_weights[~odd]) == 0.0 and np.ptp(slam.log_weights[odd]) == 0.0
    # The landmark EKFs: updated where the bearing is an inlier, untouched where not.
    assert np.all(slam.lm_cov[~odd, slot, 0, 0] < lm_cov_before[~odd, 0, 0])
    np.testing.assert_allclose(slam.lm_mean[odd, slot], lm_before[odd], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(slam.lm_cov[odd, slot], lm_cov_before[odd])


def test_held_back_bearing_weighs_each_sampled_pose_with_the_landmark_variance() -> None:
    # localise_depth_ratio = 0.3 and the landmark's depth std is half its inverse depth:
    # held back from the proposal in every particle (its direction std, 1e-3, would pass).
    # The poses are the motion prior's draws; each is weighed at its own pose by
    # N(nu; 0, R + H_m Sigma H_m^T), where the depth term (robot 2 m off the anchor)
    # dominates R.
    from filter.ekf_landmarks import gaussian_log_pdf, inverse_depth_bearing

    n = 2000
    anchor, point = np.array([0.0, -2.0]), np.array([4.0, 1.0])
    slam, slot = _known_landmark(n, anchor, point, np.diag([1e-6, (0.5 * 0.2) ** 2]), localise_depth_ratio=0.3)
    m, p = slam._prior_mean[0].copy(), slam._prior_cov[0].copy()
    lm, lm_cov = slam.lm_mean[0, slot].copy(), slam.lm_cov[0, slot].copy()
    z = float(inverse_depth_bearing(m, anchor, lm)[0]) + 0.05
    before = slam.log_weights.copy()
    res = slam.update(detections(np.array([z])))
    assert res.associations[0] == slam.ids[slot]
    sd = np.sqrt(np.diag(p))
    assert np.all(np.abs(slam.pose.mean(axis=0) - m) < 0.15 * sd)
    pred, _, h_lm = inverse_depth_bearing(slam.pose, np.broadcast_to(anchor, (n, 2)), np.broadcast_to(lm, (n, 2)))
    var = SIGMA_RAD**2 + np.einsum("ni,ij,nj->n", h_lm, lm_cov, h_lm)
    assert np.all(var > 10 * SIGMA_RAD**2)
    lik = gaussian_log_pdf(wrap_angle(z - pred), var)
    gain = slam.log_weights - before
    np.testing.assert_allclose(gain - gain[0], lik - lik[0], rtol=1e-9, atol=1e-9)


def test_new_landmark_starts_on_the_measured_ray_with_the_documented_prior() -> None:
    # theta = phi + bearing with the (scaled) bearing variance; rho ~ N(rho_0, sigma_rho^2)
    # with rho_0 -+ 2 sigma_rho at 1 / init_range_max_m and 1 / init_range_min_m; anchored
    # at the particle; capacity grows past a frame with more new landmarks than slots.
    cfg = FastSlam2Config(n_particles=10, appearance_gate=False, initial_capacity=1, bearing_sigma_scale=2.0)
    slam = FastSlam2(cfg, CameraModel(), np.random.default_rng(24))
    slam.predict(np.array([0.5, 0.3]), DT_S)
    pose = slam.pose.copy()
    bearings = np.array([-0.4, -0.1, 0.2, 0.45])
    res = slam.update(detections(bearings))
    assert res.created_ids.tolist() == [0, 1, 2, 3] and slam.active.sum() == 4
    slots = np.array([int(np.flatnonzero(slam.ids == i)[0]) for i in res.created_ids])
    np.testing.assert_allclose(slam.anchor[:, slots], np.broadcast_to(pose[:, None, :2], (10, 4, 2)))
    np.testing.assert_allclose(slam.lm_mean[:, slots, 0], wrap_angle(pose[:, 2:3] + bearings), atol=1e-12)
    rho0, sd = slam.lm_mean[0, slots[0], 1], np.sqrt(slam.lm_cov[0, slots[0], 1, 1])
    assert rho0 - 2 * sd == pytest.approx(1 / 10.0) and rho0 + 2 * sd == pytest.approx(1 / 0.5)
    expected_cov = np.diag([(2.0 * SIGMA_RAD) ** 2, sd**2])
    np.testing.assert_allclose(slam.lm_cov[:, slots], np.broadcast_to(expected_cov, (10, 4, 2, 2)), rtol=1e-12)


def test_hit_count_charges_misses_in_view_and_confirms_at_hit_confirm() -> None:
    cam = CameraModel()

    def filt(**overrides) -> FastSlam2:
        cfg = FastSlam2Config(n_particles=10, appearance_gate=False, hit_initial=1, hit_confirm=3, **overrides)
        return FastSlam2(cfg, cam, np.random.default_rng(25))

    empty = detections(np.zeros(0))
    # Created with 1 point and in view: not charged by the update that creates it; the
    # first miss takes it to 0 and deletes it.
    slam = filt()
    lid = int(slam.update(detections(np.array([0.1]))).created_ids[0])
    assert slam.score[slam.ids == lid].tolist() == [1]
    assert slam.update(empty).deleted_ids.tolist() == [lid]
    # Two hits (1 -> 3 = hit_confirm) confirm it: no run of misses deletes it then.
    slam = filt()
    lid = int(slam.update(detections(np.array([0.1]))).created_ids[0])
    for _ in range(2):
        assert slam.update(detections(np.array([0.1]))).associations[0] == lid
    for _ in range(5):
        assert slam.update(empty).deleted_ids.size == 0
    assert lid in slam.estimate().landmark_ids
    # A landmark beyond the camera's range is not predicted in view: never charged.
    slam = filt()
    lid = int(slam.update(detections(np.array([0.1]))).created_ids[0])
    slam.lm_mean[:, slam.ids == lid, 1] = 1.0 / (2.0 * cam.max_range_m)
    for _ in range(3):
        assert slam.update(empty).deleted_ids.size == 0


def test_resample_threshold_one_resamples_even_even_weights() -> None:
    slam = FastSlam2(FastSlam2Config(n_particles=10, resample_threshold=1.0), CameraModel(), np.random.default_rng(0))
    res = slam.update(Detections.empty(CameraModel().height_px, 9))
    assert res.ancestors is not None and res.ancestors.shape == (10,)
    assert slam.diagnostics()["resampled"].tolist() == [1]


def _motion(pose: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """Paper eq. 2 without noise (the translation along the new heading)."""
    h = pose[2] + u[1] * dt
    return np.array([pose[0] + u[0] * dt * np.cos(h), pose[1] + u[0] * dt * np.sin(h), h])


def test_motion_prior_is_the_linearised_eq2_and_chains_over_two_predicts() -> None:
    # The proposal's prior N(x_hat, P): controls noise through the Jacobian of eq. 2 (by
    # finite differences here) plus the jitter; a second predict before an update
    # propagates the pending prior through the Jacobian of eq. 2 in the pose. Reversing
    # (negative speed) uses |v| for the speed noise.
    cfg = FastSlam2Config(n_particles=3, pose_jitter_m=0.01, pose_jitter_rad=0.02)
    slam = FastSlam2(cfg, CameraModel(), np.random.default_rng(26))
    start = np.array([0.4, -0.3, 2.5])
    slam.pose[:] = start
    dt, controls = 0.2, (np.array([-0.8, 0.5]), np.array([1.2, -0.7]))
    jitter = np.diag([0.01**2, 0.01**2, 0.02**2])
    mean, cov = start, np.zeros((3, 3))
    eps = 1e-7
    for u in controls:
        q = np.diag([(0.05 * abs(u[0]) + 0.01) ** 2, (0.05 * abs(u[1]) + 0.02) ** 2])
        g = np.stack([(_motion(mean, u + eps * e, dt) - _motion(mean, u, dt)) / eps for e in np.eye(2)], axis=1)
        f = np.stack([(_motion(mean + eps * e, u, dt) - _motion(mean, u, dt)) / eps for e in np.eye(3)], axis=1)
        cov = f @ cov @ f.T + g @ q @ g.T + jitter
        mean = _motion(mean, u, dt)
        slam.predict(u, dt)
    np.testing.assert_allclose(slam._prior_mean, np.broadcast_to(mean, (3, 3)), atol=1e-12)
    np.testing.assert_allclose(slam._prior_cov, np.broadcast_to(cov, (3, 3, 3)), rtol=1e-5, atol=1e-12)


def test_pose_covariance_wraps_heading_residuals_and_diversity_counts_distinct_values() -> None:
    slam = FastSlam2(FastSlam2Config(n_particles=4, appearance_gate=False), CameraModel(), np.random.default_rng(0))
    slam.update(detections(np.array([0.1])))
    # Every particle at one pose: one distinct landmark value among 4 particles.
    assert slam.landmark_diversity().tolist() == [0.25]
    slam.pose[:, 2] = [np.pi - 0.01, -np.pi + 0.01, np.pi - 0.01, -np.pi + 0.01]
    est = slam.estimate()
    assert abs(est.pose_mean[2]) == pytest.approx(np.pi)
    assert est.pose_cov[2, 2] == pytest.approx(1e-4, rel=1e-6)


def _slam_with_known_landmark(n: int, seed: int, theta: float, rho: float, **overrides) -> tuple[FastSlam2, int]:
    """A filter whose particles share one landmark anchored at the origin, direction
    ``theta`` and inverse depth ``rho`` known to 1e-4 (std), with broad turn-rate noise."""
    settings = dict(n_particles=n, map_management="none", appearance_gate=False, resample_threshold=0.0,
                    speed_noise_mps=0.1, turn_noise_radps=0.2)  # fmt: skip
    slam = FastSlam2(FastSlam2Config(**{**settings, **overrides}), CameraModel(), np.random.default_rng(seed))
    slam.update(detections(np.array([theta])))
    slot = int(np.flatnonzero(slam.active)[0])
    slam.anchor[:, slot] = 0.0
    slam.lm_mean[:, slot] = [theta, rho]
    slam.lm_cov[:, slot] = np.diag([1e-8, 1e-8])
    return slam, slot


@pytest.mark.parametrize("rho", [0.01, -0.01])
def test_a_landmark_beyond_infinity_still_localises_the_pose(rho: float) -> None:
    # localise_depth_ratio compares sigma_rho with |rho| (FastSlam2Config docstring; inf:
    # always). A landmark whose inverse depth has crossed 0 ("beyond infinity", rho < 0,
    # which the EKF reaches for distant points) is as well known as one at +100 m and
    # must refine the proposal: the heading prior's std of 0.02 rad (turn noise 0.2 rad/s
    # over 0.1 s) shrinks to the bearing's ~0.005. Measured over seeds 0-9: 0.0047-0.0049
    # for either sign; held back (compared against rho itself) it stays 0.020.
    for seed in range(3):
        slam, slot = _slam_with_known_landmark(2000, seed, 0.3, rho)
        slam.predict(np.array([0.5, 0.0]), DT_S)
        prior_sd = float(np.sqrt(slam._prior_cov[0, 2, 2]))
        assert prior_sd == pytest.approx(0.02, rel=0.01)
        res = slam.update(detections(np.array([0.3])))
        assert res.associations[0] == slam.ids[slot]
        assert slam.pose[:, 2].std() < 0.4 * prior_sd, seed


def test_fastslam2_resamples_on_the_weights_of_the_update_itself() -> None:
    # The ESS / N that decides on resampling (and is recorded) is that of the weights after
    # this update's bearings: headings spread 0.2 rad before a well-known landmark's
    # bearing leave few particles with weight, and the same update resamples. Judged on
    # the weights before the update (all equal: ESS / N = 1) it would not. Measured over
    # seeds 0-29: ESS / N 0.09-0.18.
    for seed in range(3):
        slam, _ = _slam_with_known_landmark(200, seed, 0.3, 0.25, resample_threshold=0.5)
        slam.pose[:, 2] = np.random.default_rng(100 + seed).normal(0.0, 0.2, 200)
        slam.predict(np.array([0.5, 0.0]), DT_S)
        res = slam.update(detections(np.array([0.3])))
        assert res.associations[0] >= 0
        ess = slam.diagnostics()["ess_ratio"][-1]
        assert ess < 0.3 and res.ancestors is not None, (seed, ess)
        # After resampling the weights are even again.
        assert effective_sample_size(normalise_log_weights(slam.log_weights)[0]) == pytest.approx(200.0)


def test_an_unknown_depth_landmark_is_placed_and_spread_as_one_at_the_clamped_depth() -> None:
    """``inverse_depth_to_point``: ``rho`` below ``min_rho`` (a depth still unknown, or
    "beyond infinity") is clamped; the point *and* the covariance's Jacobian are taken at
    the clamped ``rho``, so the covariance stays finite and huge along the ray instead of
    blowing up (rho = 0) or flipping behind the anchor (rho < 0)."""
    from filter.ekf_landmarks import inverse_depth_to_point

    anchor = np.array([[1.0, 2.0]] * 3)
    landmarks = np.array([[0.3, 0.0], [0.3, -0.05], [0.3, 0.02]])  # the last at min_rho
    cov = np.tile(np.diag([1e-4, 1e-4]), (3, 1, 1))
    point, pcov = inverse_depth_to_point(anchor, landmarks, cov, min_rho=0.02)
    assert np.all(np.isfinite(pcov))
    np.testing.assert_allclose(point[:2], point[[2, 2]])
    np.testing.assert_allclose(pcov[:2], pcov[[2, 2]])
    # Along the ray (theta = 0.3) the spread is rho's: sigma_rho / rho^2 = 0.01 / 4e-4 = 25 m.
    ray = np.array([np.cos(0.3), np.sin(0.3)])
    assert ray @ pcov[2] @ ray == pytest.approx(25.0**2, rel=1e-9)


def test_a_weight_below_the_float_range_keeps_its_log_ratio() -> None:
    # Without resampling, a particle 800 nats behind has a normalised weight of e^-800,
    # which is 0 as a float: its log weight must stay -800 relative to the others, not
    # become -inf for good (later evidence could not bring it back, whatever it said).
    slam = FastSlam2(FastSlam2Config(n_particles=4, resample_threshold=0.0), CameraModel(), np.random.default_rng(0))
    slam.log_weights = np.array([0.0, 0.0, 0.0, -800.0])
    slam.predict(np.array([0.0, 0.0]), DT_S)
    slam.update(detections(np.zeros(0)))
    assert np.all(np.isfinite(slam.log_weights))
    assert slam.log_weights[3] - slam.log_weights[0] == pytest.approx(-800.0)
    # The three others are what they were: log(1/3), to the bit.
    np.testing.assert_array_equal(slam.log_weights[:3], np.log(np.full(3, 1.0 / 3.0)))
