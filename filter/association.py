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
    out = a - _TWO_PI * (a > np.pi)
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
        landmarks: ``(N, P, 2)`` the paired landmark of each bearing, per particle.

    Returns:
        ``(N, P)`` in (-pi, pi]; one wrap and no range, as the weighting needs nothing else.
    """
    pred = np.arctan2(landmarks[..., 1] - pose[:, 1:2], landmarks[..., 0] - pose[:, 0:1])
    return wrap_near(bearing_rad[None, :] - pred + pose[:, 2:3])


def circular_mean(angles: np.ndarray, axis: int = 0, weights: np.ndarray | None = None) -> np.ndarray:
    """Mean direction of angles along ``axis`` (optionally weighted), wrapped."""
    s = np.average(np.sin(angles), axis=axis, weights=weights)
    c = np.average(np.cos(angles), axis=axis, weights=weights)
    return np.arctan2(s, c)


def stratified_subsample(n: int, size: int, rng: np.random.Generator) -> np.ndarray:
    """``(size,)`` ascending distinct particle indices, one drawn uniformly from each of
    ``size`` equal strata of ``[0, n)`` (``size <= n``).

    Every particle is included with probability ~``size / n``, as in a simple random
    sample without replacement; after resampling, copies of one ancestor sit next to each
    other, so the strata also spread the sub-sample over the ancestors. One draw of
    ``size`` uniforms, no shuffle of ``n``.
    """
    edges = (np.arange(size + 1) * n) // size
    width = np.diff(edges)
    # u * width can round up to width for u just below 1.
    return edges[:-1] + np.minimum((rng.random(size) * width).astype(np.int64), width - 1)


def robot_frame(pose: np.ndarray, landmarks: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Landmarks in each particle's robot frame, without any angle function on the big arrays.

    Args:
        pose: ``(S, 3)`` poses.
        landmarks: ``(S, W, 2)`` positions, same frame.

    Returns:
        ``(forward, left, range2)``, each ``(S, W)``: metres ahead along the heading,
        metres to the left, squared range (m^2). The bearing is ``atan2(left, forward)``.
    """
    c = np.cos(pose[:, 2:3])
    s = np.sin(pose[:, 2:3])
    dx = landmarks[..., 0] - pose[:, 0:1]
    dy = landmarks[..., 1] - pose[:, 1:2]
    forward = c * dx
    forward += s * dy
    left = c * dy
    left -= s * dx
    range2 = dx * dx
    range2 += dy * dy
    return forward, left, range2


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
    return eta_from_sight(bearing_rad, variance_rad2, np.cos(sample_bearings), np.sin(sample_bearings), mean_bearings)


def eta_from_sight(
    bearing_rad: np.ndarray,
    variance_rad2: np.ndarray,
    forward: np.ndarray,
    left: np.ndarray,
    mean_bearings: np.ndarray | None,
    range2: np.ndarray | None = None,
) -> np.ndarray:
    """``eta_matrix`` from the sub-sample's robot-frame sight lines instead of bearings.

    Args:
        forward, left: ``(S, W)`` robot-frame coordinates of each landmark seen from each
            sub-sample particle (``robot_frame``); the bearing is ``atan2(left, forward)``.
        range2: ``(S, W)`` ``forward^2 + left^2`` when at hand (recomputed otherwise).
        Others as in ``eta_matrix``.

    The spread of the predicted bearing about its circular mean ``c`` is the mean square
    of ``atan2`` of the sight line turned by ``-c``, which is the wrapped ``b - c``; the
    best ``cos(z - b)`` over the sub-sample is ``(cos z, sin z) . (forward, left) / range``,
    one ``(K, 2) x (2, S W)`` matrix product, and ``arccos`` recovers ``|nu|`` (to ~1e-8
    rad, far below any bearing sigma). No ``cos``, ``sin`` or ``hypot`` runs on an
    ``(S, W)`` array: numpy's float64 versions of those are not vectorised and cost
    several times an ``arctan2``.
    """
    s_count, w_count = forward.shape
    if range2 is None:
        range2 = forward * forward + left * left
    inv_range = 1.0 / np.sqrt(np.maximum(range2, 1e-300))
    unit = np.empty((2, s_count, w_count))
    np.multiply(forward, inv_range, out=unit[0])
    np.multiply(left, inv_range, out=unit[1])
    mean_dir = unit.mean(axis=1)
    centre = np.arctan2(mean_dir[1], mean_dir[0])
    cc, sc = np.cos(centre), np.sin(centre)
    spread = np.mean(np.arctan2(left * cc - forward * sc, forward * cc + left * sc) ** 2, axis=0)
    sigma2 = variance_rad2[:, None] + spread[None, :]
    if mean_bearings is not None:
        nu = wrap_near(bearing_rad[:, None] - mean_bearings[None, :])
        return nu * nu / sigma2
    z = np.stack([np.cos(bearing_rad), np.sin(bearing_rad)], axis=1)
    best_cos = np.max((z @ unit.reshape(2, -1)).reshape(-1, s_count, w_count), axis=1)
    nu = np.arccos(np.clip(best_cos, -1.0, 1.0))
    return nu * nu / sigma2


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


def assign(
    eta: np.ndarray,
    associable: np.ndarray,
    appearance_ok: np.ndarray,
    partner_col: np.ndarray,
    gate_accept: float,
    gate_new: float,
) -> FrameAssociation:
    """Greedy one-to-one association by ascending ``eta`` with hysteresis.

    Args:
        eta: ``(K, W)`` statistics against the candidate landmarks (those any sub-sample
            particle sees); used in full for the new-landmark test.
        associable: ``(W,)`` bool, the landmark is predicted visible (may be associated).
        appearance_ok: ``(K, W)`` bool, the pairing passes the appearance gate.
        partner_col: ``(W,)`` int64 candidate column of each landmark's pair partner, -1.
        gate_accept, gate_new: γ1 and γ2.

    A landmark and its near/far pair partner are two hypotheses of one feature: the
    detection associated with either takes both, and only the better-fitting member is
    associated. So the members of a pair play the Gambler's-Ruin game against each other
    (§7): the one that fits wins a unit, its partner, visible but not associated, loses one.
    """
    k_count, w_count = eta.shape
    landmark = np.full(k_count, -1, dtype=np.int64)
    bearing_ok = (eta < gate_accept) & associable[None, :]
    valid = bearing_ok & appearance_ok
    ks, ws = np.nonzero(valid)
    order = np.argsort(eta[ks, ws], kind="stable")
    taken = np.zeros(w_count, dtype=bool)
    # A loop over the few candidate pairs of one frame; each decision depends on the last.
    for k, w in zip(ks[order], ws[order]):
        if landmark[k] >= 0 or taken[w]:
            continue
        landmark[k] = w
        taken[w] = True
        if partner_col[w] >= 0:
            taken[partner_col[w]] = True
    free = landmark < 0
    new = free & np.all(eta > gate_new, axis=1)
    rejected = free & ~new & np.any(bearing_ok & ~appearance_ok, axis=1)
    code = np.where(landmark >= 0, 0, np.where(new, NEW_LANDMARK, np.where(rejected, APPEARANCE_REJECTED, AMBIGUOUS)))
    return FrameAssociation(landmark=landmark, code=code.astype(np.int64))
