"""Scoring on scripted logs whose right answers are known by construction."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from filter.interface import AMBIGUOUS, APPEARANCE_REJECTED, NEW_LANDMARK
from scenarios.episode_log import EpisodeLog
from scenarios.scoring import (
    COV_FLOOR,
    DETECTION_OUTCOMES,
    FIELDS,
    LANDMARK_GATE_M,
    NEES_BOUNDS,
    REVISIT_GAP_S,
    YOUNG_LANDMARK_S,
    age_bins,
    age_in_steps,
    ancestry_depth_s,
    association_accuracy,
    association_decisions,
    detection_outcomes,
    failed_record,
    landmark_errors_at_ages,
    landmark_identities,
    map_scores,
    match_landmarks,
    nees,
    nees_in_bounds,
    pair_outcomes,
    revisit_outcomes,
    score_from_log,
    traced_creations,
)


def _log(t: int = 5, **over: np.ndarray) -> EpisodeLog:
    """A log of ``t`` rows: the truth drives along x, the estimate is 0.1 m to the left."""
    true = np.zeros((t, 3))
    true[:, 0] = np.arange(t)
    est = true.copy()
    est[1:, 1] = 0.1
    arrays = {
        "true_pose": true,
        "est_pose": est,
        "est_pose_cov": np.tile(np.diag([0.01, 0.01, 1e-4]), (t, 1, 1)),
        "diag_ess_ratio": np.linspace(1.0, 0.5, t),
        "diag_unique_ancestor_ratio": np.full(t, 0.4),
        "diag_landmark_diversity": np.array([np.nan, 0.5, 0.2, 0.005, 0.001][:t]),
        "t_env_ms": np.full(t, 2.0),
        "t_frontend_ms": np.full(t, 1.0),
        "t_filter_ms": np.full(t, 3.0),
        "true_landmark_ids": np.array([10, 11, 12]),
        "true_landmark_positions": np.array([[0.0, 5.0], [3.0, 5.0], [50.0, 50.0]]),
        "seen_true_ids": np.array([10, 11]),
        "map_ids": np.array([0, 1, 2, 3]),
        # 0 matches 10 (0.3 m), 1 matches 11 (0.4 m), 2 is a second copy of 11, 3 is spurious.
        "map_means": np.array([[0.3, 5.0], [3.0, 5.4], [3.5, 5.0], [20.0, 20.0]]),
        "map_covs": np.tile(np.eye(2) * 0.01, (4, 1, 1)),
        "det_step": np.zeros(0, dtype=np.int64),
        "det_true_id": np.zeros(0, dtype=np.int64),
        "det_association": np.zeros(0, dtype=np.int64),
        "det_quality": np.zeros(0),
        "created_step": np.zeros(0, dtype=np.int64),
        "created_id": np.zeros(0, dtype=np.int64),
        "deleted_step": np.zeros(0, dtype=np.int64),
        "deleted_id": np.zeros(0, dtype=np.int64),
        "dt_s": np.asarray(0.1),
    }
    arrays.update(over)
    return EpisodeLog(arrays=arrays, meta={"scenario": "S", "filter": "f", "seed": 0, "particles": 10})


def test_accuracy_and_impoverishment_scores_of_a_scripted_log() -> None:
    r = score_from_log(_log())
    assert list(r) == list(FIELDS)
    assert r["status"] == "ok" and r["steps"] == 4
    assert r["position_rmse_m"] == pytest.approx(0.1)
    assert r["final_position_error_m"] == pytest.approx(0.1)
    assert r["heading_rmse_rad"] == pytest.approx(0.0)
    assert r["landmark_rmse_m"] == pytest.approx(np.sqrt((0.3**2 + 0.4**2) / 2))
    assert r["map_precision"] == pytest.approx(0.5)
    assert r["map_recall"] == pytest.approx(1.0)  # landmark 12 was never seen
    assert (r["spurious_landmarks"], r["duplicate_landmarks"]) == (1, 1)
    # NEES: e = [0, -0.1, 0], P_yy = 0.01 -> 1.0 (inside the bounds) at every step.
    assert r["nees_mean"] == pytest.approx(1.0, rel=1e-6)
    assert r["nees_in_bounds"] == 1.0
    assert r["ess_ratio_min"] == pytest.approx(0.5)
    assert r["landmark_diversity_mean"] == pytest.approx((0.5 + 0.2 + 0.005 + 0.001) / 4)
    assert r["landmark_diversity_final"] == pytest.approx(0.001)
    assert r["collapse_step"] == 3
    assert r["spread_to_error"] == pytest.approx(np.sqrt(0.02) / 0.1)
    assert (r["filter_ms_per_step"], r["frontend_ms_per_step"], r["env_ms_per_step"]) == (3.0, 1.0, 2.0)
    assert r["association_accuracy"] is None  # no decision was made
    assert r["revisit_recognition"] is None and r["revisit_misassociation"] is None  # no detection


def test_collapse_at_small_n_is_the_diversity_floor() -> None:
    # N = 50: diversity cannot fall below 1/50 = 0.02; reaching it is a collapse.
    log = _log(diag_landmark_diversity=np.array([np.nan, 0.5, 0.04, 0.02, 0.3]))
    log.meta["particles"] = 50
    assert score_from_log(log)["collapse_step"] == 3
    log.meta["particles"] = 1000  # floor 0.001: 0.02 is no collapse
    assert score_from_log(log)["collapse_step"] is None


def test_nees_bounds_and_heading_wrap() -> None:
    log = _log()
    log.arrays["est_pose"][1:, 1] = 0.0
    log.arrays["true_pose"][:, 2] = np.pi - 0.01
    log.arrays["est_pose"][:, 2] = -np.pi + 0.01  # 0.02 rad apart across the cut
    e = nees(log)
    assert e[1:] == pytest.approx(np.full(4, 0.02**2 / 1e-4), rel=1e-4)
    assert NEES_BOUNDS[0] == pytest.approx(0.2158, abs=1e-4) and NEES_BOUNDS[1] == pytest.approx(9.348, abs=1e-3)
    r = score_from_log(log)
    assert r["nees_in_bounds"] == 1.0  # 4.0 lies inside
    # The heading error is wrapped too: 0.02 rad, not 2 pi - 0.02.
    assert r["heading_rmse_rad"] == pytest.approx(0.02, abs=1e-9)


def test_landmark_matching_is_optimal_and_gated() -> None:
    # Greedy would pair est 0 with true 0 (0.1 m) and leave est 1 unmatched.
    est = np.array([[0.0, 0.0], [-0.5, 0.0]])
    true = np.array([[0.1, 0.0], [-1.2, 0.0]])
    ei, ti, d = match_landmarks(est, true, gate_m=0.8)
    assert sorted(zip(ei.tolist(), ti.tolist())) == [(0, 0), (1, 1)]
    assert d.tolist() == pytest.approx([0.1, 0.7])
    ei, _, _ = match_landmarks(est, true, gate_m=0.3)
    assert ei.tolist() == [0]


def test_association_accuracy_of_scripted_decisions() -> None:
    # Row 1: true 10 creates pair (0, 1); true 11 creates single 2 -> 5 landmark ids in
    # detection order is ambiguous, so use pairs throughout: 11 creates (2, 3).
    # Row 2: 10 -> 1 (right), 11 -> 0 (wrong), spurious -> NEW (right), 10 ambiguous (no decision).
    # Row 3: 11 -> NEW although 2, 3 are live (wrong); pair member 1 deleted.
    # Row 4: 10 -> 0 (right: its pair partner was deleted but 0 lives).
    log = _log(
        det_step=np.array([1, 1, 2, 2, 2, 2, 3, 4]),
        det_true_id=np.array([10, 11, 10, 11, -1, 10, 11, 10]),
        det_association=np.array([NEW_LANDMARK, NEW_LANDMARK, 1, 0, NEW_LANDMARK, AMBIGUOUS, NEW_LANDMARK, 0]),
        created_step=np.array([1, 1, 1, 1, 2, 2, 3, 3]),
        created_id=np.array([0, 1, 2, 3, 4, 5, 6, 7]),
        deleted_step=np.array([3]),
        deleted_id=np.array([1]),
    )
    # Decisions: rows 1 (2 right), 2 (3 decisions: 2 right), 3 (1 wrong), 4 (1 right).
    assert association_accuracy(log) == pytest.approx(5 / 7)


def test_young_association_accuracy_counts_landmarks_mapped_less_than_3_s_before() -> None:
    # The decisions of the scripted log above, then 10 -> 0 (right) at step 40, 3.9 s
    # after 10 was first mapped, and 11 -> 2 (right) at step 31, exactly 3.0 s after.
    log = _log(
        det_step=np.array([1, 1, 2, 2, 2, 2, 3, 4, 31, 40]),
        det_true_id=np.array([10, 11, 10, 11, -1, 10, 11, 10, 11, 10]),
        det_association=np.array([NEW_LANDMARK, NEW_LANDMARK, 1, 0, NEW_LANDMARK, AMBIGUOUS, NEW_LANDMARK, 0, 2, 0]),
        created_step=np.array([1, 1, 1, 1, 2, 2, 3, 3]),
        created_id=np.array([0, 1, 2, 3, 4, 5, 6, 7]),
        deleted_step=np.array([3]),
        deleted_id=np.array([1]),
    )
    right, age_s = association_decisions(log)
    np.testing.assert_array_equal(right, [True, True, True, False, True, False, True, True, True])
    # First sightings (the landmark is created by this very step) and the spurious
    # detection have no age; 11's re-creation at step 3 does not reset its age.
    np.testing.assert_allclose(age_s, [np.nan, np.nan, 0.1, 0.1, np.nan, 0.2, 0.3, 3.0, 3.9])
    assert YOUNG_LANDMARK_S == 3.0
    r = score_from_log(log)
    assert r["association_accuracy"] == pytest.approx(7 / 9)
    assert r["association_accuracy_young"] == pytest.approx(2 / 4)  # ages 0.1, 0.1, 0.2, 0.3


def test_detection_outcomes_name_every_detection_and_the_decisions_are_the_first_five() -> None:
    # The young-accuracy log above, plus a detection of 10 refused by the appearance gate at
    # step 41 and a spurious edge associated with landmark 0 at step 42. Step 1 maps 10 as
    # the pair (0, 1) and 11 as (2, 3). Step 2: 10 -> 1 (right), 11 -> 0 (wrong: 11's 2 and
    # 3 are live), a spurious edge makes a new landmark (right), 10 ambiguous; step 3: 11
    # makes a new landmark beside its live 2 and 3 (a copy).
    log = _log(
        det_step=np.array([1, 1, 2, 2, 2, 2, 3, 4, 31, 40, 41, 42]),
        det_true_id=np.array([10, 11, 10, 11, -1, 10, 11, 10, 11, 10, 10, -1]),
        det_association=np.array([NEW_LANDMARK, NEW_LANDMARK, 1, 0, NEW_LANDMARK, AMBIGUOUS, NEW_LANDMARK, 0, 2, 0,
                                  APPEARANCE_REJECTED, 0]),
        created_step=np.array([1, 1, 1, 1, 2, 2, 3, 3]),
        created_id=np.array([0, 1, 2, 3, 4, 5, 6, 7]),
        deleted_step=np.array([3]),
        deleted_id=np.array([1]),
    )
    outcome, age_s = detection_outcomes(log)
    assert [DETECTION_OUTCOMES[k] for k in outcome] == [
        "new right", "new right", "associated right", "associated wrong", "new right", "ambiguous", "new copy",
        "associated right", "associated right", "associated right", "rejected", "associated, none live"]
    np.testing.assert_allclose(age_s, [np.nan, np.nan, 0.1, 0.1, np.nan, 0.1, 0.2, 0.3, 3.0, 3.9, 4.0, np.nan])
    right, decided_age_s = association_decisions(log)
    decided = np.isin(outcome, range(5))
    np.testing.assert_array_equal(right, np.isin(outcome[decided], (0, 3)))
    np.testing.assert_array_equal(decided_age_s, age_s[decided])


def test_an_association_when_no_landmark_of_its_true_id_is_live_is_none_live() -> None:
    # 10 maps (0, 1) at step 1, both deleted at step 2; at step 3 a detection of 10 goes to
    # 11's landmark 2: a new landmark would have been right.
    log = _log(
        det_step=np.array([1, 1, 3]), det_true_id=np.array([10, 11, 10]),
        det_association=np.array([NEW_LANDMARK, NEW_LANDMARK, 2]),
        created_step=np.array([1, 1, 1, 1]), created_id=np.array([0, 1, 2, 3]),
        deleted_step=np.array([2, 2]), deleted_id=np.array([0, 1]),
    )
    outcome, _ = detection_outcomes(log)
    assert DETECTION_OUTCOMES[outcome[-1]] == "associated, none live"
    assert association_decisions(log)[0].tolist() == [True, True, False]


def test_an_association_code_none_of_the_interfaces_is_named_not_counted() -> None:
    log = _log(det_step=np.array([1, 2]), det_true_id=np.array([10, 10]), det_association=np.array([NEW_LANDMARK, -7]),
               created_step=np.array([1, 1]), created_id=np.array([0, 1]),
               deleted_step=np.zeros(0, dtype=np.int64), deleted_id=np.zeros(0, dtype=np.int64))
    with pytest.raises(ValueError, match="association code -7 at step 2"):
        detection_outcomes(log)


def test_age_bins_put_an_age_on_an_edge_in_the_bin_above_whatever_the_float_rounding() -> None:
    # Ages are whole steps times dt: 29 * 0.1 is just above 2.9, 3 * 0.1 * 10 just above 3.
    ages = np.array([0.0, 29 * 0.1, 0.30000000000000004 * 10, 2.9999999999, 3.0, 12.5, np.nan, -0.5])
    assert age_bins(ages, (0.0, 3.0, 10.0)).tolist() == [0, 0, 1, 1, 1, 2, -1, -1]
    assert age_bins(np.array([2.8, 3 * 0.1 * 10 - 4e-16]), (3.0,)).tolist() == [-1, 0]


def _revisit_log() -> EpisodeLog:
    # dt 0.1 s: a revisit is a detection 30 steps or more after the last of its landmark.
    # True 10 creates pair (0, 1) and true 11 pair (2, 3) at step 1; 11 again makes a new
    # pair (4, 5) at step 50. Spurious detections (-1) are never revisits.
    return _log(
        det_step=np.array([1, 1, 2, 3, 40, 50, 52, 60, 80, 81]),
        det_true_id=np.array([10, 11, 10, -1, 10, 11, 11, -1, 10, 10]),
        det_association=np.array([NEW_LANDMARK, NEW_LANDMARK, 0, AMBIGUOUS, 1, NEW_LANDMARK, AMBIGUOUS,
                                  AMBIGUOUS, 2, 0]),
        created_step=np.array([1, 1, 1, 1, 50, 50]),
        created_id=np.array([0, 1, 2, 3, 4, 5]),
    )


def test_revisits_are_scored_by_the_landmark_they_associate() -> None:
    # Revisits: 10 at step 40 (38 steps later) -> 1, its own pair member: recognised;
    # 11 at step 50 (49 later) -> a new pair: neither; 10 at step 80 (40 later) -> 2,
    # landmark of 11: misassociated. 10 at step 81 follows step 80: not a revisit.
    r = score_from_log(_revisit_log())
    assert r["revisit_recognition"] == pytest.approx(1 / 3)
    assert r["revisit_misassociation"] == pytest.approx(1 / 3)


def test_revisit_outcomes_split_every_revisit() -> None:
    log = _revisit_log()
    third = 1 / 3
    assert revisit_outcomes(log) == pytest.approx({"recognised": third, "misassociated": third, "new_landmark": third,
                                                   "ambiguous": 0.0, "appearance_rejected": 0.0})
    # 3.9 s = 39 steps: the gaps of 38 steps no longer count, those of 40 and 49 do.
    assert revisit_outcomes(log, gap_s=3.9) == pytest.approx({"recognised": 0.0, "misassociated": 0.5,
                                                              "new_landmark": 0.5, "ambiguous": 0.0,
                                                              "appearance_rejected": 0.0})
    # 5 s = 50 steps: no gap is that long.
    assert revisit_outcomes(log, gap_s=5.0) is None
    log.arrays["dt_s"] = np.asarray(1.0)  # 3 s = 3 steps: the same three revisits
    assert revisit_outcomes(log)["recognised"] == pytest.approx(third)
    # An ambiguous and an appearance-rejected revisit.
    log.arrays["det_association"] = log["det_association"].copy()
    log.arrays["det_association"][[4, 8]] = [AMBIGUOUS, APPEARANCE_REJECTED]
    assert revisit_outcomes(log) == pytest.approx({"recognised": 0.0, "misassociated": 0.0, "new_landmark": third,
                                                   "ambiguous": third, "appearance_rejected": third})


def test_untraceable_creations_take_their_majority_label() -> None:
    # Three ids from two new-landmark decisions cannot be split by order.
    log = _log(
        det_step=np.array([1, 1, 2, 3, 3]),
        det_true_id=np.array([10, 11, 10, 10, 11]),
        det_association=np.array([NEW_LANDMARK, NEW_LANDMARK, 5, 5, 5]),
        created_step=np.array([1, 1, 1]),
        created_id=np.array([5, 6, 7]),
    )
    # Landmark 5's majority is 10: two right, one wrong; both creations counted right.
    assert association_accuracy(log) == pytest.approx(4 / 5)


def test_a_log_survives_a_round_trip_and_scores_the_same(tmp_path) -> None:
    log = _log()
    path = log.save(tmp_path / "logs" / "e.npz")
    again = EpisodeLog.load(path)
    assert again.meta == log.meta
    assert score_from_log(again) == score_from_log(log)


def test_bad_logs_and_failed_records() -> None:
    with pytest.raises(ValueError, match="no step after the reset frame"):
        score_from_log(_log(t=1))
    with pytest.raises(KeyError, match="diag_ess_ratio"):
        log = _log()
        del log.arrays["diag_ess_ratio"]
        score_from_log(log)
    with pytest.raises(ValueError, match="does not exist"):
        EpisodeLog.load("/nonexistent/x.npz")
    r = failed_record({"scenario": "S", "filter": "f", "seed": 1}, RuntimeError("boom"))
    assert r["status"] == "failed" and r["error"] == "RuntimeError: boom" and r["position_rmse_m"] is None


def test_landmark_errors_at_ages_take_the_median_and_optionally_the_better_pair_member() -> None:
    # True 10 at (0, 5) creates pair (0, 1) at step 1, true 11 at (3, 5) pair (2, 3) at
    # step 2. At 1 s: 0 is 0.3 m off, 1 (the far member) 3 m, 2 0.4 m (3 is gone); at 3 s
    # only 0 lives, 0.1 m off.
    log = _log(
        det_step=np.array([1, 2]),
        det_true_id=np.array([10, 11]),
        det_association=np.array([NEW_LANDMARK, NEW_LANDMARK]),
        created_step=np.array([1, 1, 2, 2]),
        created_id=np.array([0, 1, 2, 3]),
        aged_id=np.array([0, 1, 2, 0]),
        aged_steps=np.array([10, 10, 10, 30]),
        aged_xy=np.array([[0.3, 5.0], [0.0, 8.0], [3.0, 5.4], [0.1, 5.0]]),
    )
    assert landmark_errors_at_ages(log) == pytest.approx({"landmark_error_1s_m": 0.4, "landmark_error_3s_m": 0.1})
    best = landmark_errors_at_ages(log, best_of_pair=True)
    assert best == pytest.approx({"landmark_error_1s_m": 0.35, "landmark_error_3s_m": 0.1})  # 0.3 and 0.4
    r = score_from_log(log)
    assert (r["landmark_error_1s_m"], r["landmark_error_3s_m"]) == pytest.approx((0.4, 0.1))
    # A log from before the aged arrays were recorded scores None; so does an age no landmark reached.
    assert score_from_log(_log())["landmark_error_1s_m"] is None
    early = _log(**{k: log[k] for k in ("det_step", "det_true_id", "det_association", "created_step", "created_id")},
                 aged_id=np.array([0]), aged_steps=np.array([10]), aged_xy=np.array([[0.0, 5.0]]))
    assert landmark_errors_at_ages(early) == {"landmark_error_1s_m": 0.0, "landmark_error_3s_m": None}
    # A NaN estimate has no error: it is left out, and with nothing left the score is None
    # (a record must stay valid JSON: the batch writes it with allow_nan=False).
    lost = _log(**{k: log[k] for k in ("det_step", "det_true_id", "det_association", "created_step", "created_id",
                                       "aged_id", "aged_steps")}, aged_xy=np.full((4, 2), np.nan))
    assert landmark_errors_at_ages(lost) == {"landmark_error_1s_m": None, "landmark_error_3s_m": None}
    json.dumps(score_from_log(lost), allow_nan=False)


@pytest.mark.parametrize(("dt_s", "steps_young"), [(0.4, 7), (0.7, 4), (0.9, 3), (0.1, 29)])
def test_young_bound_holds_when_3_s_is_not_a_whole_number_of_steps(dt_s: float, steps_young: int) -> None:
    # True 10 is first mapped at step 1 (pair 0, 1); right associations follow
    # ``steps_young`` steps later (< 3 s: young) and one step after that (>= 3 s: not).
    later = 1 + steps_young
    log = _log(
        det_step=np.array([1, later, later + 1]),
        det_true_id=np.array([10, 10, 10]),
        det_association=np.array([NEW_LANDMARK, 0, 0]),
        created_step=np.array([1, 1]),
        created_id=np.array([0, 1]),
        dt_s=np.asarray(dt_s),
    )
    assert steps_young * dt_s < YOUNG_LANDMARK_S <= (steps_young + 1) * dt_s + 1e-12
    log.arrays["det_association"][2] = AMBIGUOUS  # only the young association decides
    assert score_from_log(log)["association_accuracy_young"] == 1.0
    log.arrays["det_association"][1] = AMBIGUOUS  # the one >= 3 s old is no young decision
    log.arrays["det_association"][2] = 0
    assert score_from_log(log)["association_accuracy_young"] is None


def test_landmark_gate_is_inclusive_at_1_m_and_excludes_beyond() -> None:
    # Against seen true 10 at (0, 5) and 11 at (3, 5): A (0, 6) and B (1, 5) are both
    # exactly 1.0 m from 10 (one matches, the other is a duplicate: "farther than the
    # gate" is forbidden, at the gate is not); C (3, 6.25) is 1.25 m from 11: spurious.
    assert LANDMARK_GATE_M == 1.0
    log = _log(map_ids=np.array([0, 1, 2]), map_means=np.array([[0.0, 6.0], [1.0, 5.0], [3.0, 6.25]]),
               map_covs=np.tile(np.eye(2) * 0.01, (3, 1, 1)))
    r = score_from_log(log)
    assert r["landmark_rmse_m"] == pytest.approx(1.0, abs=1e-12)
    assert r["map_precision"] == pytest.approx(1 / 3) and r["map_recall"] == pytest.approx(1 / 2)
    assert (r["spurious_landmarks"], r["duplicate_landmarks"]) == (1, 1)
    # A pair exactly at the gate is allowed in the assignment itself: e0 takes t0 at 1.0 m
    # so that e1 can take t1 (0.6 m), rather than e0 taking t1 (0.5 m) and e1 nothing.
    ei, ti, d = match_landmarks(np.array([[1.0, 0.0], [2.1, 0.0]]), np.array([[0.0, 0.0], [1.5, 0.0]]))
    assert sorted(zip(ei.tolist(), ti.tolist())) == [(0, 0), (1, 1)]
    assert sorted(d.tolist()) == pytest.approx([0.6, 1.0])


def test_matching_forbids_out_of_gate_pairs_inside_the_assignment() -> None:
    # Unconstrained, the cheapest assignment is (e0, t1) 0.2 m + (e1, t0) 1.21 m = 1.41 m;
    # dropping the 1.21 m pair afterwards would leave one match. Within the 1 m gate both
    # can match: (e0, t0) 0.95 m and (e1, t1) 0.95 m.
    est = np.array([[0.0, 0.0], [0.2, 0.95]])
    true = np.array([[0.95, 0.0], [0.2, 0.0]])
    ei, ti, d = match_landmarks(est, true, gate_m=1.0)
    assert sorted(zip(ei.tolist(), ti.tolist())) == [(0, 0), (1, 1)]
    assert d.tolist() == pytest.approx([0.95, 0.95])


def test_time_series_scores_skip_the_reset_row_and_costs_follow_their_definition() -> None:
    # Row 0 (the reset frame) carries values unlike every later row, so any score that
    # takes it in (or leaves a row out) moves.
    log = _log(
        diag_ess_ratio=np.array([0.1, 0.8, 0.6, 0.7, 0.9]),
        diag_unique_ancestor_ratio=np.array([0.1, 0.5, 0.5, 0.5, 0.5]),
        ancestry_depth=np.array([1, 1, 2, 1, 2]),
        t_env_ms=np.array([0.0, 2.0, 2.0, 4.0, 4.0]),  # row 0 has no env.step
        t_filter_ms=np.array([9.0, 1.0, 2.0, 3.0, 4.0]),  # row 0's update is charged
        t_frontend_ms=np.array([6.0, 1.0, 1.0, 1.0, 1.0]),
    )
    log.arrays["est_pose"][1:, 1] = [0.1, 0.4, 0.3, 0.2]  # the last error is neither the first nor the largest
    r = score_from_log(log)
    assert r["position_rmse_m"] == pytest.approx(np.sqrt((0.01 + 0.16 + 0.09 + 0.04) / 4))
    assert r["final_position_error_m"] == pytest.approx(0.2)
    assert r["ess_ratio_mean"] == pytest.approx(0.75) and r["ess_ratio_min"] == pytest.approx(0.6)
    assert r["unique_ancestor_ratio_mean"] == pytest.approx(0.5)
    assert r["ancestry_depth_mean_s"] == pytest.approx(1.5 * 0.1)  # (1 + 2 + 1 + 2) / 4 steps
    assert r["env_ms_per_step"] == pytest.approx(3.0)  # steps 1..4 only
    assert r["filter_ms_per_step"] == pytest.approx(19.0 / 5)  # every row, reset frame included
    assert r["frontend_ms_per_step"] == pytest.approx(10.0 / 5)


def test_collapse_is_strictly_below_the_diversity_threshold() -> None:
    # N = 200 (floor 0.005): 2 distinct values of 200 is exactly 0.01, not below it.
    log = _log(diag_landmark_diversity=np.array([np.nan, 0.5, 2 / 200, 0.004, 0.3]))
    log.meta["particles"] = 200
    assert score_from_log(log)["collapse_step"] == 3


def _two_detections(first: int, second: int, dt_s: float = 0.1) -> EpisodeLog:
    """True 10 creates pair (0, 1) at ``first`` and is associated with 0 at ``second``."""
    return _log(det_step=np.array([first, second]), det_true_id=np.array([10, 10]),
                det_association=np.array([NEW_LANDMARK, 0]), created_step=np.array([first, first]),
                created_id=np.array([0, 1]), dt_s=np.asarray(dt_s))


def test_a_revisit_gap_of_exactly_the_gap_counts_and_the_gap_rounds_to_steps() -> None:
    # dt 0.1 s: 3 s = 30 steps; a detection 30 steps after the last one is a revisit, 29 is not.
    assert revisit_outcomes(_two_detections(1, 31))["recognised"] == 1.0
    assert revisit_outcomes(_two_detections(1, 30)) is None
    # dt 0.8 s: 3 s / 0.8 s = 3.75 rounds to 4 steps (not truncated to 3).
    assert revisit_outcomes(_two_detections(1, 4, dt_s=0.8)) is None
    assert revisit_outcomes(_two_detections(1, 5, dt_s=0.8))["recognised"] == 1.0


def test_landmark_ages_round_to_whole_steps_of_at_least_one() -> None:
    assert age_in_steps(1.0, 0.1) == 10 and age_in_steps(3.0, 0.1) == 30
    assert age_in_steps(1.0, 0.6) == 2  # 1.67 steps rounds up
    assert age_in_steps(3.0, 0.8) == 4  # 3.75
    assert age_in_steps(1.0, 5.0) == 1  # 0.2 steps: still one step


def test_spurious_detections_may_create_but_never_associate() -> None:
    # A spurious detection creates pair (0, 1) at step 1 and another pair (2, 3) at step 2:
    # both right, although landmarks of "no true id" already live. At step 3 a spurious
    # detection is associated with landmark 0 (itself made from a spurious one): wrong.
    log = _log(det_step=np.array([1, 2, 3]), det_true_id=np.array([-1, -1, -1]),
               det_association=np.array([NEW_LANDMARK, NEW_LANDMARK, 0]),
               created_step=np.array([1, 1, 2, 2]), created_id=np.array([0, 1, 2, 3]))
    right, age_s = association_decisions(log)
    np.testing.assert_array_equal(right, [True, True, False])
    assert np.all(np.isnan(age_s))  # spurious detections have no age
    assert association_accuracy(log) == pytest.approx(2 / 3)


def test_three_landmarks_from_one_decision_are_not_traced() -> None:
    # One new-landmark decision can make one landmark or a pair; three cannot be split by
    # order, so only the votes name them: 7 is associated once with true 11.
    log = _log(det_step=np.array([1, 2]), det_true_id=np.array([10, 11]),
               det_association=np.array([NEW_LANDMARK, 7]),
               created_step=np.array([1, 1, 1]), created_id=np.array([5, 6, 7]))
    assert landmark_identities(log) == {7: 11}


def test_best_of_pair_leaves_out_landmarks_whose_creation_is_not_traced() -> None:
    # Pair (0, 1) traces to true 10's decision at step 1; landmark 5 appears at step 2 with
    # no decision (untraced) and takes true 11 from its vote at step 3.
    log = _log(det_step=np.array([1, 3]), det_true_id=np.array([10, 11]),
               det_association=np.array([NEW_LANDMARK, 5]),
               created_step=np.array([1, 1, 2]), created_id=np.array([0, 1, 5]),
               aged_id=np.array([0, 5]), aged_steps=np.array([10, 10]),
               aged_xy=np.array([[0.3, 5.0], [3.0, 5.2]]))
    assert landmark_errors_at_ages(log)["landmark_error_1s_m"] == pytest.approx(0.25)  # median of 0.3, 0.2
    assert landmark_errors_at_ages(log, best_of_pair=True)["landmark_error_1s_m"] == pytest.approx(0.3)


def test_pair_ranges_of_an_old_log_come_from_its_filter_or_stay_empty(tmp_path) -> None:
    from scenarios.scoring import pair_ranges_m

    def log(**meta):
        return EpisodeLog(arrays={}, meta={"filter": "modified", "particles": 50, "overrides": "", "scenario": "Office", **meta})

    assert pair_ranges_m(log()) == (2.0, 6.0)  # 0.2 and 0.6 of Office's 10 m
    assert pair_ranges_m(log(overrides="near_range_frac=0.1")) == (1.0, 6.0)
    assert pair_ranges_m(log(filter="modified-no-pair")) is None and pair_ranges_m(log(filter="standard")) is None
    assert pair_ranges_m(log(filter="my_filters:f")) is None
    # What this code cannot rebuild leaves the score empty instead of failing the folder.
    assert pair_ranges_m(log(scenario=str(tmp_path / "moved.toml"))) is None
    assert pair_ranges_m(log(overrides="known_gates=accept")) is None
    logged = EpisodeLog(arrays={"pair_ranges_m": np.array([1.5, 5.0])}, meta={"filter": "my_filters:f"})
    assert pair_ranges_m(logged) == (1.5, 5.0)


def test_nees_in_bounds_is_undefined_where_the_nees_is() -> None:
    # A filter that reports no pose covariance (NaN) has no NEES: both NEES scores are
    # undefined, not "0 % of steps in bounds"; a step without one is left out of the share.
    log = _log(est_pose_cov=np.full((5, 3, 3), np.nan))
    r = score_from_log(log)
    assert r["nees_mean"] is None
    assert r["nees_in_bounds"] is None
    cov = np.tile(np.diag([0.01, 0.01, 1e-4]), (5, 1, 1))
    cov[2] = np.nan  # one step undefined; the other three have NEES 1.0 (inside)
    r = score_from_log(_log(est_pose_cov=cov))
    assert r["nees_mean"] == pytest.approx(1.0, rel=1e-6)
    assert r["nees_in_bounds"] == 1.0


def test_a_collapsed_cloud_has_the_nees_the_covariance_floor_gives() -> None:
    # P = 0 (every particle on one pose): P + COV_FLOOR I with COV_FLOOR = 1e-9, so the
    # 0.1 m error scores 0.01 / 1e-9 = 1e7.
    assert COV_FLOOR == 1e-9
    e = nees(_log(est_pose_cov=np.zeros((5, 3, 3))))
    np.testing.assert_allclose(e[1:], 1e7, rtol=1e-9)


def test_nees_in_bounds_is_the_share_inside_the_closed_interval() -> None:
    low, high = NEES_BOUNDS
    e = np.array([low, high, 1.0, np.nextafter(low, 0.0), np.nextafter(high, np.inf), np.nan])
    assert nees_in_bounds(e) == pytest.approx(3 / 5)  # the bounds themselves are inside; NaN left out


def test_map_scores_tell_spurious_from_duplicate_landmarks_and_handle_an_empty_side() -> None:
    # Three seen true landmarks, matched at 0.1, 0.2 and 0.6 m; a second copy of 11 (0.5 m
    # from it); two estimates far from everything (one level with them, 14 m away).
    positions = np.array([[0.0, 5.0], [3.0, 5.0], [6.0, 5.0]])
    means = np.array([[0.1, 5.0], [3.0, 5.2], [6.6, 5.0], [3.5, 5.0], [20.0, 5.0], [-10.0, 0.0]])
    log = _log(true_landmark_positions=positions, seen_true_ids=np.array([10, 11, 12]), map_means=means)
    assert map_scores(log) == pytest.approx({
        "landmark_rmse_m": np.sqrt((0.1**2 + 0.2**2 + 0.6**2) / 3), "map_precision": 0.5, "map_recall": 1.0,
        "spurious_landmarks": 2, "duplicate_landmarks": 1})  # fmt: skip
    # Nothing seen: every estimate is spurious. No estimate: nothing matched.
    nothing_seen = _log(true_landmark_positions=positions, seen_true_ids=np.zeros(0, dtype=np.int64), map_means=means)
    assert map_scores(nothing_seen) == {"landmark_rmse_m": None, "map_precision": 0.0, "map_recall": None,
                                        "spurious_landmarks": 6, "duplicate_landmarks": 0}
    no_map = _log(map_means=np.zeros((0, 2)))
    assert map_scores(no_map) == {"landmark_rmse_m": None, "map_precision": None, "map_recall": 0.0,
                                  "spurious_landmarks": 0, "duplicate_landmarks": 0}
    ei, ti, d = match_landmarks(np.zeros((0, 2)), positions)
    assert ei.size == ti.size == d.size == 0
    ei, ti, d = match_landmarks(np.array([[3.0, 5.5]]), positions)  # a single estimate is matched
    assert (ei.tolist(), ti.tolist()) == ([0], [1]) and d.tolist() == pytest.approx([0.5])
    ei, ti, d = match_landmarks(positions, np.array([[3.0, 5.5]]))  # and a single true landmark
    assert (ei.tolist(), ti.tolist()) == ([1], [0]) and d.tolist() == pytest.approx([0.5])


def test_traced_creations_number_each_decision_once() -> None:
    # Step 1: one decision, a pair; step 2: three decisions, three pairs; step 3: two
    # single guesses; step 4: one decision and three landmarks (untraceable).
    log = _log(
        det_step=np.array([1, 2, 2, 2, 3, 3, 4]),
        det_true_id=np.array([10, 11, 12, -1, 10, 11, 12]),
        det_association=np.full(7, NEW_LANDMARK),
        created_step=np.array([1, 1, 2, 2, 2, 2, 2, 2, 3, 3, 4, 4, 4]),
        created_id=np.arange(13),
    )
    traced = traced_creations(log)
    assert sorted(traced) == list(range(10))
    assert [traced[i][0] for i in range(10)] == [10, 10, 11, 11, 12, 12, -1, -1, 10, 11]
    creation = [traced[i][1] for i in range(10)]
    assert creation[0::2][:4] == creation[1::2][:4]  # a pair shares its decision's number
    assert len(set(creation)) == 6  # six decisions, six numbers


def test_landmark_identity_by_votes_is_the_majority_and_landmark_0_has_one() -> None:
    # Landmark 0 was never traced to a creation; its first vote (11) is the minority.
    log = _log(det_step=np.array([1, 2, 3]), det_true_id=np.array([11, 10, 10]), det_association=np.array([0, 0, 0]))
    assert landmark_identities(log) == {0: 10}


def test_new_landmark_decisions_count_the_live_landmarks_through_deletions() -> None:
    # True ids 0 and 1 (0 is an id like any other). Landmark 9 appears at step 1 from no
    # decision and is never associated: it has no true id. Step 2: 0 and 1 each create a
    # pair (0, 1) and (2, 3). Step 3: both associated (right); 0 -> NEW while 0, 1 live
    # (wrong), a pair (4, 5). Step 5: every landmark deleted. Step 6: 0 and 1 -> NEW (right).
    log = _log(
        true_landmark_ids=np.array([0, 1, 2]),
        det_step=np.array([2, 2, 3, 3, 3, 6, 6]),
        det_true_id=np.array([0, 1, 0, 1, 0, 0, 1]),
        det_association=np.array([NEW_LANDMARK, NEW_LANDMARK, 0, 3, NEW_LANDMARK, NEW_LANDMARK, NEW_LANDMARK]),
        created_step=np.array([1, 2, 2, 2, 2, 3, 3]),
        created_id=np.array([9, 0, 1, 2, 3, 4, 5]),
        deleted_step=np.full(7, 5),
        deleted_id=np.array([0, 1, 2, 3, 4, 5, 9]),
    )
    assert 9 not in landmark_identities(log)
    right, age_s = association_decisions(log)
    np.testing.assert_array_equal(right, [True, True, True, True, False, True, True])
    # First mapped at step 2 (not at step 1 by landmark 9): ages from there.
    np.testing.assert_allclose(age_s, [np.nan, np.nan, 0.1, 0.1, 0.1, 0.4, 0.4])


def test_a_revisit_needs_at_least_one_step_and_counts_for_landmark_0() -> None:
    # gap_s 0.01 s rounds to 0 steps, raised to 1: the first detection of true 0 at step 2
    # is a revisit, the second in that frame is not.
    assert REVISIT_GAP_S == 3.0
    log = _log(true_landmark_ids=np.array([0, 1, 2]), det_step=np.array([1, 2, 2]), det_true_id=np.array([0, 0, 0]),
               det_association=np.array([NEW_LANDMARK, 0, AMBIGUOUS]), created_step=np.array([1, 1]),
               created_id=np.array([0, 1]))
    assert revisit_outcomes(log, gap_s=0.01) == pytest.approx({"recognised": 1.0, "misassociated": 0.0,
                                                               "new_landmark": 0.0, "ambiguous": 0.0,
                                                               "appearance_rejected": 0.0})


def test_collapse_floor_is_one_over_n_exactly_and_none_without_a_particle_count() -> None:
    # N = 50: 1.005 / 50 is above the floor (some landmark of ~200 still has two values).
    log = _log(diag_landmark_diversity=np.array([np.nan, 0.5, 1.005 / 50, 0.3, 0.3]))
    log.meta["particles"] = 50
    assert score_from_log(log)["collapse_step"] is None
    log.arrays["diag_landmark_diversity"] = np.array([np.nan, 0.5, 1.0 / 50, 0.3, 0.3])
    assert score_from_log(log)["collapse_step"] == 2
    del log.meta["particles"]  # no N, no floor: only the 0.01 threshold
    assert score_from_log(log)["collapse_step"] is None


def test_rms_and_mean_scores_average_over_the_steps_not_the_median() -> None:
    # Skewed per-step values, so that a median would differ from the mean.
    cov = np.tile(np.diag([0.01, 0.01, 1e-4]), (5, 1, 1))
    cov[4, :2, :2] = np.diag([0.07, 0.07])  # spread^2 per step 0.02, 0.02, 0.02, 0.14
    log = _log(ancestry_depth=np.array([1, 1, 1, 1, 4]), est_pose_cov=cov)
    log.arrays["est_pose"][1:, 2] = [0.1, 0.1, 0.1, 0.5]
    r = score_from_log(log)
    assert r["heading_rmse_rad"] == pytest.approx(np.sqrt((3 * 0.01 + 0.25) / 4))
    assert r["ancestry_depth_mean_s"] == pytest.approx(1.75 * 0.1)  # the median would be 1 step
    assert r["spread_to_error"] == pytest.approx(np.sqrt(0.05) / 0.1)


def test_landmark_errors_leave_out_lost_estimates_and_landmarks_of_no_true_id() -> None:
    # True 0 creates pair (0, 1) at step 1; landmark 7 appears at step 2 from no decision
    # (no true id). At 1 s: 0 is 0.3 m off, 1 has no estimate (NaN), 7 is far from all.
    log = _log(
        true_landmark_ids=np.array([0, 1, 2]),
        det_step=np.array([1]), det_true_id=np.array([0]), det_association=np.array([NEW_LANDMARK]),
        created_step=np.array([1, 1, 2]), created_id=np.array([0, 1, 7]),
        aged_id=np.array([0, 1, 7]), aged_steps=np.array([10, 10, 10]),
        aged_xy=np.array([[0.3, 5.0], [np.nan, np.nan], [20.0, 20.0]]),
    )
    assert landmark_errors_at_ages(log) == pytest.approx({"landmark_error_1s_m": 0.3, "landmark_error_3s_m": None})


def test_pair_right_kept_is_the_share_of_the_resolved_pairs_that_kept_the_right_member() -> None:
    # Pseudo-ranges 2 and 6 m; the robot is at (1, 0) at step 1 and (2, 0) at step 2.
    # Step 1: A (true 20, 2 m: near right), B (21, 6.5 m: far right), C (22, 1.5 m: near
    # right) make pairs (0, 1), (2, 3), (4, 5); step 2: D (23, 2.5 m: near), E (24, 4 m:
    # equally far from both guesses, near), a spurious edge (no true range) pairs (6, 7),
    # (8, 9), (10, 11); step 3: a single guess of A (12), no pair. A loses its far member
    # (right kept; its near one goes later), B its near one (right kept), C its near one
    # (wrong kept), D both in one update; E stays.
    positions = np.array([[1.0, 2.0], [1.0, 6.5], [1.0, 1.5], [2.0, 2.5], [2.0, 4.0]])
    log = _log(
        true_landmark_ids=np.arange(20, 25), true_landmark_positions=positions, seen_true_ids=np.arange(20, 25),
        pair_ranges_m=np.array([2.0, 6.0]),
        det_step=np.array([1, 1, 1, 2, 2, 2, 3]), det_true_id=np.array([20, 21, 22, 23, 24, -1, 20]),
        det_association=np.full(7, NEW_LANDMARK),
        created_step=np.repeat([1, 2, 3], [6, 6, 1]), created_id=np.arange(13),
        deleted_step=np.array([4, 3, 5, 4, 4, 6]), deleted_id=np.array([1, 2, 4, 6, 7, 0]),
    )
    out = pair_outcomes(log)
    assert [(p["outcome"], p["truth"]) for p in out] == [
        ("right kept", "near"), ("right kept", "far"), ("wrong kept", "near"), ("both", "near"), ("unresolved", "near")]
    np.testing.assert_allclose([p["true_range_m"] for p in out], [2.0, 6.5, 1.5, 2.5, 4.0])
    np.testing.assert_allclose([p["resolved_after_s"] for p in out[:4]], [0.3, 0.2, 0.4, 0.2])
    assert out[4]["resolved_after_s"] is None
    assert score_from_log(log)["pair_right_kept"] == pytest.approx(2 / 3)


def test_an_ancestry_reaching_the_start_state_is_as_old_as_the_episode_not_a_step_older() -> None:
    # The genealogy counts the start copies one update before row 0's, but both are at
    # time 0: a depth of t + 1 at row t (no common ancestor since the start) is t steps.
    never_resampled = np.arange(1, 6)  # depth t + 1 at rows 0..4
    np.testing.assert_allclose(ancestry_depth_s(never_resampled, 0.1), [0.0, 0.1, 0.2, 0.3, 0.4])
    assert score_from_log(_log(ancestry_depth=never_resampled))["ancestry_depth_mean_s"] == pytest.approx(0.25)
    # Row 1 still reaches the start (depth 2 = 1 step); later rows have a common ancestor
    # after update 0 and are their depth: (1 + 1 + 2 + 3) / 4 steps.
    mixed = np.array([1, 2, 1, 2, 3])
    np.testing.assert_allclose(ancestry_depth_s(mixed, 0.1), [0.0, 0.1, 0.1, 0.2, 0.3])
    assert score_from_log(_log(ancestry_depth=mixed))["ancestry_depth_mean_s"] == pytest.approx(0.175)
    one_particle = np.zeros(5, dtype=np.int64)  # N = 1: every particle is its own ancestor
    assert score_from_log(_log(ancestry_depth=one_particle))["ancestry_depth_mean_s"] == 0.0


def test_scores_of_all_undefined_diagnostics_are_none_without_a_warning() -> None:
    log = _log(
        diag_ess_ratio=np.full(5, np.nan),
        diag_unique_ancestor_ratio=np.full(5, np.nan),
        diag_landmark_diversity=np.full(5, np.nan),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's all-NaN RuntimeWarning would raise here
        r = score_from_log(log)
    assert r["ess_ratio_mean"] is None and r["ess_ratio_min"] is None
    assert r["unique_ancestor_ratio_mean"] is None
    assert r["landmark_diversity_mean"] is None and r["landmark_diversity_final"] is None
    assert r["collapse_step"] is None


def _no_nan(record: dict) -> bool:
    return not any(isinstance(v, float) and not np.isfinite(v) for v in record.values())


def test_episodes_with_nothing_to_score_give_none_never_nan() -> None:
    empty_i, empty_xy = np.zeros(0, dtype=np.int64), np.zeros((0, 2))
    no_map = dict(map_ids=empty_i, map_means=empty_xy, map_covs=np.zeros((0, 2, 2)))
    # No landmark ever: nothing seen, detected, created or mapped.
    r = score_from_log(_log(**no_map, seen_true_ids=empty_i, diag_landmark_diversity=np.full(5, np.nan),
                            aged_id=empty_i, aged_steps=empty_i, aged_xy=empty_xy))  # fmt: skip
    assert _no_nan(r)
    assert all(r[k] is None for k in (
        "landmark_rmse_m", "map_precision", "map_recall", "landmark_error_1s_m", "landmark_error_3s_m",
        "pair_right_kept", "association_accuracy", "association_accuracy_young", "revisit_recognition",
        "landmark_diversity_mean", "landmark_diversity_final", "collapse_step"))  # fmt: skip
    assert (r["spurious_landmarks"], r["duplicate_landmarks"]) == (0, 0)
    # Every landmark deleted: true 10 makes pair (0, 1) at row 1, both deleted at row 3
    # ("both": no pair resolved); 11 makes landmark 2, deleted in the update that made it.
    # Row 2 associates 10 with 0 (right); row 4 detects 11 again, a new landmark (right:
    # none of 11 lives). The map is empty, so nothing is matched of the 2 seen.
    r = score_from_log(_log(
        **no_map,
        det_step=np.array([1, 1, 2, 4]), det_true_id=np.array([10, 11, 10, 11]),
        det_association=np.array([NEW_LANDMARK, NEW_LANDMARK, 0, NEW_LANDMARK]),
        created_step=np.array([1, 1, 1, 4]), created_id=np.array([0, 1, 2, 3]),
        deleted_step=np.array([1, 3, 3, 4]), deleted_id=np.array([2, 0, 1, 3]),
        pair_ranges_m=np.array([2.0, 6.0]),
    ))  # fmt: skip
    assert _no_nan(r)
    assert (r["landmark_rmse_m"], r["map_precision"], r["map_recall"]) == (None, None, 0.0)
    assert r["pair_right_kept"] is None and r["association_accuracy"] == 1.0
    # One step: every time series has one sample.
    r = score_from_log(_log(t=2))
    assert _no_nan(r) and r["steps"] == 1 and r["position_rmse_m"] == pytest.approx(0.1)
    assert r["ess_ratio_min"] == pytest.approx(0.5) and r["landmark_diversity_final"] == pytest.approx(0.5)
    # A revisit that is only ever ambiguous: a revisit, not recognised; no decision made.
    r = score_from_log(_log(det_step=np.array([1, 4]), det_true_id=np.array([10, 10]),
                            det_association=np.array([AMBIGUOUS, AMBIGUOUS]), dt_s=np.asarray(1.0)))  # fmt: skip
    assert (r["revisit_recognition"], r["revisit_misassociation"], r["association_accuracy"]) == (0.0, 0.0, None)


def test_a_log_lacking_an_array_the_scores_read_is_a_value_error_naming_it() -> None:
    """A log built by hand (not by the runner) raised a bare ``KeyError`` from deep in the
    scoring, where the docstring promises a ``ValueError`` for a log it cannot read."""
    from scenarios.episode_log import EpisodeLog, MissingArrayError

    pose = np.zeros((3, 3))
    log = EpisodeLog({"true_pose": pose, "est_pose": pose, "est_pose_cov": np.tile(np.eye(3), (3, 1, 1)),
                      "dt_s": np.array(0.1)}, {"particles": 10})
    with pytest.raises(ValueError, match=r"^episode log has no array 'diag_[a-z_]+' \(a log written by an older version"):
        score_from_log(log)
    with pytest.raises(KeyError):  # still a failed lookup for those who catch that
        log["nothing"]
    assert isinstance(MissingArrayError("x"), ValueError)


def test_the_final_landmark_diversity_is_the_last_steps_with_landmarks_not_the_lowest() -> None:
    # landmark_diversity_final: "the same at the last step that has landmarks". The
    # scripted log ``_log`` falls step by step, so its last value is also its
    # lowest; here diversity dips, recovers, and the last row has no landmark (NaN).
    log = _log(diag_landmark_diversity=np.array([np.nan, 0.5, 0.2, 0.4, np.nan]))
    r = score_from_log(log)
    assert r["landmark_diversity_final"] == pytest.approx(0.4)
    assert r["landmark_diversity_mean"] == pytest.approx((0.5 + 0.2 + 0.4) / 3)


def test_the_revisit_gap_is_rounded_to_whole_steps_as_the_docs_say() -> None:
    # dt 0.7 s: 3 s / 0.7 s = 4.29 steps rounds to 4 = 2.8 s, a little under 3 s.
    assert REVISIT_GAP_S == 3.0
    assert revisit_outcomes(_two_detections(1, 5, dt_s=0.7))["recognised"] == 1.0  # 4 steps, 2.8 s
    assert revisit_outcomes(_two_detections(1, 4, dt_s=0.7)) is None  # 3 steps, 2.1 s


def test_association_accuracy_counts_the_reset_frames_decisions() -> None:
    # True 10 makes pair (0, 1) at row 0 (right: nothing was live); row 2 associates a
    # detection of 10 with 0 (right) and one of 11 with 1 (wrong): 2 of 3, not 1 of 2.
    log = _log(det_step=np.array([0, 2, 2]), det_true_id=np.array([10, 10, 11]),
               det_association=np.array([NEW_LANDMARK, 0, 1]), created_step=np.array([0, 0]),
               created_id=np.array([0, 1]))
    assert score_from_log(log)["association_accuracy"] == 2 / 3


@pytest.mark.parametrize(
    "est, message",
    [
        (np.zeros((2, 3)), r"est must be \(n, 2\) real points \[m\], got shape \(2, 3\)"),  # was 3 points
        (np.zeros(4), r"est must be \(n, 2\) real points \[m\], got shape \(4,\)"),  # was 2 points
        (np.zeros((3, 3)), r"got shape \(3, 3\)"),  # was numpy's "cannot reshape"
        ("ab", r"got shape \(\) dtype <U2"),
    ],
)
def test_match_landmarks_refuses_points_that_are_not_n_by_2(est, message):
    with pytest.raises(ValueError, match=message):
        match_landmarks(est, np.zeros((4, 2)))
    with pytest.raises(ValueError, match=message.replace("est", "true")):
        match_landmarks(np.zeros((4, 2)), est)


@pytest.mark.parametrize("gate", [-1.0, 0.0, np.nan, np.inf, "1", None, True])
def test_match_landmarks_refuses_a_gate_that_is_not_a_finite_positive_distance(gate):
    # -1 matched nothing silently; NaN failed inside scipy ("invalid numeric entries"),
    # "1" with "unsupported operand type(s)".
    with pytest.raises(ValueError, match=r"gate_m must be a finite distance > 0 \[m\]"):
        match_landmarks(np.zeros((2, 2)), np.zeros((2, 2)), gate)


def test_match_landmarks_still_takes_empty_arrays_of_any_shape():
    for empty in (np.zeros(0), np.zeros((0, 2)), [], np.zeros((0, 3))):
        ei, ti, d = match_landmarks(empty, np.zeros((3, 2)))
        assert ei.size == ti.size == d.size == 0


@pytest.mark.parametrize("age, dt", [(1.0, 0.0), (1.0, -0.1), (np.nan, 0.1), (1.0, np.inf), (-1.0, 0.1), ("1", 0.1)])
def test_age_in_steps_and_ancestry_depth_refuse_bad_times(age, dt):
    # dt 0 was a ZeroDivisionError, NaN "cannot convert float NaN to integer", dt < 0 one step.
    with pytest.raises(ValueError, match=r"(age_s|dt_s) must be a finite number"):
        age_in_steps(age, dt)
    if not (isinstance(dt, float) and np.isfinite(dt) and dt > 0):
        with pytest.raises(ValueError, match=r"dt_s must be a finite number > 0"):
            ancestry_depth_s(np.array([1, 2, 3]), dt)
