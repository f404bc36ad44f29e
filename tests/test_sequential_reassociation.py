"""``FilterConfig.sequential_reassociation``: the textbook sequential update, each detection
associated against the particles the detections before it left (off by default; the
default sequential update associates the frame once,
``test_the_sequential_update_associates_the_frame_once_before_resampling``)."""

from __future__ import annotations

import numpy as np
import pytest

from filter.config import FilterConfig
from filter.interface import AMBIGUOUS, APPEARANCE_REJECTED, NEW_LANDMARK
from filter.particle_filter import ParticleFilter
from filter.vision.quality import uiqi_rows
from tests.filter_sim import (CAMERA, SIGMA, assert_same_filters, circle_run, cli_run_calls, detections_at,
                              filter_with_landmarks, outcomes_along_circle, ring_landmarks,
                              template_at_quality, textures)

@pytest.mark.parametrize("preset", ["standard", "modified-no-batch", "modified"])
def test_the_switch_off_is_the_default_and_changes_nothing(preset: str) -> None:
    """Absent and False give the same run, outcome by outcome and draw by draw."""
    def config(**kw):
        if preset == "standard":
            return FilterConfig.standard(n_particles=100, **kw)
        return FilterConfig.modified(n_particles=100, batch_update=preset == "modified", **kw)

    assert config().sequential_reassociation is False
    absent, pf_absent = outcomes_along_circle(config())
    off, pf_off = outcomes_along_circle(config(sequential_reassociation=False))
    assert absent == off
    assert any(len(a) > 1 for a, *_ in absent)  # frames of several detections were updated
    assert_same_filters(pf_absent, pf_off)


def test_the_sequential_update_associates_the_frame_once_before_resampling() -> None:
    """§4.2's sequential update resamples after each measurement, but the frame is
    associated once, on the particles before the first resampling. Particle headings
    spread over +-0.1 rad; landmark A (world angle 0.2) and B (-0.2) 5 m away. Detection
    1 on A fits heading 0.05, detection 2 on B heading -0.05. Before any resampling B's
    predicted bearing spreads over 0.2 rad, so detection 2 is inside gamma1 of it; after
    resampling on detection 1 (heading ~0.05) it would be ~33 sigma off, beyond gamma2.
    Sequential and batch associate alike: detection 2 goes to B in both (and is
    weighed: batch settles between the two headings, ~0; sequential keeps what detection
    1 left, ~0.04, as detection 2 then fits no particle better than another)."""
    n = 400
    for batch in (False, True):
        cfg = FilterConfig.standard(n_particles=n, batch_update=batch)
        pf = filter_with_landmarks(cfg, [np.full(n, 0.2), np.full(n, -0.2)])
        pf._state.pose[:, 2] = np.linspace(-0.1, 0.1, n)
        res = pf.update(detections_at(np.array([0.2 - 0.05, -0.2 + 0.05]), SIGMA, np.repeat(textures(1), 2, axis=0)))
        assert res.associations.tolist() == [0, 1], batch
        heading = pf.estimate().pose_mean[2]
        assert abs(heading) < 0.01 if batch else 0.03 < heading < 0.06
    # What a re-association after the first resampling would have seen: B ~0.1 rad off
    # the detection with the heading pinned near 0.05 by detection 1 alone.
    one = filter_with_landmarks(FilterConfig.standard(n_particles=n), [np.full(n, 0.2), np.full(n, -0.2)])
    one._state.pose[:, 2] = np.linspace(-0.1, 0.1, n)
    one.update(detections_at(np.array([0.2 - 0.05]), SIGMA, textures(1)))
    predicted_b = -0.2 - one.estimate().pose_mean[2]
    assert ((-0.2 + 0.05) - predicted_b) ** 2 / SIGMA**2 > FilterConfig().gate_new


def test_with_it_the_later_detection_is_associated_after_the_resampling() -> None:
    """The frame of the test above: particle headings over +-0.1 rad, landmark A (0.2) and
    B (-0.2) 5 m away, detection 1 on A fits heading 0.05, detection 2 on B heading -0.05.
    Associated once, detection 2 goes to B. Re-associated after detection 1's resampling
    (heading ~0.05), B is ~33 sigma off, beyond gamma2 (and no other landmark is near):
    detection 2 starts a new landmark, and only detection 1 is weighed (heading ~0.05)."""
    n = 400
    results = {}
    for reassociate in (False, True):
        cfg = FilterConfig.standard(n_particles=n, sequential_reassociation=reassociate)
        pf = filter_with_landmarks(cfg, [np.full(n, 0.2), np.full(n, -0.2)])
        pf._state.pose[:, 2] = np.linspace(-0.1, 0.1, n)
        res = pf.update(detections_at(np.array([0.2 - 0.05, -0.2 + 0.05]), SIGMA, np.repeat(textures(1), 2, axis=0)))
        results[reassociate] = (res, pf.estimate().pose_mean[2])
    off, on = results[False][0], results[True][0]
    assert off.associations.tolist() == [0, 1] and off.created_ids.size == 0
    assert on.associations.tolist() == [0, NEW_LANDMARK]
    assert on.created_ids.tolist() == [2]  # standard: a single guess, the next id
    assert 0.045 < results[True][1] < 0.055
    # Resampled once (detection 1 only): composed ancestors are that resampling's.
    assert on.ancestors is not None and on.ancestors.shape == (n,)


def test_a_landmark_taken_earlier_in_the_frame_is_excluded_but_blocks_a_new_one() -> None:
    """Two detections inside gamma1 of one landmark: the first takes it, the second, re-
    associated, may not take it again and is not new either (the landmark still counts in
    the new-landmark test): ambiguous, as with the frame associated once."""
    n = 200
    for reassociate in (False, True):
        pf = filter_with_landmarks(FilterConfig.standard(n_particles=n, sequential_reassociation=reassociate),
                                   [np.zeros(n)])
        res = pf.update(detections_at(np.array([0.0, 0.5 * SIGMA]), SIGMA, np.repeat(textures(1), 2, axis=0)))
        assert res.associations.tolist() == [0, AMBIGUOUS] and res.created_ids.size == 0, reassociate


def test_each_detection_is_associated_alone_in_the_frames_order() -> None:
    """Two detections inside gamma1 of one landmark, the second nearer it. Associated once,
    the frame is assigned by ascending eta: the second takes the landmark and the first is
    ambiguous. Re-associated, the first detection is associated alone, before the second
    is looked at: it takes the landmark and the second is ambiguous."""
    n = 200
    outcomes = {}
    for reassociate in (False, True):
        pf = filter_with_landmarks(FilterConfig.standard(n_particles=n, sequential_reassociation=reassociate),
                                   [np.zeros(n)])
        res = pf.update(detections_at(np.array([1.0 * SIGMA, 0.2 * SIGMA]), SIGMA, np.repeat(textures(1), 2, axis=0)))
        outcomes[reassociate] = res.associations.tolist()
    assert outcomes == {False: [AMBIGUOUS, 0], True: [0, AMBIGUOUS]}


def test_a_pair_partner_of_a_taken_landmark_is_excluded_too() -> None:
    """A near/far pair on one bearing: detection 1 takes one member, detection 2 on the same
    bearing may take neither (they are one feature), so it is ambiguous."""
    n = 200
    cfg = FilterConfig.modified(n_particles=n, batch_update=False, sequential_reassociation=True)
    tex = textures(1)
    pf = filter_with_landmarks(cfg, [np.zeros(n), np.zeros(n)], np.repeat(tex, 2, axis=0), pair=True)
    res = pf.update(detections_at(np.array([0.0, 0.5 * SIGMA]), SIGMA, np.repeat(tex, 2, axis=0)))
    assert res.associations[0] in (0, 1)
    assert res.associations[1] == AMBIGUOUS and res.created_ids.size == 0


@pytest.mark.parametrize("preset", ["standard", "modified-no-batch"])
def test_with_one_detection_per_frame_on_and_off_are_identical(preset: str) -> None:
    def config(reassociate: bool) -> FilterConfig:
        if preset == "standard":
            return FilterConfig.standard(n_particles=100, sequential_reassociation=reassociate)
        return FilterConfig.modified(n_particles=100, batch_update=False, sequential_reassociation=reassociate)

    off, pf_off = outcomes_along_circle(config(False), one_per_frame=True)
    on, pf_on = outcomes_along_circle(config(True), one_per_frame=True)
    assert off == on
    assert sum(1 for a, *_ in off if a and a[0] >= 0) > 20  # associations were made and weighed
    assert_same_filters(pf_off, pf_on)


@pytest.mark.parametrize("preset", ["standard", "modified-no-batch"])
def test_with_several_detections_per_frame_it_runs_and_differs(preset: str) -> None:
    """On the ring world (several detections a frame) the run completes, stays on the
    robot's track, and makes other decisions than the frame associated once."""
    def config(reassociate: bool) -> FilterConfig:
        if preset == "standard":
            return FilterConfig.standard(n_particles=100, sequential_reassociation=reassociate)
        return FilterConfig.modified(n_particles=100, batch_update=False, sequential_reassociation=reassociate)

    off, _ = outcomes_along_circle(config(False), steps=80)
    on, pf_on = outcomes_along_circle(config(True), steps=80)
    assert off != on
    truth = list(circle_run(ring_landmarks(), 80))[-1].pose
    assert np.hypot(*(pf_on.estimate().pose_mean[:2] - truth[:2])) < 0.5
    diag = pf_on.diagnostics()
    assert all(np.all(np.isfinite(np.asarray(v, dtype=float))) for k, v in diag.items() if "ess" in k)


def test_known_association_is_re_associated_too() -> None:
    """Under known association a second detection of an id taken earlier in the frame is
    ambiguous (assign_known's one-to-one rule), with the switch as without it."""
    n = 200
    for reassociate in (False, True):
        cfg = FilterConfig.standard(n_particles=n, association="known", sequential_reassociation=reassociate)
        pf = filter_with_landmarks(cfg, [np.zeros(n), np.full(n, 0.3)])
        pf._state.true_id[pf._state.active_slots()] = [7, 8]
        res = pf.update(detections_at(np.array([0.0, 0.001, 0.3]), SIGMA, np.repeat(textures(1), 3, axis=0)),
                        true_ids=np.array([7, 7, 8]))
        assert res.associations.tolist() == [0, AMBIGUOUS, 1], reassociate


def test_it_needs_the_sequential_update() -> None:
    with pytest.raises(ValueError, match="sequential_reassociation must be false when batch_update is true"):
        FilterConfig(sequential_reassociation=True)  # the default batch_update is True
    with pytest.raises(ValueError, match="batch_update"):
        FilterConfig.modified(sequential_reassociation=True)
    assert FilterConfig.standard(sequential_reassociation=True).sequential_reassociation
    assert FilterConfig.modified(batch_update=False, sequential_reassociation=True).sequential_reassociation


def test_the_command_line_sets_it(tmp_path, monkeypatch) -> None:
    """``--set sequential_reassociation=true`` reaches the filter's config (the function the
    runner builds configs with), is refused with the batch update, and a tiny run records
    it and runs the re-associating update."""
    from scenarios.runner import filter_config

    assert filter_config("standard", 200, [("sequential_reassociation", "true")]).sequential_reassociation
    assert filter_config("modified-no-batch", 200, [("sequential_reassociation", "true")]).sequential_reassociation
    assert not filter_config("modified-no-batch", 200).sequential_reassociation
    with pytest.raises(ValueError, match="batch_update"):
        filter_config("modified", 200, [("sequential_reassociation", "true")])

    row, calls = cli_run_calls(monkeypatch, tmp_path / "run", "_reassociate_sequentially", "sequential_reassociation=true", 20)
    assert row["status"] == "ok" and row["overrides"] == "sequential_reassociation=true", row
    assert calls  # in this process (--jobs 1): the switch reached the filter


def test_known_association_excludes_the_id_even_when_its_taken_landmark_left_the_candidates() -> None:
    """Two unpaired landmarks of one true id 7 (two detections of an unmapped id in one
    frame each start one): slot 0 on bearing 0, 60 % of its particles 5 m away 0.02 rad
    off, 40 % 12 m away (beyond the camera's 10 m) on the bearing; slot 1 on bearing 0.3.
    Detection 1 (id 7, bearing 0) takes slot 0, and its resampling keeps only the far
    particles, which no particle then sees: slot 0 is no candidate of detection 2 (id 7,
    bearing 0.3). assign_known takes every landmark of the id, so detection 2 is
    ambiguous, as with the frame associated once; the exclusion must come from the taken
    slots' ids, not from the candidates'."""
    n = 400
    near = np.arange(n) < 0.6 * n
    for reassociate in (False, True):
        cfg = FilterConfig.standard(n_particles=n, association="known", sequential_reassociation=reassociate)
        pf = filter_with_landmarks(cfg, [np.zeros(n), np.full(n, 0.3)])
        st = pf._state
        slots = st.active_slots()
        st.lm[slots[0]] = np.where(near, 5.0 * np.exp(0.02j), 12.0 + 0.0j)
        st.true_id[slots] = [7, 7]
        res = pf.update(detections_at(np.array([0.0, 0.3]), SIGMA, np.repeat(textures(1), 2, axis=0)),
                        true_ids=np.array([7, 7]))
        assert res.associations.tolist() == [0, AMBIGUOUS], reassociate
        if reassociate:  # the case: after the resampling no particle sees slot 0
            assert np.all(np.abs(st.lm[slots[0]]) > CAMERA.max_range_m)


def test_map_management_counts_every_association_and_the_first_detections_visible_set() -> None:
    """Particle headings: 60 % at -0.1 rad, 40 % at 0 (the truth). Landmarks 5 m away at
    world angles A 0, B 0.5, C -0.6 (half field of view 0.524 rad): before any resampling
    B is seen by 40 % (not predicted visible), C by 60 % (visible). Detection 1 on A pins
    the heading at 0; detection 2 on B, re-associated, then takes B (all particles see it)
    and C leaves the field of view. Map management: A and B, both associated and
    weighed, win a unit (an associated landmark wins capital, as without the switch);
    C, predicted visible when the frame began and not detected, loses one."""
    n = 400
    cfg = FilterConfig.standard(n_particles=n, map_management="hit_count", sequential_reassociation=True)
    pf = filter_with_landmarks(cfg, [np.zeros(n), np.full(n, 0.5), np.full(n, -0.6)])
    st = pf._state
    st.pose[:, 2] = np.where(np.arange(n) < 0.6 * n, -0.1, 0.0)
    res = pf.update(detections_at(np.array([0.0, 0.5]), SIGMA, np.repeat(textures(1), 2, axis=0)))
    assert res.associations.tolist() == [0, 1]
    assert np.all(st.pose[:, 2] == 0.0)
    assert st.capital[st.active_slots()].tolist() == [4, 4, 2]


def test_the_ancestors_compose_the_frames_resamplings() -> None:
    """The update's ancestors say which pre-frame particle each final one copies, however
    many resamplings the frame made: poses and landmark particles are the pre-frame ones
    gathered by them (standard: no crossover moves them), and the distinct-value counts
    are the landmark particles' (the keys were gathered with them)."""
    pf = ParticleFilter(FilterConfig.standard(n_particles=60, sequential_reassociation=True), CAMERA,
                        np.random.default_rng(1))
    st = pf._state
    several = 0
    for fr in circle_run(ring_landmarks(), 40):
        pf.predict(fr.odometry, fr.dt_s)
        pose, lm, slots = st.pose.copy(), st.lm.copy(), st.active_slots().copy()
        res = pf.update(fr.detections)
        if res.ancestors is None:  # nothing weighed (the first frame): nothing moved
            assert np.array_equal(st.pose, pose)
            continue
        assert np.array_equal(st.pose, pose[res.ancestors])
        assert np.array_equal(st.lm[slots], lm[slots][:, res.ancestors])
        distinct = [np.unique(st.lm[s]).size for s in st.active_slots()]
        assert pf.landmark_diversity().tolist() == [d / st.n for d in distinct]
        several += int(np.count_nonzero(res.associations >= 0) >= 2)
    assert several >= 10  # frames that resampled twice or more


def test_a_total_underflow_is_flagged_and_the_frame_goes_on() -> None:
    """(sigma * sigma_inflation)^2 underflows to 0: every weighting of the frame leaves no
    particle any weight (known association, which no eta gates, makes the associations).
    With the switch as without it the step records an underflow and an ESS of 0, the
    weights are reset uniform, and the detections stay associated."""
    for reassociate in (False, True):
        cfg = FilterConfig.standard(n_particles=100, sigma_inflation=1e-190, association="known",
                                    sequential_reassociation=reassociate)
        pf = filter_with_landmarks(cfg, [np.linspace(-0.01, 0.01, 100), np.linspace(0.29, 0.31, 100)])
        pf._state.true_id[pf._state.active_slots()] = [7, 8]
        with np.errstate(invalid="ignore", divide="ignore"):
            res = pf.update(detections_at(np.array([0.0, 0.3]), 0.01, np.repeat(textures(1), 2, axis=0)),
                            true_ids=np.array([7, 8]))
        diag = pf.diagnostics()
        assert res.associations.tolist() == [0, 1], reassociate
        assert diag["weight_underflow"].tolist() == [1.0] and diag["ess_ratio"].tolist() == [0.0], reassociate
        assert np.array_equal(pf._state.log_weights, np.zeros(100))


def test_appearance_bookkeeping_per_detection() -> None:
    """Modified-no-batch, landmarks A (bearing 0) and B (0.3) with their templates. Detection
    1 on A's bearing with another texture fails the appearance gate; detection 2 on B with
    a template of Q ~0.95 is associated. With the switch as without it: the rejected
    detection reports its best pairing's Q, the associated one its pairing's, and the
    associated landmark's stored template is refreshed to the detection's with
    ``template_refresh`` (A's is not)."""
    n = 200
    tex = textures(2)
    for reassociate in (False, True):
        rng = np.random.default_rng(4)
        det_t = np.stack([textures(1, seed=99)[0], template_at_quality(tex[1], 0.95, rng)]).astype(np.float32)
        cfg = FilterConfig.modified(n_particles=n, batch_update=False, template_refresh=True,
                                    sequential_reassociation=reassociate)
        pf = filter_with_landmarks(cfg, [np.zeros(n), np.full(n, 0.3)], tex)
        st = pf._state
        slots = st.active_slots()
        res = pf.update(detections_at(np.array([0.0, 0.3]), SIGMA, det_t))
        assert res.associations.tolist() == [APPEARANCE_REJECTED, 1], reassociate
        q_rejected = uiqi_rows(tex[:1].reshape(1, -1), det_t[:1].reshape(1, -1))[0]
        q_taken = uiqi_rows(tex[1:].reshape(1, -1), det_t[1:].reshape(1, -1))[0]
        assert q_rejected < cfg.appearance_threshold < q_taken
        np.testing.assert_allclose(res.quality, [q_rejected, q_taken], rtol=1e-6)
        assert np.array_equal(st.templates[slots[1]], det_t[1]), reassociate
        assert np.array_equal(st.templates[slots[0]], tex[0]), reassociate
