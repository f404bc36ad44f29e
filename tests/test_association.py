"""Data association (§5): hysteresis gates, diversified test, appearance gate, pairs (the
near/far decision: its margin, its gates, its evidence whatever the weights' scale), the
sub-sample and which landmarks are candidates or predicted visible, one detection per
landmark and frame."""

from __future__ import annotations

import numpy as np
import pytest

from envs.camera import wrap_angle
from filter.association import assign, circular_mean, eta_matrix, predicted_bearings, stratified_subsample
from filter.config import FilterConfig
from filter.interface import AMBIGUOUS, APPEARANCE_REJECTED, NEW_LANDMARK
from filter.particle_filter import ParticleFilter
from filter.vision.quality import uiqi
from tests.filter_sim import (CAMERA, SIGMA, detections_at, filter_with_landmarks, template_at_quality, textures,
                              true_bearings)

G1, G2 = 3.8, 10.8


def test_assign_hysteresis_bands():
    eta = np.array([[1.0, 50.0], [5.0, 40.0], [30.0, 20.0], [2.0, 0.5]])
    frame = assign(eta, np.ones(2, bool), np.ones(eta.shape, bool), np.array([-1, -1]), G1, G2)
    # 0 -> landmark 0; 3 -> landmark 1 (its best); 1 in the band; 2 beyond gamma2 everywhere.
    np.testing.assert_array_equal(frame.landmark, [0, -1, -1, 1])
    np.testing.assert_array_equal(frame.code, [0, AMBIGUOUS, NEW_LANDMARK, 0])


def test_assign_is_one_to_one_and_takes_a_pair_together():
    eta = np.array([[0.5, 0.7, 60.0], [1.0, 0.2, 60.0]])
    # Landmarks 0 and 1 are a near/far pair: detection 1 fits member 1 best and takes both,
    # so detection 0 (inside gamma1 of both) is left ambiguous, not a new landmark.
    frame = assign(eta, np.ones(3, bool), np.ones(eta.shape, bool), np.array([1, 0, -1]), G1, G2)
    np.testing.assert_array_equal(frame.landmark, [-1, 1])
    np.testing.assert_array_equal(frame.code, [AMBIGUOUS, 0])


def test_assign_appearance_rejection_and_invisible_landmarks():
    eta = np.array([[0.5, 90.0], [80.0, 1.0]])
    ok = np.array([[False, True], [True, True]])
    frame = assign(eta, np.array([True, False]), ok, np.array([-1, -1]), G1, G2)
    np.testing.assert_array_equal(frame.code, [APPEARANCE_REJECTED, AMBIGUOUS])


def test_diversified_eta_uses_the_best_particle_and_the_spread():
    sample = np.array([[0.0], [0.2], [0.4]])  # predicted bearings of one landmark, 3 particles
    spread = np.var([0.0, 0.2, 0.4])
    eta_div = eta_matrix(np.array([0.4]), np.array([1e-4]), sample, None)
    eta_nn = eta_matrix(np.array([0.4]), np.array([1e-4]), sample, np.array([0.2]))
    assert eta_div[0, 0] == 0.0
    np.testing.assert_allclose(eta_nn[0, 0], 0.04 / (1e-4 + spread))
    # Wrapped innovation: a measurement at +pi - 0.01 is 0.02 away from one at -pi + 0.01.
    wrap = eta_matrix(np.array([np.pi - 0.01]), np.array([1e-4]), np.array([[-np.pi + 0.01]] * 2), None)
    np.testing.assert_allclose(wrap[0, 0], 0.02**2 / 1e-4)


def _filter_with_one_landmark(config: FilterConfig):
    """A filter that has seen one landmark from several poses, so its estimate is sharp."""
    landmark = np.array([[3.0, 0.3]])
    tmpl = textures(2)
    pf = ParticleFilter(config, CAMERA, np.random.default_rng(0))
    pose = np.zeros(3)
    rng = np.random.default_rng(5)
    ids = None
    for step in range(25):
        if step:
            v, w, dt = 0.4, 0.2, 0.1
            phi = pose[2] + w * dt
            pose = np.array([pose[0] + v * dt * np.cos(phi), pose[1] + v * dt * np.sin(phi), phi])
            pf.predict(np.array([v, w]), dt)
        b, _ = true_bearings(pose, landmark)
        assert CAMERA.in_view(b)[0]
        res = pf.update(detections_at(b + 0.003 * rng.standard_normal(1), 0.003, tmpl[:1]))
        ids = res.created_ids if step == 0 else ids
    return pf, pose, landmark, tmpl, ids


def test_filter_associates_a_known_landmark_and_pairs_a_far_detection():
    cfg = FilterConfig.modified(n_particles=300)
    pf, pose, landmark, tmpl, first_ids = _filter_with_one_landmark(cfg)
    est = pf.estimate()
    assert est.landmark_ids.size == 1 and est.landmark_ids[0] in first_ids  # pair resolved
    known = int(est.landmark_ids[0])
    b, _ = true_bearings(pose, landmark)
    far = b[0] + 0.35  # well away from the landmark, still in the field of view
    res = pf.update(detections_at(np.array([b[0], far]), 0.003, np.concatenate([tmpl[:1], tmpl[1:]])))
    assert res.associations[0] == known
    assert res.associations[1] == NEW_LANDMARK
    assert res.created_ids.size == 2  # a near/far pair
    book = pf.landmark_book()
    a, c = res.created_ids
    assert book.partner_ids[list(book.ids).index(a)] == c
    assert res.quality[0] > 0.9 and res.quality[1] == 1.0


def test_appearance_gate_rejects_a_different_looking_edge_at_the_known_bearing():
    cfg = FilterConfig.modified(n_particles=300)
    pf, pose, landmark, tmpl, _ = _filter_with_one_landmark(cfg)
    b, _ = true_bearings(pose, landmark)
    res = pf.update(detections_at(b, 0.003, tmpl[1:]))
    assert res.associations[0] == APPEARANCE_REJECTED
    assert res.quality[0] < cfg.appearance_threshold
    assert res.created_ids.size == 0


@pytest.mark.parametrize("refresh", [False, True])
def test_template_refresh_compares_consecutive_sightings(refresh):
    cfg = FilterConfig.modified(n_particles=300, template_refresh=refresh)
    pf, pose, landmark, tmpl, _ = _filter_with_one_landmark(cfg)
    known = int(pf.estimate().landmark_ids[0])
    b, _ = true_bearings(pose, landmark)
    changed = tmpl[:1] + np.random.default_rng(5).normal(0.0, 25.0, tmpl[:1].shape).astype(np.float32)
    first = pf.update(detections_at(b, 0.003, changed))
    again = pf.update(detections_at(b, 0.003, changed))
    assert first.associations[0] == again.associations[0] == known
    assert cfg.appearance_threshold < first.quality[0] < 0.99
    if refresh:  # the stored template is now the last sighting's
        assert again.quality[0] == pytest.approx(1.0)
    else:  # still the creation frame's
        assert again.quality[0] == pytest.approx(first.quality[0])


def test_detection_in_the_hysteresis_band_is_ignored():
    # The sub-sample is every particle, so eta can be computed here exactly as the filter does.
    cfg = FilterConfig.standard(n_particles=300, subsample_fraction=1.0)
    pf, pose, landmark, tmpl, _ = _filter_with_one_landmark(cfg)
    before = pf.estimate()
    snap = pf.snapshot()
    pred, _ = predicted_bearings(snap.pose[:, None, :], snap.landmarks)
    spread = np.mean(wrap_angle(pred[:, 0] - circular_mean(pred[:, 0])) ** 2)
    mean_bearing, _ = predicted_bearings(before.pose_mean, before.landmark_means[0])
    sigma = 0.003

    def at_eta(eta: float) -> np.ndarray:
        return np.array([mean_bearing + np.sqrt(eta * (sigma**2 + spread))])

    res = pf.update(detections_at(at_eta(0.5 * (G1 + G2)), sigma, tmpl[:1]))
    assert res.associations[0] == AMBIGUOUS and res.created_ids.size == 0
    after = pf.estimate()
    np.testing.assert_array_equal(after.landmark_means, before.landmark_means)  # used for nothing
    np.testing.assert_array_equal(after.pose_mean, before.pose_mean)
    # Just inside gamma1: associated. Just beyond gamma2: a new landmark.
    assert pf.update(detections_at(at_eta(0.9 * G1), sigma, tmpl[:1])).associations[0] == before.landmark_ids[0]
    # Beyond gamma2 (same deterministic filter, rebuilt): a new landmark.
    fresh, *_ = _filter_with_one_landmark(cfg)
    assert fresh.update(detections_at(at_eta(1.2 * G2), sigma, tmpl[:1])).associations[0] == NEW_LANDMARK


def test_wrap_near_equals_wrap_angle_and_falls_back_outside_three_pi():
    from filter.association import wrap_near

    a = np.random.default_rng(0).uniform(-3 * np.pi, 3 * np.pi, 10_000)
    a[:4] = [np.pi, -np.pi, 3 * np.pi, -2 * np.pi]
    np.testing.assert_allclose(wrap_near(a), wrap_angle(a), rtol=0, atol=1e-15)
    assert wrap_near(np.array([-np.pi]))[0] == np.pi
    far = np.array([10 * np.pi + 0.1, -7.5])
    np.testing.assert_array_equal(wrap_near(far), wrap_angle(far))


def test_nearest_on_circle_matches_brute_force_across_pi():
    from filter.association import nearest_on_circle

    rng = np.random.default_rng(3)
    points = wrap_angle(rng.normal(np.pi, 0.4, (30, 17)))  # rows straddle +-pi
    points[:5] = rng.uniform(-np.pi, np.pi, (5, 17))
    points[5, :] = 0.25  # one repeated point
    query = np.concatenate([wrap_angle(rng.uniform(-np.pi, np.pi, 9)), [np.pi, -np.pi + 1e-12, 0.25]])
    brute = np.abs(wrap_angle(query[None, :, None] - points[:, None, :])).min(axis=2)
    np.testing.assert_allclose(nearest_on_circle(query, points), brute, rtol=0, atol=1e-12)
    single = nearest_on_circle(np.array([3.0]), np.array([[-3.0]]))
    np.testing.assert_allclose(single, [[2 * np.pi - 6.0]], atol=1e-12)


def test_diversified_eta_with_a_cutoff_is_exact_up_to_it_and_inf_only_beyond():
    from filter.association import SightLines, eta_from_sight

    rng = np.random.default_rng(11)
    w_count, s_count = 60, 25
    centres = rng.uniform(-np.pi, np.pi, w_count)
    centres[:6] = np.pi - 0.01  # rows straddling +-pi
    bearing = wrap_angle(centres[:, None] + rng.normal(0.0, 0.05, (w_count, s_count)) * rng.uniform(0.1, 3.0, (w_count, 1)))
    bearing[7] = 0.3  # a row without spread
    sight = SightLines(bearing, np.ones(bearing.shape), np.stack([np.cos(bearing).mean(axis=1), np.sin(bearing).mean(axis=1)]))
    # Detections at some landmarks, near others, and one across +-pi.
    z = wrap_angle(np.concatenate([centres[:10] + rng.normal(0.0, 0.03, 10), rng.uniform(-np.pi, np.pi, 10), [-np.pi + 0.02]]))
    variance = np.full(z.size, 3e-3**2)
    exact = eta_from_sight(z, variance, sight, None)
    screened = eta_from_sight(z, variance, sight, None, cutoff=G2)
    near = exact <= G2
    assert 10 <= near.sum() < near.size // 4  # both kinds of entry are exercised
    np.testing.assert_array_equal(screened[near], exact[near])  # bit for bit
    assert np.all((screened[~near] == exact[~near]) | (np.isinf(screened[~near]) & (exact[~near] > G2)))
    assert np.isinf(screened).sum() > near.size // 2  # most far pairings were not searched


def test_assign_known_follows_the_true_ids():
    from filter.association import assign_known

    # Columns: a near/far pair of env landmark 5, landmark 7 (not predicted visible), 8.
    column_ids = np.array([5, 5, 7, 8])
    associable = np.array([True, True, False, True])
    true_ids = np.array([5, 7, 9, -1, 5, 8])
    mapped = np.array([True, True, False, False, True, True])
    eta = np.array([[40.0, 2.0, 0.1, 0.1]] * 6)  # the far member (column 1) fits id 5 better
    frame = assign_known(true_ids, column_ids, associable, mapped, eta)
    np.testing.assert_array_equal(frame.landmark, [1, -1, -1, -1, -1, 3])
    # 7 unseen by the filter and 5's second detection (its pair taken): unused; 9 has no
    # landmark yet: new; -1 is spurious: unused. eta beyond every gate does not matter.
    np.testing.assert_array_equal(frame.code, [0, AMBIGUOUS, NEW_LANDMARK, AMBIGUOUS, AMBIGUOUS, 0])


def test_assign_known_with_an_accept_gate():
    from filter.association import assign_known

    eta = np.array([[5.0, 0.5], [9.0, 20.0]])
    frame = assign_known(np.array([1, 2]), np.array([1, 2]), np.ones(2, bool), np.ones(2, bool), eta, gate_accept=3.8)
    np.testing.assert_array_equal(frame.landmark, [-1, -1])
    np.testing.assert_array_equal(frame.code, [AMBIGUOUS, AMBIGUOUS])  # mapped: never new
    open_gate = assign_known(np.array([1, 2]), np.array([1, 2]), np.ones(2, bool), np.ones(2, bool), eta)
    np.testing.assert_array_equal(open_gate.landmark, [0, 1])


@pytest.mark.parametrize("rescue", [True, False])
def test_diversified_rescue_decides_a_detection_only_a_few_particles_explain(rescue: bool):
    """One landmark, 5 m ahead: 190 of 200 particles hold it at bearing 0.3 rad, 10 (the
    sub-sample's first stratum) at 0. A detection at bearing 0 is far outside γ1 of the
    mean state (eta ~ 19) but fits one sub-sample particle exactly (eta ~ 0)."""
    n = 200
    pf = ParticleFilter(FilterConfig.modified(n_particles=n, diversified_rescue=rescue), CAMERA, np.random.default_rng(0))
    st = pf._state
    slot = st.allocate(1)
    st.activate(slot, np.array([0]))
    pf._next_id = 1  # the landmarks the filter creates get the ids that follow
    st.lm[slot[0]] = 5.0 * np.exp(1j * np.where(np.arange(n) < 10, 0.0, 0.3))
    tmpl = textures(1)
    st.templates[slot] = tmpl
    res = pf.update(detections_at(np.array([0.0]), 0.003, tmpl))
    assert res.created_ids.size == 0  # below γ2 for a sub-sample particle: not a new landmark
    if rescue:
        assert res.associations[0] == 0 and pf.diagnostics()["resampled"][-1] == 1.0
    else:
        assert res.associations[0] == AMBIGUOUS and pf.diagnostics()["resampled"][-1] == 0.0


def test_assign_gates_are_strict_inequalities():
    # eta == γ1 does not associate (η < γ1 does); eta == γ2 against every landmark is not
    # new (η > γ2 is): both boundaries fall in the ambiguous band.
    eta = np.array([[G1, 50.0], [G2, G2], [np.nextafter(G1, 0.0), 50.0]])
    frame = assign(eta[:2], np.ones(2, bool), np.ones((2, 2), bool), np.array([-1, -1]), G1, G2)
    np.testing.assert_array_equal(frame.landmark, [-1, -1])
    np.testing.assert_array_equal(frame.code, [AMBIGUOUS, AMBIGUOUS])
    just_inside = assign(eta[2:], np.ones(2, bool), np.ones((1, 2), bool), np.array([-1, -1]), G1, G2)
    np.testing.assert_array_equal(just_inside.landmark, [0])


def test_assign_known_takes_the_whole_id_even_the_member_it_did_not_use():
    from filter.association import assign_known

    # Two detections of env landmark 5, whose near/far pair is columns 0 and 1. The first
    # fits only column 1 under the gate; its id is then taken, so the second detection is
    # unused although it fits column 0, the member the first one did not use.
    eta = np.array([[9.0, 1.0], [1.0, 9.0]])
    both = np.ones(2, bool)
    frame = assign_known(np.array([5, 5]), np.array([5, 5]), both, both, eta, gate_accept=3.8)
    np.testing.assert_array_equal(frame.landmark, [1, -1])
    np.testing.assert_array_equal(frame.code, [0, AMBIGUOUS])
    # The accept gate is strict: eta == gate_accept is not associated.
    at_gate = assign_known(np.array([5]), np.array([5]), np.ones(1, bool), np.ones(1, bool), np.array([[3.8]]), 3.8)
    np.testing.assert_array_equal(at_gate.code, [AMBIGUOUS])


def _one_landmark_filter(config: FilterConfig, bearing_of_particle: np.ndarray, range_m: np.ndarray):
    """A filter holding one landmark, particle ``n`` at ``range_m[n]`` along ``bearing_of_particle[n]``."""
    pf = ParticleFilter(config, CAMERA, np.random.default_rng(0))
    st = pf._state
    slot = st.allocate(1)
    st.activate(slot, np.array([0]))
    pf._next_id = 1  # the landmarks the filter creates get the ids that follow
    st.lm[slot[0]] = range_m * np.exp(1j * bearing_of_particle)
    if st.templates is not None:
        st.templates[slot] = textures(1)
    return pf


def test_a_landmark_seen_by_part_of_the_subsample_blocks_a_new_landmark():
    """200 particles, sub-sample one per stratum of 10: particles 0-59 (6 of the 20 strata)
    hold the landmark 5 m ahead, the rest 50 m ahead (beyond the 10 m range). Seen by 0.3
    of the sub-sample, below visible_fraction 0.5: it cannot be associated, but the
    detection right on it (eta = 0) is not "beyond γ2 for every landmark" either, so it is
    ambiguous, not a second landmark."""
    n = 200
    pf = _one_landmark_filter(
        FilterConfig.modified(n_particles=n), np.zeros(n), np.where(np.arange(n) < 60, 5.0, 50.0)
    )
    pf._state.capital[pf._state.active_slots()] = 3
    res = pf.update(detections_at(np.array([0.0]), 0.003, textures(1)))
    assert res.associations[0] == AMBIGUOUS and res.created_ids.size == 0
    assert pf.landmark_book().capital.tolist() == [3]  # not predicted visible: no capital change


def test_nearest_association_judges_by_the_mean_state():
    """The set-up of the diversified-rescue test (190 of 200 particles hold the landmark at
    0.3 rad, 10 at 0): under nearest neighbour a detection at 0 is ~19 from the mean
    state's bearing (beyond γ2), so it starts a new landmark instead of being associated."""
    n = 200
    pf = _one_landmark_filter(
        FilterConfig.modified(n_particles=n, association="nearest"),
        np.where(np.arange(n) < 10, 0.0, 0.3),
        np.full(n, 5.0),
    )
    res = pf.update(detections_at(np.array([0.0]), 0.003, textures(1)))
    assert res.associations[0] == NEW_LANDMARK and res.created_ids.size == 2


def test_pair_members_are_decided_by_the_weighted_marginal_likelihood():
    """A near/far pair, both exactly on the detection for some sub-sample particles (eta 0):
    particles 0-5 (3 of the 10 strata) have log weight 0 and hold member 0 on the bearing,
    member 1 0.004 rad off (~1.3 sigma); particles 6-19 (log weight -20) the reverse.
    Weighted, member 0 explains the bearing better (log evidence ratio ~0.9, an undecided
    round); counted without weights, member 1 would (7 particles against 3)."""
    n = 20
    heavy = np.arange(n) < 6
    tmpl = textures(1)
    pf = filter_with_landmarks(
        FilterConfig.modified(n_particles=n),
        [np.where(heavy, 0.0, 0.004), np.where(heavy, 0.004, 0.0)],
        np.concatenate([tmpl, tmpl]),
        pair=True,
    )
    pf._state.log_weights = np.where(heavy, 0.0, -20.0)
    res = pf.update(detections_at(np.array([0.0]), 0.003, tmpl))
    assert res.associations[0] == 0
    assert pf.landmark_book().capital.tolist() == [4, 4]  # undecided: the partner counts as seen


def test_a_pair_partner_outside_gamma1_is_not_an_undecided_member():
    """Member 0 is on the detection (eta 0), member 1 is off it by sqrt(5) sigma in every
    particle (eta 5 > γ1). The log evidence ratio, 2.5, is within pair_decision_margin,
    but member 1 failed the gate: it is a visible miss and loses a unit, not a tie."""
    n = 20
    sigma = 0.003
    tmpl = textures(1)
    pf = filter_with_landmarks(
        FilterConfig.modified(n_particles=n),
        [np.zeros(n), np.full(n, np.sqrt(5.0) * sigma)],
        np.concatenate([tmpl, tmpl]),
        pair=True,
    )
    res = pf.update(detections_at(np.array([0.0]), sigma, tmpl))
    assert res.associations[0] == 0
    assert pf.landmark_book().capital.tolist() == [4, 2]


def test_a_rejected_detection_reports_the_quality_of_its_bearing_accepted_pairings():
    """Landmark 0 is on the detection (eta 0) but looks different (Q below the threshold:
    rejected); landmark 1, eta 6 (between the gates), has the detection's own template.
    The Q reported is landmark 0's: landmark 1 never passed the bearing gate."""
    n = 20
    sigma = 0.003
    tmpl = textures(2)
    pf = filter_with_landmarks(
        FilterConfig.modified(n_particles=n), [np.zeros(n), np.full(n, np.sqrt(6.0) * sigma)], tmpl[::-1]
    )
    res = pf.update(detections_at(np.array([0.0]), sigma, tmpl[:1]))
    assert res.associations[0] == APPEARANCE_REJECTED and res.created_ids.size == 0
    assert res.quality[0] < pf.config.appearance_threshold


def test_sight_lines_are_robot_frame_bearings_squared_ranges_and_mean_unit_vectors():
    from filter.association import sight_lines

    rng = np.random.default_rng(21)
    s_count, w_count = 7, 4  # S != W: the mean runs over the sub-sample's S particles
    pose = np.column_stack([rng.normal(0.0, 1.0, (s_count, 2)), rng.uniform(-np.pi, np.pi, s_count)])
    # Ranges from 0.5 m to 20 m, so a mean weighted by range would point elsewhere.
    dx, dy = rng.uniform(0.5, 20.0, (2, w_count, s_count)) * rng.choice([-1.0, 1.0], (2, w_count, s_count))
    sight = sight_lines(pose, (pose[None, :, 0] + dx) + 1j * (pose[None, :, 1] + dy))
    bearing = wrap_angle(np.arctan2(dy, dx) - pose[None, :, 2])
    np.testing.assert_allclose(sight.bearing, bearing, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sight.range2, dx**2 + dy**2, rtol=1e-12)
    unit_mean = np.stack([np.cos(bearing).mean(axis=1), np.sin(bearing).mean(axis=1)])
    np.testing.assert_allclose(sight.mean_direction, unit_mean, rtol=0, atol=1e-12)
    kept = sight.landmarks(np.array([False, True, False, True]))
    np.testing.assert_array_equal(kept.bearing, sight.bearing[[1, 3]])
    np.testing.assert_array_equal(kept.mean_direction, sight.mean_direction[:, [1, 3]])


def test_stratified_subsample_draws_one_index_from_each_stratum_and_reaches_every_particle():
    from filter.association import _strata, stratified_subsample

    n, size = 23, 5
    edges = (np.arange(size + 1) * n) // size  # strata [0, 4), [4, 9), [9, 13), [13, 18), [18, 23)
    rng = np.random.default_rng(4)
    draws = np.array([stratified_subsample(n, size, rng) for _ in range(300)])
    assert np.all(draws >= edges[:-1]) and np.all(draws < edges[1:])  # one per stratum, ascending
    np.testing.assert_array_equal(np.unique(draws), np.arange(n))  # every particle can be drawn
    np.testing.assert_array_equal(stratified_subsample(n, n, rng), np.arange(n))
    start, width = _strata(n, size)
    with pytest.raises(ValueError):  # the cached strata are read-only
        start[0] = 1
    with pytest.raises(ValueError):
        width[0] = 1


def test_wrap_near_of_nothing_and_just_beyond_three_pi():
    from filter.association import wrap_near

    assert wrap_near(np.zeros(0)).shape == (0,)
    # Outside (-3 pi, 3 pi] one shift by 2 pi is not enough: the general wrap is used.
    beyond = np.array([3 * np.pi + 0.05, -3 * np.pi - 0.05, 0.5])
    np.testing.assert_allclose(wrap_near(beyond), [-np.pi + 0.05, np.pi - 0.05, 0.5], rtol=0, atol=1e-12)


def test_assign_gives_a_detection_its_best_landmark_not_a_later_one():
    # Detection 0 is inside γ1 of both landmarks: it takes landmark 0 (smaller eta), and
    # landmark 1, still free, does not take it over.
    eta = np.array([[0.5, 1.0], [50.0, 50.0]])
    frame = assign(eta, np.ones(2, bool), np.ones(eta.shape, bool), np.array([-1, -1]), G1, G2)
    np.testing.assert_array_equal(frame.landmark, [0, -1])
    np.testing.assert_array_equal(frame.code, [0, NEW_LANDMARK])


def test_frame_association_unused_leaves_the_detections_ambiguous():
    from filter.association import FrameAssociation

    frame = FrameAssociation(
        landmark=np.array([2, 0, -1]), code=np.array([0, 0, NEW_LANDMARK]), undecided_partner=np.array([3, -1, -1])
    )
    dropped = frame.unused(np.array([0]))
    np.testing.assert_array_equal(dropped.landmark, [-1, 0, -1])
    np.testing.assert_array_equal(dropped.code, [AMBIGUOUS, 0, NEW_LANDMARK])
    np.testing.assert_array_equal(dropped.undecided_partner, [-1, -1, -1])
    np.testing.assert_array_equal(frame.landmark, [2, 0, -1])  # the original is unchanged
    np.testing.assert_array_equal(frame.undecided_partner, [3, -1, -1])
    # Without an undecided partner given, every detection has none (-1).
    np.testing.assert_array_equal(FrameAssociation(landmark=frame.landmark, code=frame.code).undecided_partner, [-1] * 3)
    none = frame.unused(np.zeros(0, dtype=np.int64))
    np.testing.assert_array_equal(none.landmark, frame.landmark)
    np.testing.assert_array_equal(none.code, frame.code)
    np.testing.assert_array_equal(none.undecided_partner, frame.undecided_partner)


def test_assign_known_env_id_0_is_an_id_and_no_id_is_never_associated():
    from filter.association import assign_known

    # Env landmark 0 is a landmark like any other: mapped it is associated, unmapped new.
    eta = np.zeros((1, 1))
    one = np.ones(1, bool)
    mapped = assign_known(np.array([0]), np.array([0]), one, one, eta)
    np.testing.assert_array_equal(mapped.landmark, [0])
    np.testing.assert_array_equal(mapped.code, [0])
    unmapped = assign_known(np.array([0]), np.array([1]), one, ~one, eta)
    np.testing.assert_array_equal(unmapped.code, [NEW_LANDMARK])
    # A detection with no id (-1) is unused, even against a column of no id.
    spurious = assign_known(np.array([-1]), np.array([-1]), one, one, eta)
    np.testing.assert_array_equal(spurious.landmark, [-1])
    np.testing.assert_array_equal(spurious.code, [AMBIGUOUS])


def test_diversified_eta_cutoff_is_exact_up_to_it_at_wide_bearing_variances():
    from filter.association import SightLines, eta_from_sight

    # sigma = 0.5 rad: detections 1 to 2 rad from a tight landmark still have eta near γ2
    # (|nu|^2 / sigma^2 from 4 to 16), so the bound must prune on |nu|^2, nothing else.
    bearing = np.array([[0.0, 0.01, -0.01]])
    sight = SightLines(bearing, np.ones(bearing.shape), np.stack([np.cos(bearing).mean(axis=1), np.sin(bearing).mean(axis=1)]))
    z = np.linspace(-2.0, 2.0, 41)
    variance = np.full(z.size, 0.25)
    exact = eta_from_sight(z, variance, sight, None)
    screened = eta_from_sight(z, variance, sight, None, cutoff=G2)
    near = exact <= G2
    assert near.sum() >= 30 and (~near).sum() >= 4  # both kinds of entry, many beyond 1 rad
    np.testing.assert_array_equal(screened[near], exact[near])
    assert np.all((screened[~near] == exact[~near]) | np.isinf(screened[~near]))


@pytest.mark.parametrize("n, minimum, want", [(50, 80, 50), (10, 10, 10), (200, 30, 30), (5000, 10, 500)])
def test_the_association_sub_sample_is_capped_at_n(n: int, minimum: int, want: int) -> None:
    # max(subsample_min, round(0.1 N)) capped at N (FilterConfig docstring): 80 wanted of
    # 50 particles gives all 50; beyond N the strata would be empty and repeat particles.
    cfg = FilterConfig.modified(n_particles=n, subsample_min=minimum)
    assert cfg.subsample_size == want
    sub = stratified_subsample(n, cfg.subsample_size, np.random.default_rng(0))
    assert np.unique(sub).size == want and sub.min() >= 0 and sub.max() < n


def _landmark_ahead_filter(config: FilterConfig, range_m: np.ndarray) -> ParticleFilter:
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


def test_a_landmark_no_particle_sees_does_not_block_a_new_landmark() -> None:
    """Every particle holds the landmark 50 m straight ahead, beyond the camera's 10 m:
    no sub-sample particle sees it, so it is no candidate. A detection on its bearing
    (eta 0 against it) starts a new pair, and the unseen landmark keeps its capital."""
    n = 200
    pf = _landmark_ahead_filter(FilterConfig.modified(n_particles=n), np.full(n, 50.0))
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
    pf = _landmark_ahead_filter(FilterConfig.modified(n_particles=n), np.where(np.arange(n) < 100, 5.0, 50.0))
    assert pf.config.subsample_size == 20 and pf.config.visible_fraction == 0.5
    res = pf.update(detections_at(np.array([0.0]), SIGMA, textures(1)))
    assert res.associations[0] == 0
    assert pf.landmark_book().capital.tolist() == [4]


def test_a_pairing_whose_quality_equals_the_appearance_threshold_is_accepted() -> None:
    """The gate rejects a Q *below* appearance_threshold: with the threshold at 1, the
    landmark's own template (Q exactly 1) still passes, and the detection is associated."""
    tmpl = textures(1)
    n = 20
    pf = filter_with_landmarks(FilterConfig.modified(n_particles=n, appearance_threshold=1.0), [np.zeros(n)], tmpl)
    res = pf.update(detections_at(np.array([0.0]), SIGMA, tmpl))
    assert res.quality[0] == 1.0
    assert res.associations[0] == 0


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


def test_a_diversified_detection_between_the_gates_is_ambiguous() -> None:
    """Diversified association, every particle holding the landmark at bearing 0 (no
    spread): a detection sqrt(7) sigma off has eta 7, between γ1 = 3.8 and γ2 = 10.8, so
    it is used for nothing: no association, no new landmark, no weighting."""
    n = 20
    tmpl = textures(1)
    pf = filter_with_landmarks(FilterConfig.modified(n_particles=n), [np.zeros(n)], tmpl)
    res = pf.update(detections_at(np.array([np.sqrt(7.0) * SIGMA]), SIGMA, tmpl))
    assert res.associations[0] == AMBIGUOUS and res.created_ids.size == 0 and res.ancestors is None


def test_a_landmark_takes_one_detection_per_frame_and_the_other_is_unused() -> None:
    """§5.1 tests each measurement on its own; the code assigns greedily one to one (by
    ascending eta). Two detections inside gamma1 of the one landmark: the closer is
    associated, the other is neither associated nor new, but ambiguous and unused."""
    n = 200
    pf = filter_with_landmarks(FilterConfig.standard(n_particles=n), [np.zeros(n)])
    res = pf.update(detections_at(np.array([0.0, 0.5 * SIGMA]), SIGMA, np.repeat(textures(1), 2, axis=0)))
    assert res.associations.tolist() == [0, AMBIGUOUS] and res.created_ids.size == 0


def test_a_rejected_detection_reports_the_quality_of_a_pairing_the_gate_refused():
    # Landmarks A and B 0.004 rad apart; detection 0 on A takes it, detection 1 between
    # them carries A's template too: its pairing with A passes the gate (Q = 1) but A is
    # taken, its pairing with B is refused (Q below the threshold): it is rejected, and
    # its Q is B's, not A's.
    cfg = FilterConfig.modified(n_particles=100)
    tex = textures(3)
    pf = filter_with_landmarks(cfg, [np.full(100, 0.100), np.full(100, 0.104)], tex[:2])
    res = pf.update(detections_at(np.array([0.100, 0.1025]), 0.003, np.stack([tex[0], tex[0]])))
    assert res.associations[0] >= 0 and res.associations[1] == APPEARANCE_REJECTED
    assert res.quality[1] < cfg.appearance_threshold


def test_a_rejected_detection_reports_the_best_of_the_qualities_the_gate_refused():
    # Between landmarks A and B, a template a little like A's (Q 0.06) and unlike B's
    # (Q 0): both pairings refused, the detection reports the better, A's.
    cfg = FilterConfig.modified(n_particles=100)
    tex = textures(2)
    det = template_at_quality(tex[0], 0.2, np.random.default_rng(0)).astype(np.float32)
    q_a, q_b = uiqi(tex[0], det), uiqi(tex[1], det)
    assert cfg.appearance_threshold > q_a > q_b
    pf = filter_with_landmarks(cfg, [np.full(100, 0.100), np.full(100, 0.104)], tex)
    res = pf.update(detections_at(np.array([0.102]), 0.003, det[None]))
    assert res.associations.tolist() == [APPEARANCE_REJECTED] and res.quality[0] == pytest.approx(q_a)
