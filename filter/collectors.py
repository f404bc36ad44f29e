"""Per-update diagnostics as collectors (after the ``particles`` library's design).

The filter builds one ``StepRecord`` per ``update``; each collector reads the figure it
is named after and appends it. ``summary`` turns them into ``(T,)`` arrays, the
``SlamFilter.diagnostics`` mapping the scorer reads impoverishment from. A filter takes
collectors of its own beside these (``ParticleFilter(..., collectors=[...])``, the same
for ``FastSlam2``; ``collectors_with``): subclass ``Collector`` with a ``name`` and a
``fetch(record)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np


@dataclass(frozen=True)
class StepRecord:
    """What one update left behind, for the collectors.

    Attributes:
        ess_ratio: smallest ESS/N of the update's weightings (before resampling); the
            current ESS/N when no measurement was used; 0 when a weighting underflowed.
        unique_ancestor_ratio: distinct ancestors / N over the update's resamplings
            (1 when it did not resample).
        landmark_diversity: ``(L,)`` distinct particle values / N of each active landmark.
        pose: ``(N, 3)`` particle poses after the update.
        weights: ``(N,)`` normalised weights after the update.
        resampled: the update resampled at least once.
        weight_underflow: every weight underflowed in a weighting and was reset to uniform
            (a numerical failure: a cloud collapsed onto one particle shows as an
            ``ess_ratio`` near 1/N instead).
    """

    ess_ratio: float
    unique_ancestor_ratio: float
    landmark_diversity: np.ndarray
    pose: np.ndarray
    weights: np.ndarray
    resampled: bool
    weight_underflow: bool


@dataclass
class Collector:
    """Base collector: ``fetch`` one float from a ``StepRecord`` per update."""

    name: str = ""
    values: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        # A subclass that is no dataclass names itself by a class attribute (``name =
        # "mine"``), which the inherited ``__init__`` would otherwise shadow with "".
        declared = getattr(type(self), "name", "")
        if not self.name and declared != self.__dataclass_fields__["name"].default:
            self.name = declared

    def collect(self, record: StepRecord) -> None:
        """Append this step's figure."""
        self.values.append(float(self.fetch(record)))

    def fetch(self, record: StepRecord) -> float:
        """The figure of one step."""
        raise NotImplementedError


@dataclass
class ESSRatio(Collector):
    """Effective sample size / N."""

    name: str = "ess_ratio"

    def fetch(self, record: StepRecord) -> float:
        """``record.ess_ratio``."""
        return record.ess_ratio


@dataclass
class UniqueAncestorRatio(Collector):
    """Distinct resampling ancestors / N."""

    name: str = "unique_ancestor_ratio"

    def fetch(self, record: StepRecord) -> float:
        """``record.unique_ancestor_ratio``."""
        return record.unique_ancestor_ratio


@dataclass
class LandmarkDiversity(Collector):
    """Mean over active landmarks of distinct particle values / N (NaN with no landmark)."""

    name: str = "landmark_diversity"

    def fetch(self, record: StepRecord) -> float:
        """Mean of ``record.landmark_diversity`` ``(L,)``; NaN when ``L == 0``."""
        d = record.landmark_diversity
        return float(d.sum()) / d.size if d.size else float("nan")


@dataclass
class PositionSpread(Collector):
    """``sqrt(var x + var y)`` of the weighted particle positions, metres."""

    name: str = "position_spread_m"

    def fetch(self, record: StepRecord) -> float:
        """Weighted spread of ``record.pose[:, :2]`` ``(N, 2)``, metres (filter frame)."""
        w = record.weights
        xy = record.pose[:, :2]
        d = xy - w @ xy
        return math.sqrt(max(float(w @ np.einsum("ij,ij->i", d, d)), 0.0))


@dataclass
class HeadingSpread(Collector):
    """Circular standard deviation ``sqrt(-2 ln R)`` of the weighted headings, radians."""

    name: str = "heading_spread_rad"

    def fetch(self, record: StepRecord) -> float:
        """Circular standard deviation of ``record.pose[:, 2]`` ``(N,)``, radians."""
        resultant = abs(complex(record.weights @ np.exp(1j * record.pose[:, 2])))
        return math.sqrt(-2.0 * math.log(min(max(resultant, 1e-300), 1.0)))


@dataclass
class LandmarkCount(Collector):
    """Number of active landmarks."""

    name: str = "n_landmarks"

    def fetch(self, record: StepRecord) -> float:
        """``L``, the length of ``record.landmark_diversity``."""
        return float(record.landmark_diversity.size)


@dataclass
class Resampled(Collector):
    """1 when the update resampled, else 0."""

    name: str = "resampled"

    def fetch(self, record: StepRecord) -> float:
        """``record.resampled`` as 1.0 or 0.0."""
        return float(record.resampled)


@dataclass
class WeightUnderflow(Collector):
    """1 when every weight underflowed and was reset, else 0."""

    name: str = "weight_underflow"

    def fetch(self, record: StepRecord) -> float:
        """``record.weight_underflow`` as 1.0 or 0.0."""
        return float(record.weight_underflow)


def unique_ancestor_ratio(ancestors: np.ndarray | None, n_particles: int) -> float:
    """Distinct indices among an update's ``(N,)`` composed resampling ancestors, / N (1 when
    the update did not resample): ``StepRecord.unique_ancestor_ratio``."""
    if ancestors is None:
        return 1.0
    return np.count_nonzero(np.bincount(ancestors, minlength=n_particles)) / n_particles


def default_collectors() -> list[Collector]:
    """One of each collector, in the order of ``SlamFilter.diagnostics``' keys."""
    return [
        ESSRatio(),
        UniqueAncestorRatio(),
        LandmarkDiversity(),
        PositionSpread(),
        HeadingSpread(),
        LandmarkCount(),
        Resampled(),
        WeightUnderflow(),
    ]


def collectors_with(extra: Sequence[Collector] = ()) -> list[Collector]:
    """``default_collectors()`` followed by ``extra``: collectors of your own, each a fresh
    ``Collector`` whose ``fetch`` reads a ``StepRecord`` (its ``name`` the diagnostics key,
    logged by the runner as ``diag_<name>``).

    Raises:
        TypeError: an item that is not a ``Collector``.
        ValueError: a name that is empty or taken (by a default collector or another
            item), or a collector that already holds values or was given to another
            filter (one per filter: a shared one would mix two filters' steps).
    """
    if isinstance(extra, (str, bytes)) or not isinstance(extra, Iterable):
        raise TypeError(f"collectors must be a sequence of filter.collectors.Collector, got {type(extra).__name__} {extra!r}")
    extra = list(extra)  # an iterator is read twice below
    collectors = default_collectors()
    for item in extra:
        if not isinstance(item, Collector):
            raise TypeError(f"a collector must be a filter.collectors.Collector, got {type(item).__name__}")
        if not isinstance(item.name, str) or not item.name:
            raise ValueError(f"collector {type(item).__name__} needs a non-empty name (its diagnostics key)")
        if item.name in {c.name for c in collectors}:
            raise ValueError(f"collector name {item.name!r} is taken; the diagnostics keys are "
                             f"{', '.join(c.name for c in collectors)}")
        if item.values or getattr(item, "_given_to_a_filter", False):
            held = f"already holds {len(item.values)} values" if item.values else "is already another filter's"
            raise ValueError(f"collector {item.name!r} {held}: give each filter a fresh one")
        collectors.append(item)
    for item in extra:
        try:
            item._given_to_a_filter = True  # type: ignore[attr-defined]
        except AttributeError:  # a collector with __slots__: its values tell once it has run
            pass
    return collectors


def summary(collectors: list[Collector]) -> dict[str, np.ndarray]:
    """``{name: (T,) float64 array}`` of every collector."""
    return {c.name: np.asarray(c.values, dtype=np.float64) for c in collectors}
