"""``FilterConfig.new_landmark_test``: which landmarks the ``eta > gate_new`` test of a new
landmark runs over. ``candidates`` (default, project choice): those at least one
sub-sample particle sees (``test_the_new_landmark_test_skips_landmarks_no_subsample_particle_sees``);
``all`` (§5.1 as written, paper notes §4): every active landmark."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from filter import association as assoc
from filter.config import FilterConfig
from filter.interface import AMBIGUOUS, NEW_LANDMARK
from filter.particle_filter import ParticleFilter
from tests.filter_sim import (CAMERA, SIGMA, assert_same_filters, circle_run, cli_run_calls, detections_at,
                              filter_with_landmarks, outcomes_along_circle, ring_landmarks, textures)

N = 200


def _config(preset: str, **kw) -> FilterConfig:
    if preset == "standard":
        return FilterConfig.standard(n_particles=N, **kw)
    if preset == "modified-seq":
        return FilterConfig.modified(n_particles=N, batch_update=False, sequential_reassociation=True, **kw)
    return FilterConfig.modified(n_particles=N, **kw)


def _beyond_range(cfg: FilterConfig, extra: list[np.ndarray] = ()) -> ParticleFilter:
    """A filter whose landmark 0 sits, every particle, on bearing 0 but 12 m away (beyond
    the camera's 10 m: no sub-sample particle sees it); landmarks 1.. 5 m away at the
    bearings ``extra``."""
    pf = filter_with_landmarks(cfg, [np.zeros(N), *extra], textures(1 + len(extra)))
    st = pf._state
    st.lm[st.active_slots()[0]] = np.full(N, 12.0 + 0.0j)
    assert 12.0 > CAMERA.max_range_m
    return pf


@pytest.mark.parametrize("preset", ["standard", "modified-no-batch", "modified", "modified-seq"])
def test_the_default_is_candidates_and_changes_nothing(preset: str) -> None:
    """Absent and ``candidates`` give the same run, outcome by outcome and draw by draw."""
    def config(**kw):
        if preset == "modified-no-batch":
            return FilterConfig.modified(n_particles=100, batch_update=False, **kw)
        return dataclasses.replace(_config(preset, **kw), n_particles=100)

    assert config().new_landmark_test == "candidates"
    absent, pf_absent = outcomes_along_circle(config())
    explicit, pf_explicit = outcomes_along_circle(config(new_landmark_test="candidates"))
    assert absent == explicit
    assert any(NEW_LANDMARK in a for a, *_ in absent)  # landmarks were started
    assert_same_filters(pf_absent, pf_explicit)


def test_the_new_landmark_test_skips_landmarks_no_subsample_particle_sees() -> None:
    """Notes §4: "eta > gamma2 for every landmark: a new landmark". The code takes that
    over the candidate landmarks only, those at least one sub-sample particle sees (in
    the field of view, within ``max_range_m``). A landmark whose every particle sits on
    the detection's bearing (eta = 0) but 12 m away, beyond the camera's 10 m, does not
    stop the detection from starting a new pair."""
    n = 200
    pf = filter_with_landmarks(FilterConfig.modified(n_particles=n), [np.zeros(n)], textures(1))
    st = pf._state
    st.lm[st.active_slots()[0]] = np.full(n, 12.0 + 0.0j)
    assert 12.0 > CAMERA.max_range_m
    res = pf.update(detections_at(np.array([0.0]), SIGMA, textures(1)))
    assert res.associations[0] == NEW_LANDMARK and res.created_ids.size == 2
    # Inside the range the same landmark is associated (eta 0 < gamma1).
    pf = filter_with_landmarks(FilterConfig.modified(n_particles=n), [np.zeros(n)], textures(1))
    assert pf.update(detections_at(np.array([0.0]), SIGMA, textures(1))).associations[0] == 0


@pytest.mark.parametrize("preset", ["standard", "modified", "modified-seq"])
def test_a_landmark_beyond_range_on_the_bearing_blocks_a_new_one(preset: str) -> None:
    """The case of the test above (the no-candidate branch: the one landmark is seen by no
    sub-sample particle): with ``all`` the detection on its bearing is ambiguous and
    unused, and nothing is created."""
    pf = _beyond_range(_config(preset))
    assert pf.update(detections_at(np.array([0.0]), SIGMA, textures(1))).associations[0] == NEW_LANDMARK
    pf = _beyond_range(_config(preset, new_landmark_test="all"))
    st = pf._state
    assert not CAMERA.sees(np.zeros(1), np.array([144.0]))[0]
    res = pf.update(detections_at(np.array([0.0]), SIGMA, textures(1)))
    assert res.associations.tolist() == [AMBIGUOUS] and res.created_ids.size == 0
    assert st.active_slots().size == 1  # nothing created, nothing deleted


@pytest.mark.parametrize("preset", ["standard", "modified", "modified-seq"])
def test_with_candidates_too_only_the_detection_near_the_unseen_landmark_is_blocked(preset: str) -> None:
    """Landmark 0 beyond range on bearing 0, landmark 1 seen 5 m away on bearing 0.3.
    Detections on 0.3 (landmark 1's), 0 (landmark 0's) and -0.3 (nobody's): the first is
    associated either way; the second is new with ``candidates`` and ambiguous with
    ``all``; the third is new either way."""
    bearings = np.array([0.3, 0.0, -0.3])
    tex = np.concatenate([textures(2)[1:], textures(2)[:1], textures(3, seed=5)[:1]])
    out = {}
    for test in ("candidates", "all"):
        pf = _beyond_range(_config(preset, new_landmark_test=test), [np.full(N, 0.3)])
        res = pf.update(detections_at(bearings, SIGMA, tex))
        out[test] = res.associations.tolist(), len(res.created_ids)
    per_new = 1 if preset == "standard" else 2  # single guess or near/far pair
    assert out["candidates"] == ([1, NEW_LANDMARK, NEW_LANDMARK], 2 * per_new)
    assert out["all"] == ([1, AMBIGUOUS, NEW_LANDMARK], per_new)


@pytest.mark.parametrize("preset", ["standard", "modified"])
def test_a_landmark_far_off_the_bearing_still_lets_a_new_one_start(preset: str) -> None:
    """Unseen landmarks far from the detection's bearing (one beyond range at bearing 0,
    one 5 m behind the robot, outside the field of view) do not block: eta > gamma2."""
    behind = np.full(N, np.pi)
    pf = _beyond_range(_config(preset, new_landmark_test="all"), [behind])
    sight = assoc.sight_lines(pf._state.pose[:10], pf._state.lm[pf._state.active_slots()][:, :10])
    assert not CAMERA.sees(sight.bearing, sight.range2).any()  # no candidate at all
    res = pf.update(detections_at(np.array([0.2]), SIGMA, textures(1)))  # 67 sigma off landmark 0
    assert res.associations.tolist() == [NEW_LANDMARK] and res.created_ids.size == (1 if preset == "standard" else 2)


@pytest.mark.parametrize("preset", ["standard", "modified"])
def test_the_gate_is_gamma2_not_gamma1(preset: str) -> None:
    """Between the gates: a detection whose eta against the unseen landmark lies in
    (gamma1, gamma2] is blocked; just beyond gamma2 it is not. Landmark 0's particles all
    sit on bearing 0 (sigma^2 is the detection's variance alone)."""
    cfg = _config(preset, new_landmark_test="all")
    for eta, blocked in ((0.5 * (cfg.gate_accept + cfg.gate_new), True), (cfg.gate_new * 1.05, False)):
        pf = _beyond_range(cfg)
        res = pf.update(detections_at(np.array([np.sqrt(eta) * SIGMA]), SIGMA, textures(1)))
        assert res.associations[0] == (AMBIGUOUS if blocked else NEW_LANDMARK), eta


def test_no_landmark_at_all_starts_one() -> None:
    pf = ParticleFilter(FilterConfig.modified(n_particles=N, new_landmark_test="all"), CAMERA, np.random.default_rng(0))
    res = pf.update(detections_at(np.array([0.0]), SIGMA, textures(1)))
    assert res.associations.tolist() == [NEW_LANDMARK] and res.created_ids.size == 2


def test_sequential_reassociation_tests_every_landmark_per_detection() -> None:
    """With ``sequential_reassociation`` each detection's own association applies the rule."""
    cfg = FilterConfig.standard(n_particles=N, sequential_reassociation=True, new_landmark_test="all")
    pf = _beyond_range(cfg, [np.full(N, 0.3)])
    res = pf.update(detections_at(np.array([0.3, 0.0, -0.3]), SIGMA, np.repeat(textures(1), 3, axis=0)))
    assert res.associations.tolist() == [1, AMBIGUOUS, NEW_LANDMARK] and res.created_ids.size == 1


def _blocked_reference(pf: ParticleFilter, bearing: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """``(K,)`` which detections some non-candidate landmark keeps within gamma2, by brute
    force (no cutoff): the update's sub-sample redrawn from a copy of the generator."""
    cfg, st = pf.config, pf._state
    slots = st.active_slots()
    if slots.size == 0:
        return np.zeros(bearing.size, bool)
    sub = assoc.stratified_subsample(st.n, cfg.subsample_size, copy.deepcopy(pf._rng))
    sight = assoc.sight_lines(st.pose[sub], st.lm[slots][:, sub])
    unseen = ~CAMERA.sees(sight.bearing, sight.range2).any(axis=1)
    if not unseen.any():
        return np.zeros(bearing.size, bool)
    mean = pf._mean_state_bearings(slots[unseen]) if cfg.association == "nearest" else None
    eta = assoc.eta_from_sight(bearing, (sigma * cfg.sigma_inflation) ** 2, sight.landmarks(unseen), mean)
    return (eta <= cfg.gate_new).any(axis=1)


# Ring radii on which the rule fires for each preset (it rarely does on the ring world).
@pytest.mark.parametrize(("preset", "ring_m"), [("standard", 7.0), ("modified", 5.0)])
def test_along_a_run_all_turns_exactly_the_reference_new_ones_ambiguous(preset: str, ring_m: float) -> None:
    """On the ring world, step by step from one state: ``all`` decides as ``candidates``
    except that a new landmark whose detection lies within gamma2 of a non-candidate
    landmark (brute force, no cutoff) is ambiguous; the same random draws either way."""
    cfg = dataclasses.replace(_config(preset, new_landmark_test="all"), n_particles=100)
    pf = ParticleFilter(cfg, CAMERA, np.random.default_rng(5))
    fired = 0
    for fr in circle_run(ring_landmarks(radius_m=ring_m), 150):
        pf.predict(fr.odometry, fr.dt_s)
        other = copy.deepcopy(pf)
        other.config = dataclasses.replace(cfg, new_landmark_test="candidates")
        bearing = fr.detections.bearing_rad
        blocked = _blocked_reference(pf, bearing, fr.detections.sigma_rad) if bearing.size else np.zeros(0, bool)
        a, c = pf.update(fr.detections), other.update(fr.detections)
        expect = c.associations.copy()
        turned = (expect == NEW_LANDMARK) & blocked
        expect[turned] = AMBIGUOUS
        assert a.associations.tolist() == expect.tolist()
        fired += int(turned.sum())
        if not turned.any():  # the rule draws nothing (a blocked creation draws less)
            assert a.created_ids.tolist() == c.created_ids.tolist()
            assert pf._rng.bit_generator.state == other._rng.bit_generator.state
    assert fired > 0  # the rule fired on this run


def test_bad_values_are_refused() -> None:
    with pytest.raises(ValueError, match=r"new_landmark_test must be one of \('candidates', 'all'\), got 'every'"):
        FilterConfig(new_landmark_test="every")
    for gates in ("none", "accept", "hysteresis"):
        with pytest.raises(ValueError, match="new_landmark_test must be 'candidates' when association is 'known'"):
            FilterConfig.standard(association="known", known_gates=gates, new_landmark_test="all")
    assert FilterConfig.standard(association="known", new_landmark_test="candidates").new_landmark_test == "candidates"
    assert FilterConfig.standard(new_landmark_test="all").new_landmark_test == "all"


def test_the_command_line_sets_it(tmp_path, monkeypatch) -> None:
    """``--set new_landmark_test=all`` reaches the filter's config and the filter."""
    from scenarios.runner import filter_config

    assert filter_config("standard", 200, [("new_landmark_test", "all")]).new_landmark_test == "all"
    assert filter_config("modified", 200, [("new_landmark_test", "all")]).new_landmark_test == "all"
    assert filter_config("modified", 200).new_landmark_test == "candidates"
    with pytest.raises(ValueError, match="new_landmark_test"):
        filter_config("modified", 200, [("new_landmark_test", "some")])

    row, calls = cli_run_calls(monkeypatch, tmp_path / "run", "_block_new_near_unseen", "new_landmark_test=all", 60)
    assert row["status"] == "ok" and row["overrides"] == "new_landmark_test=all", row
    assert calls  # in this process (--jobs 1): the rule ran in the filter
