"""Log-weight normalisation and resampling schemes (pure functions, a registry by name).

Every resampler has the signature ``resampler(weights, rng) -> indices``: ``weights`` is a
``(N,)`` float64 array of normalised weights (non-negative, summing to 1), ``rng`` a
``numpy.random.Generator``; the result is ``(N,)`` int64 ancestor indices in ascending
order (order is irrelevant to the filter; ascending keeps copies of one ancestor
adjacent). All draw by ``np.searchsorted`` on a cumulative sum whose last element is
forced to exactly 1, so a uniform draw just below 1 can never index past the end nor
select a zero-weight particle. The public schemes check their weights first
(``check_weights``: a ``ValueError`` naming the scheme for NaN, negative, empty or
unnormalised weights); the filters call them unchecked on their own normalised weights
(``trusted_resampler``).

A resampler of your own is named ``module:function`` (``FilterConfig(resampling=
"my_resamplers:keep_best")``, ``--set resampling=my_resamplers:keep_best``) and has the
same signature; ``get_resampler`` imports it and checks each result it returns.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from filter.references import import_callable, is_reference

Resampler = Callable[[np.ndarray, np.random.Generator], np.ndarray]

_BELOW_ONE = float(np.nextafter(1.0, 0.0))


def _finite_and_top(log_weights: np.ndarray) -> tuple[np.ndarray, float]:
    """``(log weights with NaN and +inf as -inf, their largest)`` (``-inf`` when empty)."""
    lw = np.asarray(log_weights, dtype=np.float64)
    lw = np.where(np.isfinite(lw), lw, -np.inf)
    return lw, (lw.max() if lw.size else -np.inf)


def normalise_log_weights(log_weights: np.ndarray) -> tuple[np.ndarray, bool]:
    """Normalised weights from log weights by log-sum-exp.

    NaN and +inf entries count as -inf (an invalid particle has zero weight).

    Returns:
        ``(weights (N,), underflow)``; when no entry is finite every weight underflowed:
        the weights are reset to uniform and ``underflow`` is True.
    """
    lw, top = _finite_and_top(log_weights)
    if not np.isfinite(top):
        return np.full(lw.shape, 1.0 / max(lw.size, 1)), True
    w = np.exp(lw - top)
    return w / w.sum(), False


def shift_log_weights(log_weights: np.ndarray) -> np.ndarray:
    """``log_weights`` shifted so that the largest is 0 (NaN and +inf become -inf), or all
    zeros (uniform) when no entry is finite: the log of ``normalise_log_weights``'
    weights up to a constant, without their underflow."""
    lw, top = _finite_and_top(log_weights)
    return lw - top if np.isfinite(top) else np.zeros(lw.shape)


def effective_sample_size(weights: np.ndarray) -> float:
    """ESS ``1 / sum(w^2)`` of normalised weights."""
    return float(1.0 / np.dot(weights, weights))


def _cumulative(weights: np.ndarray) -> np.ndarray:
    c = np.cumsum(weights)
    c /= c[-1]
    c[-1] = 1.0
    return c


def _draw(weights: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Indices for sorted uniforms ``u`` in [0, 1)."""
    # (i + U) / N can round up to exactly 1.0; past the last cumulative value it would
    # pick the last particle even when its weight is 0.
    u = np.minimum(u, _BELOW_ONE)
    idx = np.searchsorted(_cumulative(weights), u, side="right")
    return np.minimum(idx, weights.size - 1).astype(np.int64)


def _multinomial(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """N independent draws from the categorical distribution ``weights``."""
    n = weights.size
    return _draw(weights, np.sort(rng.random(n)))


def _stratified(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One independent uniform draw in each stratum ``[i/N, (i+1)/N)``."""
    n = weights.size
    return _draw(weights, (np.arange(n) + rng.random(n)) / n)


def _systematic(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One uniform offset shared by all strata: ``u_i = (i + U) / N``."""
    n = weights.size
    return _draw(weights, (np.arange(n) + rng.random()) / n)


def _residual(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``floor(N w_i)`` deterministic copies, the rest multinomial on ``N w_i - floor(N w_i)``."""
    n = weights.size
    scaled = n * weights
    counts = np.floor(scaled).astype(np.int64)
    rest = n - int(counts.sum())
    if rest > 0:
        frac = scaled - counts
        drawn = _draw(frac / frac.sum(), np.sort(rng.random(rest)))
        counts += np.bincount(drawn, minlength=n)
    # Round-off in N w_i can push the floors one copy over N; drop the surplus.
    return np.repeat(np.arange(n, dtype=np.int64), counts)[:n]


#: How far from 1 the sum of a resampler's weights may lie: round-off of a normalisation
#: (``normalise_log_weights``' weights sum to 1 within ~N * 1e-16) is far below it.
WEIGHT_SUM_TOLERANCE = 1e-6


def check_weights(weights: object, scheme: str) -> np.ndarray:
    """``weights`` as the ``(N,)`` float64 array the schemes read (the array itself when it
    already is one), or a ``ValueError`` naming ``scheme`` and what is wrong: not real
    numbers, not 1-D, empty, NaN, negative or inf, or not summing to 1. O(N); the filters'
    own weights (``normalise_log_weights``) pass by construction and skip it
    (``trusted_resampler``)."""
    try:
        w = np.asarray(weights)
    except (TypeError, ValueError):  # ragged nesting
        raise ValueError(f"{scheme}: weights must be a (N,) array of normalised weights, got {weights!r}") from None
    if w.dtype.kind not in "iuf":  # not bool: True is no weight
        raise ValueError(f"{scheme}: weights must be real numbers, got dtype {w.dtype}")
    w = w.astype(np.float64, copy=False)
    if w.ndim != 1 or w.size == 0:
        raise ValueError(f"{scheme}: weights must be a non-empty (N,) array, got shape {w.shape}")
    lowest = w.min()
    if not lowest >= 0.0:  # NaN fails this too
        raise ValueError(f"{scheme}: weights must be >= 0 and not NaN, got {float(lowest)!r}")
    total = float(w.sum())
    if not abs(total - 1.0) <= WEIGHT_SUM_TOLERANCE:  # inf fails this too
        raise ValueError(
            f"{scheme}: weights must sum to 1 (normalised; normalise_log_weights gives them from log "
            f"weights), got sum {total!r}"
        )
    return w


def multinomial(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """N independent draws from the categorical distribution ``weights`` (``check_weights``:
    ``ValueError`` for weights that are not ``(N,)``, >= 0, finite and summing to 1)."""
    return _multinomial(check_weights(weights, "multinomial"), rng)


def stratified(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One independent uniform draw in each stratum ``[i/N, (i+1)/N)`` (weights checked as
    ``multinomial``'s)."""
    return _stratified(check_weights(weights, "stratified"), rng)


def systematic(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One uniform offset shared by all strata, ``u_i = (i + U) / N`` (weights checked as
    ``multinomial``'s)."""
    return _systematic(check_weights(weights, "systematic"), rng)


def residual(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``floor(N w_i)`` deterministic copies, the rest multinomial on ``N w_i - floor(N w_i)``
    (weights checked as ``multinomial``'s)."""
    return _residual(check_weights(weights, "residual"), rng)


#: Resampling schemes by name (``FilterConfig.resampling``).
RESAMPLERS: dict[str, Resampler] = {
    "multinomial": multinomial,
    "residual": residual,
    "stratified": stratified,
    "systematic": systematic,
}

#: The same schemes without ``check_weights``, for the filters' own weights.
_UNCHECKED: dict[str, Resampler] = {
    "multinomial": _multinomial,
    "residual": _residual,
    "stratified": _stratified,
    "systematic": _systematic,
}


def get_resampler(name: str) -> Resampler:
    """The resampler registered as ``name``, or the one a ``module:function`` name refers
    to (``load_resampler``).

    Raises:
        ValueError: an unknown name (naming the known ones), or a reference that does not
            import.
    """
    if is_reference(name):
        return load_resampler(name)
    try:
        return RESAMPLERS[name]
    except KeyError:
        raise ValueError(
            f"unknown resampling scheme {name!r}; known: {sorted(RESAMPLERS)}, or module:function, "
            "a resampler of your own"
        ) from None


def trusted_resampler(name: str) -> Resampler:
    """``get_resampler(name)`` for a filter's own weights, which ``normalise_log_weights``
    makes (``(N,)``, finite, >= 0, summing to 1): a built-in scheme without
    ``check_weights`` (O(N) per resampling, the same draws), a ``module:function`` one as
    ``load_resampler`` wraps it.

    Raises:
        ValueError: as ``get_resampler``.
    """
    if is_reference(name):
        return load_resampler(name)
    get_resampler(name)  # the unknown-name error
    return _UNCHECKED[name]


def load_resampler(reference: str) -> Resampler:
    """A resampler of your own, ``module:function``, imported (on ``sys.path``, then in
    the working directory) and wrapped so that each call is checked
    (``CheckedResampler``).

    Raises:
        ValueError: the reference does not import, or names no callable.
    """
    return CheckedResampler(reference)


class CheckedResampler:
    """A ``module:function`` resampler, each call checked; pickles by its reference (a
    filter holding one goes to a pool worker or a checkpoint as a built-in's does).

    A call hands the function a read-only copy of the ``(N,)`` weights and the filter's
    ``rng``, and returns a ``(N,)`` int64 copy of its ancestors. What the function raises,
    and a result of another shape, a non-integer dtype or an index outside ``[0, N)``, is
    a ``ValueError`` naming the resampler.

    Raises:
        ValueError: on construction, the reference does not import or names no callable.
    """

    def __init__(self, reference: str) -> None:
        self.reference = reference
        self._resampler = import_callable(reference, "resampler")

    def __reduce__(self) -> tuple[type, tuple[str]]:
        return (CheckedResampler, (self.reference,))

    def __call__(self, weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        n = weights.size
        given = np.array(weights, dtype=np.float64)
        given.flags.writeable = False  # a resampler that writes to its weights is told so
        try:
            out = np.asarray(self._resampler(given, rng))
        except Exception as exc:  # whatever the function raises, named with it
            raise ValueError(f"resampler {self.reference!r} raised {type(exc).__name__}: {exc}") from exc
        if out.shape != (n,) or not np.issubdtype(out.dtype, np.integer):
            raise ValueError(
                f"resampler {self.reference!r} returned {out.dtype} values of shape {out.shape}; "
                f"it must return ({n},) integer ancestor indices"
            )
        if n and (out.min() < 0 or out.max() >= n):
            raise ValueError(
                f"resampler {self.reference!r} returned ancestor indices in [{out.min()}, {out.max()}]; "
                f"they must lie in [0, {n})"
            )
        return np.array(out, dtype=np.int64)  # a copy: the function may reuse its array
