"""The joint-state particle arrays and per-landmark bookkeeping of the particle filter.

Each particle is a whole state vector (paper eq. 4): a pose and every landmark. Landmark
slots have a fixed capacity ``C`` that doubles when full; ``active`` marks the slots in
use. Everything is in the filter frame (the robot's start pose), metres and radians.

Distinct-value tracking: ``lineage[c, n]`` is a label such that two particles hold the
same value of landmark slot ``c`` exactly when their labels are equal. Resampling gathers
labels with the particles, the crossover gives each moved particle a fresh label
(``N + n``), initialisation gives all ``N`` distinct labels, and ``canonicalise`` maps the
labels back into ``[0, N)`` (each group labelled by the index of one of its members) and
counts the groups, in O(N C) without sorting. Labels are int32 (half the memory traffic of
intp; ``2 N C`` must stay below 2^31, checked at allocation), and only the active prefix
of the slots (rows ``[0, hi)``, ``hi`` = highest active slot + 1; slots fill from the lowest
free index) is gathered and relabelled: an inactive row is rewritten when its slot is
initialised. With ``track_diversity=False`` none of this runs (and ``distinct`` is
meaningless).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LandmarkBook:
    """Per-landmark bookkeeping of the active landmarks, in ascending id order.

    Attributes:
        ids: ``(L,)`` int64 stable landmark ids.
        partner_ids: ``(L,)`` int64 id of the near/far pair partner, -1 when unpaired.
        capital: ``(L,)`` int64 hit-count / gambler's capital (§7).
        confirmed: ``(L,)`` bool, reached the goal capital.
        quality: ``(L,)`` float64, ``Q`` of the landmark's last pairing (1 initially).
        created_step: ``(L,)`` int64, index of the update that created it.
    """

    ids: np.ndarray
    partner_ids: np.ndarray
    capital: np.ndarray
    confirmed: np.ndarray
    quality: np.ndarray
    created_step: np.ndarray


class ParticleState:
    """Particle arrays (``N`` particles, ``C`` landmark slots) and landmark bookkeeping.

    Attributes:
        pose: ``(N, 3)`` ``[x, y, phi]``.
        landmarks: ``(N, C, 2)`` landmark positions; only active slots are meaningful.
        log_weights: ``(N,)`` unnormalised log weights.
        lineage: ``(C, N)`` distinct-value labels (see module doc).
        distinct: ``(C,)`` distinct particle values per slot after ``canonicalise``.
        active, ids, partner, capital, confirmed, quality, created_step: ``(C,)`` slot
            bookkeeping (``partner`` holds the partner's *id*, -1 for none).
        templates: ``(C, H, T)`` float32 stored appearance templates, or None when the
            filter does not use appearance.
    """

    def __init__(
        self, n_particles: int, capacity: int, template_shape: tuple[int, int] | None, track_diversity: bool = True
    ) -> None:
        n = n_particles
        self.n = n
        self.track_diversity = track_diversity
        self.pose = np.zeros((n, 3))
        self.log_weights = np.zeros(n)
        self.template_shape = template_shape
        self._allocate(capacity)

    def _allocate(self, capacity: int) -> None:
        n = self.n
        self.landmarks = np.zeros((n, capacity, 2))
        if 2 * n * capacity >= 2**31:
            raise ValueError(f"{n} particles x {capacity} landmark slots exceed the int32 lineage labels")
        self.lineage = np.broadcast_to(np.arange(n, dtype=np.int32), (capacity, n)).copy()
        self.distinct = np.zeros(capacity, dtype=np.int64)
        self.active = np.zeros(capacity, dtype=bool)
        self.ids = np.full(capacity, -1, dtype=np.int64)
        self.partner = np.full(capacity, -1, dtype=np.int64)
        self.capital = np.zeros(capacity, dtype=np.int64)
        self.confirmed = np.zeros(capacity, dtype=bool)
        self.quality = np.ones(capacity)
        self.created_step = np.zeros(capacity, dtype=np.int64)
        self.templates = (
            None if self.template_shape is None else np.zeros((capacity, *self.template_shape), np.float32)
        )
        self._rows = self.lineage.copy()  # (C, N): row index n in every slot
        self._offsets = (np.arange(capacity, dtype=np.int32) * np.int32(2 * n))[:, None]
        self._rep = np.empty(capacity * 2 * n, dtype=np.int32)

    @property
    def capacity(self) -> int:
        """Number of landmark slots ``C``."""
        return int(self.active.size)

    def active_slots(self) -> np.ndarray:
        """``(A,)`` indices of the active slots in ascending landmark-id order."""
        slots = np.flatnonzero(self.active)
        return slots[np.argsort(self.ids[slots], kind="stable")]

    def slots_of(self, landmark_ids: np.ndarray) -> np.ndarray:
        """Slot indices holding the (active) ``landmark_ids``."""
        slots = self.active_slots()
        return slots[np.searchsorted(self.ids[slots], landmark_ids)]

    def allocate(self, count: int) -> np.ndarray:
        """``(count,)`` free slot indices, doubling the capacity as often as needed."""
        free = np.flatnonzero(~self.active)
        while free.size < count:
            self._grow()
            free = np.flatnonzero(~self.active)
        return free[:count]

    def _grow(self) -> None:
        old = self.capacity
        saved = {
            name: getattr(self, name)
            for name in ("landmarks", "lineage", "distinct", "active", "ids", "partner",
                         "capital", "confirmed", "quality", "created_step", "templates")
        }
        self._allocate(2 * old)
        self.landmarks[:, :old] = saved["landmarks"]
        self.lineage[:old] = saved["lineage"]
        for name in ("distinct", "active", "ids", "partner", "capital", "confirmed", "quality", "created_step"):
            getattr(self, name)[:old] = saved[name]
        if self.templates is not None:
            self.templates[:old] = saved["templates"]

    def active_end(self) -> int:
        """``hi``: one past the highest active slot (0 when none is active)."""
        active = np.flatnonzero(self.active)
        return int(active[-1]) + 1 if active.size else 0

    def resample(self, ancestors: np.ndarray) -> None:
        """Replace every particle by a copy of ``ancestors[n]`` (fancy indexing copies)."""
        self.pose = self.pose[ancestors]
        self.landmarks = self.landmarks[ancestors]
        hi = self.active_end()
        # np.take keeps the rows C-contiguous; lineage[:, ancestors] would not be, and every
        # later pass over it would then stride across memory.
        if self.track_diversity and hi:
            self.lineage[:hi] = np.take(self.lineage[:hi], ancestors, axis=1)
        self.log_weights = np.zeros(self.n)

    def canonicalise(self) -> None:
        """Relabel ``lineage`` into ``[0, N)`` and count the distinct values of each active slot."""
        hi = self.active_end()
        if hi == 0 or not self.track_diversity:
            return
        key = self.lineage[:hi] + self._offsets[:hi]
        rows = self._rows[:hi]
        # Any member may end up as a group's representative; all members then read it.
        self._rep[key.ravel()] = rows.ravel()
        self.lineage[:hi] = self._rep[key]
        self.distinct[:hi] = np.count_nonzero(self.lineage[:hi] == rows, axis=1)

    def book(self) -> LandmarkBook:
        """Bookkeeping of the active landmarks in ascending id order (copies)."""
        s = self.active_slots()
        return LandmarkBook(
            ids=self.ids[s].copy(),
            partner_ids=self.partner[s].copy(),
            capital=self.capital[s].copy(),
            confirmed=self.confirmed[s].copy(),
            quality=self.quality[s].copy(),
            created_step=self.created_step[s].copy(),
        )
