"""Means and confidence intervals over seeds, and paired differences between two filters.

What every table of this project reports: a score's mean over the episodes (seeds) of a
group with its two-sided 95 % Student-t interval (``mean_ci``), and the difference of one
score between two filters over the episodes both ran, paired by env episode, so the same
world, route and env noise (``paired_difference``). Null, NaN and inf values are left out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Mapping, Sequence

import numpy as np
from scipy import stats

CONFIDENCE = 0.95


@dataclass(frozen=True)
class Interval:
    """Mean and two-sided confidence interval of a sample.

    Attributes:
        n: number of finite values used.
        mean: their mean (None when ``n == 0``).
        ci_half_width: half-width of the ``CONFIDENCE`` Student-t interval, None when
            ``n < 2`` (a single seed says nothing about the spread).
    """

    n: int
    mean: float | None
    ci_half_width: float | None


#: How many decimals ``interval_decimals`` may add to a column's.
MAX_EXTRA_DECIMALS = 3


def interval_decimals(half_width: float | None, decimals: int) -> int:
    """Decimals to show an interval's mean and half-width with: ``decimals``, or more when a
    nonzero half-width would print as zero at ``decimals`` (``± 0.00`` reads as no
    uncertainty, and hides whether the interval reaches 0): enough for its first
    significant digit, at most ``MAX_EXTRA_DECIMALS`` more. A half-width too small to show
    even then (rounding noise, ~1e-17 where every difference is the same) keeps
    ``decimals``: more zeros would say nothing more."""
    if half_width is None or not math.isfinite(half_width) or half_width == 0.0:
        return decimals
    if float(f"{abs(half_width):.{decimals}f}") != 0.0:
        return decimals
    wider = min(decimals + MAX_EXTRA_DECIMALS, -math.floor(math.log10(abs(half_width))))
    return wider if float(f"{abs(half_width):.{wider}f}") != 0.0 else decimals


def format_number(value: float, decimals: int, signed: bool = False) -> str:
    """``decimals`` fixed decimals; 3 significant digits with an exponent from 1e5 up
    (a diverged NEES would otherwise fill the cell); ``signed``: with its sign, ``+`` too
    (a paired difference)."""
    sign = "+" if signed else ""
    return f"{value:{sign}.3g}" if abs(value) >= 1e5 else f"{value:{sign}.{decimals}f}"


def finite_values(values: Iterable[float | str | None]) -> np.ndarray:
    """The scores ``mean_ci`` counts, as float64: null, empty, NaN and inf dropped."""
    arr = np.array([np.nan if v is None or v == "" else float(v) for v in values], dtype=np.float64)
    return arr[np.isfinite(arr)]


def mean_ci(values: Iterable[float | None], confidence: float = CONFIDENCE) -> Interval:
    """Mean and Student-t confidence interval over seeds; null/NaN values are dropped.

    ``half = t_{(1 + confidence) / 2, n - 1} * s / sqrt(n)`` with ``s`` the sample
    standard deviation (``ddof = 1``).

    Raises:
        ValueError: ``confidence`` outside (0, 1).
    """
    if not (0.0 < confidence < 1.0):
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")
    arr = finite_values(values)
    n = int(arr.size)
    if n == 0:
        return Interval(0, None, None)
    mean = float(arr.mean())
    if n == 1:
        return Interval(1, mean, None)
    sem = float(arr.std(ddof=1)) / math.sqrt(n)
    half = float(stats.t.ppf(0.5 * (1.0 + confidence), df=n - 1)) * sem
    return Interval(n, mean, half)


@dataclass(frozen=True)
class PairedDifference:
    """``variant - reference`` of one score over the episodes both ran: the same scenario,
    seed, root seed and step cap, so the same world, route and env noise.

    Attributes:
        n_pairs: episodes where both have a finite value.
        reference_mean, variant_mean: the two means over those pairs (None when none).
        difference: mean and CI of ``variant - reference`` over the pairs, or with
            ``by_seed`` over the seeds (``difference.n`` of them).
        n_larger, n_smaller: pairs (with ``by_seed``: seeds) where the variant's value is
            larger, smaller.
    """

    n_pairs: int
    reference_mean: float | None
    variant_mean: float | None
    difference: Interval
    n_larger: int
    n_smaller: int


def paired_difference(
    rows: Sequence[Mapping], reference: str, variant: str, field: str, by_seed: bool = False
) -> PairedDifference:
    """``PairedDifference`` of ``field`` between filters ``reference`` and ``variant`` over
    the ``ok`` rows, paired by env episode: scenario, seed, root seed and step cap (the
    measurement source may differ: the same episode seen through another source).

    ``by_seed``: the interval is taken over seeds, not pairs: each seed (seed and root
    seed) contributes the mean of its pairs' differences. The episodes of one seed share
    their noise streams in every world (the env spawns them from the seeds alone), so
    the pairs of one seed are not independent draws; the seeds are.
    """
    def by_pair(name: str) -> dict[tuple, float]:
        out = {}
        for r in rows:
            value = r.get(field)
            if r["filter"] == name and r.get("status") == "ok" and value not in (None, ""):
                if math.isfinite(float(value)):
                    out[(r["scenario"], int(r["seed"]), r.get("root_seed"), r.get("max_steps"))] = float(value)
        return out

    ref, var = by_pair(reference), by_pair(variant)
    keys = sorted(set(ref) & set(var))
    diffs = np.array([var[k] - ref[k] for k in keys], dtype=np.float64)
    if by_seed:
        seeds: dict[tuple, list[float]] = {}
        for k, d in zip(keys, diffs):
            seeds.setdefault(k[1:3], []).append(float(d))
        diffs = np.array([np.mean(v) for v in seeds.values()])
    return PairedDifference(
        n_pairs=len(keys),
        reference_mean=float(np.mean([ref[k] for k in keys])) if keys else None,
        variant_mean=float(np.mean([var[k] for k in keys])) if keys else None,
        difference=mean_ci(diffs.tolist()),
        n_larger=int(np.sum(diffs > 0)),
        n_smaller=int(np.sum(diffs < 0)),
    )
