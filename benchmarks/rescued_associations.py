"""Which of the diversified association's *rescued* associations cost the modified PF its
position accuracy: the wrong ones, or the right ones?

A rescued association is one that only the diversified test (§5.2) makes: its ``eta`` at
the mean state (§5.1's test, the same sigma^2) is at least γ1, but some sub-sample
particle's is below it. ``FilterConfig.diversified_rescue=False`` drops them all. This
script tells them apart by the truth: a rescued association is *right* when the
detection's true landmark is the one whose detection created the filter landmark it was
associated with. On the same episodes (the runner's ``filter_factory``), the modified PF
runs six times, dropping (leaving ambiguous and unused)

* ``none``: no rescued association — the modified PF itself, to the last digit;
* ``wrong``: only the wrong ones (an oracle: a filter cannot know);
* ``right``: only the right ones (ditto);
* ``all``: every one — ``diversified_rescue=False``;
* ``over 3 s``, ``over 10 s``: the ones onto a landmark the filter created 3 s (10 s)
  or more before, a rule a filter can apply: §5.2's test kept while a landmark is new.

Prints, per variant, the mean position RMSE and its paired difference from ``none``
(95 % Student-t CI, pairs over scenario x seed), the rescued associations and how many
were right; then the modified PF's own rescued associations (``none``) by two ages, with
the share right in each: the detection's true landmark's (``scoring.detection_outcomes``:
seconds since the filter first mapped it; young is under ``scoring.YOUNG_LANDMARK_S``)
and the age of the filter landmark it went to (seconds since the filter created that
landmark); and, on the same particles, the other associations (those whose ``eta`` at
the mean state, against the landmark they went to, is below γ1: nearest neighbour on
the same state makes nearly all of them itself, though its greedy order and pair-member
choice on the mean-state ``eta`` can place a few elsewhere) by the first age, so that
the two tests' decisions are compared on one filter's state. ``--json PATH`` also
writes ``{"episodes": [...], "summary": [...], "by_age": [...]}``; each ``by_age``
row (the true landmark's age) has the rescues (``rescued``, ``right``, and
``by_filter_landmark_age``) and the other associations (``other_associations``,
``other_right``).

    .venv/bin/python benchmarks/rescued_associations.py            # 108 episodes, ~3 min on 2 cores
    .venv/bin/python benchmarks/rescued_associations.py --seeds 36 --filters none   # its own rescues only
"""

from __future__ import annotations

import dataclasses
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from filter import association as assoc
from filter.interface import NEW_LANDMARK, UpdateResult
from filter.measurements import Detections
from filter.particle_filter import ParticleFilter
from scenarios.cli import parse_episode_grid, write_json
from scenarios.intervals import paired_difference
from scenarios.runner import EpisodeSpec, run_wrapped_episode
from scenarios.scoring import YOUNG_LANDMARK_S, age_bins, detection_outcomes, is_association, is_right

DROPS = ("none", "wrong", "right", "all", "over 3 s", "over 10 s")
#: The filter landmark's age [s] from which the ``over ...`` variants drop a rescue.
DROP_FROM_AGE_S = {"over 3 s": YOUNG_LANDMARK_S, "over 10 s": 10.0}
#: Lower edges [s] of the age bins of the rescued associations (the last bin open), and their labels.
AGE_EDGES_S = (0.0, YOUNG_LANDMARK_S, 10.0)
AGE_LABELS = (f"young (< {YOUNG_LANDMARK_S:g} s)", f"{YOUNG_LANDMARK_S:g}-10 s", "over 10 s")


class TruthSplitFilter(ParticleFilter):
    """The modified PF that drops the rescued associations ``drop`` says, judged by the
    true ids the runner passes to ``update``."""

    def __init__(self, pf: ParticleFilter, rng: np.random.Generator, drop: str) -> None:
        # Mean-state eta is computed for every frame; which rescued ones go is decided here.
        super().__init__(dataclasses.replace(pf.config, diversified_rescue=False), pf.camera, rng)
        self.drop = drop
        self.origin: dict[int, int] = {}  # filter landmark id -> true id of its creating detection
        self.counts = {"rescued": 0, "rescued_right": 0, "dropped": 0}
        # (update index, detection index in its frame, right, filter landmark's age [s]) of each
        self.rescues: list[tuple[int, int, bool, float]] = []
        self._truth = np.zeros(0, dtype=np.int64)
        self._dt_s = 0.0

    def predict(self, odometry: np.ndarray, dt_s: float) -> None:
        self._dt_s = float(dt_s)  # the built-in worlds' steps are all one length
        super().predict(odometry, dt_s)

    def update(self, detections: Detections, true_ids: np.ndarray | None = None) -> UpdateResult:
        self._truth = np.full(len(detections), -1, dtype=np.int64) if true_ids is None else np.asarray(true_ids)
        result = super().update(detections, true_ids)
        new = np.flatnonzero(result.associations == NEW_LANDMARK)
        for k, ids in zip(new, result.created_ids.reshape(new.size, -1) if new.size else []):
            self.origin.update((int(i), int(self._truth[k])) for i in ids)
        return result

    def _rescued_to_drop(
        self, frame: assoc.FrameAssociation, rescued: np.ndarray, cand: np.ndarray
    ) -> np.ndarray:
        cand_ids = self._state.ids[cand]
        right = np.array(
            [self._truth[k] >= 0 and self.origin.get(int(cand_ids[frame.landmark[k]])) == self._truth[k] for k in rescued],
            dtype=bool,
        )
        self.counts["rescued"] += rescued.size
        self.counts["rescued_right"] += int(right.sum())
        age_s = self._landmark_age_s(frame, rescued, cand)
        self.rescues.extend((self._step, int(k), bool(r), float(a)) for k, r, a in zip(rescued, right, age_s))
        if self.drop in DROP_FROM_AGE_S:
            chosen = rescued[age_bins(age_s, (DROP_FROM_AGE_S[self.drop],)) == 0]
        else:
            chosen = {"none": rescued[:0], "wrong": rescued[~right], "right": rescued[right], "all": rescued}[self.drop]
        self.counts["dropped"] += chosen.size
        return chosen

    def _landmark_age_s(self, frame: assoc.FrameAssociation, rescued: np.ndarray, cand: np.ndarray) -> np.ndarray:
        """``(R,)`` seconds since the filter created the landmark each rescued detection went
        to: updates since the one that created it (``_step`` counts them), times dt."""
        return (self._step - self._state.created_step[cand[frame.landmark[rescued]]]) * self._dt_s


def run_one(args: tuple[str, int, int, int | None, str]) -> dict[str, Any]:
    """One episode: ``(scenario, seed index, particles, max_steps, drop)``."""
    scenario, seed, particles, max_steps, drop = args
    spec = EpisodeSpec(scenario=scenario, filter="modified", seed_index=seed, particles=particles, max_steps=max_steps)
    record, log, pf = run_wrapped_episode(spec, lambda filt, rng: TruthSplitFilter(filt, rng, drop))
    outcome, age_s = detection_outcomes(log)
    return {"scenario": scenario, "seed": seed, "drop": drop, "status": record["status"],
            "position_rmse_m": record["position_rmse_m"], "landmark_rmse_m": record["landmark_rmse_m"],
            "association_accuracy": record["association_accuracy"], **pf.counts,
            "rescued_by_age": rescues_by_age(pf.rescues, log["det_step"], age_s),
            "others_by_age": others_by_age(pf.rescues, log["det_step"], outcome, age_s)}


def _rescued_detections(rescues: list[tuple[int, int, bool, float]], det_step: np.ndarray) -> np.ndarray:
    """``(R,)`` index into the log's detections of each rescue; the runner updates once
    per step, so update ``u`` is step ``u``."""
    if not rescues:
        return np.zeros(0, dtype=np.int64)
    steps, ks = (np.array(c) for c in list(zip(*rescues))[:2])
    return np.searchsorted(det_step, steps) + ks  # each frame's first detection, plus k


def rescues_by_age(
    rescues: list[tuple[int, int, bool, float]], det_step: np.ndarray, age_s: np.ndarray
) -> list[list[list[int]]]:
    """``[right, rescued]`` by the age of the detection's true landmark (rows: the
    ``AGE_EDGES_S`` bins, then no age) and of the filter landmark it went to (columns: the
    ``AGE_EDGES_S`` bins).

    Args:
        rescues: ``TruthSplitFilter.rescues``; the runner updates once per step, so update
            ``u`` is step ``u``.
        det_step: ``(K,)`` the log's step of every detection, ascending.
        age_s: ``(K,)`` each detection's true landmark's age in seconds, NaN where it has
            none (``scoring.detection_outcomes``).
    """
    counts = [[[0, 0] for _ in AGE_EDGES_S] for _ in range(len(AGE_EDGES_S) + 1)]
    if not rescues:
        return counts
    _, _, rights, landmark_ages_s = zip(*rescues)
    detection = _rescued_detections(rescues, det_step)
    # A true landmark with no age is bin -1: the last row.
    for row, col, right in zip(age_bins(age_s[detection], AGE_EDGES_S), age_bins(landmark_ages_s, AGE_EDGES_S), rights):
        counts[row][col][0] += int(right)
        counts[row][col][1] += 1
    return counts


def others_by_age(
    rescues: list[tuple[int, int, bool, float]], det_step: np.ndarray, outcome: np.ndarray, age_s: np.ndarray
) -> list[list[int]]:
    """``[right, associations]`` of the episode's associations that are not rescues (their
    ``eta`` at the mean state, against the landmark they went to, is below γ1), by the age
    of the detection's true landmark (rows as ``rescues_by_age``'s: the
    ``AGE_EDGES_S`` bins, then no age).

    Args:
        rescues, det_step: as ``rescues_by_age``'s.
        outcome, age_s: ``(K,)`` ``scoring.detection_outcomes`` of the log.
    """
    other = is_association(outcome)
    other[_rescued_detections(rescues, det_step)] = False
    right = is_right(outcome)
    bins = age_bins(age_s, AGE_EDGES_S)
    return [[int(np.sum(other & (bins == b) & right)), int(np.sum(other & (bins == b)))]
            for b in (*range(len(AGE_EDGES_S)), -1)]


def main(argv: list[str] | None = None) -> None:
    args, scenarios, drops = parse_episode_grid(
        "The modified PF with its rescued associations dropped by the truth (none, the wrong ones, "
        "the right ones, all) or by the age of the landmark they go to (3 s or more, 10 s or more): "
        "position RMSE paired against none; the rescues by age. --filters picks the variants by what "
        "they drop; none runs always (every variant is paired with it; the tables by age are its rescues).",
        argv, filters=DROPS,
    )
    drops = ["none", *(d for d in dict.fromkeys(drops) if d != "none")]
    jobs = [(sc, s, args.particles, args.max_steps, d) for d in drops for sc in scenarios for s in range(args.seeds)]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        episodes = list(pool.map(run_one, jobs))
    rows = [dict(e, filter=e["drop"]) for e in episodes]
    print(f"{'dropped':>9} {'pos RMSE m':>10} {'minus none':>22} {'lm RMSE m':>10} {'assoc acc':>9} "
          f"{'rescued/ep':>10} {'right':>6} {'dropped/ep':>10}")
    summary = []
    for drop in drops:
        mine = [e for e in episodes if e["drop"] == drop]
        d = paired_difference(rows, "none", drop, "position_rmse_m")
        row = {
            "drop": drop,
            "position_rmse_m": float(np.mean([e["position_rmse_m"] for e in mine])),
            "minus_none": {"mean": d.difference.mean, "ci95": d.difference.ci_half_width,
                           "n_larger": d.n_larger, "n_pairs": d.n_pairs},
            "landmark_rmse_m": float(np.mean([e["landmark_rmse_m"] for e in mine])),
            "association_accuracy": float(np.mean([e["association_accuracy"] for e in mine])),
            "rescued_per_episode": float(np.mean([e["rescued"] for e in mine])),
            "rescued_right_fraction": sum(e["rescued_right"] for e in mine) / max(sum(e["rescued"] for e in mine), 1),
            "dropped_per_episode": float(np.mean([e["dropped"] for e in mine])),
        }
        summary.append(row)
        ci = d.difference.ci_half_width  # None for a single pair
        diff = "" if drop == "none" else (f"{d.difference.mean:+.3f} ± {'n/a' if ci is None else f'{ci:.3f}'} "
                                          f"({d.n_larger}/{d.n_pairs})")
        print(f"{drop:>9} {row['position_rmse_m']:>10.3f} {diff:>22} {row['landmark_rmse_m']:>10.3f} "
              f"{row['association_accuracy']:>9.3f} {row['rescued_per_episode']:>10.0f} "
              f"{row['rescued_right_fraction']:>6.3f} {row['dropped_per_episode']:>10.0f}")
    mine = [e for e in episodes if e["drop"] == "none"]
    table = np.sum([e["rescued_by_age"] for e in mine], axis=0)  # (true bin, filter bin, [right, rescued])
    labels = list(AGE_LABELS)
    print("\nthe modified PF's rescued associations (none dropped): rescued (share right) by the age of the "
          "detection's true landmark (rows) and of the filter landmark it went to (columns)")
    print(f"{'true / filter':>15}" + "".join(f"{c:>22}" for c in labels + ["any"]))
    by_age = []
    for b, label in enumerate(labels + ["no age"]):
        cells = [*table[b], table[b].sum(axis=0)]
        print(f"{label:>15}" + "".join(f"{_cell(right, rescued):>22}" for right, rescued in cells))
        by_age.append({"age": label, "rescued": int(cells[-1][1]), "right": int(cells[-1][0]),
                       "by_filter_landmark_age": [{"age": c, "rescued": int(n), "right": int(r)}
                                                  for c, (r, n) in zip(labels, table[b])]})
    cells = [*table.sum(axis=0), table.sum(axis=(0, 1))]
    print(f"{'any':>15}" + "".join(f"{_cell(right, rescued):>22}" for right, rescued in cells))
    others = np.sum([e["others_by_age"] for e in mine], axis=0)  # (true bin, [right, associations])
    print("\nthe same episodes' other associations (not rescued: eta at the mean state below gate 1 against the "
          "landmark they went to): associations (share right) by the age of the detection's true landmark")
    print("".join(f"{label:>22}" for label in labels + ["no age", "any"]))
    print("".join(f"{_cell(right, n):>22}" for right, n in [*others, others.sum(axis=0)]))
    for entry, (right, n) in zip(by_age, others):
        entry.update(other_associations=int(n), other_right=int(right))
    if args.json:
        write_json(args.json, {"episodes": episodes, "summary": summary, "by_age": by_age})


def _cell(right: int, rescued: int) -> str:
    return f"{rescued} ({right / rescued:.3f})" if rescued else "0"


if __name__ == "__main__":
    main()
