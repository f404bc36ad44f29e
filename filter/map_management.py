"""Map management (Kwok & Rad §7; project choice, paper-notes §6): hit count and Gambler's Ruin.

Each landmark holds a capital. When predicted visible it wins one unit if associated
and loses one if not (capped at the goal ``K``). With win probability ``p`` and
``q = 1 - p``, the probability of ruin (capital 0) before reaching ``K`` from capital
``c`` is ``((q/p)^c - (q/p)^K) / (1 - (q/p)^K)``, and ``1 - c/K`` when ``p = q``.

Modes: ``none`` keeps every landmark; ``hit_count`` deletes at capital 0; ``gamblers_ruin``
also deletes when the ruin probability exceeds a threshold, and on reaching ``K``
confirms the landmark and deletes its near/far pair partner.
"""

from __future__ import annotations

import numpy as np

# |p - 1/2| below this uses the p = q limit, where the general form is 0/0.
_FAIR_EPS = 1e-9


def ruin_probability(capital: np.ndarray, goal: int, p: np.ndarray) -> np.ndarray:
    """Probability of reaching 0 before ``goal`` from ``capital`` with win probability ``p``.

    Args:
        capital: integer capitals in ``[0, goal]`` (any shape, broadcast with ``p``).
        goal: the goal capital ``K >= 1``.
        p: win probabilities in ``(0, 1]``.

    Returns:
        Ruin probabilities in [0, 1] (float64), computed without overflow for any ``p``.
    """
    c = np.asarray(capital, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64)
    c, p = np.broadcast_arrays(c, p)
    q = 1.0 - p
    fair = np.abs(p - 0.5) < _FAIR_EPS
    out = np.where(fair, 1.0 - c / goal, 0.0)
    # q/p < 1: the closed form as written is bounded.
    lo = ~fair & (p > 0.5)
    r = q[lo] / p[lo]
    out[lo] = (r ** c[lo] - r**goal) / (1.0 - r**goal)
    # q/p > 1: divide through by (q/p)^K, i.e. use s = p/q < 1.
    hi = ~fair & (p < 0.5)
    s = p[hi] / q[hi]
    out[hi] = (s ** (goal - c[hi]) - 1.0) / (s**goal - 1.0)
    return np.clip(out, 0.0, 1.0)


def update_capital(capital: np.ndarray, visible: np.ndarray, hit: np.ndarray, goal: int) -> np.ndarray:
    """New capitals: +1 for visible hits, -1 for visible misses, unchanged if not visible, <= goal."""
    step = np.where(visible, np.where(hit, 1, -1), 0)
    return np.minimum(capital + step, goal)


def deletions(
    mode: str,
    capital: np.ndarray,
    goal: int,
    win_probability: np.ndarray,
    ruin_threshold: float,
) -> np.ndarray:
    """Boolean mask of landmarks to delete under ``mode`` (before pair resolution)."""
    if mode == "none":
        return np.zeros(capital.shape, dtype=bool)
    ruined = capital <= 0
    if mode == "hit_count":
        return ruined
    return ruined | (ruin_probability(np.maximum(capital, 0), goal, win_probability) > ruin_threshold)
