"""Scores of one episode: one flat record, recomputable from the saved ``EpisodeLog``.

``score_from_log(log)`` is the only scorer: the runner calls it on the log it has just
built, and anyone can call it again on the saved ``.npz``. The log holds truth and
estimates in the world frame, the estimates mapped out of the filter frame (the robot's
true start pose) by the runner; every score is invariant under that rigid transform.
Time-series scores use the rows after the reset frame (env steps
``1..steps``), so an episode of ``steps`` steps contributes ``steps`` samples.

Record fields (the names are the interface; units in brackets; ``None`` is written as an
empty CSV cell / JSON ``null`` where a score is undefined, e.g. no landmark matched):

Identity
    ``scenario``: scenario name (built-in) or scenario file path.
    ``filter``: filter name (``standard``, ``modified``, an ablation variant such as
    ``modified-no-crossover``, ``fastslam2``, or a factory of one's own ``module:function``).
    ``seed``: the seed index within the batch (0, 1, ...), equal to ``seed_index``.
    ``root_seed``: the batch's root ``SeedSequence`` entropy. Episode ``seed`` runs on
    ``SeedSequence(root_seed, spawn_key=(seed,))`` (child ``seed`` of the root), which
    spawns the env, filter, controller and measurement-source streams; ``env_seed``,
    ``filter_seed``, ``controller_seed``, ``source_seed`` record the first 32-bit word of
    each (``env_seed`` is what ``env.reset`` gets).
    ``status``: ``ok`` or ``failed``; ``error``: ``""`` or ``ExceptionType: message``.
    ``steps``: env steps run [count]; ``particles``: N [count].
    ``source``: ``frontend``, ``frontend:FIELD=VALUE,...``, ``oracle`` or
    ``oracle:correlation=RHO`` (``scenarios.runner.parse_source``); ``overrides``: the ``--set`` overrides as
    ``field=value`` joined by ``;`` (sorted); ``max_steps``: step cap (``None``: none);
    ``log``: the episode log's path relative to the results folder (``logs/...npz``).

Accuracy
    ``position_rmse_m``: root mean square of the estimated-minus-true position error over
    the steps [m].
    ``final_position_error_m``: position error at the last step [m].
    ``heading_rmse_rad``: RMS of the wrapped heading error [rad].
    ``landmark_rmse_m``: final map against the true landmarks ever seen: optimal
    one-to-one matching (``scipy.optimize.linear_sum_assignment`` on Euclidean distance)
    with pairs farther than ``gate_m`` (``LANDMARK_GATE_M`` = 1.0 m) forbidden; RMS
    distance of the matched pairs [m]. A map holding many copies of each landmark scores
    a low RMSE (the best copy is matched): read it together with ``map_precision``.
    ``landmark_error_1s_m``, ``landmark_error_3s_m``: how fast new landmarks converge
    (paper claim 6): the median, over the landmarks the filter created that were still
    alive 1 s (3 s) after their creation and whose true landmark is known (identities
    as for ``association_accuracy``), of the distance from the landmark's
    estimate at that age to its true landmark [m; ``None``: no such landmark, or a log
    written before the ``aged_*`` arrays existed]. Both members of a near/far pair
    count while they live.
    ``map_precision``: matched estimated landmarks / estimated landmarks [0-1].
    ``map_recall``: matched true landmarks / true landmarks seen [0-1].
    ``spurious_landmarks``: estimated landmarks with no true landmark seen in the
    episode within the gate [count]. ``duplicate_landmarks``: unmatched estimated
    landmarks within the gate of some seen true landmark (a second copy) [count]. Estimated = matched + spurious +
    duplicate.
    ``pair_right_kept``: of the near/far pairs (paper claim 6) made from detections of a
    true landmark whose pair was resolved — one member deleted while the other still
    lived — the share that kept the *right* member: the one whose pseudo-range guess
    (``pair_ranges_m``) is nearer the landmark's true range from the robot at creation
    [0-1; ``None``: the filter makes no pairs, or no pair was resolved].
    ``pair_outcomes`` gives every pair's outcome.
    ``association_accuracy``: share of the filter's decisions on detections that were
    right [0-1]. A decision is an association with a landmark (code >= 0) or a
    new-landmark decision; ambiguous and appearance-rejected detections are not
    decisions. The reset frame's decisions count too (decisions, not a time series:
    row 0's are new landmarks, all right). Each filter landmark takes the true id of the detection that created it
    (both members of a near/far pair alike); where creation cannot be traced, the most
    frequent true id among its associated detections. An association is right when the
    landmark's true id equals the detection's; a new-landmark decision is right when no
    live landmark had that true id (or the detection was spurious); associating a
    spurious detection is wrong.
    ``association_accuracy_young``: the same over the decisions on detections of a true
    landmark the filter first mapped less than ``YOUNG_LANDMARK_S`` = 3 s before, while
    its estimate is still uncertain (paper claim 5) [0-1; ``None``: no such decision].
    Detections of a true landmark not yet mapped, and spurious ones, are not counted.
    ``revisit_recognition``: share of revisits associated with a landmark of the right
    true id [0-1; ``None``: no revisit]. A revisit is a detection of a true landmark
    whose last detection before was ``REVISIT_GAP_S`` = 3 s or more earlier, the gap
    rounded to whole steps (30 at dt 0.1 s; at a step that does not divide 3 s the
    rounded gap can be a little shorter, 4 steps = 2.8 s at dt 0.7 s) (out of view, or
    missed by the front-end; a second detection of it in the same
    frame is not one): the robot comes back to something it may have mapped,
    and a filter that closes the loop recognises it. Identities as for
    ``association_accuracy``.
    ``revisit_misassociation``: share of revisits associated with a landmark of another
    true id [0-1; ``None``: no revisit]. The rest of the revisits made a new landmark,
    were ambiguous or failed the appearance gate (``revisit_outcomes`` gives each share).
    ``nees_mean``: mean over steps of the pose NEES ``e^T P^-1 e`` (``e`` the
    true-minus-estimated ``[x, y, phi]``, heading wrapped; ``P`` the filter's pose
    covariance, regularised by ``COV_FLOOR`` on its diagonal) [dimensionless; 3 for a
    consistent filter]. Where a collapsed cloud puts ``P`` below the floor, the floor
    sets the NEES (1e5-1e8 for the particle filters here): ``nees_in_bounds`` is then
    the figure to read.
    ``nees_in_bounds``: share of steps whose NEES lies inside the two-sided 95 % chi^2
    bounds for 3 degrees of freedom, [0.2158, 9.348] (the exact quantiles) [0-1], over
    the steps that have a NEES, as ``nees_mean`` (``None`` when none has: a filter that
    reports no pose covariance).

Impoverishment (from the filter's per-step collectors; ``spread_to_error`` from its
pose covariance)
    ``ess_ratio_mean``/``ess_ratio_min``: mean / smallest over the steps of the effective
    sample size ``1 / sum(w^2)`` / N of the update's weights before it resamples, the
    smallest over its weightings (``filter.collectors.StepRecord.ess_ratio``: the
    particle filters' sequential update weighs once per associated detection, their batch
    update and FastSLAM 2.0 once per update; 0 where one underflowed) [0-1].
    ``unique_ancestor_ratio_mean``: mean over the steps of the distinct ancestors / N of
    the update's resampling (composed over the sequential update's), 1 at an update that
    did not resample [0-1].
    ``landmark_diversity_mean``: per-landmark distinct particle values / N, averaged over
    active landmarks, then over the steps that have landmarks [0-1].
    ``landmark_diversity_final``: the same at the last step that has landmarks [0-1].
    ``ancestry_depth_mean_s``: mean over the steps of the ancestry depth (how far back
    every particle descends from one particle: ``filter.genealogy``) in seconds,
    ``ancestry_depth_s`` [s; ``None`` for logs written before it was recorded]. Before
    that depth the filter's poses, and the landmark estimates built on them, are one
    hypothesis.
    ``collapse_step``: first step whose landmark diversity falls below
    ``COLLAPSE_DIVERSITY`` = 0.01, or reaches its floor ``1/N`` (every particle of every
    active landmark identical; the only way to collapse when ``N <= 100``) [step;
    ``None`` if never]. Diversity fluctuates from step to step, so this marks the first
    dip, not a lasting state; ``landmark_diversity_mean`` tells the lasting level.
    ``spread_to_error``: RMS particle position spread ``sqrt(P_xx + P_yy)`` over RMS
    position error [ratio; ~1 when the cloud covers the error, << 1 when it has collapsed
    around a wrong pose].

Cost (mean wall time per row, the env's over the steps since row 0 has no
``env.step``; these alone differ between identical runs)
    ``filter_ms_per_step``: ``predict`` + ``update`` [ms].
    ``frontend_ms_per_step``: measurement source (front-end or oracle) [ms].
    ``env_ms_per_step``: ``env.step`` incl. physics and rendering [ms].
"""

from __future__ import annotations

import math
import os
from collections import Counter
from typing import Any, NamedTuple, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.stats import chi2

from envs.camera import is_finite_number, wrap_angle
from filter.interface import AMBIGUOUS, APPEARANCE_REJECTED, NEW_LANDMARK
from scenarios.episode_log import EpisodeLog

#: Largest distance [m] at which an estimated landmark may match a true one.
LANDMARK_GATE_M = 1.0
#: Landmark diversity below which the landmark particles count as collapsed.
COLLAPSE_DIVERSITY = 0.01
#: Added to the pose covariance's diagonal before inverting it (m^2, rad^2).
COV_FLOOR = 1e-9
#: Time [s] a true landmark must go undetected before its next detection is a revisit.
REVISIT_GAP_S = 3.0
#: Landmarks first mapped less than this long ago count as young: ``association_accuracy_young``.
YOUNG_LANDMARK_S = 3.0
#: Ages are whole steps times dt_s: an age this close below a bin edge counts as on it, so
#: float rounding stays off the edge (half a step of slack dropped ages within half a step
#: below it, e.g. 2.8 s at dt_s = 0.4).
AGE_EDGE_SLACK_S = 1e-9
#: Ages [s] at which the runner logs each new landmark's estimate (``aged_*`` arrays),
#: scored as ``landmark_error_<age>s_m``.
LANDMARK_AGES_S = (1.0, 3.0)
#: Two-sided 95 % chi^2 bounds of a 3-dof NEES.
NEES_BOUNDS = (float(chi2.ppf(0.025, 3)), float(chi2.ppf(0.975, 3)))


def age_in_steps(age_s: float, dt_s: float) -> int:
    """An age of ``LANDMARK_AGES_S`` in whole env steps (at least 1): the runner logs and
    the scorer reads the ``aged_*`` rows by it.

    Raises:
        ValueError: ``age_s`` not a finite number >= 0, or ``dt_s`` not one > 0.
    """
    _check_seconds("age_s", age_s, positive=False)
    _check_seconds("dt_s", dt_s, positive=True)
    return max(1, int(round(age_s / dt_s)))


def _check_seconds(name: str, value: object, positive: bool) -> None:
    """``ValueError`` unless ``value`` is a finite real number > 0 (``positive``) or >= 0."""
    ok = is_finite_number(value) and (value > 0.0 if positive else value >= 0.0)  # type: ignore[operator]
    if not ok:
        raise ValueError(f"{name} must be a finite number {'> 0' if positive else '>= 0'} [s], got {value!r}")


IDENTITY_FIELDS = (
    "scenario", "filter", "seed", "status", "error", "steps", "particles",
    "seed_index", "root_seed", "source", "overrides", "max_steps",
    "env_seed", "filter_seed", "controller_seed", "source_seed", "log",
)  # fmt: skip
ACCURACY_FIELDS = (
    "position_rmse_m", "final_position_error_m", "heading_rmse_rad", "landmark_rmse_m",
    *(f"landmark_error_{a:g}s_m" for a in LANDMARK_AGES_S),
    "map_precision", "map_recall", "spurious_landmarks", "duplicate_landmarks", "pair_right_kept",
    "association_accuracy", "association_accuracy_young", "revisit_recognition", "revisit_misassociation",
    "nees_mean", "nees_in_bounds",
)  # fmt: skip
IMPOVERISHMENT_FIELDS = (
    "ess_ratio_mean", "ess_ratio_min", "unique_ancestor_ratio_mean",
    "landmark_diversity_mean", "landmark_diversity_final", "ancestry_depth_mean_s", "collapse_step",
    "spread_to_error",
)  # fmt: skip
COST_FIELDS = ("filter_ms_per_step", "frontend_ms_per_step", "env_ms_per_step")
#: Every record field, in CSV column order.
FIELDS = IDENTITY_FIELDS + ACCURACY_FIELDS + IMPOVERISHMENT_FIELDS + COST_FIELDS


def _num(x: float) -> float | None:
    """A finite float, or ``None`` for NaN/inf (undefined scores)."""
    x = float(x)
    return x if math.isfinite(x) else None


def _mean(x: np.ndarray) -> float | None:
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    return _num(x.mean()) if x.size else None


def _min(x: np.ndarray) -> float | None:
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    return _num(x.min()) if x.size else None


def ancestry_depth_s(depth: np.ndarray, dt_s: float) -> np.ndarray:
    """The log's ``ancestry_depth`` ``(T,)`` (updates back, ``filter.genealogy``) as how
    far back [s] the particles' common ancestor lives, per row.

    A common ancestor in the population after update ``k >= 0`` lives ``depth`` steps
    back. The genealogy counts the start state's copies as one update before row 0's,
    but row 0's update is at time 0 too (the reset frame: no motion before it), so a
    depth that reaches the start state (``t + 1`` at row ``t``) is ``t`` steps back: the
    robot's whole past, not one step more.

    Raises:
        ValueError: ``dt_s`` not a finite number > 0.
    """
    _check_seconds("dt_s", dt_s, positive=True)
    depth = np.asarray(depth, dtype=np.float64).reshape(-1)
    return np.minimum(depth, np.arange(depth.size)) * float(dt_s)


def match_landmarks(
    est: np.ndarray, true: np.ndarray, gate_m: float = LANDMARK_GATE_M
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Optimal one-to-one matching of estimated ``(L, 2)`` to true ``(G, 2)`` landmarks
    (positions in metres, one frame; the log's world frame).

    Returns ``(est_idx, true_idx, dist)`` of the ``P`` matched pairs, each ``(P,)``:
    int64 row indices into ``est`` and ``true``, and float64 distances [m], each within
    ``gate_m`` [m].

    Raises:
        ValueError: ``est`` or ``true`` not real ``(n, 2)`` points (an empty array of any
            shape is no points), or ``gate_m`` not a finite number > 0.
    """
    est = _points("est", est)
    true = _points("true", true)
    if not (is_finite_number(gate_m) and gate_m > 0.0):
        raise ValueError(f"gate_m must be a finite distance > 0 [m], got {gate_m!r}")
    empty = np.zeros(0, dtype=np.int64)
    if est.shape[0] == 0 or true.shape[0] == 0:
        return empty, empty, np.zeros(0)
    dist = np.linalg.norm(est[:, None, :] - true[None, :, :], axis=2)
    # Forbidden pairs cost more than any allowed assignment could, so the solver only
    # takes them when nothing else is left; they are dropped afterwards.
    big = 1e6 * (1.0 + gate_m) * (est.shape[0] + true.shape[0])
    rows, cols = linear_sum_assignment(np.where(dist <= gate_m, dist, big))
    keep = dist[rows, cols] <= gate_m
    return rows[keep].astype(np.int64), cols[keep].astype(np.int64), dist[rows[keep], cols[keep]]


def _points(name: str, points: object) -> np.ndarray:
    """``points`` as ``(n, 2)`` float64, or a ``ValueError`` naming ``name``: a ``(2, 3)``
    array must not be read as three points, nor a flat ``(4,)`` one as two."""
    arr = np.asarray(points)
    if arr.size == 0 and arr.dtype.kind in "iufO":
        return np.zeros((0, 2))
    if arr.dtype.kind not in "iuf" or arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must be (n, 2) real points [m], got shape {arr.shape} dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


class MapMatching(NamedTuple):
    """The final map matched against the true landmarks seen (``map_scores``' matching).

    Attributes:
        est: ``(L, 2)`` estimated landmarks (``map_means``, world frame, metres).
        true: ``(G, 2)`` true landmarks seen in the episode; ``true_ids`` ``(G,)`` their ids.
        est_idx, true_idx, dist: ``(P,)`` the matched pairs (``match_landmarks``).
        unmatched: ``(L,)`` the estimate has no match.
        near_any: ``(L,)`` the estimate lies within the gate of some seen true landmark
            (unmatched and near: a duplicate; unmatched and not near: spurious).
    """

    est: np.ndarray
    true: np.ndarray
    true_ids: np.ndarray
    est_idx: np.ndarray
    true_idx: np.ndarray
    dist: np.ndarray
    unmatched: np.ndarray
    near_any: np.ndarray


def map_matching(log: EpisodeLog, gate_m: float = LANDMARK_GATE_M) -> MapMatching:
    """The final map of ``log`` matched one to one against the true landmarks it saw,
    with ``gate_m`` [m] (see ``MapMatching``)."""
    est = log["map_means"].reshape(-1, 2)
    seen = np.isin(log["true_landmark_ids"], log["seen_true_ids"])
    true = log["true_landmark_positions"].reshape(-1, 2)[seen]
    ei, ti, d = match_landmarks(est, true, gate_m)
    if est.shape[0] and true.shape[0]:
        near_any = (np.linalg.norm(est[:, None, :] - true[None, :, :], axis=2) <= gate_m).any(axis=1)
    else:
        near_any = np.zeros(est.shape[0], dtype=bool)
    unmatched = np.ones(est.shape[0], dtype=bool)
    unmatched[ei] = False
    return MapMatching(est, true, log["true_landmark_ids"][seen], ei, ti, d, unmatched, near_any)


def map_scores(log: EpisodeLog, gate_m: float = LANDMARK_GATE_M) -> dict[str, Any]:
    """``landmark_rmse_m``, precision/recall, spurious and duplicate counts."""
    m = map_matching(log, gate_m)
    n_est, n_true, n_match = m.est.shape[0], m.true.shape[0], m.est_idx.shape[0]
    return {
        "landmark_rmse_m": _num(np.sqrt(np.mean(m.dist**2))) if n_match else None,
        "map_precision": n_match / n_est if n_est else None,
        "map_recall": n_match / n_true if n_true else None,
        "spurious_landmarks": int(np.sum(m.unmatched & ~m.near_any)),
        "duplicate_landmarks": int(np.sum(m.unmatched & m.near_any)),
    }


def landmark_errors_at_ages(
    log: EpisodeLog, identity: dict[int, int] | None = None, best_of_pair: bool = False
) -> dict[str, float | None]:
    """``landmark_error_<age>s_m`` for each of ``LANDMARK_AGES_S`` (see the module doc).

    ``identity``: ``landmark_identities(log)``, if already at hand. ``best_of_pair``:
    count each new-landmark decision once, by the member of its near/far pair nearer its
    true landmark (the most favourable reading for pairs; a single-guess landmark is its
    own best). Only landmarks whose creation traces to a decision count.
    """
    names = [f"landmark_error_{a:g}s_m" for a in LANDMARK_AGES_S]
    if "aged_id" not in log:
        return dict.fromkeys(names)
    identity = landmark_identities(log) if identity is None else identity
    creation = {lid: c for lid, (_, c) in traced_creations(log).items()} if best_of_pair else None
    truth = dict(zip(log["true_landmark_ids"].tolist(), log["true_landmark_positions"]))
    dt_s = float(log["dt_s"])
    out: dict[str, float | None] = {}
    for name, age in zip(names, LANDMARK_AGES_S):
        at_age = log["aged_steps"] == age_in_steps(age, dt_s)
        errors: dict[int, float] = {}  # per landmark, or per creation with best_of_pair
        for lid, xy in zip(log["aged_id"][at_age].tolist(), log["aged_xy"][at_age]):
            label = identity.get(lid, -1)
            if label not in truth or (creation is not None and lid not in creation):
                continue
            error = float(np.linalg.norm(xy - truth[label]))
            if not math.isfinite(error):  # no estimate to measure
                continue
            key = lid if creation is None else creation[lid]
            errors[key] = min(errors.get(key, math.inf), error)
        out[name] = _num(np.median(list(errors.values()))) if errors else None
    return out


def traced_creations(log: EpisodeLog) -> dict[int, tuple[int, int]]:
    """``{landmark id: (true id, creation)}`` for every landmark whose creation traces to
    the new-landmark decision that made it; ``creation`` numbers those decisions, so the
    two members of a near/far pair share it."""
    det_step, det_true, det_assoc = log["det_step"], log["det_true_id"], log["det_association"]
    created_step, created_id = log["created_step"], log["created_id"]
    traced: dict[int, tuple[int, int]] = {}
    decision = 0
    for step in np.unique(created_step):
        ids = created_id[created_step == step]
        new_labels = det_true[(det_step == step) & (det_assoc == NEW_LANDMARK)]
        # Each new-landmark decision creates one landmark (single guess) or a near/far
        # pair, in detection order; any other count cannot be traced to detections.
        if new_labels.size and ids.size % new_labels.size == 0 and ids.size // new_labels.size in (1, 2):
            per = ids.size // new_labels.size
            for k, lid in enumerate(ids):
                traced[int(lid)] = (int(new_labels[k // per]), decision + k // per)
            decision += new_labels.size
    return traced


#: What ``pair_outcomes`` calls each resolution of a pair (see its doc).
PAIR_OUTCOMES = ("right kept", "wrong kept", "both", "unresolved")


def pair_ranges_m(log: EpisodeLog) -> tuple[float, float] | None:
    """The near and far pseudo-ranges [m] of the episode's pairs: the log's
    ``pair_ranges_m``; for a log written before it was recorded, those of the filter's
    configuration as this code builds it from ``log.meta``. None when the filter makes no
    pairs, or when that configuration cannot be rebuilt (a filter of one's own, a
    scenario file no longer where it was, overrides this code refuses)."""
    if "pair_ranges_m" in log:
        near, far = log["pair_ranges_m"].tolist()
        return near, far
    from scenarios.runner import FILTER_VARIANTS, filter_config, overrides_from_text
    from scenarios.schema import scenario_for

    meta = log.meta
    if meta.get("filter") not in FILTER_VARIANTS:
        return None
    try:
        config = filter_config(meta["filter"], int(meta["particles"]), overrides_from_text(meta.get("overrides")))
        if getattr(config, "initialisation", None) != "pair":
            return None
        r = scenario_for(meta["scenario"]).camera.max_range_m
    except (ValueError, TypeError, KeyError):
        return None  # an old log's score left empty rather than the whole folder unreadable
    return config.near_range_frac * r, config.far_range_frac * r


def pair_outcomes(
    log: EpisodeLog,
    ranges_m: tuple[float, float] | None = None,
    traced: dict[int, tuple[int, int]] | None = None,
) -> list[dict[str, Any]]:
    """Every near/far pair made from a detection of a true landmark (``traced_creations``;
    the near member has the lower id), and how it was resolved (paper claim 6).

    Each is ``{"outcome", "truth", "true_range_m", "resolved_after_s"}``: ``truth`` is
    ``"near"`` or ``"far"``, the member whose pseudo-range (``ranges_m``, default
    ``pair_ranges_m(log)``) is nearer the landmark's true range from the robot at
    creation (the *right* member); ``outcome`` is ``"right kept"`` (the other member was
    deleted first, the right one still alive then), ``"wrong kept"``, ``"both"`` (deleted
    in one update) or ``"unresolved"`` (both alive at the end); ``resolved_after_s`` is the
    time from creation to the first deletion [s; None if unresolved]. ``[]`` without pairs.
    ``traced``: ``traced_creations(log)``, if already at hand.
    """
    ranges_m = pair_ranges_m(log) if ranges_m is None else ranges_m
    if ranges_m is None:
        return []
    near_m, far_m = ranges_m
    members: dict[int, list[tuple[int, int]]] = {}
    for lid, (true_id, creation) in (traced_creations(log) if traced is None else traced).items():
        members.setdefault(creation, []).append((lid, true_id))
    created = dict(zip(log["created_id"].tolist(), log["created_step"].tolist()))
    deleted = dict(zip(log["deleted_id"].tolist(), log["deleted_step"].tolist()))
    truth = dict(zip(log["true_landmark_ids"].tolist(), log["true_landmark_positions"]))
    true_xy, dt_s = log["true_pose"][:, :2], float(log["dt_s"])
    out = []
    for pair in members.values():
        if len(pair) != 2 or pair[0][1] not in truth:
            continue  # a single guess, or a spurious detection's pair (no true range)
        (near_id, true_id), (far_id, _) = sorted(pair)
        row = created[near_id]
        true_range = float(np.linalg.norm(truth[true_id] - true_xy[row]))
        right = near_id if abs(true_range - near_m) <= abs(true_range - far_m) else far_id
        gone = {lid: deleted[lid] for lid in (near_id, far_id) if lid in deleted}
        first_row = min(gone.values()) if gone else None
        first = [lid for lid, r in gone.items() if r == first_row]
        outcome = ("unresolved" if not gone else "both" if len(first) == 2
                   else "wrong kept" if first[0] == right else "right kept")
        out.append({
            "outcome": outcome, "truth": "near" if right == near_id else "far", "true_range_m": true_range,
            "resolved_after_s": None if first_row is None else (first_row - row) * dt_s,
        })  # fmt: skip
    return out


def pair_right_kept(pairs: list[dict[str, Any]]) -> float | None:
    """Share of the resolved ones (right or wrong member kept) among ``pairs``
    (``pair_outcomes``) that kept the right one; None when none was resolved."""
    resolved = [p["outcome"] == "right kept" for p in pairs if p["outcome"] in ("right kept", "wrong kept")]
    return sum(resolved) / len(resolved) if resolved else None


def landmark_identities(log: EpisodeLog, traced: dict[int, tuple[int, int]] | None = None) -> dict[int, int]:
    """True id of each filter landmark id (see ``association_accuracy``); ``traced``:
    ``traced_creations(log)``, if already at hand."""
    det_assoc, det_true = log["det_association"], log["det_true_id"]
    identity = {lid: label for lid, (label, _) in (traced_creations(log) if traced is None else traced).items()}
    votes: dict[int, Counter] = {}
    for lid, label in zip(det_assoc[det_assoc >= 0], det_true[det_assoc >= 0]):
        votes.setdefault(int(lid), Counter())[int(label)] += 1
    for lid, counter in votes.items():
        identity.setdefault(lid, counter.most_common(1)[0][0])
    return identity


def association_accuracy(log: EpisodeLog, identity: dict[int, int] | None = None) -> float | None:
    """Share of right association / new-landmark decisions (``None``: no decision).

    ``identity``: ``landmark_identities(log)``, if already at hand.
    """
    return _share(association_decisions(log, identity)[0])


def _share(right: np.ndarray) -> float | None:
    return float(right.mean()) if right.size else None


#: What became of a detection (``detection_outcomes``), by index: associated with a
#: landmark of its true id; with another while one of its true id was live; with a
#: landmark when none of its true id was live or it had none (a spurious edge), where a
#: new landmark would have been right; a new landmark then (right), or beside a live one
#: of its true id (a copy); ambiguous (between the gates, used for nothing); refused by
#: the appearance gate. The first five are decisions (``association_decisions``), the
#: first and fourth the right ones.
DETECTION_OUTCOMES = (
    "associated right", "associated wrong", "associated, none live", "new right", "new copy", "ambiguous", "rejected"
)
_ASSOCIATED_RIGHT, _ASSOCIATED_WRONG, _ASSOCIATED_NONE_LIVE, _NEW_RIGHT, _NEW_COPY, _AMBIGUOUS, _REJECTED = range(
    len(DETECTION_OUTCOMES)
)


def detection_outcomes(log: EpisodeLog, identity: dict[int, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """What became of every detection of the episode: ``(outcome, age_s)``, one entry per
    detection of the log (the ``det_*`` arrays' length), in step order.

    Returns:
        ``outcome`` int64, an index into ``DETECTION_OUTCOMES``;
        ``age_s`` float, seconds since the filter first mapped the detection's true
        landmark (NaN for a spurious detection or one of a landmark not mapped yet).
    ``identity``: ``landmark_identities(log)``, if already at hand.

    Raises:
        ValueError: an association code that is none of ``filter.interface``'s.
    """
    identity = landmark_identities(log) if identity is None else identity
    det_step, det_true, det_assoc = log["det_step"], log["det_true_id"], log["det_association"]
    created_step, created_id = log["created_step"], log["created_id"]
    deleted_step, deleted_id = log["deleted_step"], log["deleted_id"]
    first_mapped: dict[int, int] = {}  # true id -> step its first filter landmark was created
    for step, lid in zip(created_step, created_id):
        label = identity.get(int(lid), -1)
        if label >= 0:
            first_mapped[label] = min(int(step), first_mapped.get(label, int(step)))
    dt_s = float(log["dt_s"])
    live: Counter = Counter()  # true id -> number of live filter landmarks carrying it
    outcome: list[int] = []
    age_s: list[float] = []
    for step in np.unique(np.concatenate([det_step, created_step, deleted_step])):
        here = det_step == step
        for label, assoc in zip(det_true[here], det_assoc[here]):
            none_live = label < 0 or live[int(label)] == 0
            if assoc >= 0:
                if label >= 0 and identity.get(int(assoc), -1) == label:
                    outcome.append(_ASSOCIATED_RIGHT)
                else:
                    outcome.append(_ASSOCIATED_NONE_LIVE if none_live else _ASSOCIATED_WRONG)
            elif assoc == NEW_LANDMARK:
                outcome.append(_NEW_RIGHT if none_live else _NEW_COPY)
            elif assoc == AMBIGUOUS:
                outcome.append(_AMBIGUOUS)
            elif assoc == APPEARANCE_REJECTED:
                outcome.append(_REJECTED)
            else:
                raise ValueError(
                    f"episode log has association code {int(assoc)} at step {int(step)}: codes are landmark ids "
                    f">= 0, {NEW_LANDMARK}, {AMBIGUOUS} or {APPEARANCE_REJECTED} (filter.interface)"
                )
            first = first_mapped.get(int(label)) if label >= 0 else None
            age_s.append((step - first) * dt_s if first is not None and first < step else math.nan)
        for lid in created_id[created_step == step]:
            live[identity.get(int(lid), -1)] += 1
        for lid in deleted_id[deleted_step == step]:
            live[identity.get(int(lid), -1)] -= 1
    return np.array(outcome, dtype=np.int64), np.array(age_s, dtype=np.float64)


def age_bins(age_s: np.ndarray, edges_s: Sequence[float]) -> np.ndarray:
    """``(K,)`` int64: for each age [s] the index ``i`` of its bin ``[edges_s[i],
    edges_s[i + 1])`` (the last one open; ``edges_s`` ascending), an age on an edge in the
    bin above (``AGE_EDGE_SLACK_S``); -1 for NaN (no age) or an age below the first edge."""
    age_s = np.asarray(age_s, dtype=np.float64)
    bins = np.searchsorted(np.asarray(edges_s, dtype=np.float64) - AGE_EDGE_SLACK_S, age_s, side="right") - 1
    return np.where(np.isnan(age_s), -1, bins).astype(np.int64)


def association_decisions(log: EpisodeLog, identity: dict[int, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Every association / new-landmark decision of the episode, in order: ``(right, age_s)``.

    Returns:
        ``right`` ``(D,)`` bool, the decision was right (see ``association_accuracy``);
        ``age_s`` ``(D,)`` float, seconds since the filter first mapped the detection's
        true landmark (NaN for a spurious detection or one of a landmark not mapped yet).
    The detections of ``detection_outcomes`` less the ambiguous and refused ones.
    """
    return decisions_from_outcomes(*detection_outcomes(log, identity))


def is_decision(outcome: np.ndarray) -> np.ndarray:
    """``(K,)`` bool of ``detection_outcomes``' outcomes: an association or a new landmark
    (not ambiguous, not refused)."""
    return np.asarray(outcome) < _AMBIGUOUS


def is_association(outcome: np.ndarray) -> np.ndarray:
    """``(K,)`` bool of ``detection_outcomes``' outcomes: associated with a landmark, right or wrong."""
    return np.asarray(outcome) < _NEW_RIGHT


def is_right(outcome: np.ndarray) -> np.ndarray:
    """``(K,)`` bool of ``detection_outcomes``' outcomes: a right association or a right new landmark."""
    return np.isin(outcome, (_ASSOCIATED_RIGHT, _NEW_RIGHT))


def decisions_from_outcomes(outcome: np.ndarray, age_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``association_decisions``' ``(right, age_s)`` from ``detection_outcomes``' arrays."""
    decided = is_decision(outcome)
    return is_right(outcome[decided]), age_s[decided]


def revisit_outcomes(
    log: EpisodeLog, gap_s: float = REVISIT_GAP_S, identity: dict[int, int] | None = None
) -> dict[str, float] | None:
    """What the filter did at each revisit (see ``revisit_recognition`` in the module doc).

    ``gap_s`` [s] becomes ``round(gap_s / dt_s)`` steps (at least 1); ``identity``:
    ``landmark_identities(log)``, if already at hand.

    Returns:
        Shares of the revisits, summing to 1: ``recognised`` (associated with a landmark
        of the detection's true id), ``misassociated`` (with another's),
        ``new_landmark``, ``ambiguous``, ``appearance_rejected``; ``None`` when the
        episode has no revisit.
    """
    det_step, det_true, det_assoc = log["det_step"], log["det_true_id"], log["det_association"]
    gap_steps = max(1, int(round(gap_s / float(log["dt_s"]))))
    order = np.lexsort((det_step, det_true))
    step, true, assoc = det_step[order], det_true[order], det_assoc[order]
    # Each detection against the one before it of the same true landmark (order sorts by
    # true id, then step): a revisit when that one is at least the gap earlier.
    revisit = np.flatnonzero((true[1:] == true[:-1]) & (true[1:] >= 0) & (step[1:] - step[:-1] >= gap_steps)) + 1
    if revisit.size == 0:
        return None
    identity = landmark_identities(log) if identity is None else identity
    codes = assoc[revisit]
    associated = [(int(a), int(t)) for a, t in zip(codes, true[revisit]) if a >= 0]
    right = sum(identity.get(a, -1) == t for a, t in associated)
    n = revisit.size
    return {
        "recognised": right / n,
        "misassociated": (len(associated) - right) / n,
        "new_landmark": float(np.count_nonzero(codes == NEW_LANDMARK)) / n,
        "ambiguous": float(np.count_nonzero(codes == AMBIGUOUS)) / n,
        "appearance_rejected": float(np.count_nonzero(codes == APPEARANCE_REJECTED)) / n,
    }


def nees(log: EpisodeLog) -> np.ndarray:
    """Pose NEES ``e^T (P + COV_FLOOR I)^-1 e`` per row ``(T,)`` (every row, the reset
    frame's too; ``e`` true minus estimated ``[x, y, phi]``, heading wrapped)."""
    err = log["true_pose"] - log["est_pose"]
    err[:, 2] = wrap_angle(err[:, 2])
    cov = log["est_pose_cov"] + COV_FLOOR * np.eye(3)
    return np.einsum("ti,ti->t", err, np.linalg.solve(cov, err[:, :, None])[:, :, 0])


def nees_in_bounds(e: np.ndarray) -> float | None:
    """Share of the finite NEES values ``e`` inside ``NEES_BOUNDS`` (None: none finite)."""
    e = np.asarray(e, dtype=np.float64)
    e = e[np.isfinite(e)]
    return float(np.mean((e >= NEES_BOUNDS[0]) & (e <= NEES_BOUNDS[1]))) if e.size else None


def score_from_log(log: EpisodeLog | str | os.PathLike) -> dict[str, Any]:
    """The flat score record of one episode (fields in ``FIELDS`` order), from its log or
    the path of its ``.npz`` (``EpisodeLog.load``).

    Raises:
        TypeError: ``log`` is neither.
        ValueError: the log has no row after the reset frame, lacks an array the scores
            read (``episode_log.MissingArrayError``, naming it: a log of an older runner,
            or not the runner's; ``scenarios.runner.run_episode`` scores an episode of
            your own), or the file is not a readable episode log (naming it).
    """
    if isinstance(log, (str, os.PathLike)):
        log = EpisodeLog.load(log)
    elif not isinstance(log, EpisodeLog):
        raise TypeError(f"score_from_log takes an EpisodeLog or the path of its .npz, got {type(log).__name__}")
    meta = log.meta
    rows = slice(1, None)  # skip the reset frame: no motion, no error yet
    true, est = log["true_pose"][rows], log["est_pose"][rows]
    if true.shape[0] == 0:
        raise ValueError("episode log has no step after the reset frame; nothing to score")
    pos_err = np.linalg.norm(est[:, :2] - true[:, :2], axis=1)
    head_err = wrap_angle(est[:, 2] - true[:, 2])
    e = nees(log)[rows]
    cov = log["est_pose_cov"][rows]
    spread = np.sqrt(np.maximum(cov[:, 0, 0] + cov[:, 1, 1], 0.0))
    diversity = log["diag_landmark_diversity"][rows]
    floor = 1.0 / float(meta["particles"]) if meta.get("particles") else 0.0
    collapsed = np.flatnonzero(
        np.isfinite(diversity) & ((diversity < COLLAPSE_DIVERSITY) | (diversity <= floor * (1.0 + 1e-9)))
    )
    finite_div = diversity[np.isfinite(diversity)]
    rmse = float(np.sqrt(np.mean(pos_err**2)))
    traced = traced_creations(log)  # shared by the identities and the pair outcomes
    identity = landmark_identities(log, traced)  # shared by the scores that need it
    revisits = revisit_outcomes(log, identity=identity)
    decided_right, decided_age_s = association_decisions(log, identity)
    dt_s = float(log["dt_s"])

    record: dict[str, Any] = {name: meta.get(name) for name in IDENTITY_FIELDS}
    record.update(status="ok", error="", steps=int(true.shape[0]))
    record.update(
        position_rmse_m=_num(rmse),
        final_position_error_m=_num(pos_err[-1]),
        heading_rmse_rad=_num(np.sqrt(np.mean(head_err**2))),
        **map_scores(log),
        **landmark_errors_at_ages(log, identity),
        pair_right_kept=pair_right_kept(pair_outcomes(log, traced=traced)),
        association_accuracy=_share(decided_right),
        association_accuracy_young=_share(decided_right[age_bins(decided_age_s, (0.0, YOUNG_LANDMARK_S)) == 0]),
        revisit_recognition=None if revisits is None else revisits["recognised"],
        revisit_misassociation=None if revisits is None else revisits["misassociated"],
        nees_mean=_mean(e),
        nees_in_bounds=nees_in_bounds(e),
        ess_ratio_mean=_mean(log["diag_ess_ratio"][rows]),
        ess_ratio_min=_min(log["diag_ess_ratio"][rows]),
        unique_ancestor_ratio_mean=_mean(log["diag_unique_ancestor_ratio"][rows]),
        landmark_diversity_mean=_mean(diversity),
        landmark_diversity_final=_num(finite_div[-1]) if finite_div.size else None,
        ancestry_depth_mean_s=(
            _mean(ancestry_depth_s(log["ancestry_depth"], dt_s)[rows]) if "ancestry_depth" in log else None
        ),
        # Rows after the reset frame are numbered from step 1.
        collapse_step=int(collapsed[0]) + 1 if collapsed.size else None,
        spread_to_error=_num(np.sqrt(np.mean(spread**2)) / rmse) if rmse > 0 else None,
        filter_ms_per_step=_mean(log["t_filter_ms"]),
        frontend_ms_per_step=_mean(log["t_frontend_ms"]),
        env_ms_per_step=_mean(log["t_env_ms"][rows]),
    )
    # A score that came out NaN or inf is undefined (null), never a number in a record.
    return {
        name: _num(value) if isinstance(value, float) else value
        for name, value in ((name, record.get(name)) for name in FIELDS)
    }


def failed_record(meta: dict[str, Any], error: BaseException | str) -> dict[str, Any]:
    """The record of an episode that raised: identity and the error, no scores."""
    record = {name: meta.get(name) for name in FIELDS}
    text = error if isinstance(error, str) else f"{type(error).__name__}: {error}"
    record.update(status="failed", error=text)
    return record
