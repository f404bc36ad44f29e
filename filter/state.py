"""The joint-state particle arrays and per-landmark bookkeeping of the particle filter.

Each particle is a whole state vector (paper eq. 4): a pose and every landmark. Landmark
slots have a fixed capacity ``C`` that doubles when full; ``active`` marks the slots in
use. Everything is in the filter frame (the robot's start pose), metres and radians.

The landmark particles are stored slot-major, as complex numbers ``x + iy``: ``lm[c, n]``
is particle ``n``'s landmark ``c``, and ``landmarks`` views the same memory as ``(N, R, 2)``.
Every per-landmark pass (the likelihood of the associated landmarks, the association
sub-sample, the crossover, the estimates) then reads contiguous rows; with the
particle-major ``(N, C, 2)`` layout each of them strided across the whole array, one
cache miss per particle (measured: the likelihood of 8 landmarks at N = 1000 took 0.5 ms
in a filter step against 0.1 ms with the array in cache). Resampling gathers the rows of
the active prefix (rows ``[0, hi)``, ``hi`` = highest active slot + 1; slots fill from
the lowest free index), so ``lm`` and ``keys`` hold ``R`` rows, ``hi <= R <= C``: rows
past the prefix are dropped by resampling and restored when a slot beyond them is
activated.

Distinct-value tracking: each landmark slot ``c`` keeps, per particle, a label such that
two particles hold the same value of that landmark when their labels are equal, and
different values when they are not, but for one case: a crossover child that rounds onto
another particle's value (parents a few ulps apart, a collapsed landmark) gets a label of
its own, so ``distinct`` can count one value twice. Measured (helper 106): never on
Office's route (modified, N = 20, 50 and 200, 0 of 916 steps); at ``crossover_prob = 0.6``
and N = 10 in a ring world, 35 of 300 steps, by up to 4. Comparing values would need a
sort per landmark, which this bookkeeping exists to avoid.
Labels live in ``[0, (B + 1) N)`` (``B = RELABEL_EVERY``) and are stored offset by the
slot's table row, ``keys[c, n] = W c + label`` (``W >= (B + 1) N``), so that every
slot's labels index one flat table without a per-step addition. Resampling gathers keys
with the particles; initialisation gives all ``N`` distinct labels ``0 .. N-1``; the
crossover gives each particle it moves a fresh label ``b N + n`` in the current *band*
``b`` (1 to ``B``), which no particle of the slot can hold. ``count_distinct`` marks the
labels in use in a boolean table and counts them per slot (one scatter over the active
prefix of the slots, rows ``[0, hi)``, and a popcount of the table); every ``B`` bands it
also relabels the keys back into ``[0, N)`` (each group labelled by one member's index)
so that the bands can be reused. No sort anywhere. With ``track_diversity=False`` none
of this runs (and ``distinct`` is meaningless).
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


#: Crossover label bands between two relabellings (see the module doc).
RELABEL_EVERY = 4

_BOOK_FIELDS = ("distinct", "active", "ids", "partner", "capital", "confirmed", "quality", "created_step", "true_id")


class ParticleState:
    """Particle arrays (``N`` particles, ``C`` landmark slots) and landmark bookkeeping.

    Attributes:
        pose: ``(N, 3)`` ``[x, y, phi]``.
        lm: ``(R, N)`` complex128 landmark positions ``x + iy`` (see module doc); only
            active slots are meaningful.
        log_weights: ``(N,)`` unnormalised log weights.
        keys: ``(R', N)`` intp distinct-value labels offset by ``W c`` (see module doc),
            ``hi <= R' <= C`` rows like ``lm`` (no rows with ``track_diversity=False``).
        distinct: ``(C,)`` distinct particle values per slot after ``count_distinct``.
        active, ids, partner, capital, confirmed, quality, created_step: ``(C,)`` slot
            bookkeeping (``partner`` holds the partner's *id*, -1 for none). Change
            ``active`` and ``ids`` only through ``activate`` / ``deactivate``, which keep
            the cached slot order.
        true_id: ``(C,)`` env landmark id the slot was created from under known
            association (``FilterConfig.association = "known"``), else -1.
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
        self.lm = np.zeros((capacity, n), dtype=np.complex128)
        # Table row width: room for B + 1 label bands, a multiple of 8 for the popcount.
        width = -(-(RELABEL_EVERY + 1) * n // 8) * 8
        self._width = width
        rows = capacity if self.track_diversity else 0
        # Read-only: every slot's keys when each particle holds its own value (the
        # relabelling's targets, kept rather than rebuilt each time).
        self._own = (np.arange(rows, dtype=np.intp) * width)[:, None] + np.arange(n, dtype=np.intp)
        self._own.flags.writeable = False
        self.keys = self._own.copy()
        self._band = 1
        self._band_used = False
        self._in_use = np.zeros(rows * width, dtype=bool)
        self._rep = np.empty(rows * width, dtype=np.intp)
        self.distinct = np.zeros(capacity, dtype=np.int64)
        self.active = np.zeros(capacity, dtype=bool)
        self.ids = np.full(capacity, -1, dtype=np.int64)
        self.partner = np.full(capacity, -1, dtype=np.int64)
        self.capital = np.zeros(capacity, dtype=np.int64)
        self.confirmed = np.zeros(capacity, dtype=bool)
        self.quality = np.ones(capacity)
        self.created_step = np.zeros(capacity, dtype=np.int64)
        self.true_id = np.full(capacity, -1, dtype=np.int64)
        self.templates = (
            None if self.template_shape is None else np.zeros((capacity, *self.template_shape), np.float32)
        )
        self._refresh_slots()

    @property
    def landmarks(self) -> np.ndarray:
        """``(N, R, 2)`` float64 view of ``lm`` (``[..., 0]`` x, ``[..., 1]`` y), no copy."""
        return self.lm.view(np.float64).reshape(self.lm.shape[0], self.n, 2).transpose(1, 0, 2)

    @property
    def capacity(self) -> int:
        """Number of landmark slots ``C``."""
        return int(self.active.size)

    def _refresh_slots(self) -> None:
        slots = np.flatnonzero(self.active)
        self._hi = int(slots[-1]) + 1 if slots.size else 0
        self._slots = slots[np.argsort(self.ids[slots], kind="stable")]
        self._slots.flags.writeable = False

    def active_slots(self) -> np.ndarray:
        """``(A,)`` indices of the active slots in ascending landmark-id order (read-only)."""
        return self._slots

    def active_end(self) -> int:
        """``hi``: one past the highest active slot (0 when none is active)."""
        return self._hi

    def slots_of(self, landmark_ids: np.ndarray) -> np.ndarray:
        """Slot indices holding the (active) ``landmark_ids``."""
        return self._slots[np.searchsorted(self.ids[self._slots], landmark_ids)]

    def allocate(self, count: int) -> np.ndarray:
        """``(count,)`` free slot indices, doubling the capacity as often as needed."""
        free = np.flatnonzero(~self.active)
        while free.size < count:
            self._grow()
            free = np.flatnonzero(~self.active)
        return free[:count]

    def activate(self, slots: np.ndarray, ids: np.ndarray) -> None:
        """Mark ``slots`` active with landmark ``ids``; every particle's value counts as distinct."""
        self.active[slots] = True
        self.ids[slots] = ids
        if slots.size and slots.max() >= self.lm.shape[0]:
            self.lm = np.concatenate([self.lm, np.zeros((self.capacity - self.lm.shape[0], self.n), np.complex128)])
        if self.track_diversity:
            if slots.size and slots.max() >= self.keys.shape[0]:
                self.keys = np.concatenate([self.keys, self._own[self.keys.shape[0] :]])
            self.keys[slots] = self._own[slots]
        self.distinct[slots] = self.n
        self._refresh_slots()

    def deactivate(self, slots: np.ndarray) -> None:
        """Free ``slots`` (their ids become -1)."""
        self.active[slots] = False
        self.ids[slots] = -1
        self._refresh_slots()

    def _grow(self) -> None:
        old = self.capacity
        saved = {name: getattr(self, name) for name in ("lm", "keys", "templates", *_BOOK_FIELDS)}
        band, band_used = self._band, self._band_used
        self._allocate(2 * old)
        self._band, self._band_used = band, band_used
        self.lm[: saved["lm"].shape[0]] = saved["lm"]
        self.keys[: saved["keys"].shape[0]] = saved["keys"]
        for name in _BOOK_FIELDS:
            getattr(self, name)[:old] = saved[name]
        if self.templates is not None:
            self.templates[:old] = saved["templates"]
        self._refresh_slots()

    def resample(self, ancestors: np.ndarray) -> None:
        """Replace every particle by a copy of ``ancestors[n]`` (fancy indexing copies)."""
        self.pose = self.pose[ancestors]
        hi = self._hi
        # np.take along the rows keeps the result C-contiguous and is no slower than
        # lm[:hi, ancestors]. Measured against a row gather of the particle-major layout:
        # as fast at N = 5000, M = 40; ~1.5x at N = 1000, M = 200 (the price of the
        # layout that makes every per-landmark pass contiguous).
        self.lm = np.take(self.lm[:hi], ancestors, axis=1)
        if self.track_diversity and hi:
            self.keys = np.take(self.keys[:hi], ancestors, axis=1)
        self.log_weights = np.zeros(self.n)

    def mark_moved(self, slots: np.ndarray, index: np.ndarray, changed: np.ndarray) -> None:
        """Give fresh labels to the landmark particles the crossover changed.

        Args:
            slots: ``(A,)`` the crossed slots.
            index: ``(A, P)`` flat indices ``N c + n`` (slot ``c = slots[a]``, particle
                ``n``) into ``lm``.
            changed: ``(A, P)`` bool: that landmark particle's value was changed.
        """
        if not self.track_diversity or not changed.any():
            return
        # Fresh label b N + n, key W c + b N + n = (N c + n) + (W - N) c + b N: nothing in
        # the slot holds band b yet.
        fresh = index + ((self._width - self.n) * slots + self._band * self.n)[:, None]
        self.keys.reshape(-1)[index[changed]] = fresh[changed]
        self._band_used = True

    def count_distinct(self) -> None:
        """Count the distinct values of each active slot into ``distinct`` (relabelling
        the keys into ``[0, N)`` once every ``RELABEL_EVERY`` crossover bands)."""
        hi = self._hi
        if hi == 0 or not self.track_diversity:
            return
        keys = self.keys[:hi]
        in_use = self._in_use[: hi * self._width]
        in_use[:] = False
        in_use[keys] = True
        # One byte per label: the set bits of the table's 64-bit words count the labels.
        self.distinct[:hi] = np.bitwise_count(in_use.view(np.uint64)).reshape(hi, -1).sum(axis=1)
        if not self._band_used:
            return
        self._band_used = False
        if self._band < RELABEL_EVERY:
            self._band += 1
            return
        self._band = 1
        # Any member may end up as a group's representative; all members then read it.
        self._rep[keys] = self._own[:hi]
        self.keys = np.take(self._rep, keys)

    def book(self) -> LandmarkBook:
        """Bookkeeping of the active landmarks in ascending id order (copies)."""
        s = self._slots
        return LandmarkBook(
            ids=self.ids[s].copy(),
            partner_ids=self.partner[s].copy(),
            capital=self.capital[s].copy(),
            confirmed=self.confirmed[s].copy(),
            quality=self.quality[s].copy(),
            created_step=self.created_step[s].copy(),
        )
