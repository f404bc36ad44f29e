"""BLX-α crossover on landmark particles (Kwok & Rad §4.1), vectorised over all landmarks.

For a pair of particles ``i, j`` of one landmark, with ``d = x_j - x_i`` (Cartesian):
``x̂_i = x_i - α d``, ``x̂_j = x_j + α d``, then with one ``r ~ U[0, 1]`` per pair
``x̃_i = r x̂_i + (1 - r) x̂_j`` and ``x̃_j = r x̂_j + (1 - r) x̂_i``. Both children lie on
the parents' segment extended by ``α |d|`` at each end, and ``x̃_i + x̃_j = x_i + x_j``, so
the landmark's particle mean is unchanged in expectation.
"""

from __future__ import annotations

import math

import numpy as np


def blx_children(
    x_i: np.ndarray, x_j: np.ndarray, alpha: float, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Children of parents ``x_i, x_j`` with mixing ``r`` in [0, 1], ``r`` broadcast against them.

    Parents are ``(..., 2)`` Cartesian arrays with ``r`` ``(..., 1)``, or complex
    ``x + iy`` arrays with ``r`` of the same shape.
    """
    d = x_j - x_i
    # x~_i = r (x_i - a d) + (1 - r)(x_j + a d) = x_i + t d with t = (1 - r)(1 + 2a) - a;
    # x~_j = x_i + x_j - x~_i keeps the pair's sum.
    t = (1.0 - r) * (1.0 + 2.0 * alpha) - alpha
    child_i = x_i + t * d
    return child_i, x_i + x_j - child_i


def crossover_pairs(n_particles: int, crossover_prob: float) -> int:
    """Pairs drawn per step so that the expected moved fraction is ``crossover_prob``.

    Pairs are drawn independently (a particle may be drawn twice), so ``2P`` draws touch
    ``1 - exp(-2P/N)`` of the particles in expectation; ``P = -N ln(1 - p_c) / 2`` makes
    that ``p_c``.
    """
    if crossover_prob <= 0.0:
        return 0
    return max(1, int(round(-0.5 * n_particles * math.log1p(-crossover_prob))))


def crossover_landmarks(
    landmarks: np.ndarray,
    slots: np.ndarray,
    alpha: float,
    crossover_prob: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Apply BLX-α in place to landmark slots ``slots`` of ``landmarks`` (``(N, C, 2)``).

    ``P`` pairs of particles ``(i, j)``, ``i != j``, are drawn uniformly, and every
    landmark of ``i`` in ``slots`` is crossed with the same landmark of ``j``, each
    landmark with its own ``r``: a fraction ~``p_c`` of the particles moves (§4.1), in
    every landmark. A particle's landmarks lie together in memory, so the pairs cost a
    few cache lines each; ``landmarks`` is addressed as ``N * C`` complex numbers
    ``x + iy`` (one gather per parent instead of two). When a particle is drawn in two
    pairs, one of its children is kept.

    Returns:
        ``(moved, changed)``: ``(2P,)`` int64 indices of the particles drawn (``i`` then
        ``j``) and ``(2P, A)`` bool, True where that particle's final value of landmark
        ``slots[a]`` differs from its value before the crossover (identical parents give
        children equal to themselves), for the caller's distinct-value bookkeeping.
    """
    if landmarks.dtype != np.float64 or not landmarks.flags.c_contiguous:
        raise ValueError("crossover_landmarks needs a C-contiguous float64 landmarks array (it writes through a view)")
    n, capacity, _ = landmarks.shape
    a = slots.size
    p = crossover_pairs(n, crossover_prob)
    if a == 0 or p == 0 or n < 2:
        return np.zeros(0, dtype=np.int64), np.zeros((0, a), dtype=bool)
    i = rng.integers(0, n, size=p)
    j = rng.integers(0, n - 1, size=p)
    j += j >= i  # uniform over the other N - 1 particles
    flat = landmarks.view(np.complex128).reshape(n * capacity)
    fi = (i * capacity)[:, None] + slots
    fj = (j * capacity)[:, None] + slots
    z_i, z_j = flat[fi], flat[fj]
    child_i, child_j = blx_children(z_i, z_j, alpha, rng.random((p, a)))
    flat[fi] = child_i
    flat[fj] = child_j
    # Judged on the value each particle ends with: a particle drawn in two pairs keeps the
    # last write, which may come from a pair of identical parents (its value unchanged).
    return np.concatenate([i, j]), np.concatenate([flat[fi] != z_i, flat[fj] != z_j])
