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
    # Landmark-major (W, S): every reduction over the sub-sample runs along contiguous
    # memory, and the (2, W S) operand of the product below needs no further copy.
    s_count, w_count = sample_bearings.shape
    bt = np.ascontiguousarray(sample_bearings.T)
    b = np.empty((2, w_count, s_count))
    np.cos(bt, out=b[0])
    np.sin(bt, out=b[1])
    centre = np.arctan2(b[1].mean(axis=1), b[0].mean(axis=1))
    spread = np.mean(wrap_near(bt - centre[:, None]) ** 2, axis=1)
    sigma2 = variance_rad2[:, None] + spread[None, :]
    if mean_bearings is not None:
        nu = wrap_near(bearing_rad[:, None] - mean_bearings[None, :])
        return nu * nu / sigma2
    # The smallest wrapped |nu| over the sub-sample is the largest cos(nu), and
    # cos(z - b) = cos z cos b + sin z sin b is one (K, 2) x (2, W S) matrix product;
    # arccos then recovers |nu| (to ~1e-8 rad, far below any bearing sigma).
    z = np.stack([np.cos(bearing_rad), np.sin(bearing_rad)], axis=1)
    best_cos = np.max((z @ b.reshape(2, -1)).reshape(-1, w_count, s_count), axis=2)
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
