"""Filter-core rules other tests leave open (mutation review, round 7): which landmarks
are candidates and which predicted visible, the appearance gate at its threshold, the
near/far pair decision (its margin, its gates, its evidence whatever the weights'
scale), the smallest ESS of a sequential update and the weights it leaves, a freed slot
reused by a new landmark, and the ids an update reports deleted."""

from __future__ import annotations

import numpy as np
import pytest

from filter.config import FilterConfig
from filter.interface import AMBIGUOUS, NEW_LANDMARK
from filter.measurements import Detections
from filter.particle_filter import ParticleFilter
from tests.filter_sim import CAMERA, detections_at, filter_with_landmarks, textures

SIGMA = 0.003


def _one_landmark_filter(config: FilterConfig, range_m: np.ndarray) -> ParticleFilter:
    """One landmark (id 0) straight ahead, particle ``n`` at ``range_m[n]``, the stored
    template ``textures(1)``."""
    pf = ParticleFilter(config, CAMERA, np.random.default_rng(0))
    st = pf._state
    slot = st.allocate(1)
    st.activate(slot, np.array([0]))
    st.lm[slot[0]] = range_m.astype(np.complex128)
    st.capital[slot] = 3
    st.templates[slot] = textures(1)
    pf._next_id = 1  # the ids of landmarks it creates follow
    return pf


# ------------------------------------------------- candidates and visibility
def test_a_landmark_no_particle_sees_does_not_block_a_new_landmark() -> None:
    """Every particle holds the landmark 50 m straight ahead, beyond the camera's 10 m:
    no sub-sample particle sees it, so it is no candidate. A detection on its bearing
    (eta 0 against it) starts a new pair, and the unseen landmark keeps its capital."""
    n = 200
    pf = _one_landmark_filter(FilterConfig.modified(n_particles=n), np.full(n, 50.0))
    res = pf.update(detections_at(np.array([0.0]), SIGMA, textures(1)))
    assert res.associations[0] == NEW_LANDMARK and res.created_ids.size == 2
    book = pf.landmark_book()
    assert book.capital[book.ids == 0].tolist() == [3]


def test_a_landmark_seen_by_exactly_the_visible_fraction_is_predicted_visible() -> None:
    """200 particles, a sub-sample of one per stratum of 10: particles 0-99 (10 of the 20
    strata) hold the landmark 5 m ahead, the rest 50 m (out of range). Seen by exactly
    0.5 of the sub-sample, it is predicted visible ("at least visible_fraction"), so the
    detection on it is associated and the landmark wins a unit."""
    n = 200
    pf = _one_landmark_filter(FilterConfig.modified(n_particles=n), np.where(np.arange(n) < 100, 5.0, 50.0))
    assert pf.config.subsample_size == 20 and pf.config.visible_fraction == 0.5
    res = pf.update(detections_at(np.array([0.0]), SIGMA, textures(1)))
    assert res.associations[0] == 0
    assert pf.landmark_book().capital.tolist() == [4]


# ---------------------------------------------------------- appearance gate
def test_a_pairing_whose_quality_equals_the_appearance_threshold_is_accepted() -> None:
    """The gate rejects a Q *below* appearance_threshold: with the threshold at 1, the
    landmark's own template (Q exactly 1) still passes, and the detection is associated."""
    tmpl = textures(1)
    n = 20
    pf = filter_with_landmarks(FilterConfig.modified(n_particles=n, appearance_threshold=1.0), [np.zeros(n)], tmpl)
    res = pf.update(detections_at(np.array([0.0]), SIGMA, tmpl))
    assert res.quality[0] == 1.0
    assert res.associations[0] == 0


# ------------------------------------------------------- near/far pair rule
def test_a_pair_with_no_evidence_either_way_is_undecided_even_at_margin_zero() -> None:
    """Both members of a pair hold the same particles (a log evidence ratio of exactly 0).
    The partner loses capital only when the ratio *exceeds* pair_decision_margin: at a
    margin of 0 a ratio of 0 is still a tie, and both members count as seen."""
    n = 20
    tmpl = textures(1)
    b = np.linspace(-0.002, 0.002, n)
    pf = filter_with_landmarks(
        FilterConfig.modified(n_particles=n, pair_decision_margin=0.0), [b, b], np.concatenate([tmpl, tmpl]), pair=True
    )
    res = pf.update(detections_at(np.array([0.0]), SIGMA, tmpl))
    assert res.associations[0] == 0
    assert pf.landmark_book().capital.tolist() == [4, 4]


def test_a_pair_partner_that_fails_the_appearance_gate_is_a_miss_not_a_tie() -> None:
    """Both members sit on the detection's bearing in every particle, but the partner's
    stored template looks nothing like the detection's (Q 0, under the 0.3 gate): it
    failed a gate, so it is a visible miss and loses a unit; the member that looks right
    is associated and wins one."""
    n = 20
    tmpl = textures(2)
    pf = filter_with_landmarks(FilterConfig.modified(n_particles=n), [np.zeros(n), np.zeros(n)], tmpl, pair=True)
    res = pf.update(detections_at(np.array([0.0]), SIGMA, tmpl[:1]))
    assert res.associations[0] == 0
    assert pf.landmark_book().capital.tolist() == [4, 2]


def test_a_strong_pair_decision_holds_when_the_fitting_particles_weigh_little() -> None:
    """Every particle is in the sub-sample. Particles 0-9 (log weight 0) hold both members
    0.3 rad off the detection; particles 10-19 (log weight -800, e^-800 underflowing to 0)
    hold member 0 on it and member 1 2.5 sigma off. The marginal likelihoods are each
    ~e^-800, their log ratio 3.1 > pair_decision_margin 3: member 0 is associated and
    member 1 decided against (it loses a unit), however small both evidences are."""
    n = 20
    tmpl = textures(1)
    fit = np.arange(n) >= 10
    cfg = FilterConfig.modified(n_particles=n, subsample_fraction=1.0)
    pf = filter_with_landmarks(
        cfg, [np.where(fit, 0.0, 0.3), np.where(fit, 2.5 * SIGMA, 0.3)], np.concatenate([tmpl, tmpl]), pair=True
    )
    pf._state.log_weights = np.where(fit, -800.0, 0.0)
    res = pf.update(detections_at(np.array([0.0]), SIGMA, tmpl))
    assert res.associations[0] == 0
    assert pf.landmark_book().capital.tolist() == [4, 2]


def test_a_pair_member_not_predicted_visible_is_never_the_one_associated() -> None:
    """200 particles, a sub-sample of 20. Member 0 is 5 m away, 1.5 sigma off the
    detection in every particle (eta 2.25 < γ1): predicted visible. Member 1 is on the
    detection's bearing, but only particles 0-59 (0.3 of the sub-sample) hold it within
    the camera's range: not predicted visible, so it may not be associated, however
    well it fits. The detection goes to member 0."""
    n = 200
    tmpl = textures(1)
    pf = filter_with_landmarks(
        FilterConfig.modified(n_particles=n), [np.full(n, 1.5 * SIGMA), np.zeros(n)], np.concatenate([tmpl, tmpl]),
        pair=True,
    )
    st = pf._state
    st.lm[st.slots_of(np.array([1]))[0]] *= np.where(np.arange(n) < 60, 1.0, 10.0)  # 5 m or 50 m
    res = pf.update(detections_at(np.array([0.0]), SIGMA, tmpl))
    assert res.associations[0] == 0
    assert pf.landmark_book().capital.tolist() == [4, 3]  # member 1 unseen: unchanged


# -------------------------------------------------------- sequential update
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


# ------------------------------------------------------------ slot reuse
def test_a_new_landmark_in_a_freed_slot_starts_afresh() -> None:
    """A confirmed landmark whose last pairing Q was 0.2 loses its last unit of capital
    and is deleted; the next detection's pair takes the freed slot. The new landmarks
    start unconfirmed, with Q 1, the initial capital and this update's creation step."""
    n = 20
    pf = filter_with_landmarks(FilterConfig.modified(n_particles=n), [np.zeros(n)], textures(1))
    st = pf._state
    slot = st.active_slots()[0]
    st.capital[slot], st.confirmed[slot], st.quality[slot] = 1, True, 0.2
    gone = pf.update(Detections.empty(CAMERA.height_px, pf.config.template_width_px)).deleted_ids
    assert gone.tolist() == [0]
    created = pf.update(detections_at(np.array([0.2]), SIGMA, textures(1))).created_ids
    assert created.size == 2 and slot in st.slots_of(created)
    book = pf.landmark_book()
    assert book.ids.tolist() == sorted(created.tolist())
    assert book.confirmed.tolist() == [False, False]
    assert book.quality.tolist() == [1.0, 1.0]
    assert book.capital.tolist() == [pf.config.initial_capital] * 2
    assert book.created_step.tolist() == [1, 1]


# ------------------------------------------------------------ deleted ids
def test_a_partner_both_ruined_and_beaten_is_reported_deleted_once() -> None:
    """A pair, member 0 at capital 9 on the detection, member 1 at capital 1 and sqrt(5)
    sigma off it in every particle (outside γ1: a visible miss). Member 0 reaches the
    goal and is confirmed, member 1 reaches capital 0: deleted both for its ruin and as
    the confirmed member's partner, and reported once."""
    n = 20
    tmpl = textures(1)
    pf = filter_with_landmarks(
        FilterConfig.modified(n_particles=n), [np.zeros(n), np.full(n, np.sqrt(5.0) * SIGMA)],
        np.concatenate([tmpl, tmpl]), pair=True,
    )
    st = pf._state
    st.capital[st.slots_of(np.array([0, 1]))] = [9, 1]
    res = pf.update(detections_at(np.array([0.0]), SIGMA, tmpl))
    assert res.associations[0] == 0
    assert res.deleted_ids.tolist() == [1]
    book = pf.landmark_book()
    assert book.ids.tolist() == [0] and book.confirmed.tolist() == [True] and book.partner_ids.tolist() == [-1]


# ------------------------------------------------- diversified hysteresis band
def test_a_diversified_detection_between_the_gates_is_ambiguous() -> None:
    """Diversified association, every particle holding the landmark at bearing 0 (no
    spread): a detection sqrt(7) sigma off has eta 7, between γ1 = 3.8 and γ2 = 10.8, so
    it is used for nothing: no association, no new landmark, no weighting."""
    n = 20
    tmpl = textures(1)
    pf = filter_with_landmarks(FilterConfig.modified(n_particles=n), [np.zeros(n)], tmpl)
    res = pf.update(detections_at(np.array([np.sqrt(7.0) * SIGMA]), SIGMA, tmpl))
    assert res.associations[0] == AMBIGUOUS and res.created_ids.size == 0 and res.ancestors is None


# ------------------------------------------------------------ config defaults
@pytest.mark.parametrize("on_it, resamples", [(26, True), (33, False)])
def test_resampling_on_demand_resamples_below_half_the_particles_by_default(on_it: int, resamples: bool) -> None:
    """``resample_always=False`` (README: "resampling only below ESS/N = 0.5") with the
    default threshold: ``on_it`` of 64 particles on the detection, the rest 0.2 rad off
    (weight 0 once normalised), give ESS/N = 26/64 ~ 0.41 < 0.5, and the update
    resamples, or 33/64 ~ 0.52, and it does not."""
    n = 64
    tmpl = textures(1)
    cfg = FilterConfig.modified(n_particles=n, resample_always=False)
    pf = filter_with_landmarks(cfg, [np.where(np.arange(n) < on_it, 0.0, 0.2)], tmpl)
    res = pf.update(detections_at(np.array([0.0]), SIGMA, tmpl))
    assert res.associations[0] == 0
    assert pf.diagnostics()["ess_ratio"][-1] == pytest.approx(on_it / 64, abs=1e-12)
    assert (res.ancestors is not None) == resamples and pf.diagnostics()["resampled"][-1] == float(resamples)


def test_crossover_switched_on_in_the_standard_preset_is_the_papers_blx_alpha() -> None:
    """``FilterConfig.standard(crossover=True)`` (``--filter standard --set
    crossover=true``) crosses over as §4.1 says, with α = 0.5 and p_c = 0.1, as the
    modified preset does."""
    std, mod = FilterConfig.standard(crossover=True), FilterConfig.modified()
    assert (std.crossover_alpha, std.crossover_prob) == (mod.crossover_alpha, mod.crossover_prob) == (0.5, 0.1)
    # And it does cross over: after an update that resamples, some landmark particles hold
    # values no particle held before (BLX-α children), none without crossover.
    n = 200
    tmpl = textures(1)
    spread = np.random.default_rng(3).normal(0.0, 2 * SIGMA, n)
    for crossover in (True, False):
        pf = filter_with_landmarks(FilterConfig.standard(n_particles=n, crossover=crossover), [spread], tmpl)
        before = set(pf._state.lm[pf._state.active_slots()[0]].tolist())
        assert pf.update(detections_at(np.array([0.0]), SIGMA, tmpl)).ancestors is not None
        new = [v for v in pf._state.lm[pf._state.active_slots()[0]].tolist() if v not in before]
        assert (len(new) > 0) == crossover
