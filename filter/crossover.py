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
    # x~_i = r (x_i - a d) + (1 - r)(x_j + a d) = x_i + t d with t = (1 + a) - (1 + 2a) r,
    # and x~_j = x_i + x_j - x~_i = x_j - t d keeps the pair's sum.
    step = ((1.0 + alpha) - (1.0 + 2.0 * alpha) * r) * d
    return x_i + step, x_j - step


def crossover_pairs(n_particles: int, crossover_prob: float) -> int:
    """Pairs drawn per landmark so that the expected moved fraction is ``crossover_prob``.

    Parents are drawn with replacement (independently per landmark), so ``2P`` draws
    touch ``1 - exp(-2P/N)`` of the particles in expectation; ``P = -N ln(1 - p_c) / 2``
    makes that ``p_c``. At least one pair whenever ``p_c > 0``: below about ``p_c = 1/N``
    that draws more than ``p_c`` (one pair moves ``2/N``, 4 % at ``N = 50``).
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
    """Apply BLX-α in place to landmark slots ``slots`` of ``landmarks``.

    Args:
        landmarks: ``(R, N)`` complex128 slot-major landmark particles ``x + iy``
            (``ParticleState.lm``); modified.
        slots: ``(A,)`` slot indices (rows), all ``< R``.
        alpha: BLX-α extension ``α`` (``FilterConfig.crossover_alpha``).
        crossover_prob: expected fraction of particles moved per slot; ``P =
            crossover_pairs(N, crossover_prob)`` pairs are drawn per slot.
        rng: the source of the pairs and the mixing ``r``.

    For every slot, ``P`` pairs ``(i, j)``, ``i != j``, are drawn uniformly and
    independently of the other slots; all slots are processed at once by flat indexing,
    each slot's pairs within its own row of ``landmarks``. When a particle is drawn in two
    pairs of one slot, one of its children is kept. (Crossing whole particles instead,
    the same pairs for every landmark, mapped the Office world worse: over seeds 0-5 of
    ``tests/test_filter_office.py`` the mean final position error was 0.27 m against
    0.17 m, the landmark RMSE per true landmark 2.02 m against 1.65 m.)

    Returns:
        ``(index, changed)``, each ``(A, 2P)``: flat indices ``N c + n`` into
        ``landmarks`` of the landmark particles drawn (per slot: the ``i`` of every pair,
        then the ``j``), and True where that particle's final value differs from its value
        before the crossover (identical parents give children equal to themselves), for
        the caller's distinct-value bookkeeping.
    """
    if landmarks.dtype != np.complex128 or landmarks.ndim != 2 or not landmarks.flags.c_contiguous:
        raise ValueError("crossover_landmarks needs a C-contiguous (R, N) complex128 landmarks array")
    rows, n = landmarks.shape
    a = slots.size
    p = crossover_pairs(n, crossover_prob)
    if a == 0 or p == 0 or n < 2:  # a lone particle has no partner
        return np.zeros((a, 0), dtype=np.int64), np.zeros((a, 0), dtype=bool)
    i = rng.integers(0, n, size=(a, p))
    j = rng.integers(0, n - 1, size=(a, p))
    j += j >= i  # uniform over the other N - 1 particles
    flat = landmarks.reshape(-1)
    base = (slots * n)[:, None]
    fi = base + i
    fj = base + j
    z_i, z_j = flat[fi], flat[fj]
    child_i, child_j = blx_children(z_i, z_j, alpha, rng.random((a, p)))
    flat[fi] = child_i
    flat[fj] = child_j
    # Judged on the value each particle ends with: a particle drawn in two pairs keeps the
    # last write, which may come from a pair of identical parents (its value unchanged).
    changed = np.concatenate([flat[fi] != z_i, flat[fj] != z_j], axis=1)
    return np.concatenate([fi, fj], axis=1), changed
