"""Filter-side rules other tests leave open (mutation review, round 3): FastSLAM 2.0's
localisation rule on ``|rho|`` and its resampling on the update's own weights, the
smoother's solved odometry and odometry floor, and the new landmarks' range band and ray
noise (``filter.initialisation``)."""

from __future__ import annotations

import numpy as np
import pytest

from envs.camera import CameraModel
from filter.fastslam2 import FastSlam2, FastSlam2Config
from filter.initialisation import RangeGuess, landmark_particles
from filter.resampling import effective_sample_size, normalise_log_weights
from tests.test_fastslam2 import detections

DT_S = 0.1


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


# ------------------------------------------------------------------- FastSLAM 2.0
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


# ----------------------------------------------------------------------- smoother
def test_solved_odometry_inverts_eq2_also_reversing_and_turning() -> None:
    # The reweighting passes take the odometry stds at the (v, omega) that eq. 2 turns into
    # each solved increment: v from the displacement along the new heading (negative when
    # reversing), omega = heading change / dt.
    gtsam = pytest.importorskip("gtsam")
    from gtsam.symbol_shorthand import X

    from filter.smoother import _solved_odometry, dead_reckon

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
    from filter.smoother import SmootherConfig, _odometry_covariances

    cfg = SmootherConfig(speed_noise_frac=0.0, speed_noise_mps=0.0, turn_noise_frac=0.0, turn_noise_radps=0.0,
                         floor_sigma_m=0.1, floor_sigma_rad=0.01)  # fmt: skip
    cov = _odometry_covariances(np.array([[0.5, 0.2], [-1.0, 0.0]]), 0.1, cfg)
    np.testing.assert_allclose(cov, np.broadcast_to(np.diag([0.01, 0.01, 1e-4]), (2, 3, 3)), rtol=1e-12, atol=0)


# ----------------------------------------------------------------- initialisation
def test_a_range_band_beyond_the_maximum_range_collapses_onto_it() -> None:
    # The band is clipped to [min_range_m, max_range_m] and, when it lies wholly outside,
    # collapses onto the clipped centre: the maximum range for a band beyond it (the
    # minimum range for one below it: tests/test_filter.py).
    pose = np.zeros((500, 3))
    xy = landmark_particles(pose, np.array([0.2, -0.3]), np.full(2, 0.01), RangeGuess(20.0, 1.0), 0.5, 2.5,
                            np.random.default_rng(0))  # fmt: skip
    np.testing.assert_allclose(np.hypot(xy[..., 0], xy[..., 1]), 2.5, rtol=1e-12)


def test_each_detection_draws_its_own_ray_direction() -> None:
    # The ray direction noise is per particle and per detection: two detections of one
    # frame do not share it (correlation measured 0.01 over 4000 particles; shared, 1).
    n = 4000
    pose = np.zeros((n, 3))
    bearing = np.array([0.2, -0.3])
    xy = landmark_particles(pose, bearing, np.full(2, 0.01), RangeGuess(1.5, 0.5), 0.5, 2.5, np.random.default_rng(1))
    noise = np.arctan2(xy[..., 1], xy[..., 0]) - bearing
    assert noise.std(axis=0) == pytest.approx([0.01, 0.01], rel=0.05)
    assert abs(np.corrcoef(noise[:, 0], noise[:, 1])[0, 1]) < 0.1
