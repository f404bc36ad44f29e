"""Data association (Kwok & Rad §5): hysteresis nearest neighbour, diversified, appearance.

The test statistic of detection ``k`` against landmark ``m`` is ``eta = nu^2 / sigma^2``
with ``nu`` the wrapped bearing innovation and ``sigma^2`` the innovation variance: the
detection's bearing variance plus the variance of the landmark's predicted bearing over
the particle sub-sample. ``nearest`` (§5.1) takes ``nu`` from the predicted bearing of the
mean pose and mean landmark; ``diversified`` (§5.2) takes the smallest ``eta`` over the
sub-sample's particles (robot and landmark parts together).

Hysteresis: ``eta < gate_accept`` (γ1) associates; ``eta > gate_new`` (γ2) against every
candidate landmark makes a new landmark; anything else is ambiguous and unused.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from envs.camera import wrap_angle
from filter.interface import AMBIGUOUS, APPEARANCE_REJECTED, NEW_LANDMARK


_TWO_PI = 2.0 * np.pi


def wrap_near(angle: np.ndarray) -> np.ndarray:
    """``envs.camera.wrap_angle`` for angles in (-3 pi, 3 pi], e.g. sums or differences of a
    few wrapped angles: one conditional shift by 2 pi (several times cheaper than the
    general ``np.mod``; equal to it up to rounding). Falls back to ``wrap_angle`` when
    any value lies outside that range (or is not finite).
    """
    a = np.asarray(angle, dtype=np.float64)
    if a.size and not np.abs(a).max() <= 3.0 * np.pi:
        return wrap_angle(a)
    return wrap_within_3pi(a)


def wrap_within_3pi(angle: np.ndarray) -> np.ndarray:
    """``wrap_near`` for angles known to lie in (-3 pi, 3 pi] (sums and differences of up
    to three wrapped angles), without its range check; NaN stays NaN."""
    out = angle - _TWO_PI * (angle > np.pi)
    out += _TWO_PI * (out <= -np.pi)
    return out


def predicted_bearings(pose: np.ndarray, landmarks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Robot-frame bearing (eq. 3, wrapped) and range of landmarks from poses.

    Args:
        pose: ``(..., 3)`` poses, broadcast against ``landmarks[..., 0]``; e.g. ``(N, 1, 3)``
            with ``(N, M, 2)`` landmarks.
        landmarks: ``(..., 2)`` positions, same frame.

    Returns:
        ``(bearing_rad, range_m)``, each of the broadcast shape.
    """
    dx = landmarks[..., 0] - pose[..., 0]
    dy = landmarks[..., 1] - pose[..., 1]
    return wrap_near(np.arctan2(dy, dx) - pose[..., 2]), np.hypot(dx, dy)


def bearing_innovation(bearing_rad: np.ndarray, pose: np.ndarray, landmarks: np.ndarray) -> np.ndarray:
    """Wrapped innovation ``z - h(x)`` (eq. 3) of ``P`` bearings for every particle.

    Args:
        bearing_rad: ``(P,)`` measured bearings.
        pose: ``(N, 3)`` particle poses.
        landmarks: ``(P, N)`` complex ``x + iy``, the paired landmark of each bearing, per
            particle (slot-major, as ``ParticleState.lm``).

    Returns:
        ``(P, N)`` in (-pi, pi]; one wrap and no range, as the weighting needs nothing else.
    """
    offset = landmarks - (pose[:, 0] + 1j * pose[:, 1])[None, :]
    pred = np.arctan2(offset.imag, offset.real)
    return wrap_within_3pi(bearing_rad[:, None] - pred + pose[None, :, 2])


def circular_mean(angles: np.ndarray, axis: int = 0, weights: np.ndarray | None = None) -> np.ndarray:
    """Mean direction of angles along ``axis`` (optionally weighted), in (-pi, pi]."""
    s = np.average(np.sin(angles), axis=axis, weights=weights)
    c = np.average(np.cos(angles), axis=axis, weights=weights)
    # arctan2 gives -pi for a sine sum of -0.0 or one rounding to it (headings at +-pi:
    # pi and -pi + 1 ulp average to exactly -pi); the convention keeps +pi. Only -pi is
    # replaced, every other value stays bit for bit.
    mean = np.arctan2(s, c)
    return np.where(mean == -np.pi, np.pi, mean)


def stratified_subsample(n: int, size: int, rng: np.random.Generator) -> np.ndarray:
    """``(size,)`` ascending distinct particle indices, one drawn uniformly from each of
    ``size`` equal strata of ``[0, n)`` (``size <= n``).

    Every particle is included with probability ~``size / n``, as in a simple random
    sample without replacement; after resampling, copies of one ancestor sit next to each
    other, so the strata also spread the sub-sample over the ancestors. One draw of
    ``size`` uniforms, no shuffle of ``n``.
    """
    start, width = _strata(n, size)
    # u < 1 keeps u * width below width: for an integer width < 2^53 the product of the
    # largest double below 1 and width rounds to less than width.
    return start + (rng.random(size) * width).astype(np.int64)


@functools.lru_cache(maxsize=16)
def _strata(n: int, size: int) -> tuple[np.ndarray, np.ndarray]:
    """``(start, width)``, each ``(size,)`` read-only: the strata of ``stratified_subsample``
    (a filter draws from the same strata every step)."""
    edges = (np.arange(size + 1) * n) // size
    start, width = edges[:-1], np.diff(edges)
    start.flags.writeable = width.flags.writeable = False
    return start, width


@dataclass(frozen=True)
class SightLines:
    """Landmarks as seen from each particle of the association sub-sample (robot frame).

    Landmark-major: row ``w`` holds landmark ``w`` seen from the ``S`` particles, so every
    reduction over the sub-sample runs along contiguous memory.

    Attributes:
        bearing: ``(W, S)`` bearings in (-pi, pi], positive left.
        range2: ``(W, S)`` squared ranges, m^2.
        mean_direction: ``(2, W)`` mean over the sub-sample of the sight lines' unit
            vectors ``[cos, sin]`` (its angle is the circular mean bearing).
    """

    bearing: np.ndarray
    range2: np.ndarray
    mean_direction: np.ndarray

    def landmarks(self, keep: np.ndarray) -> "SightLines":
        """The sight lines of the landmarks ``keep`` (a ``(W,)`` mask or indices)."""
        return SightLines(self.bearing[keep], self.range2[keep], self.mean_direction[:, keep])


def sight_lines(pose: np.ndarray, landmarks: np.ndarray) -> SightLines:
    """Sight lines of ``W`` landmarks from ``S`` poses.

    Args:
        pose: ``(S, 3)`` poses.
        landmarks: ``(W, S)`` complex ``x + iy``: landmark ``w`` of sub-sample particle ``s``.

    The offsets are turned into the robot frame as complex numbers, one multiplication by
    ``exp(-i phi)``; the one angle function on the ``(W, S)`` arrays is a contiguous
    ``arctan2`` (numpy's float64 ``cos``, ``sin`` and ``hypot`` are not vectorised and
    cost several times an ``arctan2``).
    """
    offset = landmarks - (pose[:, 0] + 1j * pose[:, 1])[None, :]
    offset *= np.exp(-1j * pose[:, 2])[None, :]
    forward = offset.real.copy()
    left = offset.imag.copy()
    range2 = forward * forward
    range2 += left * left
    inv_range = 1.0 / np.sqrt(np.maximum(range2, 1e-300))
    s_count = range2.shape[1]
    mean_direction = np.stack([np.einsum("ws,ws->w", forward, inv_range), np.einsum("ws,ws->w", left, inv_range)])
    mean_direction /= s_count
    return SightLines(np.arctan2(left, forward), range2, mean_direction)


def eta_matrix(
    bearing_rad: np.ndarray,
    variance_rad2: np.ndarray,
    sample_bearings: np.ndarray,
    mean_bearings: np.ndarray | None,
) -> np.ndarray:
    """Association statistic ``eta`` for ``K`` detections against ``W`` landmarks.

    Args:
        bearing_rad: ``(K,)`` measured bearings.
        variance_rad2: ``(K,)`` measurement variances.
        sample_bearings: ``(S, W)`` predicted bearings of the sub-sample's particles.
        mean_bearings: ``(W,)`` predicted bearings of the mean state for ``nearest``, or
            None for ``diversified`` (best over the sub-sample).

    Returns:
        ``(K, W)`` float64.
    """
    b = np.ascontiguousarray(wrap_near(np.asarray(sample_bearings, dtype=np.float64)).T)
    sight = SightLines(b, np.ones(b.shape), np.stack([np.cos(b).mean(axis=1), np.sin(b).mean(axis=1)]))
    return eta_from_sight(bearing_rad, variance_rad2, sight, mean_bearings)


def eta_from_sight(
    bearing_rad: np.ndarray,
    variance_rad2: np.ndarray,
    sight: SightLines,
    mean_bearings: np.ndarray | None,
    cutoff: float | None = None,
) -> np.ndarray:
    """``eta_matrix`` from the sub-sample's ``SightLines``.

    ``sigma^2`` adds the spread of the predicted bearing about its circular mean (the
    mean square of the wrapped deviation) to each detection's variance. For
    ``diversified``, ``|nu|`` is the angular distance from each bearing to the nearest
    sub-sample bearing (``nearest_on_circle``).

    With a ``cutoff`` (``diversified`` only), a pairing whose ``eta`` is proven to exceed
    it is returned as ``+inf`` without its nearest bearing being searched: on the circle
    ``|nu| >= d(z, centre) - max_s d(bearing_s, centre)``. Every other entry is exact, so
    gates at or below ``cutoff`` decide as without it.
    """
    centre = np.arctan2(sight.mean_direction[1], sight.mean_direction[0])
    deviation = circle_distance(sight.bearing, centre[:, None])
    reach = deviation.max(axis=1) if cutoff is not None and mean_bearings is None else None
    deviation *= deviation
    sigma2 = variance_rad2[:, None] + deviation.sum(axis=1) / deviation.shape[1]
    if mean_bearings is not None:
        nu = wrap_within_3pi(bearing_rad[:, None] - mean_bearings[None, :])
    elif reach is None:
        nu = nearest_on_circle(bearing_rad, sight.bearing).T
    else:
        bound = circle_distance(bearing_rad[:, None], centre[None, :]) - reach[None, :]
        # The margin covers the rounding of the bound (absolute ~1e-15 rad).
        with np.errstate(divide="ignore", invalid="ignore"):
            far = (bound > 1e-12) & ((bound - 1e-12) ** 2 / sigma2 > cutoff)
        near_k, near_w = np.nonzero(~far)
        nu = np.full(far.shape, np.inf)
        nu[near_k, near_w] = circle_distance(bearing_rad[near_k, None], sight.bearing[near_w]).min(axis=1)
    return nu * nu / sigma2


def circle_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``|wrap(a - b)|`` in [0, pi] for angles ``a``, ``b`` in (-pi, pi] (broadcast)."""
    d = np.abs(a - b)
    return np.minimum(d, _TWO_PI - d, out=d)


def nearest_on_circle(query_rad: np.ndarray, points_rad: np.ndarray) -> np.ndarray:
    """Angular distance from each query to the nearest of each row's points.

    Args:
        query_rad: ``(K,)`` angles in (-pi, pi].
        points_rad: ``(W, S)`` angles in (-pi, pi], ``S >= 1``.

    Returns:
        ``(W, K)`` distances in [0, pi]: ``min_s |wrap(query_k - points_ws)|``, exact.

    Each row is sorted once and the rows are laid end to end, ``8`` rad apart (more than
    the span of a row), so one ``searchsorted`` finds every query's place in every row;
    on a circle the nearest point is the predecessor or the successor there, the first
    and last points of a row being neighbours across +-pi.
    """
    w_count, s_count = points_rad.shape
    ordered = np.sort(points_rad, axis=1)
    row = np.arange(w_count)[:, None]
    lift = 8.0 * row
    start = s_count * row
    place = np.searchsorted((ordered + lift).ravel(), (query_rad + lift).ravel()).reshape(w_count, -1) - start
    neighbours = ordered.ravel()[np.stack([place % s_count, (place - 1) % s_count]) + start]
    return circle_distance(query_rad, neighbours).min(axis=0)


@dataclass(frozen=True)
class FrameAssociation:
    """Outcome of associating one frame's ``K`` detections with ``W`` candidate landmarks.

    Attributes:
        landmark: ``(K,)`` int64 candidate column associated with detection ``k``, -1 if none.
        undecided_partner: ``(K,)`` int64 column of the associated landmark's pair partner
            when the detection did not decide between the two members (both count as
            seen by map management; only ``landmark`` is weighted), else -1.
        code: ``(K,)`` int64: 0 when associated, else ``NEW_LANDMARK``, ``AMBIGUOUS`` or
            ``APPEARANCE_REJECTED``.
    """

    landmark: np.ndarray
    code: np.ndarray
    undecided_partner: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.undecided_partner is None:
            object.__setattr__(self, "undecided_partner", np.full(self.landmark.shape, -1, dtype=np.int64))

    def unused(self, detections: np.ndarray) -> "FrameAssociation":
        """This association with the detections ``detections`` (indices) left
        ``AMBIGUOUS``: associated with nothing, weighted by nothing."""
        if detections.size == 0:
            return self
        landmark, code, undecided = self.landmark.copy(), self.code.copy(), self.undecided_partner.copy()
        landmark[detections], code[detections], undecided[detections] = -1, AMBIGUOUS, -1
        return FrameAssociation(landmark=landmark, code=code, undecided_partner=undecided)


def assign(
    eta: np.ndarray,
    associable: np.ndarray,
    appearance_ok: np.ndarray,
    partner_col: np.ndarray,
    gate_accept: float,
    gate_new: float,
    taken: np.ndarray | None = None,
) -> FrameAssociation:
    """Greedy one-to-one association by ascending ``eta`` with hysteresis.

    Args:
        eta: ``(K, W)`` statistics against the candidate landmarks (those any sub-sample
            particle sees); used in full for the new-landmark test.
        associable: ``(W,)`` bool, the landmark is predicted visible (may be associated).
        appearance_ok: ``(K, W)`` bool, the pairing passes the appearance gate.
        partner_col: ``(W,)`` int64 candidate column of each landmark's pair partner, -1.
        gate_accept, gate_new: γ1 and γ2.
        taken: ``(W,)`` bool, columns already taken this frame (by earlier detections,
            ``FilterConfig.sequential_reassociation``): associated with none of these
            detections, as a column this assignment took, but still in the new-landmark
            test. None: none.

    A landmark and its near/far pair partner are two hypotheses of one feature: the
    detection associated with either takes both, and only the better-fitting member is
    associated. So the members of a pair play the Gambler's-Ruin game against each other
    (§7): the one that fits wins a unit, its partner, visible but not associated, loses one.
    """
    k_count, w_count = eta.shape
    bearing_ok = (eta < gate_accept) & associable[None, :]
    valid = bearing_ok & appearance_ok
    ks, ws = np.nonzero(valid)
    order = np.argsort(eta[ks, ws], kind="stable")
    # A loop over the few candidate pairs of one frame; each decision depends on the last
    # (plain Python lists: numpy scalar indexing costs more than the loop itself).
    chosen = [-1] * k_count
    taken_cols: set[int] = set() if taken is None else set(np.flatnonzero(taken).tolist())
    partners = partner_col.tolist()
    for k, w in zip(ks[order].tolist(), ws[order].tolist()):
        if chosen[k] >= 0 or w in taken_cols:
            continue
        chosen[k] = w
        taken_cols.add(w)
        taken_cols.add(partners[w])
    landmark = np.array(chosen, dtype=np.int64)
    free = landmark < 0
    new = free & (eta > gate_new).all(axis=1)
    rejected = free & ~new & (bearing_ok & ~appearance_ok).any(axis=1)
    code = np.full(k_count, AMBIGUOUS, dtype=np.int64)
    code[rejected] = APPEARANCE_REJECTED
    code[new] = NEW_LANDMARK
    code[~free] = 0
    return FrameAssociation(landmark=landmark, code=code)


def assign_known(
    true_ids: np.ndarray,
    column_true_ids: np.ndarray,
    associable: np.ndarray,
    mapped: np.ndarray,
    eta: np.ndarray,
    gate_accept: float = np.inf,
    taken: np.ndarray | None = None,
) -> FrameAssociation:
    """Association by the detections' true landmark ids (a research baseline, not §5).

    Args:
        true_ids: ``(K,)`` int64 env landmark behind each detection, -1 for none.
        column_true_ids: ``(W,)`` int64 env landmark each candidate column was created
            from (a near/far pair shares one).
        associable: ``(W,)`` bool, the landmark is predicted visible.
        mapped: ``(K,)`` bool, some live landmark (candidate or not) has detection
            ``k``'s true id.
        eta: ``(K, W)``; between two columns of one id the smaller is taken (the pair
            rule of the filter may still swap them).
        gate_accept: a pairing is associated only when its ``eta`` is below this
            (``inf``: always).
        taken: ``(W,)`` bool, columns already taken this frame (as in ``assign``), or
            None.

    A detection whose id has no live landmark is a ``NEW_LANDMARK``; one with no id, or
    whose id's landmarks are none predicted visible (or none below ``gate_accept``), or
    already taken this frame, is ``AMBIGUOUS`` (unused). Loops over the frame's few
    detections, in their order. Two detections of one unmapped id in one frame both
    start a landmark: the sources label by nearest true column, not one to one
    (measured with the front-end, modified PF, before the labels checked polarity: 1 such
    frame of 916 in Office seed 0, 3 of 554 in Corridor seed 0; the
    known-association figures of scenarios/RESULTS.md, measured then too, include them).
    """
    k_count = true_ids.size
    landmark = np.full(k_count, -1, dtype=np.int64)
    code = np.full(k_count, AMBIGUOUS, dtype=np.int64)
    code[(true_ids >= 0) & ~mapped] = NEW_LANDMARK
    taken = np.zeros(column_true_ids.size, dtype=bool) if taken is None else taken.copy()
    for k in np.flatnonzero((true_ids >= 0) & mapped):
        own = column_true_ids == true_ids[k]
        cols = np.flatnonzero(own & associable & ~taken & (eta[k] < gate_accept))
        if cols.size:
            landmark[k] = cols[np.argmin(eta[k, cols])]
            code[k] = 0
            taken |= own
    return FrameAssociation(landmark=landmark, code=code)
