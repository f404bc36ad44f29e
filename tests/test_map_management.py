"""Map management (§7): Gambler's-Ruin probability, capital, pair resolution in a run, a
landmark deleted twice over reported once, a new landmark in a freed slot."""

from __future__ import annotations

import numpy as np
import pytest

from envs.camera import wrap_angle
from filter.config import FilterConfig
from filter.interface import NEW_LANDMARK
from filter.map_management import deletions, ruin_probability, update_capital
from filter.measurements import Detections
from filter.particle_filter import ParticleFilter
from tests.filter_sim import (CAMERA, SIGMA, detections_at, filter_with_landmarks, template_at_quality, textures,
                              true_bearings)


def _ruin_by_linear_system(goal: int, p: float) -> np.ndarray:
    """P(c) = p P(c+1) + q P(c-1), P(0) = 1, P(K) = 0, solved directly (independent of the closed form)."""
    a = np.zeros((goal + 1, goal + 1))
    b = np.zeros(goal + 1)
    a[0, 0] = a[goal, goal] = 1.0
    b[0] = 1.0
    for c in range(1, goal):
        a[c, c] = 1.0
        a[c, c + 1] = -p
        a[c, c - 1] = -(1.0 - p)
    return np.linalg.solve(a, b)


@pytest.mark.parametrize("p", [0.05, 0.3, 0.5, 0.5 + 1e-12, 0.7, 0.9, 0.999])
def test_ruin_probability_matches_the_markov_chain(p):
    goal = 10
    c = np.arange(goal + 1)
    np.testing.assert_allclose(ruin_probability(c, goal, np.full(c.shape, p)), _ruin_by_linear_system(goal, p), atol=1e-9)


def test_ruin_probability_closed_forms_and_extremes():
    goal = 8
    c = np.arange(goal + 1)
    np.testing.assert_allclose(ruin_probability(c, goal, np.full(9, 0.5)), 1 - c / goal)
    q_over_p = 0.4 / 0.6
    expected = (q_over_p**c - q_over_p**goal) / (1 - q_over_p**goal)
    np.testing.assert_allclose(ruin_probability(c, goal, np.full(9, 0.6)), expected)
    np.testing.assert_allclose(ruin_probability(c[1:], goal, np.ones(8)), 0.0)
    # A long goal with a poor win probability neither overflows nor leaves [0, 1].
    r = ruin_probability(np.array([1, 500]), 1000, np.array([1e-3, 1e-3]))
    assert np.all(np.isfinite(r)) and np.all((r >= 0) & (r <= 1)) and r[0] == pytest.approx(1.0)


def test_fair_and_unfair_win_probabilities_mix_elementwise():
    # One array holding p = 1/2 (the 1 - c/K limit) and other p (the general form): each
    # entry as the Markov chain of its own p.
    goal = 10
    c = np.array([3, 3, 7, 7, 0, 10])
    p = np.array([0.5, 0.7, 0.5, 0.3, 0.5, 0.5])
    expected = [_ruin_by_linear_system(goal, pk)[ck] for ck, pk in zip(c, p)]
    np.testing.assert_allclose(ruin_probability(c, goal, p), expected, atol=1e-9)


def test_capital_moves_only_when_visible_and_is_capped():
    cap = update_capital(np.array([3, 3, 3, 10]), np.array([True, True, False, True]), np.array([True, False, True, True]), 10)
    np.testing.assert_array_equal(cap, [4, 2, 3, 10])


def test_deletion_modes():
    cap = np.array([0, 1, 5])
    p = np.array([0.9, 0.45, 0.45])
    np.testing.assert_array_equal(deletions("none", cap, 10, p, 0.9), [False, False, False])
    np.testing.assert_array_equal(deletions("hit_count", cap, 10, p, 0.9), [True, False, False])
    # With p = 0.45, K = 10: ruin from capital 1 is ~0.965 (> 0.9), from capital 5 ~0.73.
    np.testing.assert_array_equal(deletions("gamblers_ruin", cap, 10, p, 0.9), [True, True, False])


def test_far_member_of_a_pair_is_deleted_when_the_landmark_is_near():
    """Scripted run: the landmark is 2.6 m away, 0.3 rad to the left; the robot drives
    straight past it, so parallax shows the far pseudo-range copy (3-9 m) is wrong.
    Measured over seeds 0-5: the far member is deleted after 6-10 steps, the near one
    ends within 0.1 m of the landmark."""
    landmark = np.array([[2.5, 0.8]])
    tmpl = textures(1)
    cfg = FilterConfig.modified(n_particles=400, template_width_px=9)
    pf = ParticleFilter(cfg, CAMERA, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    sigma = 0.004
    pose = np.zeros(3)
    first = pf.update(detections_at(true_bearings(pose, landmark)[0], sigma, tmpl))
    assert first.associations[0] == NEW_LANDMARK and first.created_ids.size == 2
    near_id, far_id = first.created_ids
    book = pf.landmark_book()
    assert book.partner_ids[list(book.ids).index(near_id)] == far_id
    deleted: list[int] = []
    for _ in range(40):
        v, dt, w = 0.5, 0.1, 0.0
        phi = pose[2] + w * dt
        pose = np.array([pose[0] + v * dt * np.cos(phi), pose[1] + v * dt * np.sin(phi), wrap_angle(phi)])
        pf.predict(np.array([v, w]), dt)
        b, _ = true_bearings(pose, landmark)
        if not CAMERA.in_view(b)[0]:
            break
        res = pf.update(detections_at(b + sigma * rng.standard_normal(1), sigma, tmpl + rng.normal(0, 3, tmpl.shape)))
        deleted.extend(res.deleted_ids.tolist())
    assert far_id in deleted
    assert near_id not in deleted
    est = pf.estimate()
    i = list(est.landmark_ids).index(near_id)
    assert est.landmark_ids.tolist() == [near_id]
    assert np.linalg.norm(est.landmark_means[i] - landmark[0]) < 0.3


def test_a_frame_without_detections_charges_the_visible_landmarks():
    pf = ParticleFilter(FilterConfig.modified(n_particles=100), CAMERA, np.random.default_rng(0))
    pf.update(detections_at(np.array([0.1, -0.2]), 0.003, textures(2)))
    before = pf.landmark_book()
    np.testing.assert_array_equal(before.capital, pf.config.initial_capital)  # new landmarks start there
    result = pf.update(Detections.empty(CAMERA.height_px, pf.config.template_width_px))
    after = pf.landmark_book()
    assert result.associations.size == 0 and result.created_ids.size == 0
    # All four (two near/far pairs) are in view from every particle: each loses one unit.
    np.testing.assert_array_equal(after.ids, before.ids)
    np.testing.assert_array_equal(after.capital, before.capital - 1)
    assert np.all(np.isfinite(pf.estimate().landmark_means))


@pytest.mark.parametrize("keep_confirmed", [False, True])
def test_a_confirmed_landmark_survives_misses_only_with_keep_confirmed(keep_confirmed: bool) -> None:
    """Scripted run: 25 steps past a landmark 2.6 m away confirm its near member (the far
    one is deleted); then the robot stands still and the landmark, still in view, goes
    undetected. Measured over seeds 0-3: without the switch it is deleted on the 10th
    empty frame (its capital, 10 at the goal, reaches 0); with it, it stays."""
    landmark = np.array([[2.5, 0.8]])
    tmpl = textures(1)
    cfg = FilterConfig.modified(n_particles=200, template_width_px=9, keep_confirmed=keep_confirmed)
    pf = ParticleFilter(cfg, CAMERA, np.random.default_rng(0))
    rng = np.random.default_rng(10)
    sigma = 0.004
    pose = np.zeros(3)
    near_id, far_id = pf.update(detections_at(true_bearings(pose, landmark)[0], sigma, tmpl)).created_ids
    for _ in range(25):
        pose = pose + np.array([0.03, 0.0, 0.0])
        pf.predict(np.array([0.3, 0.0]), 0.1)
        b, _ = true_bearings(pose, landmark)
        pf.update(detections_at(b + sigma * rng.standard_normal(1), sigma, tmpl + rng.normal(0, 3, tmpl.shape)))
    book = pf.landmark_book()
    assert book.ids.tolist() == [near_id] and book.confirmed.tolist() == [True]
    assert CAMERA.in_view(true_bearings(pose, landmark)[0])[0]
    deleted_on = None
    for frame in range(1, 31):
        pf.predict(np.array([0.0, 0.0]), 0.1)
        if near_id in pf.update(Detections.empty(CAMERA.height_px, 9)).deleted_ids:
            deleted_on = frame
            break
    if keep_confirmed:
        assert deleted_on is None and pf.landmark_book().ids.tolist() == [near_id]
    else:
        assert deleted_on == 10


@pytest.mark.parametrize("mode", ["none", "hit_count", "gamblers_ruin"])
def test_the_book_keeps_the_last_pairing_quality_in_every_mode(mode: str) -> None:
    pf = ParticleFilter(FilterConfig.modified(n_particles=100, map_management=mode), CAMERA, np.random.default_rng(0))
    tmpl = textures(1)
    pf.update(detections_at(np.array([0.1]), 0.003, tmpl))
    assert np.all(pf.landmark_book().quality == 1.0)  # fresh landmarks start at 1
    seen = tmpl.copy()
    seen[0, :, 4:] += 30.0  # the same edge, a little changed: 0 < Q < 1
    result = pf.update(detections_at(np.array([0.1]), 0.003, seen))
    assert result.associations[0] >= 0 and 0.0 < result.quality[0] < 1.0
    book = pf.landmark_book()
    assert book.quality[book.ids == result.associations[0]][0] == pytest.approx(result.quality[0])
    # Seen from where they were made, the near and far members explain the bearing alike:
    # the partner is not decided against, counts as seen, and takes the same Q.
    assert book.ids.size == 2
    np.testing.assert_allclose(book.quality, result.quality[0])


def test_a_ruin_probability_at_the_threshold_does_not_delete():
    # p = 1/2, K = 10, capital 5: ruin probability 1 - 5/10 = 0.5 exactly. "Exceeds the
    # threshold" deletes: at 0.5 the landmark stays, just below 0.5 it goes.
    cap, p = np.array([5]), np.array([0.5])
    assert ruin_probability(cap, 10, p)[0] == 0.5
    assert not deletions("gamblers_ruin", cap, 10, p, 0.5)[0]
    assert deletions("gamblers_ruin", cap, 10, p, float(np.nextafter(0.5, 0.0)))[0]


def test_a_poor_last_pairing_quality_lowers_the_win_probability_and_deletes():
    """Two near/far pairs at capital 3; one pair's last pairing Q is set to 0.2. An empty
    frame costs every (visible) landmark a unit: capital 2. With p = 0.9 the ruin
    probability from 2 is ~0.012 (kept); with p = 0.9 * 0.2 = 0.18 it is ~1 (deleted)."""
    pf = ParticleFilter(FilterConfig.modified(n_particles=100), CAMERA, np.random.default_rng(0))
    created = pf.update(detections_at(np.array([0.1, -0.2]), 0.003, textures(2))).created_ids
    st = pf._state
    poor = created[:2]  # the first detection's pair
    st.quality[st.slots_of(poor)] = 0.2
    result = pf.update(Detections.empty(CAMERA.height_px, pf.config.template_width_px))
    assert sorted(result.deleted_ids.tolist()) == sorted(poor.tolist())
    assert pf.landmark_book().ids.tolist() == sorted(created[2:].tolist())


@pytest.mark.parametrize("ruin_on_hit", [True, False])
def test_a_middling_hit_deletes_its_landmark_only_with_ruin_on_hit(ruin_on_hit: bool) -> None:
    # A new pair (capital 3 each) seen again with Q about 0.4: above the appearance gate
    # (0.3), so associated and +1, but p = 0.9 Q ~ 0.36 puts the ruin probability from
    # capital 4 above 0.9 (any Q below 0.46 does, README The filters).
    rng = np.random.default_rng(1)
    tmpl = textures(1)
    cfg = FilterConfig.modified(n_particles=200, ruin_on_hit=ruin_on_hit)
    pf = ParticleFilter(cfg, CAMERA, np.random.default_rng(0))
    created = pf.update(detections_at(np.array([0.05]), 0.01, tmpl)).created_ids
    pf.predict(np.array([0.2, 0.0]), 0.1)
    result = pf.update(detections_at(np.array([0.05]), 0.01, template_at_quality(tmpl, 0.38, rng)))
    assert result.associations[0] in created and 0.3 < result.quality[0] < 0.46
    assert ruin_probability(4, cfg.goal_capital, cfg.detection_probability * result.quality[0]) > cfg.ruin_threshold
    if ruin_on_hit:
        assert set(result.deleted_ids) == set(created)  # the hit, and its partner counted as seen
    else:
        assert result.deleted_ids.size == 0 and set(pf.landmark_book().ids) == set(created)
        assert pf.landmark_book().capital.tolist() == [4, 4]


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
