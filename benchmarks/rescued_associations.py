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
* ``over 3 s``, ``over 10 s``: the ones onto a landmark the filter created more than
  3 s (10 s) before, a rule a filter can apply: §5.2's test kept while a landmark is new.

Prints, per variant, the mean position RMSE and its paired difference from ``none``
(95 % Student-t CI, pairs over scenario x seed), the rescued associations and how many
were right; then the modified PF's own rescued associations (``none``) by the age of the
detection's landmark (``scoring.detection_outcomes``: seconds since the filter first
mapped it; young is under ``scoring.YOUNG_LANDMARK_S``), with the share right in each.
``--json PATH`` also writes ``{"episodes": [...], "summary": [...], "by_age": [...]}``.

    .venv/bin/python benchmarks/rescued_associations.py            # 108 episodes, ~3 min on 2 cores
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
from scenarios.scoring import YOUNG_LANDMARK_S, detection_outcomes

DROPS = ("none", "wrong", "right", "all", "over 3 s", "over 10 s")
#: The landmark age [s] past which the ``over ...`` variants drop a rescue.
DROP_OLDER_THAN_S = {"over 3 s": 3.0, "over 10 s": 10.0}
#: The age bins of the rescued associations: (label, lower edge, upper edge) in seconds.
AGE_BINS = (
    (f"young (< {YOUNG_LANDMARK_S:g} s)", 0.0, YOUNG_LANDMARK_S),
    (f"{YOUNG_LANDMARK_S:g}-10 s", YOUNG_LANDMARK_S, 10.0),
    ("over 10 s", 10.0, np.inf),
)
# Ages are whole steps times dt; the margin keeps an age exactly on an edge in the bin above.
_EDGE_MARGIN_S = 1e-9


class TruthSplitFilter(ParticleFilter):
    """The modified PF that drops the rescued associations ``drop`` says, judged by the
    true ids the runner passes to ``update``."""

    def __init__(self, pf: ParticleFilter, rng: np.random.Generator, drop: str) -> None:
        # Mean-state eta is computed for every frame; which rescued ones go is decided here.
        super().__init__(dataclasses.replace(pf.config, diversified_rescue=False), pf.camera, rng)
        self.drop = drop
        self.origin: dict[int, int] = {}  # filter landmark id -> true id of its creating detection
        self.counts = {"rescued": 0, "rescued_right": 0, "dropped": 0}
        self.rescues: list[tuple[int, int, bool]] = []  # (update index, detection index, right) of each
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
        self.rescues.extend((self._step, int(k), bool(r)) for k, r in zip(rescued, right))
        if self.drop in DROP_OLDER_THAN_S:
            # The landmark's age as the filter knows it: updates since the one that created it.
            age_s = (self._step - self._state.created_step[cand[frame.landmark[rescued]]]) * self._dt_s
            chosen = rescued[age_s > DROP_OLDER_THAN_S[self.drop]]
        else:
            chosen = {"none": rescued[:0], "wrong": rescued[~right], "right": rescued[right], "all": rescued}[self.drop]
        self.counts["dropped"] += chosen.size
        return chosen


def run_one(args: tuple[str, int, int, int | None, str]) -> dict[str, Any]:
    """One episode: ``(scenario, seed index, particles, max_steps, drop)``."""
    scenario, seed, particles, max_steps, drop = args
    spec = EpisodeSpec(scenario=scenario, filter="modified", seed_index=seed, particles=particles, max_steps=max_steps)
    record, log, pf = run_wrapped_episode(spec, lambda filt, rng: TruthSplitFilter(filt, rng, drop))
    return {"scenario": scenario, "seed": seed, "drop": drop, "status": record["status"],
            "position_rmse_m": record["position_rmse_m"], "landmark_rmse_m": record["landmark_rmse_m"],
            "association_accuracy": record["association_accuracy"], **pf.counts,
            "rescued_by_age": rescues_by_age(pf.rescues, log["det_step"], detection_outcomes(log)[1])}


def rescues_by_age(rescues: list[tuple[int, int, bool]], det_step: np.ndarray, age_s: np.ndarray) -> list[list[int]]:
    """``[right, rescued]`` per ``AGE_BINS`` bin, then for the rescues with no age.

    Args:
        rescues: ``(update index, detection index in its frame, right)`` of each rescued
            association; the runner updates once per step, so update ``u`` is step ``u``.
        det_step: ``(K,)`` the log's step of every detection, ascending.
        age_s: ``(K,)`` each detection's age in seconds, NaN where it has none
            (``scoring.detection_outcomes``).
    """
    counts = [[0, 0] for _ in range(len(AGE_BINS) + 1)]
    first = np.searchsorted(det_step, [u for u, _, _ in rescues])  # each frame's first detection
    for start, (_, k, right) in zip(first, rescues):
        age = age_s[start + k]
        b = len(AGE_BINS)
        if not np.isnan(age):
            b = next(i for i, (_, lo, hi) in enumerate(AGE_BINS) if lo - _EDGE_MARGIN_S <= age < hi - _EDGE_MARGIN_S)
        counts[b][0] += int(right)
        counts[b][1] += 1
    return counts


def main(argv: list[str] | None = None) -> None:
    args, scenarios, _ = parse_episode_grid(
        "The modified PF with its rescued associations dropped by the truth (none, the wrong ones, "
        "the right ones, all): position RMSE paired against none.", argv,
    )
    jobs = [(sc, s, args.particles, args.max_steps, d) for d in DROPS for sc in scenarios for s in range(args.seeds)]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        episodes = list(pool.map(run_one, jobs))
    rows = [dict(e, filter=e["drop"]) for e in episodes]
    print(f"{'dropped':>9} {'pos RMSE m':>10} {'minus none':>22} {'lm RMSE m':>10} {'assoc acc':>9} "
          f"{'rescued/ep':>10} {'right':>6} {'dropped/ep':>10}")
    summary = []
    for drop in DROPS:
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
    by_age = []
    mine = [e for e in episodes if e["drop"] == "none"]
    print("\nthe modified PF's rescued associations (none dropped) by the age of the detection's landmark")
    print(f"{'age':>15} {'rescued':>8} {'per episode':>11} {'right':>6}")
    for b, label in enumerate([label for label, _, _ in AGE_BINS] + ["no age"]):
        right, rescued = (sum(e["rescued_by_age"][b][i] for e in mine) for i in (0, 1))
        by_age.append({"age": label, "rescued": rescued, "right": right})
        share = f"{right / rescued:.3f}" if rescued else "n/a"
        print(f"{label:>15} {rescued:>8} {rescued / len(mine):>11.1f} {share:>6}")
    if args.json:
        write_json(args.json, {"episodes": episodes, "summary": summary, "by_age": by_age})


if __name__ == "__main__":
    main()
