"""Wang–Bovik universal image quality index (UIQI), IEEE Signal Processing Letters 9(3), 2002.

For two images ``a`` and ``b`` with means ``mu_a, mu_b``, variances ``var_a, var_b`` and
covariance ``cov``::

    Q = 4 cov mu_a mu_b / ((var_a + var_b) (mu_a^2 + mu_b^2))
      = [2 cov / (var_a + var_b)] * [2 mu_a mu_b / (mu_a^2 + mu_b^2)]
      =      structure S          *          luminance L

``S`` is the product of the paper's correlation and contrast terms. For gray levels
(non-negative, as camera images are) ``Q`` lies in [-1, 1] and is 1 only for identical
images; every function here floors each factor at 0 and clips ``Q`` to [0, 1], so an
anti-correlated (e.g. contrast-inverted) patch scores 0. The floor is for signed values
whose mean is not 0: ``x`` against ``-x`` then has ``S = L = -1``, whose product would be
1. For gray levels ``L >= 0`` and the floor changes nothing.

Constant patches (the 0/0 cases), by the limit of each factor:

* both patches constant (``var_a + var_b == 0``): ``S = 1`` (no structure to disagree
  on), so ``Q = max(L, 0)``: 1 when the two constants are equal, ``2 mu_a mu_b / (mu_a^2 +
  mu_b^2)`` otherwise;
* one constant, the other not: ``cov = 0`` so ``S = 0`` and ``Q = 0``;
* both means zero (``mu_a^2 + mu_b^2 == 0``): ``L = 1``, so ``Q = S``.

"Constant" is decided with a tolerance far below one gray level, so float round-off in
the moments of a constant patch cannot turn ``S`` into noise.

Variances and covariance use the same normalisation; the index depends only on their
ratios, so ``1/N`` and ``1/(N-1)`` give the same ``Q``.

Every function here uses the *global* index over the whole patch or strip, not
Wang–Bovik's mean over sliding 8 x 8 windows. Inside a flat wall panel a small window
holds only grain and sensor noise, whose structure term is chance: on the environment's
strips (grain std ~2, pixel noise std 2) the windowed index of two frames of a robot at
rest was only 0.45, and it fell to its noise floor after a 3 px image shift. The global
index is carried by the panel structure: 0.999 at rest, falling smoothly with the image
motion between frames (measured by ``benchmarks/frontend_accuracy.py``).
"""

from __future__ import annotations

import numpy as np

# A variance sum below _VAR_REL_EPS * (mu_a^2 + mu_b^2 + 1) counts as zero: the moments
# of a constant float patch carry round-off ~1e-16 of its squared level, while one pixel
# of a 32 x 320 strip differing by one gray level already gives a variance of ~1e-4.
_VAR_REL_EPS = 1e-10
# Below this (gray levels squared) a squared-mean sum counts as zero: both patches black.
_MEAN_EPS = 1e-12


def _index_from_moments(
    mu_a: np.ndarray, mu_b: np.ndarray, var_a: np.ndarray, var_b: np.ndarray, cov: np.ndarray
) -> np.ndarray:
    """UIQI from elementwise moments (any common shape), with the 0/0 limits and each
    factor floored at 0 (see the module doc); not yet clipped to 1."""
    var_sum = var_a + var_b
    mean_sq_sum = mu_a * mu_a + mu_b * mu_b
    flat = var_sum <= _VAR_REL_EPS * (mean_sq_sum + 1.0)
    dark = mean_sq_sum <= _MEAN_EPS
    structure = np.divide(2.0 * cov, var_sum, out=np.ones(var_sum.shape), where=~flat)
    luminance = np.divide(2.0 * mu_a * mu_b, mean_sq_sum, out=np.ones(var_sum.shape), where=~dark)
    return np.maximum(structure, 0.0) * np.maximum(luminance, 0.0)


def _check_finite(name: str, x: np.ndarray) -> None:
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} contains NaN or inf")


def _as_float_array(name: str, x: object) -> np.ndarray:
    arr = np.asarray(x)
    if arr.dtype.kind not in "biuf":
        raise ValueError(f"{name} must be a numeric array, got dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


def uiqi_pairs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Global UIQI of each pair of patches, clipped to [0, 1].

    Args:
        a: ``(K, H, T)`` patches (gray levels; any real dtype).
        b: ``(K, H, T)`` patches, same shape as ``a``.

    Returns:
        ``(K,)`` float64 in [0, 1]; ``Q[k]`` compares ``a[k]`` with ``b[k]`` over all
        ``H * T`` pixels. ``K = 0`` gives an empty array.

    Raises:
        ValueError: shapes are not 3-D and equal, a patch is empty, values are NaN/inf,
            or so large (beyond ~1e150) that their moments overflow.
    """
    fa = _as_float_array("uiqi_pairs: a", a)
    fb = _as_float_array("uiqi_pairs: b", b)
    if fa.ndim != 3 or fb.ndim != 3:
        raise ValueError(f"uiqi_pairs expects (K, H, T) arrays, got shapes {fa.shape} and {fb.shape}")
    if fa.shape != fb.shape:
        raise ValueError(f"uiqi_pairs: shapes differ, {fa.shape} vs {fb.shape}")
    k, h, t = fa.shape
    if h * t == 0:
        raise ValueError(f"uiqi_pairs: patches must have at least one pixel, got shape {fa.shape}")
    _check_finite("uiqi_pairs: a", fa)
    _check_finite("uiqi_pairs: b", fb)
    q = uiqi_rows(fa.reshape(k, h * t), fb.reshape(k, h * t))
    if np.isnan(q).any():  # inf / inf: only when a squared value overflows float64
        raise ValueError("uiqi_pairs: values too large, their moments overflow float64 (|value| must stay below ~1e150)")
    return q


def uiqi_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``uiqi_pairs`` of already validated patches flattened to rows, without the checks.

    Args:
        a, b: ``(K, P)`` finite real arrays (``P >= 1`` pixels per patch, any real dtype).

    Returns:
        ``(K,)`` float64 in [0, 1].
    """
    k, n = a.shape
    x = np.empty((2, k, n))
    x[0] = a
    x[1] = b
    mu = x.sum(axis=2) / n
    x -= mu[..., None]
    var = np.einsum("ikn,ikn->ik", x, x) / n
    cov = np.einsum("kn,kn->k", x[0], x[1]) / n
    q = _index_from_moments(mu[0], mu[1], var[0], var[1], cov)
    return np.clip(q, 0.0, 1.0)


def uiqi(a: np.ndarray, b: np.ndarray) -> float:
    """Global UIQI of two equally shaped images (any ndim >= 1), clipped to [0, 1].

    Raises:
        ValueError: shapes differ, an image is empty, values are NaN/inf, or so large
            (beyond ~1e150) that their moments overflow.
    """
    fa = _as_float_array("uiqi: a", a)
    fb = _as_float_array("uiqi: b", b)
    if fa.shape != fb.shape:
        raise ValueError(f"uiqi: shapes differ, {fa.shape} vs {fb.shape}")
    if fa.size == 0:
        raise ValueError("uiqi: images must have at least one pixel")
    return float(uiqi_pairs(fa.reshape(1, 1, -1), fb.reshape(1, 1, -1))[0])


def frame_quality(prev_strip: np.ndarray, strip: np.ndarray) -> float:
    """Image quality in [0, 1] of a camera strip against the previous frame.

    The similarity of consecutive frames (Kwok & Rad §5): the global UIQI of the two
    strips. Turning shifts the image between frames (``|omega| dt focal_px`` pixels) and
    smears it by motion blur (``|omega| exposure focal_px``); both lower the similarity,
    so the figure falls as the turn rate, and with it the blur, grows.

    Args:
        prev_strip: ``(H, W)`` previous frame, gray levels (any real dtype).
        strip: ``(H, W)`` current frame.

    Raises:
        ValueError: not two equal ``(H, W)`` images, or values are NaN/inf.
    """
    a, b = np.asarray(prev_strip), np.asarray(strip)
    if a.ndim != 2 or a.shape != b.shape:
        raise ValueError(f"frame_quality expects two equal (H, W) strips, got {a.shape} and {b.shape}")
    return uiqi(a, b)
