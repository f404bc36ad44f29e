"""ParticleFilter: config, interface, input errors, numerics, determinism, a simulated run."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from filter.config import FilterConfig, did_you_mean
from filter.initialisation import RangeGuess, landmark_particles
from filter.interface import NEW_LANDMARK, SlamFilter
from filter.measurements import Detections
from filter.particle_filter import ParticleFilter
from tests.filter_sim import CAMERA, circle_run, detections_at, ring_landmarks, textures

DIAG_KEYS = {
    "ess_ratio", "unique_ancestor_ratio", "landmark_diversity", "position_spread_m",
    "heading_spread_rad", "n_landmarks", "resampled", "weight_underflow",
}


def _pf(config: FilterConfig | None = None, seed: int = 0) -> ParticleFilter:
    return ParticleFilter(config or FilterConfig.modified(n_particles=200), CAMERA, np.random.default_rng(seed))


# ------------------------------------------------------------------ config
def test_presets_switch_every_modification():
    std, mod = FilterConfig.standard(), FilterConfig.modified()
    assert (std.crossover, std.batch_update, std.quality_exponent, std.appearance_gate) == (False,) * 4
    assert (std.association, std.initialisation, std.map_management) == ("nearest", "single", "none")
    assert (mod.crossover, mod.batch_update, mod.quality_exponent, mod.appearance_gate) == (True,) * 4
    assert (mod.association, mod.initialisation, mod.map_management) == ("diversified", "pair", "gamblers_ruin")
    assert (mod.crossover_alpha, mod.crossover_prob, mod.gate_accept, mod.gate_new) == (0.5, 0.1, 3.8, 10.8)
    assert FilterConfig.modified(n_particles=50).subsample_size == 10
    assert FilterConfig.modified(n_particles=5000).subsample_size == 500
    assert FilterConfig.standard(n_particles=123).n_particles == 123
    with pytest.raises(dataclasses.FrozenInstanceError):
        mod.n_particles = 3  # type: ignore[misc]


def test_with_overrides_parses_strings_to_field_types():
    cfg = FilterConfig.modified().with_overrides(
        {"crossover": "false", "n_particles": "500", "crossover_prob": "0.3", "resampling": "residual",
         "batch_update": "0", "ess_threshold_ratio": 0.25}
    )
    assert cfg.crossover is False and cfg.batch_update is False
    assert cfg.n_particles == 500 and cfg.crossover_prob == 0.3 and cfg.resampling == "residual"
    assert cfg.ess_threshold_ratio == 0.25


@pytest.mark.parametrize(
    "overrides, match",
    [
        ({"crossovr": "true"}, "unknown FilterConfig field 'crossovr'"),
        ({"crossover": "maybe"}, "crossover"),
        ({"n_particles": "many"}, "n_particles"),
        ({"n_particles": "2.5"}, "n_particles"),
        ({"n_particles": "3"}, "n_particles must be >= 10"),
        ({"resampling": "bogus"}, "resampling must be one of"),
        ({"crossover_prob": "1.0"}, "crossover_prob"),
        ({"gate_new": "1.0"}, r"gate_new must be >= gate_accept \(3.8\), got 1.0"),
        ({"gate_accept": "20"}, r"gate_new must be >= gate_accept \(20.0\), got 10.8"),
        ({"goal_capital": "2"}, r"goal_capital must be > initial_capital \(3\), got 2"),
        ({"known_gates": "accept"}, "known_gates must be 'none' unless association is 'known'"),
        ({"sigma_inflation": "nan"}, "sigma_inflation"),
        # Its square overflowed: inf variances, NaN landmark means.
        ({"sigma_inflation": "1e300"}, r"sigma_inflation must be in \(0, 1000\]"),
        # Beyond 1 the crossover's spread grows every update: unseen landmarks ran off to 1e26 m.
        ({"crossover_alpha": "2"}, r"crossover_alpha must be in \[0, 1\], got 2.0"),
        ({"crossover_alpha": "-0.1"}, r"crossover_alpha must be in \[0, 1\]"),
        ({"n_particles": True}, "n_particles must be int"),
        # An int beyond float64's range in a float field: was an OverflowError from math.isnan.
        ({"gate_accept": 10**400}, "gate_accept must be float"),
        # Beyond int64: was an OverflowError deep in the first update (capital is int64).
        ({"initial_capital": 2**63, "goal_capital": 2**64}, "initial_capital must be an int within int64"),
        ({"goal_capital": "99999999999999999999"}, "goal_capital must be an int within int64"),
        ({"min_range_frac": "1.0"}, "min_range_frac must be < 1"),
        ({"far_range_frac": "1.5"}, r"far_range_frac must be such that .* overlaps \[min_range_frac, 1\]"),
        ({"near_range_frac": "0.01", "near_spread_frac": "0.0"}, "near_range_frac must be such that"),
        ({"near_range_frac": "0.9", "far_range_frac": "0.1"},
         r"near_range_frac must be < far_range_frac \(0.1\): the near guess nearer than the far one, got 0.9"),
        ({"near_range_frac": "0.6"}, r"near_range_frac must be < far_range_frac \(0.6\)"),
    ],
)
def test_bad_overrides_name_the_field(overrides, match):
    with pytest.raises(ValueError, match=match):
        FilterConfig.modified().with_overrides(overrides)


@pytest.mark.parametrize("overrides", [None, [("crossover", "false")], "crossover=false"])
def test_overrides_that_are_no_mapping_are_a_type_error(overrides):
    # None had raised AttributeError: 'NoneType' object has no attribute 'items'.
    with pytest.raises(TypeError, match="FilterConfig overrides must be a mapping"):
        FilterConfig.modified().with_overrides(overrides)


@pytest.mark.parametrize("field, hint", [("crossover_prb", " (did you mean 'crossover_prob'?); "),
                                         ("Sigma_Inflation", " (did you mean 'sigma_inflation'?); "),
                                         ("bogus", "'bogus'; known fields: ")])
def test_an_unknown_field_suggests_the_closest_one(field, hint):
    with pytest.raises(ValueError) as info:
        FilterConfig.modified().with_overrides({field: "1"})
    assert hint in str(info.value) and ("did you mean" in hint) == ("did you mean" in str(info.value))


@pytest.mark.parametrize("field", ["speed_noise_frac", "speed_noise_mps", "turn_noise_frac", "turn_noise_radps"])
def test_odometry_noise_stds_have_the_bound_fastslam2_has(field: str) -> None:
    """The particle filters' odometry-noise stds (m/s, rad/s, or per unit) lie in
    [0, ``MAX_NOISE_STD`` = 1e6], as FastSLAM 2.0's: ``speed_noise_mps = 1e200`` had been
    accepted and given inf and NaN landmark covariances from the first predict."""
    from filter import fastslam2
    from filter.config import MAX_NOISE_STD

    assert fastslam2.MAX_NOISE_STD == MAX_NOISE_STD == 1e6
    with pytest.raises(ValueError, match=rf"FilterConfig.{field} must be in \[0, 1e\+06\], got 1e\+200"):
        FilterConfig.modified(**{field: 1e200})
    assert getattr(FilterConfig.standard(**{field: MAX_NOISE_STD}), field) == MAX_NOISE_STD


@pytest.mark.parametrize("field", [1, None, 2.5, ("crossover",)])
def test_an_unknown_field_that_is_no_string_is_a_value_error_naming_it(field: object) -> None:
    """A key that is no string is an unknown field like any other: the "did you mean"
    hint had called ``.lower()`` on it (AttributeError: 'int' object has no attribute 'lower')."""
    with pytest.raises(ValueError, match=rf"unknown FilterConfig field {re.escape(repr(field))}; known fields: "):
        FilterConfig.modified().with_overrides({field: "1"})
    assert did_you_mean(3, ["a", "b"]) == "" and did_you_mean("b", ["b", 3, None]) == " (did you mean 'b'?)"


# --------------------------------------------------------------- interface
def test_meets_the_slam_filter_protocol_and_starts_at_the_origin():
    pf = _pf()
    for name in ("predict", "update", "estimate", "snapshot", "diagnostics"):
        assert callable(getattr(pf, name)) and name in SlamFilter.__dict__
    est = pf.estimate()
    np.testing.assert_array_equal(est.pose_mean, [0.0, 0.0, 0.0])
    assert est.landmark_ids.shape == (0,) and est.landmark_means.shape == (0, 2)
    assert est.landmark_covs.shape == (0, 2, 2)
    assert pf.diagnostics().keys() == DIAG_KEYS
    snap = pf.snapshot()
    assert snap.pose.shape == (200, 3) and snap.landmarks.shape == (200, 0, 2)
    assert snap.weights.sum() == pytest.approx(1.0)


@pytest.mark.parametrize(
    "odometry, dt, match",
    [
        (np.zeros(3), 0.1, "odometry must be a"),
        (np.array([np.nan, 0.0]), 0.1, "NaN"),
        ("fast", 0.1, "odometry must be a"),
        (np.zeros(2), 0.0, "dt_s"),
        (np.zeros(2), -0.1, "dt_s"),
        (np.zeros(2), float("nan"), "dt_s"),
        (np.zeros(2), "soon", "dt_s"),
        # A numeric string is no number either (float("0.1") took it as 0.1 s).
        (np.zeros(2), "0.1", "dt_s must be a number, got '0.1'"),
        (np.zeros(2), np.array("0.1"), "dt_s must be a number"),
        # Finite, but the poses' covariance would overflow.
        (np.array([1e300, 0.0]), 0.1, "exceeds"),
        (np.array([0.0, -1e300]), 0.1, "exceeds"),
        (np.zeros(2), 1e308, "dt_s"),
    ],
)
def test_bad_predict_inputs_raise_value_error(odometry, dt, match):
    with pytest.raises(ValueError, match=match):
        _pf().predict(odometry, dt)


def test_bad_update_inputs():
    pf = _pf()
    with pytest.raises(TypeError, match="Detections"):
        pf.update({"bearing_rad": [0.1]})  # type: ignore[arg-type]
    wide = detections_at(np.array([0.1]), 0.01, textures(1)).templates
    bad = Detections(np.array([0.1]), np.array([0.01]), np.array([150.0]), np.array([10.0]),
                     np.ones(1, np.int8), np.zeros((1, CAMERA.height_px, 5), np.float32))
    with pytest.raises(ValueError, match="template_width_px"):
        pf.update(bad)
    assert wide.shape[2] == 9
    # Without appearance the template size does not matter.
    assert _pf(FilterConfig.standard(n_particles=50)).update(bad).associations[0] == NEW_LANDMARK
    # Templates are checked where they enter: the filter's appearance test trusts them.
    nan_patch = wide.copy()
    nan_patch[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="templates"):
        Detections(np.array([0.1]), np.array([0.01]), np.array([150.0]), np.array([10.0]), np.ones(1, np.int8), nan_patch)
    rest = (np.array([150.0]), np.array([10.0]), np.ones(1, np.int8), wide)
    with pytest.raises(ValueError, match="bearing_rad must be real numbers"):
        Detections(np.array([0.1 + 0.2j]), np.array([0.01]), *rest)
    with pytest.raises(ValueError, match="sigma_rad must be real numbers"):
        Detections(np.array([0.1]), np.array([0.01 + 0j]), *rest)
    # A sigma whose square underflows would void every weighting.
    with pytest.raises(ValueError, match=r"sigma_rad must lie in \[1e-12, 6.28319\] rad"):
        Detections(np.array([0.1]), np.array([1e-200]), *rest)
    # Beyond a full turn a bearing says nothing; near 1e200 its square overflowed.
    for sigma in (7.0, 1e200, np.inf, np.nan):
        with pytest.raises(ValueError, match=r"sigma_rad must lie in \[1e-12, 6.28319\] rad"):
            Detections(np.array([0.1]), np.array([sigma]), *rest)
    assert Detections(np.array([0.1]), np.array([2 * np.pi]), *rest).sigma_rad[0] == 2 * np.pi
    good = dict(bearing_rad=np.array([0.1]), sigma_rad=np.array([0.01]), column_px=np.array([150.0]),
                contrast=np.array([10.0]), polarity=np.ones(1, np.int8), templates=wide)
    for field, value, match in (
        ("contrast", np.array([np.nan]), "contrast must be finite and >= 0"),
        ("contrast", np.array([-5.0]), "contrast must be finite and >= 0"),
        ("polarity", np.array([7.5]), "polarity must be"),
        ("column_px", np.array(["x"]), "column_px must be real numbers"),
        ("column_px", np.array([np.inf]), "column_px contains inf"),
        ("frame_quality", "0.5", "frame_quality must be a number"),
        ("frame_quality", 1.5, "frame_quality must be a number in"),
    ):
        with pytest.raises(ValueError, match=match):
            Detections(**{**good, field: value})
    # Lists become the documented arrays; a NaN column (no image) is allowed.
    d = Detections(**{**good, "bearing_rad": [0.1], "polarity": [-1], "column_px": [np.nan], "frame_quality": 1})
    assert d.bearing_rad.dtype == np.float64 and d.polarity.dtype == np.int8 and isinstance(d.frame_quality, float)


def test_heading_is_averaged_on_the_circle():
    pf = _pf(FilterConfig.standard(n_particles=400, turn_noise_radps=0.05, turn_noise_frac=0.0))
    pf.predict(np.array([0.0, np.pi]), 1.0)  # headings scatter around +-pi
    snap = pf.snapshot()
    assert np.any(snap.pose[:, 2] > 3.0) and np.any(snap.pose[:, 2] < -3.0)
    est = pf.estimate()
    assert abs(abs(est.pose_mean[2]) - np.pi) < 0.01
    assert est.pose_cov[2, 2] == pytest.approx(0.05**2, rel=0.3)


def test_mean_heading_is_never_minus_pi():
    # Headings pi and -pi + 1 ulp: their sines sum to -4.4e-16 and arctan2 of that over a
    # cosine sum of -2 rounds to exactly -pi, outside (-pi, pi].
    pf = _pf(FilterConfig.standard(n_particles=10))
    pf._state.pose[:, 2] = np.resize([np.pi, np.nextafter(-np.pi, 0.0)], 10)
    heading = pf.estimate().pose_mean[2]
    assert -np.pi < heading <= np.pi
    assert heading == pytest.approx(np.pi)


def test_same_seed_same_run_and_different_seed_differs():
    landmarks = ring_landmarks()

    def run(seed: int) -> np.ndarray:
        pf = _pf(seed=seed)
        for f in circle_run(landmarks, 30):
            pf.predict(f.odometry, f.dt_s)
            pf.update(f.detections)
        est = pf.estimate()
        return np.concatenate([est.pose_mean, est.landmark_means.ravel()])

    np.testing.assert_array_equal(run(1), run(1))
    assert not np.array_equal(run(1), run(2))


def test_total_weight_underflow_is_flagged_and_recovered():
    # (sigma * sigma_inflation)^2 underflows to 0: every log-likelihood is -inf or NaN.
    pf = _pf(FilterConfig.standard(n_particles=100, sigma_inflation=1e-190))
    tmpl = textures(1)
    pf.update(detections_at(np.array([0.1]), 0.01, tmpl))
    pf.predict(np.array([0.3, 0.0]), 0.1)
    res = pf.update(detections_at(np.array([0.1]), 0.01, tmpl))
    diag = pf.diagnostics()
    assert res.associations[0] >= 0
    assert diag["weight_underflow"].tolist() == [0.0, 1.0]
    assert diag["ess_ratio"][1] == 0.0  # no particle kept a weight, whatever the reset gives
    snap = pf.snapshot()
    np.testing.assert_allclose(snap.weights, 1.0 / 100)
    est = pf.estimate()
    assert np.all(np.isfinite(est.pose_mean)) and np.all(np.isfinite(est.landmark_means))
    assert all(np.all(np.isfinite(v[~np.isnan(v)])) for v in diag.values())


def test_capacity_doubles_and_ids_stay_stable():
    pf = _pf(FilterConfig.modified(n_particles=50, initial_capacity=1, map_management="none"))
    tmpl = textures(6)
    first = pf.update(detections_at(np.array([0.4]), 0.01, tmpl[:1]))
    est0 = pf.estimate()
    second = pf.update(detections_at(np.linspace(-0.45, 0.0, 5), 0.01, tmpl[1:]))
    assert first.created_ids.tolist() == [0, 1]
    assert second.created_ids.tolist() == list(range(2, 12))
    est = pf.estimate()
    assert est.landmark_ids.tolist() == list(range(12))
    assert pf.landmark_diversity().shape == (12,)
    # The first pair survived the growth (its particles were resampled, not lost).
    assert np.all(np.abs(est.landmark_means[:2] - est0.landmark_means) < 3.0)


def test_weights_kept_without_resampling_stay_in_log_space():
    """Weights far below 1e-300 keep their ratios: a particle 5000 log units behind is
    not raised to -690 (log 1e-300), so opposite evidence later balances it exactly."""
    n = 20
    cfg = FilterConfig.modified(n_particles=n, resample_always=False, ess_threshold_ratio=0.3, crossover=False)
    pf = _pf(cfg)
    st = pf._state
    slot = st.allocate(1)
    st.activate(slot, np.array([0]))
    # One landmark at bearing 0 for half the particles, 0.5 rad for the other half.
    st.lm[slot[0]] = 5.0 * np.exp(1j * np.where(np.arange(n) < n // 2, 0.0, 0.5))
    half_precision = np.array([0.5 / 0.005**2])  # 0.5 rad off: log-likelihood -5000
    ess, ancestors, _ = pf._weight_and_resample(np.array([0.0]), half_precision, slot, np.ones(1))
    assert ancestors is None and ess == pytest.approx(0.5)
    np.testing.assert_allclose(st.log_weights[n // 2 :], -5000.0)
    pf._weight_and_resample(np.array([0.5]), half_precision, slot, np.ones(1))
    np.testing.assert_allclose(st.log_weights, 0.0, atol=1e-9)  # the two halves are even again


def test_ess_threshold_skips_resampling_when_weights_are_even():
    cfg = FilterConfig.standard(n_particles=100, resample_always=False, ess_threshold_ratio=0.01)
    pf = _pf(cfg)
    tmpl = textures(1)
    pf.update(detections_at(np.array([0.1]), 0.01, tmpl))
    pf.update(detections_at(np.array([0.1]), 0.5, tmpl))  # a flat likelihood: ESS ~ N
    diag = pf.diagnostics()
    assert diag["resampled"].tolist() == [0.0, 0.0]
    assert diag["ess_ratio"][1] > 0.9 and diag["unique_ancestor_ratio"][1] == 1.0


# -------------------------------------------------------------- a simulated run
@pytest.fixture(scope="module")
def circle_runs():
    """Standard and modified presets, N = 300, 300 steps (1.9 laps of a 2 m circle), seeds
    0-5 (world and filter seed alike); both tests below judge all six."""
    landmarks = ring_landmarks()
    out = {}
    for name, make in (("standard", FilterConfig.standard), ("modified", FilterConfig.modified)):
        for seed in range(6):
            pf = ParticleFilter(make(n_particles=300), CAMERA, np.random.default_rng(seed))
            for f in circle_run(landmarks, 300, seed=seed):
                pf.predict(f.odometry, f.dt_s)
                pf.update(f.detections)
            out[name, seed] = (pf, f.pose, landmarks)
    return out


def test_standard_landmark_diversity_collapses_and_modified_does_not(circle_runs):
    def final_diversity(name: str, seed: int) -> float:
        pf = circle_runs[name, seed][0]
        return float(np.nanmean(pf.diagnostics()["landmark_diversity"][-50:]))

    seeds = range(6)
    std = np.array([final_diversity("standard", s) for s in seeds])
    mod = np.array([final_diversity("modified", s) for s in seeds])
    # Measured over seeds 0-9: standard 0.003-0.008; modified 0.11-0.36, median 0.29. One
    # seed's value moves with any change to the random stream (an extra draw took seed 0
    # from 0.11 to 0.035), so the modified preset is judged by its median, and per seed
    # only against the standard's.
    assert np.all(std < 0.02)
    assert np.median(mod) > 0.15
    assert np.all(mod > 3.0 * std)


def test_modified_run_tracks_the_pose_and_maps_the_landmarks(circle_runs):
    # Measured with the modified preset over seeds 0-89, and over seeds 0-5 under 1-5 extra
    # draws before the association sub-sample (126 runs). One run's landmark RMSE has a long
    # tail (0.48-2.87 m, 5 of 90 seeds above 2.0 m: a landmark or two mapped off its ring;
    # seed 16 at 2.87 m, and seed 1 at 2.54 m after one extra draw, against the former
    # per-seed bound of 2.5 m), as has its count of resampling steps (216-299 of 300;
    # seeds 5, 7, 16, 60 at or below the former per-seed 250): the former checks of seeds 0
    # and 1 failed 4 of 90 seeds, about one stream shift in 11. So the map and the
    # resampling rate are judged on the median of seeds 0-5 (RMSE median 1.02-1.40 m,
    # resampled median 292-299 over the six stream shifts), each seed only against a gross
    # failure (RMSE 4 m, 150 resamplings); the position error stays per seed (0.017-0.37 m
    # over the 126 runs, bound 0.6 m).
    rmse, resampled = [], []
    for seed in range(6):
        pf, pose, landmarks = circle_runs["modified", seed]
        est = pf.estimate()
        assert np.hypot(*(est.pose_mean[:2] - pose[:2])) < 0.6
        dist = np.linalg.norm(est.landmark_means[:, None] - landmarks[None], axis=2)
        # Every true landmark has an estimate (best estimate per true landmark).
        rmse.append(float(np.sqrt(np.mean(dist.min(axis=0) ** 2))))
        diag = pf.diagnostics()
        assert all(v.shape == (300,) for v in diag.values())
        resampled.append(int(diag["resampled"].sum()))
        assert diag["weight_underflow"].sum() == 0
        np.testing.assert_allclose(pf.landmark_diversity().mean(), diag["landmark_diversity"][-1])
    assert np.median(rmse) < 2.0 and max(rmse) < 4.0, rmse
    assert np.median(resampled) > 270 and min(resampled) > 150, resampled


def test_diversity_tracking_off_changes_nothing_but_the_diagnostic():
    landmarks = ring_landmarks()

    def run(track: bool):
        pf = _pf(FilterConfig.modified(n_particles=200, track_diversity=track), seed=4)
        for f in circle_run(landmarks, 40):
            pf.predict(f.odometry, f.dt_s)
            pf.update(f.detections)
        return pf

    on, off = run(True), run(False)
    np.testing.assert_array_equal(on.snapshot().landmarks, off.snapshot().landmarks)
    np.testing.assert_array_equal(on.estimate().pose_mean, off.estimate().pose_mean)
    assert np.all(np.isnan(off.landmark_diversity())) and np.all(np.isnan(off.diagnostics()["landmark_diversity"]))
    assert np.all(on.landmark_diversity() > 0)


@pytest.mark.parametrize("capacity", [16, 1])
def test_landmark_diversity_is_the_exact_count_of_distinct_particle_values(capacity: int):
    # The lineage bookkeeping (int32 labels, active prefix only) against np.unique on the
    # particle values themselves, after resampling, crossover, creation and deletion; with
    # capacity 1 the slots also grow (to 8) during the run, which must keep the
    # crossover's label band.
    landmarks = ring_landmarks()
    pf = _pf(FilterConfig.modified(n_particles=200, initial_capacity=capacity), seed=5)
    for f in circle_run(landmarks, 60, seed=5):
        pf.predict(f.odometry, f.dt_s)
        pf.update(f.detections)
        snap = pf.snapshot()
        exact = [np.unique(snap.landmarks[:, i], axis=0).shape[0] / 200 for i in range(snap.landmark_ids.size)]
        np.testing.assert_allclose(pf.landmark_diversity(), exact)


# ------------------------------------------------------- weights and estimates
def _four_groups_filter(**overrides) -> ParticleFilter:
    """20 particles at the origin holding one landmark 5 m away at bearing 0, 0.1, 0.2 or
    0.3 rad (groups of 5), weights kept unless ESS/N < 0.3, no crossover."""
    n = 20
    cfg = FilterConfig.modified(
        n_particles=n, resample_always=False, ess_threshold_ratio=0.3, crossover=False, **overrides
    )
    pf = _pf(cfg)
    st = pf._state
    slot = st.allocate(1)
    st.activate(slot, np.array([0]))
    st.lm[slot[0]] = 5.0 * np.exp(1j * 0.1 * (np.arange(n) // 5))
    return pf


def test_resampling_and_total_underflow_leave_uniform_log_weights():
    pf = _four_groups_filter()
    st = pf._state
    slot = st.active_slots()
    # z = 0.3, sigma 0.2: log-likelihoods -1.125, -0.5, -0.125, 0 by group; ESS/N ~0.9, kept.
    _, ancestors, _ = pf._weight_and_resample(np.array([0.3]), np.array([12.5]), slot, np.ones(1))
    assert ancestors is None and np.ptp(st.log_weights) == pytest.approx(1.125)
    # z = 0, sigma 0.005: only group 0 keeps weight, ESS/N = 0.25 < 0.3: resampled, and the
    # copies carry uniform weights (the old log weights belonged to other particles).
    _, ancestors, _ = pf._weight_and_resample(np.array([0.0]), np.array([2e4]), slot, np.ones(1))
    assert ancestors is not None and np.all(ancestors < 5)
    np.testing.assert_array_equal(st.log_weights, 0.0)
    np.testing.assert_array_equal(pf.snapshot().weights, 1.0 / 20)

    pf = _four_groups_filter()
    st = pf._state
    pf._weight_and_resample(np.array([0.3]), np.array([12.5]), slot, np.ones(1))
    assert np.ptp(st.log_weights) > 1.0
    # An infinite precision makes every log-likelihood -inf: reset to uniform.
    _, ancestors, underflow = pf._weight_and_resample(np.array([0.05]), np.array([np.inf]), slot, np.ones(1))
    assert underflow and ancestors is None
    np.testing.assert_array_equal(st.log_weights, 0.0)


def test_an_update_that_does_not_resample_does_not_cross_over():
    pf = _pf(FilterConfig.modified(n_particles=100))
    pf.update(detections_at(np.array([0.1]), 0.003, textures(1)))
    before = pf.snapshot().landmarks
    result = pf.update(Detections.empty(CAMERA.height_px, pf.config.template_width_px))
    assert result.ancestors is None and result.deleted_ids.size == 0
    np.testing.assert_array_equal(pf.snapshot().landmarks, before)


def test_nearest_association_uses_the_weighted_mean_landmark():
    """18 of 20 particles hold the landmark at 0.3 rad with log weight -50, 2 at 0 with
    log weight 0: the weighted mean is at ~0 rad, the plain mean at 0.27. A detection at
    0 is associated (eta ~0 at the weighted mean; ~9 at the plain one, ambiguous)."""
    n = 20
    pf = _pf(FilterConfig.standard(n_particles=n))
    st = pf._state
    slot = st.allocate(1)
    st.activate(slot, np.array([0]))
    heavy = np.arange(n) < 2
    st.lm[slot[0]] = 5.0 * np.exp(1j * np.where(heavy, 0.0, 0.3))
    st.log_weights = np.where(heavy, 0.0, -50.0)
    assert pf.update(detections_at(np.array([0.0]), 0.003, textures(1))).associations[0] == 0


def test_estimates_and_diagnostics_use_the_particle_weights():
    """With weights kept between resamplings (ESS/N threshold 0.2), every update's estimate
    and spread diagnostics are the weighted figures of the snapshot, and the unique-ancestor
    ratio is that of the update's ancestors."""
    cfg = FilterConfig.modified(n_particles=200, resample_always=False, ess_threshold_ratio=0.2)
    pf = _pf(cfg, seed=3)
    uneven = 0
    for f in circle_run(ring_landmarks(), 40, seed=3):
        pf.predict(f.odometry, f.dt_s)
        result = pf.update(f.detections)
        snap, est, diag = pf.snapshot(), pf.estimate(), pf.diagnostics()
        w, pose, lm = snap.weights, snap.pose, snap.landmarks
        uneven += np.ptp(w) > 1e-3 / 200
        heading = np.angle(w @ np.exp(1j * pose[:, 2]))
        np.testing.assert_allclose(est.pose_mean, [w @ pose[:, 0], w @ pose[:, 1], heading], atol=1e-12)
        resid = pose - est.pose_mean
        resid[:, 2] = np.angle(np.exp(1j * resid[:, 2]))
        np.testing.assert_allclose(est.pose_cov, np.einsum("n,ni,nj->ij", w, resid, resid), atol=1e-12)
        lm_mean = np.einsum("n,nli->li", w, lm)
        np.testing.assert_allclose(est.landmark_means, lm_mean, atol=1e-9)
        d = lm - lm_mean
        np.testing.assert_allclose(est.landmark_covs, np.einsum("n,nli,nlj->lij", w, d, d), atol=1e-9)
        xy = pose[:, :2] - w @ pose[:, :2]
        assert diag["position_spread_m"][-1] == pytest.approx(np.sqrt(w @ (xy**2).sum(axis=1)), rel=1e-9)
        resultant = abs(w @ np.exp(1j * pose[:, 2]))
        assert diag["heading_spread_rad"][-1] == pytest.approx(np.sqrt(-2.0 * np.log(resultant)), rel=1e-6)
        ratio = 1.0 if result.ancestors is None else np.unique(result.ancestors).size / 200
        assert diag["unique_ancestor_ratio"][-1] == ratio
    assert uneven >= 10 and 0 < diag["resampled"].sum() < 40  # both kinds of update occurred


# ---------------------------------------------------------- initialisation (§6)
def test_new_landmark_particles_fill_the_range_band_clipped_to_the_camera():
    from filter.initialisation import RangeGuess, landmark_particles

    n = 4000
    pose = np.zeros((n, 3))
    bearing = np.array([0.2, -0.4])
    sigma = np.array([0.01, 0.01])

    def particles(guess: RangeGuess) -> np.ndarray:
        xy = landmark_particles(pose, bearing, sigma, guess, 0.5, 2.5, np.random.default_rng(1))
        assert xy.shape == (n, 2, 2)
        # In front of the camera along each detection's ray (within ~4 sigma of it).
        assert np.all(xy[..., 0] * np.cos(bearing) + xy[..., 1] * np.sin(bearing) > 0.99 * np.hypot(*xy.T).T)
        return np.hypot(xy[..., 0], xy[..., 1])

    r = particles(RangeGuess(1.0, 2.0))  # [-1, 3] clipped to [0.5, 2.5]
    assert r.min() >= 0.5 - 1e-9 and r.max() <= 2.5 + 1e-9
    assert r.min() < 0.52 and r.max() > 2.48  # the whole clipped band, uniformly
    assert abs(np.corrcoef(r[:, 0], r[:, 1])[0, 1]) < 0.1  # each detection its own draw
    # A band entirely below the minimum range puts every particle at the minimum range.
    np.testing.assert_allclose(particles(RangeGuess(0.1, 0.05)), 0.5, rtol=1e-12)


def test_new_landmark_ray_noise_is_the_inflated_detection_sigma():
    # From the start pose, every particle's landmark bearing is the detection's bearing
    # plus N(0, (sigma * sigma_inflation)^2): 0.01 * 3.
    pf = _pf(FilterConfig.standard(n_particles=4000, sigma_inflation=3.0))
    pf.update(detections_at(np.array([0.1]), 0.01, textures(1)))
    lm = pf.snapshot().landmarks[:, 0]
    angle = np.arctan2(lm[:, 1], lm[:, 0])
    assert angle.mean() == pytest.approx(0.1, abs=0.003)
    assert angle.std() == pytest.approx(0.03, rel=0.05)


def test_a_range_band_beyond_the_maximum_range_collapses_onto_it() -> None:
    # The band is clipped to [min_range_m, max_range_m] and, when it lies wholly outside,
    # collapses onto the clipped centre: the maximum range for a band beyond it (the
    # minimum range for one below it: the test above).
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


# --------------------------------------------------------------- motion (eq. 2)
def test_motion_noise_scales_with_the_magnitude_of_reversed_controls():
    from filter.motion import OdometryNoise, propagate

    n = 20000
    pose = np.zeros((n, 3))
    noise = OdometryNoise(speed_frac=0.1, speed_mps=0.05, turn_frac=0.2, turn_radps=0.01)
    propagate(pose, -1.0, -0.5, 1.0, noise, np.random.default_rng(2))
    phi = pose[:, 2]
    # The translation follows the new heading, by the particle's (signed) speed.
    step = pose[:, 0] * np.cos(phi) + pose[:, 1] * np.sin(phi)
    np.testing.assert_allclose(pose[:, :2], step[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=1), atol=1e-12)
    # std = frac * |control| + constant: 0.1 * 1 + 0.05 and 0.2 * 0.5 + 0.01 (se ~0.5 %).
    assert step.mean() == pytest.approx(-1.0, abs=0.005) and step.std() == pytest.approx(0.15, rel=0.03)
    assert phi.mean() == pytest.approx(-0.5, abs=0.005) and phi.std() == pytest.approx(0.11, rel=0.03)


def test_detections_validation_edges():
    good = dict(bearing_rad=np.array([0.1, -0.2]), sigma_rad=np.array([0.01, 0.01]), column_px=np.array([150.0, 80.0]),
                contrast=np.array([10.0, 3.0]), polarity=np.array([1, -1], np.int8),
                templates=np.zeros((2, 4, 3), np.float32))  # fmt: skip
    for field, value, match in (
        ("bearing_rad", np.array(0.1), "bearing_rad must be 1-D"),
        ("bearing_rad", np.array([0.1, np.nan]), "bearing_rad contains NaN"),
        ("polarity", np.array([1], np.int8), r"polarity must have shape \(2,\)"),
        ("templates", np.zeros((3, 4, 3), np.float32), r"templates must have shape \(2, H, T\)"),
        ("templates", np.zeros((2, 4, 3), np.complex64), "templates must be real numbers"),
        ("frame_quality", True, "frame_quality must be a number"),
    ):
        with pytest.raises(ValueError, match=match):
            Detections(**{**good, field: value})
    # The documented bounds are inclusive: sigma = MIN_SIGMA_RAD and frame quality 0.
    from filter.measurements import MIN_SIGMA_RAD

    edge = Detections(**{**good, "sigma_rad": np.full(2, MIN_SIGMA_RAD), "frame_quality": 0})
    assert edge.frame_quality == 0.0 and type(edge.frame_quality) is float
    empty = Detections.empty(4, 3, frame_quality=0.25)
    assert len(empty) == 0 and empty.frame_quality == 0.25 and empty.templates.shape == (0, 4, 3)


def test_detections_cast_templates_and_wrap_only_bearings_outside_the_half_open_interval():
    good = dict(bearing_rad=np.array([0.1, -0.2]), sigma_rad=np.array([0.01, 0.01]), column_px=np.array([150.0, 80.0]),
                contrast=np.array([10.0, 3.0]), polarity=np.array([1, -1], np.int8))  # fmt: skip
    listed = Detections(**good, templates=np.full((2, 4, 3), 7).tolist())
    assert listed.templates.dtype == np.float32 and np.all(listed.templates == 7.0)
    assert Detections(**good, templates=np.zeros((2, 4, 3), np.uint8)).templates.dtype == np.float32
    # Finite as float64, inf as the float32 the filters store: refused where it enters.
    with pytest.raises(ValueError, match="templates must be finite"):
        Detections(**good, templates=np.full((2, 4, 3), 1e39))
    inside = np.array([np.pi, -np.pi + 1e-9, 0.1 + 2e-17])
    kept = Detections(**{**good, "bearing_rad": inside, "sigma_rad": np.full(3, 0.01), "column_px": np.zeros(3),
                         "contrast": np.ones(3), "polarity": np.ones(3, np.int8)}, templates=np.zeros((3, 4, 3)))
    assert kept.bearing_rad.tobytes() == inside.tobytes()  # bit for bit
    outside = np.array([4.0, -np.pi, 2 * np.pi + 0.1])
    wrapped = Detections(**{**good, "bearing_rad": outside, "sigma_rad": np.full(3, 0.01), "column_px": np.zeros(3),
                            "contrast": np.ones(3), "polarity": np.ones(3, np.int8)}, templates=np.zeros((3, 4, 3)))
    np.testing.assert_allclose(wrapped.bearing_rad, [4.0 - 2 * np.pi, np.pi, 0.1], atol=1e-12)


def test_a_bearing_outside_the_field_of_view_is_refused_not_mapped_anew_at_every_sighting():
    from filter.measurements import FOV_TOLERANCE_SIGMAS

    half = 0.5 * CAMERA.hfov_rad
    for cfg in (FilterConfig.standard(n_particles=50), FilterConfig.modified(n_particles=50)):
        pf = _pf(cfg)
        # Noise on an edge at the border: just past the edge, within the tolerance, is taken.
        edge = half + 0.9 * FOV_TOLERANCE_SIGMAS * 0.01
        assert pf.update(detections_at(np.array([edge, 0.0]), 0.01, textures(2))).created_ids.size >= 2
        with pytest.raises(ValueError, match=r"detection 1 has bearing -0\.9000 rad, outside the camera's field of view"):
            pf.update(detections_at(np.array([0.0, -0.9]), 0.01, textures(2)))
        with pytest.raises(ValueError, match="field of view"):
            pf.update(detections_at(np.array([np.pi]), 0.01, textures(1)))


def test_ragged_detection_fields_and_bad_empty_frames_are_refused_by_name():
    # Before: numpy's "setting an array element with a sequence ... inhomogeneous shape"
    # from np.shape, and Detections.empty(-1, 9) numpy's "negative dimensions".
    good = dict(bearing_rad=[0.1], sigma_rad=[0.01], column_px=[150.0], contrast=[10.0], polarity=[1],
                templates=np.zeros((1, 4, 3)))
    for field, ragged in (("templates", [[[1, 2], [3]]]), ("bearing_rad", [[0.1], [0.2, 0.3]]), ("polarity", [[1], [1, -1]])):
        with pytest.raises(ValueError, match=rf"Detections.{field} must be an array, got a ragged sequence"):
            Detections(**{**good, field: ragged})
    for args, name in (((-1, 9), "height_px"), ((4, 9.5), "template_width_px"), ((4, 0), "template_width_px"),
                       ((True, 9), "height_px"), (("4", 9), "height_px")):
        with pytest.raises(ValueError, match=rf"Detections.empty: {name} must be an integer >= 1, got"):
            Detections.empty(*args)
    assert Detections.empty(np.int64(4), 3).templates.shape == (0, 4, 3)
