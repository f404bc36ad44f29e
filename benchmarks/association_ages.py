"""Association accuracy by the landmark's age, one filter against another (claim 5).

Not a speed figure: a reading of saved episodes (``scenarios.scoring.detection_outcomes``).
Every association or new-landmark decision of an episode is right or wrong against the
true ids (as ``association_accuracy`` counts it) and has an age: seconds since the filter
first mapped the detection's true landmark (none for a spurious edge or a landmark not
mapped yet). Per age bin, each episode's share of right decisions, paired between the
two filters on the same episodes (results folder, scenario, seed, root seed, particle
count, ``--set`` overrides, source, step cap): each filter's mean over the episodes, the
mean difference ``variant - reference`` ± 95 % Student-t half-width, the episodes where
the variant's share is the larger, and the variant's decisions in the bin. Two more
rows: ``young`` (age under ``scoring.YOUNG_LANDMARK_S``, the records'
``association_accuracy_young``) and ``all`` (every decision, ``association_accuracy``).
An episode with no decision in a bin leaves that bin's pairs.

``--outcomes`` adds what became of every detection in each bin, the undecided ones too
(``scoring.detection_outcomes``: associated right, wrong past a live landmark of its
true id or wrong with none live, a new landmark right or a copy, ambiguous, refused by
the appearance gate): each outcome's share of the bin's detections, paired the same
way. It shows where a filter that decides more often puts the decisions it adds.
``--heading`` adds each filter's heading error at its decisions, per age bin: the mean
over the bin's decisions of ``|wrap(estimated - true heading)|`` in degrees at the
decision's step (the log's ``est_pose``, the estimate after that step's update, and
``true_pose``), paired the same way, and
Spearman's rank correlation over the pairs between the difference in heading error and
the difference in the share of right decisions, its p-value and that p Holm-adjusted
over the rows that have one (``scenarios.ablation.holm_adjusted``; six rows with the
default edges, one family tested together). Two filters run on their own particles,
so a difference in accuracy may come from the state each has made (its drift) as much as
from its test.
``--json PATH`` also writes ``{"variant", "reference", "episodes", "rows": [...]}``, with
``--outcomes`` also ``"outcome_rows"``, with ``--heading`` also ``"heading_rows"``.

    .venv/bin/python benchmarks/association_ages.py runs/ablation --outcomes
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from scipy.stats import spearmanr

from envs.camera import wrap_angle
from scenarios.ablation import holm_adjusted
from scenarios.cli import json_output, write_json
from scenarios.episode_log import EpisodeLog
from scenarios.intervals import mean_ci
from scenarios.results import ok_records
from scenarios.scoring import (DETECTION_OUTCOMES, YOUNG_LANDMARK_S, age_bins, decisions_from_outcomes,
                               detection_outcomes, is_decision)

#: Two records are the same episode when they agree on these (``folder``: the results
#: folder given on the command line, which ``ok_records`` sets).
EPISODE_FIELDS = ("folder", "scenario", "seed", "root_seed", "particles", "overrides", "source", "max_steps")
#: Lower edges of the age bins [s]; the last bin is open.
DEFAULT_EDGES_S = (0.0, 1.0, 3.0, 10.0)


def bin_labels(edges_s: Sequence[float]) -> list[str]:
    """``["0-1 s", "1-3 s", ..., "over 10 s"]`` for the lower edges ``edges_s``."""
    labels = [f"{lo:g}-{hi:g} s" for lo, hi in zip(edges_s[:-1], edges_s[1:])]
    return labels + [f"over {edges_s[-1]:g} s"]


def _bin_masks(age_s: np.ndarray, edges_s: Sequence[float]) -> list[np.ndarray]:
    """``(K,)`` bool masks of the ages ``age_s`` (NaN: none) in each bin, then ``young``
    and ``all``."""
    bins = age_bins(age_s, edges_s)
    masks = [bins == b for b in range(len(edges_s))]
    masks.append(age_bins(age_s, (0.0, YOUNG_LANDMARK_S)) == 0)
    masks.append(np.ones(bins.shape, dtype=bool))
    return masks


def heading_errors_deg(log: EpisodeLog) -> np.ndarray:
    """``(K,)`` ``|wrap(estimated - true heading)|`` [deg] at the step of each of the log's
    detections (world frame, the log's ``est_pose`` and ``true_pose``)."""
    error = np.abs(wrap_angle(log["est_pose"][:, 2] - log["true_pose"][:, 2]))
    return np.degrees(error)[log["det_step"]]


def sums_by_age(value: np.ndarray, age_s: np.ndarray, edges_s: Sequence[float]) -> list[tuple[float, int]]:
    """``(sum of value, count)`` per age bin, then for ``young`` and ``all`` (``value``,
    ``age_s`` ``(D,)``, one entry per decision)."""
    return [(float(value[m].sum()), int(m.sum())) for m in _bin_masks(age_s, edges_s)]


def shares_by_age(right: np.ndarray, age_s: np.ndarray, edges_s: Sequence[float]) -> list[tuple[int, int]]:
    """``(right, decisions)`` per age bin, then for ``young`` and ``all``.

    Args:
        right: ``(D,)`` bool, each decision right.
        age_s: ``(D,)`` its age in seconds, NaN where it has none.
        edges_s: ascending lower edges of the bins, seconds.
    """
    return [(int(right[m].sum()), int(m.sum())) for m in _bin_masks(age_s, edges_s)]


def outcomes_by_age(outcome: np.ndarray, age_s: np.ndarray, edges_s: Sequence[float]) -> list[np.ndarray]:
    """Per age bin, then for ``young`` and ``all``: ``(len(DETECTION_OUTCOMES),)`` counts of
    the detections by outcome (``outcome``, ``age_s``: ``scoring.detection_outcomes``)."""
    size = len(DETECTION_OUTCOMES)
    return [np.bincount(outcome[m], minlength=size) for m in _bin_masks(age_s, edges_s)]


def _episode_means(
    variant: list[list[tuple[float, int]]], reference: list[list[tuple[float, int]]], b: int
) -> dict[int, tuple[float, float]]:
    """``{episode: (variant mean, reference mean)}`` in row ``b``, from ``(sum, decisions)``
    pairs, for the episodes where both filters have a decision there."""
    return {e: (v[b][0] / v[b][1], r[b][0] / r[b][1]) for e, (v, r) in enumerate(zip(variant, reference))
            if v[b][1] and r[b][1]}


def paired_rows(
    variant: list[list[tuple[float, int]]], reference: list[list[tuple[float, int]]], labels: Sequence[str]
) -> list[dict[str, Any]]:
    """One row per label: means, paired difference ± CI, episodes larger, variant decisions.

    ``variant[e][b]`` and ``reference[e][b]`` are ``(right, decisions)`` of episode ``e``
    in row ``b`` (the same episodes in the same order), or ``(sum, decisions)`` of any
    per-decision value (``sums_by_age``): each episode counts its mean over its decisions.
    """
    rows = []
    for b, label in enumerate(labels):
        pairs = list(_episode_means(variant, reference, b).values())
        ours = np.array([p[0] for p in pairs])
        theirs = np.array([p[1] for p in pairs])
        diff = mean_ci(ours - theirs)
        rows.append({
            "age": label, "pairs": len(pairs),
            "variant_mean": float(ours.mean()) if pairs else None,
            "reference_mean": float(theirs.mean()) if pairs else None,
            "difference": diff.mean, "ci95": diff.ci_half_width, "variant_larger": int(np.sum(ours > theirs)),
            "variant_decisions": sum(v[b][1] for v in variant),
        })  # fmt: skip
    return rows


def paired_correlations(
    x_variant: list[list[tuple[float, int]]], x_reference: list[list[tuple[float, int]]],
    y_variant: list[list[tuple[float, int]]], y_reference: list[list[tuple[float, int]]], labels: Sequence[str],
) -> list[dict[str, Any]]:
    """Per label, Spearman's rank correlation over the episodes between the paired
    difference of one per-decision mean (``x``, e.g. ``sums_by_age`` of the heading error)
    and of another (``y``, e.g. ``shares_by_age``), each ``(sum, decisions)`` of episode
    ``e`` in row ``b`` as ``paired_rows`` reads them. ``rho`` and ``p`` are None with fewer
    than three pairs or a constant difference; ``p_holm`` is ``p`` Holm-adjusted over the
    rows that have one."""
    rows = []
    for b, label in enumerate(labels):
        x = _episode_means(x_variant, x_reference, b)
        y = _episode_means(y_variant, y_reference, b)
        pairs = [(x[e][0] - x[e][1], y[e][0] - y[e][1]) for e in sorted(x.keys() & y.keys())]
        rho = p = None
        if len(pairs) >= 3:
            dx, dy = np.array(pairs).T
            if np.ptp(dx) > 0 and np.ptp(dy) > 0:
                result = spearmanr(dx, dy)
                rho, p = float(result.statistic), float(result.pvalue)
        rows.append({"age": label, "pairs": len(pairs), "rho": rho, "p": p})
    for row, p_holm in zip(rows, holm_adjusted([r["p"] for r in rows])):
        row["p_holm"] = p_holm
    return rows


def paired_outcome_rows(
    variant: list[list[np.ndarray]], reference: list[list[np.ndarray]], labels: Sequence[str]
) -> list[dict[str, Any]]:
    """One row per label and outcome: each filter's mean share of the label's detections
    with that outcome, the paired difference ± CI and the episodes where the variant's
    share is the larger.

    ``variant[e][b]`` and ``reference[e][b]`` are ``outcomes_by_age`` counts of episode
    ``e`` in row ``b`` (the same episodes in the same order).
    """
    rows = []
    for b, label in enumerate(labels):
        pairs = [(v[b] / v[b].sum(), r[b] / r[b].sum()) for v, r in zip(variant, reference) if v[b].sum() and r[b].sum()]
        for k, outcome in enumerate(DETECTION_OUTCOMES):
            ours = np.array([p[0][k] for p in pairs])
            theirs = np.array([p[1][k] for p in pairs])
            diff = mean_ci(ours - theirs)
            rows.append({
                "age": label, "outcome": outcome, "pairs": len(pairs),
                "variant_mean": float(ours.mean()) if pairs else None,
                "reference_mean": float(theirs.mean()) if pairs else None,
                "difference": diff.mean, "ci95": diff.ci_half_width, "variant_larger": int(np.sum(ours > theirs)),
                "variant_detections": int(sum(v[b].sum() for v in variant)),
            })  # fmt: skip
    return rows


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    parser = argparse.ArgumentParser(description="Association accuracy by the landmark's age, paired between two filters.")
    parser.add_argument("dirs", nargs="+", type=Path, help="results folders (bearing-slam run / ablate)")
    parser.add_argument("--variant", default="modified", help="filter name (default modified)")
    parser.add_argument("--reference", default="modified-no-diversified", help="filter name (default modified-no-diversified)")
    parser.add_argument("--edges", default=",".join(f"{e:g}" for e in DEFAULT_EDGES_S),
                        help="ascending lower edges of the age bins in seconds, the first 0 (default 0,1,3,10)")
    parser.add_argument("--outcomes", action="store_true",
                        help="also: each age bin's detections by outcome (scoring.DETECTION_OUTCOMES: associated "
                             "right, wrong, wrong with none of its id live; new right or a copy; ambiguous; "
                             "rejected), as shares paired between the two filters")
    parser.add_argument("--heading", action="store_true",
                        help="also: each filter's mean heading error [deg] at its decisions in each age bin, paired")
    parser.add_argument("--json", type=json_output, default=None, help="also write the table(s) to this JSON file")
    args = parser.parse_args(argv)
    try:
        edges = tuple(float(e) for e in args.edges.split(","))
    except ValueError:
        parser.error(f"--edges must be comma-separated numbers, got {args.edges!r}")
    if edges[0] != 0.0 or any(not math.isfinite(e) for e in edges) or any(b <= a for a, b in zip(edges, edges[1:])):
        parser.error(f"--edges must start at 0 and rise, finite, got {args.edges!r}")
    if args.variant == args.reference:
        parser.error("--variant and --reference name the same filter")
    # filter -> episode key -> the episode's log file (loaded only for the pairs found)
    found: dict[str, dict[tuple, Path]] = {args.variant: {}, args.reference: {}}
    try:
        for record, log_path in ok_records(args.dirs):
            if record.get("filter") in found:
                found[record["filter"]][tuple(record.get(f) for f in EPISODE_FIELDS)] = log_path
    except ValueError as exc:  # a folder without episodes.jsonl
        parser.error(str(exc))
    keys = sorted(set(found[args.variant]) & set(found[args.reference]), key=str)
    if not keys:
        parser.error(f"no episode that both {args.variant} and {args.reference} ran in those folders")

    def counts(log_path: Path) -> tuple[list[tuple[int, int]], list[np.ndarray] | None, list[tuple[float, int]] | None]:
        log = EpisodeLog.load(log_path)
        try:
            outcome, age_s = detection_outcomes(log)
            heading = None
            if args.heading:
                decided = is_decision(outcome)
                heading = sums_by_age(heading_errors_deg(log)[decided], age_s[decided], edges)
        except ValueError as exc:  # a log that lacks an array or holds an unknown code
            raise ValueError(f"episode log {log_path}: {exc}") from exc
        shares = shares_by_age(*decisions_from_outcomes(outcome, age_s), edges)
        return shares, (outcomes_by_age(outcome, age_s, edges) if args.outcomes else None), heading

    labels = bin_labels(edges) + [f"young (< {YOUNG_LANDMARK_S:g} s)", "all"]
    try:
        ours = [counts(found[args.variant][k]) for k in keys]
        theirs = [counts(found[args.reference][k]) for k in keys]
    except ValueError as exc:  # a damaged episode log, named
        parser.error(str(exc))
    rows = paired_rows([c[0] for c in ours], [c[0] for c in theirs], labels)
    print(f"{args.variant} against {args.reference}, {len(keys)} episodes: share of right decisions by the age "
          "of the detection's landmark (mean over episodes; difference paired, 95 % Student-t)")
    print(f"{'age':>14} {args.variant:>24} {args.reference:>24} {'difference':>18} {'larger':>7} {'decisions':>10}")
    for r in rows:
        if not r["pairs"]:
            print(f"{r['age']:>14} {'no decisions':>24}")
            continue
        half = "n/a" if r["ci95"] is None else f"{r['ci95']:.3f}"
        print(f"{r['age']:>14} {r['variant_mean']:>24.3f} {r['reference_mean']:>24.3f} "
              f"{r['difference']:>+10.3f} ± {half:>5} {r['variant_larger']:>3}/{r['pairs']:<3} {r['variant_decisions']:>10}")
    result: dict[str, Any] = {"variant": args.variant, "reference": args.reference, "episodes": len(keys), "rows": rows}
    if args.outcomes:
        outcome_rows = paired_outcome_rows([c[1] for c in ours], [c[1] for c in theirs], labels)
        print()
        print("share of the detections of each age bin by outcome (mean over episodes; difference paired, 95 % "
              "Student-t; decisions are the first five)")
        width = max(len(o) for o in DETECTION_OUTCOMES)
        print(f"{'age':>14} {'outcome':>{width}} {args.variant:>24} {args.reference:>24} {'difference':>18} {'larger':>7}")
        for r in outcome_rows:
            if not r["pairs"]:
                continue
            half = "n/a" if r["ci95"] is None else f"{r['ci95']:.4f}"
            print(f"{r['age']:>14} {r['outcome']:>{width}} {r['variant_mean']:>24.4f} {r['reference_mean']:>24.4f} "
                  f"{r['difference']:>+10.4f} ± {half:>6} {r['variant_larger']:>3}/{r['pairs']:<3}")
        result["outcome_rows"] = outcome_rows
    if args.heading:
        heading_rows = paired_rows([c[2] for c in ours], [c[2] for c in theirs], labels)
        correlations = paired_correlations([c[2] for c in ours], [c[2] for c in theirs],
                                           [c[0] for c in ours], [c[0] for c in theirs], labels)
        print()
        print("heading error at the decisions of each age bin, degrees (mean over the bin's decisions, then over "
              "episodes; difference paired, 95 % Student-t; Spearman's rho over the pairs between its difference and "
              "the difference in the share of right decisions, its p and that p Holm-adjusted over the rows)")
        print(f"{'age':>14} {args.variant:>24} {args.reference:>24} {'difference':>18} {'larger':>7} "
              f"{'rho (p, Holm p)':>24}")
        for r, c in zip(heading_rows, correlations):
            r["share_difference_rho"], r["share_difference_p"] = c["rho"], c["p"]
            r["share_difference_p_holm"] = c["p_holm"]
            if not r["pairs"]:
                print(f"{r['age']:>14} {'no decisions':>24}")
                continue
            half = "n/a" if r["ci95"] is None else f"{r['ci95']:.2f}"
            rho = "n/a" if c["rho"] is None else f"{c['rho']:+.2f} ({c['p']:.2g}, {c['p_holm']:.2g})"
            print(f"{r['age']:>14} {r['variant_mean']:>24.2f} {r['reference_mean']:>24.2f} "
                  f"{r['difference']:>+10.2f} ± {half:>5} {r['variant_larger']:>3}/{r['pairs']:<3} {rho:>24}")
        result["heading_rows"] = heading_rows
    if args.json is not None:
        write_json(args.json, result)
    return rows


if __name__ == "__main__":
    main()
