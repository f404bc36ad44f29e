"""The particle filter's weighting and its wiring, checked number for number.

Each test pins one rule of ``filter.particle_filter`` that a statistical end-to-end run
only detects by chance: the ``Q`` exponent of eq. 6 (``log w += Q * loglik``), the wrap
of the bearing innovation across +-pi, the composition of the sequential update's
resamplings (and batch vs sequential weighting), the near/far pseudo-range bands,
the quality reported for an appearance-rejected detection, the smallest ESS a sequential
update records and the weights it leaves after a resampling, and the resampling threshold
(exactly at it, and the default on demand).
"""

from __future__ import annotations

import numpy as np
import pytest

from envs.camera import wrap_angle
from filter.association import bearing_innovation, predicted_bearings
from filter.config import FilterConfig
from filter.interface import APPEARANCE_REJECTED
from filter.particle_filter import ParticleFilter
from filter.vision.quality import uiqi_rows
from tests.filter_sim import CAMERA, SIGMA, detections_at, filter_with_landmarks, template_at_quality, textures


# ------------------------------------------------------------- eq. 6 with w^Q
@pytest.mark.parametrize("quality_exponent", [True, False])
def test_log_weights_gain_q_times_the_bearing_log_likelihood(quality_exponent: bool) -> None:
    """One landmark, particle n at bearing b_n in [-6, 6] mrad; a detection at 1 mrad,
    sigma 3 mrad, whose template matches the stored one at Q ~ 0.6. Not resampled (ESS
    threshold 1e-9), so the log weights are exactly ``Q^e * -(z - b_n)^2 / (2 sigma^2)``
    shifted to a maximum of 0 (spanning ~2.7 * Q, so Q = 0.6 against 1 differs by ~1.1)."""
    n, sigma, z = 20, 0.003, 0.001
    b = np.linspace(-0.006, 0.006, n)
    stored = textures(1)
    seen = template_at_quality(stored, 0.6, np.random.default_rng(3)).astype(np.float32)
    cfg = FilterConfig.modified(
        n_particles=n, quality_exponent=quality_exponent, resample_always=False, ess_threshold_ratio=1e-9
    )
    pf = filter_with_landmarks(cfg, [b], stored)
    res = pf.update(detections_at(np.array([z]), sigma, seen))
    assert res.associations[0] == 0 and res.ancestors is None
    q = uiqi_rows(stored.reshape(1, -1), seen.reshape(1, -1))[0]
    assert 0.45 < q < 0.75
    assert res.quality[0] == pytest.approx(q, abs=1e-12)
    expected = -((z - b) ** 2) / (2.0 * sigma**2) * (q if quality_exponent else 1.0)
    np.testing.assert_allclose(pf._state.log_weights, expected - expected.max(), rtol=0, atol=1e-9)


# ------------------------------------------------------- the innovation's wrap
def test_bearing_innovation_is_the_wrapped_difference_to_the_predicted_bearing() -> None:
    """Random poses (every heading) and landmarks all around: ``z - h(x)`` wrapped, as
    ``predicted_bearings`` gives ``h``; a robot heading near pi with a landmark across
    the world's -x axis is the case an unwrapped difference gets 2 pi wrong."""
    rng = np.random.default_rng(0)
    n, p = 500, 3
    pose = np.column_stack([rng.uniform(-5, 5, n), rng.uniform(-5, 5, n), rng.uniform(-np.pi, np.pi, n)])
    lm = rng.uniform(-10, 10, (p, n)) + 1j * rng.uniform(-10, 10, (p, n))
    z = rng.uniform(-0.5, 0.5, p)
    nu = bearing_innovation(z, pose, lm)
    pred, _ = predicted_bearings(pose[None, :, :], np.stack([lm.real, lm.imag], axis=-1))
    np.testing.assert_allclose(nu, wrap_angle(z[:, None] - pred), rtol=0, atol=1e-12)
    assert np.all(np.abs(nu) <= np.pi)

    # Heading pi - 0.05, landmark 5 m away at world angle pi + 0.05 (atan2 gives -pi + 0.05):
    # its robot-frame bearing is 0.1, so a measurement of 0.1 has zero innovation.
    seam = np.array([[0.0, 0.0, np.pi - 0.05]])
    on_seam = np.array([[5.0 * np.exp(1j * (np.pi + 0.05))]])
    assert bearing_innovation(np.array([0.1]), seam, on_seam)[0, 0] == pytest.approx(0.0, abs=1e-12)


# ----------------------------------------------- sequential vs batch weighting
@pytest.mark.parametrize("batch", [False, True])
def test_sequential_update_composes_its_resamplings_and_batch_weighs_once(batch: bool) -> None:
    """40 particles at the origin, two landmarks at +-0.2 rad. Landmark A fits its
    detection (error 0) in particles 0-19, landmark B in particles 0-9 and 20-29; every
    other particle is 10 sigma off (weight e^-50). Only particles 0-9 fit both.

    Sequential: weighting A gives ESS/N = 0.5, systematic resampling copies each of 0-19
    twice, B then fits half of those copies: ESS/N 0.5 again. Batch: one weighting by
    both, ESS/N = 10/40 = 0.25. Either way every particle after the update descends from
    one of 0-9 (the resamplings composed), so both landmarks sit on their detections."""
    n, sigma = 40, 0.003
    idx = np.arange(n)
    off = 10 * sigma
    fit_a = idx < 20
    fit_b = (idx < 10) | ((idx >= 20) & (idx < 30))
    tmpl = textures(2)
    cfg = FilterConfig.modified(n_particles=n, batch_update=batch, crossover=False)
    pf = filter_with_landmarks(cfg, [np.where(fit_a, 0.2, 0.2 + off), np.where(fit_b, -0.2, -0.2 + off)], tmpl)
    res = pf.update(detections_at(np.array([0.2, -0.2]), sigma, tmpl))
    assert res.associations.tolist() == [0, 1]
    assert pf.diagnostics()["ess_ratio"][-1] == pytest.approx(0.25 if batch else 0.5, abs=1e-9)
    assert res.ancestors is not None and np.all(res.ancestors < 10)
    lm = pf.snapshot().landmarks  # (N, 2, 2)
    np.testing.assert_allclose(np.arctan2(lm[:, 0, 1], lm[:, 0, 0]), 0.2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.arctan2(lm[:, 1, 1], lm[:, 1, 0]), -0.2, rtol=0, atol=1e-12)


# ------------------------------------------------------ near/far bands (§6)
def test_a_new_pair_fills_the_near_and_the_far_band() -> None:
    """Defaults with a 10 m camera: near 0.2 +- 0.15 -> [0.5, 3.5] m, far 0.6 +- 0.3 ->
    [3, 9] m; 4000 particles fill each band to within 2 cm of its ends."""
    pf = ParticleFilter(FilterConfig.modified(n_particles=4000), CAMERA, np.random.default_rng(1))
    assert pf.pair_ranges_m == pytest.approx((2.0, 6.0))
    res = pf.update(detections_at(np.array([0.1]), 0.005, textures(1)))
    near_id, far_id = res.created_ids.tolist()
    est = pf.snapshot()
    ranges = np.hypot(est.landmarks[..., 0], est.landmarks[..., 1])  # (N, 2), id order
    order = est.landmark_ids.tolist()
    for lid, (lo, hi) in ((near_id, (0.5, 3.5)), (far_id, (3.0, 9.0))):
        r = ranges[:, order.index(lid)]
        assert lo - 1e-9 <= r.min() < lo + 0.02 and hi - 0.02 < r.max() <= hi + 1e-9
    assert pf.landmark_book().partner_ids.tolist() == [far_id, near_id]


# ------------------------------------------- the Q of a rejected detection
def test_a_rejected_detection_reports_its_best_bearing_accepted_quality() -> None:
    """Two landmarks on the detection's bearing, both looking different from it (Q ~ 0.25
    and ~ 0.05, under the 0.3 gate): rejected, reporting the larger Q."""
    n, sigma = 20, 0.003
    det = textures(1)
    rng = np.random.default_rng(2)
    stored = np.concatenate([template_at_quality(det, 0.25, rng), template_at_quality(det, 0.05, rng)]).astype(np.float32)
    pf = filter_with_landmarks(FilterConfig.modified(n_particles=n), [np.zeros(n), np.zeros(n)], stored)
    res = pf.update(detections_at(np.array([0.0]), sigma, det))
    q = uiqi_rows(stored.reshape(2, -1), np.repeat(det.reshape(1, -1), 2, axis=0))
    assert res.associations[0] == APPEARANCE_REJECTED and np.all(q < 0.3) and q[0] - q[1] > 0.1
    assert res.quality[0] == pytest.approx(q.max(), abs=1e-12)


def test_an_ess_exactly_at_the_threshold_does_not_resample() -> None:
    """64 particles, 32 on the detection and 32 0.2 rad off it (log weight ~ -2200, exactly
    0 once normalised): ESS/N is exactly 0.5, and the rule is ``ESS / N < threshold``."""
    n, sigma = 64, 0.003
    tmpl = textures(1)
    cfg = FilterConfig.modified(n_particles=n, resample_always=False, ess_threshold_ratio=0.5)
    pf = filter_with_landmarks(cfg, [np.where(np.arange(n) < 32, 0.0, 0.2)], tmpl)
    res = pf.update(detections_at(np.array([0.0]), sigma, tmpl))
    assert res.associations[0] == 0
    assert pf.diagnostics()["ess_ratio"][-1] == 0.5
    assert res.ancestors is None and pf.diagnostics()["resampled"][-1] == 0.0


# ----------------------------------- the sequential update and its resamplings
def _two_landmark_filter(config: FilterConfig, fit_a: np.ndarray, off_b: np.ndarray) -> ParticleFilter:
    """40 particles at the origin; landmark A at 0.2 rad in the particles ``fit_a``, 10
    sigma off in the others; landmark B at ``-0.2 + off_b[n]`` rad."""
    tmpl = textures(2)
    return filter_with_landmarks(config, [np.where(fit_a, 0.2, 0.2 + 10 * SIGMA), -0.2 + off_b], tmpl)


def test_a_sequential_update_records_its_smallest_ess() -> None:
    """Sequential update of two detections: A fits particles 0-9 of 40 (ESS/N 0.25, then
    resampled), B fits every particle (ESS/N 1). The update's ess_ratio is the smaller."""
    n = 40
    cfg = FilterConfig.modified(n_particles=n, batch_update=False, crossover=False)
    pf = _two_landmark_filter(cfg, np.arange(n) < 10, np.zeros(n))
    res = pf.update(detections_at(np.array([0.2, -0.2]), SIGMA, textures(2)))
    assert res.associations.tolist() == [0, 1]
    assert pf.diagnostics()["ess_ratio"][-1] == pytest.approx(0.25, abs=1e-12)


def test_a_sequential_update_keeps_the_weights_of_a_measurement_after_its_resampling() -> None:
    """Sequential update, ESS/N threshold 0.5: A fits particles 0-9 of 40 (ESS/N 0.25:
    resampled, every particle now a copy of one of 0-9); B is then on its detection in
    the copies of even particles and 1 sigma off in those of odd ones (ESS/N ~0.95: not
    resampled). The update leaves B's weights, exp(-nu^2 / 2 sigma^2) of each particle
    after the resampling, in the snapshot and the estimate."""
    n = 40
    idx = np.arange(n)
    cfg = FilterConfig.modified(n_particles=n, batch_update=False, crossover=False, resample_always=False)
    pf = _two_landmark_filter(cfg, idx < 10, np.where(idx % 2 == 0, 0.0, SIGMA))
    res = pf.update(detections_at(np.array([0.2, -0.2]), SIGMA, textures(2)))
    assert res.associations.tolist() == [0, 1]
    assert res.ancestors is not None and np.all(res.ancestors < 10)
    snap = pf.snapshot()
    lm_b = snap.landmarks[:, snap.landmark_ids.tolist().index(1)]
    nu = -0.2 - np.arctan2(lm_b[:, 1], lm_b[:, 0])
    expected = np.exp(-(nu**2) / (2 * SIGMA**2))
    expected /= expected.sum()
    assert 0.0 < np.ptp(expected)
    np.testing.assert_allclose(snap.weights, expected, rtol=1e-9)
    np.testing.assert_allclose(pf.estimate().landmark_means[1], snap.weights @ lm_b, rtol=1e-12)


# -------------------------------------------- the default resampling threshold
@pytest.mark.parametrize("on_it, resamples", [(26, True), (33, False)])
def test_resampling_on_demand_resamples_below_half_the_particles_by_default(on_it: int, resamples: bool) -> None:
    """``resample_always=False`` (scenarios/RESULTS.md, Ancestry depth: "resampling only below
    ESS/N = 0.5") with the default threshold: ``on_it`` of 64 particles on the detection,
    the rest 0.2 rad off (weight 0 once normalised), give ESS/N = 26/64 ~ 0.41 < 0.5, and
    the update resamples, or 33/64 ~ 0.52, and it does not."""
    n = 64
    tmpl = textures(1)
    cfg = FilterConfig.modified(n_particles=n, resample_always=False)
    pf = filter_with_landmarks(cfg, [np.where(np.arange(n) < on_it, 0.0, 0.2)], tmpl)
    res = pf.update(detections_at(np.array([0.0]), SIGMA, tmpl))
    assert res.associations[0] == 0
    assert pf.diagnostics()["ess_ratio"][-1] == pytest.approx(on_it / 64, abs=1e-12)
    assert (res.ancestors is not None) == resamples and pf.diagnostics()["resampled"][-1] == float(resamples)
