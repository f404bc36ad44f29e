"""New landmark particles from one bearing (Kwok & Rad §6): pseudo range along the ray.

A bearing carries no range, so each particle of a new landmark is placed along its own
particle's measured ray, at a pseudo range drawn uniformly in
``[centre - spread, centre + spread]`` (clipped to ``[min_range, max_range]``), with the
ray's direction drawn from the detection's bearing noise. ``single`` uses one such guess;
``pair`` makes a *near* and a *far* landmark (project choice: both ranges and spreads are
fractions of the camera's useful range).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RangeGuess:
    """A pseudo-range band in metres: uniform in ``[centre_m - spread_m, centre_m + spread_m]``."""

    centre_m: float
    spread_m: float


def landmark_particles(
    pose: np.ndarray,
    bearing_rad: np.ndarray,
    sigma_rad: np.ndarray,
    guess: RangeGuess,
    min_range_m: float,
    max_range_m: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Landmark particles for ``K`` detections, one per particle pose.

    Args:
        pose: ``(N, 3)`` particle poses ``[x m, y m, phi rad]`` (filter frame).
        bearing_rad: ``(K,)`` robot-frame bearings, radians, positive left.
        sigma_rad: ``(K,)`` bearing standard deviations, radians (the ray direction's noise).
        guess: the pseudo-range band, metres.
        min_range_m, max_range_m: the band is clipped to ``[min_range_m, max_range_m]``
            (collapsed onto the clipped centre when the two do not overlap).
        rng: the source of the ranges and directions.

    Returns:
        ``(N, K, 2)`` landmark positions in the filter frame, metres.
    """
    n = pose.shape[0]
    k = bearing_rad.size
    lo = max(guess.centre_m - guess.spread_m, min_range_m)
    hi = min(guess.centre_m + guess.spread_m, max_range_m)
    if hi < lo:
        lo = hi = min(max(guess.centre_m, min_range_m), max_range_m)
    rng_m = rng.uniform(lo, hi, size=(n, k))
    angle = pose[:, 2:3] + bearing_rad[None, :] + sigma_rad[None, :] * rng.standard_normal((n, k))
    out = np.empty((n, k, 2))
    out[..., 0] = pose[:, 0:1] + rng_m * np.cos(angle)
    out[..., 1] = pose[:, 1:2] + rng_m * np.sin(angle)
    return out
