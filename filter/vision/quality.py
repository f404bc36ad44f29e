"""Wang–Bovik universal image quality index (UIQI), IEEE Signal Processing Letters 9(3), 2002.

For two images ``a`` and ``b`` with means ``mu_a, mu_b``, variances ``var_a, var_b`` and
covariance ``cov``::

    Q = 4 cov mu_a mu_b / ((var_a + var_b) (mu_a^2 + mu_b^2))
      = [2 cov / (var_a + var_b)] * [2 mu_a mu_b / (mu_a^2 + mu_b^2)]
      =      structure S          *          luminance L

``S`` is the product of the paper's correlation and contrast terms. ``Q`` lies in
[-1, 1] and is 1 only for identical images; every function here clips it to [0, 1],
so an anti-correlated (e.g. contrast-inverted) patch scores 0.

Constant patches (the 0/0 cases), by the limit of each factor:

* both patches constant (``var_a + var_b == 0``): ``S = 1`` (no structure to disagree
  on), so ``Q = L``: 1 when the two constants are equal, ``2 mu_a mu_b / (mu_a^2 +
  mu_b^2)`` otherwise;
* one constant, the other not: ``cov = 0`` so ``S = 0`` and ``Q = 0``;
* both means zero (``mu_a^2 + mu_b^2 == 0``): ``L = 1``, so ``Q = S``.

"Constant" is decided with a tolerance far below one gray level, so float round-off in
the moments of a constant patch cannot turn ``S`` into noise.

Variances and covariance use the same normalisation; the index depends only on their
ratios, so ``1/N`` and ``1/(N-1)`` give the same ``Q``.

``uiqi`` and ``uiqi_pairs`` use the *global* index over the whole patch (templates are a
few columns wide). ``frame_quality`` uses the paper's own *windowed* index: the mean of
the local index over sliding ``B x B`` windows (``B = 8`` as in Wang–Bovik), which is
sensitive to local structure (edges, grain) that a global index over a whole strip
averages away.
"""

from __future__ import annotations

import numpy as np

#: Side of the sliding window of ``frame_quality`` in pixels (Wang–Bovik use 8).
FRAME_WINDOW_PX = 8

# A variance sum below _VAR_REL_EPS * (mu_a^2 + mu_b^2 + 1) counts as zero. The windowed
# moments come from integral images (E[x^2] - E[x]^2), whose round-off is ~1e-16 of the
# squared gray level; one pixel differing by one gray level in an 8 x 8 window already
# has variance ~1.5e-2, so the tolerance (~1e-5 gray levels^2 at mid-gray) separates them.
_VAR_REL_EPS = 1e-10
# Below this (gray levels squared) a squared-mean sum counts as zero: both patches black.
_MEAN_EPS = 1e-12


def _index_from_moments(
    mu_a: np.ndarray, mu_b: np.ndarray, var_a: np.ndarray, var_b: np.ndarray, cov: np.ndarray
) -> np.ndarray:
    """Unclipped UIQI from elementwise moments (any common shape), with the 0/0 limits."""
    var_sum = var_a + var_b
    mean_sq_sum = mu_a * mu_a + mu_b * mu_b
    flat = var_sum <= _VAR_REL_EPS * (mean_sq_sum + 1.0)
    dark = mean_sq_sum <= _MEAN_EPS
    structure = np.where(flat, 1.0, 2.0 * cov / np.where(flat, 1.0, var_sum))
    luminance = np.where(dark, 1.0, 2.0 * mu_a * mu_b / np.where(dark, 1.0, mean_sq_sum))
    return structure * luminance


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
        ValueError: shapes are not 3-D and equal, a patch is empty, or values are NaN/inf.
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
    if k == 0:
        return np.zeros(0, dtype=np.float64)
    xa = fa.reshape(k, h * t)
    xb = fb.reshape(k, h * t)
    mu_a = xa.mean(axis=1)
    mu_b = xb.mean(axis=1)
    da = xa - mu_a[:, None]
    db = xb - mu_b[:, None]
    var_a = np.einsum("kn,kn->k", da, da) / (h * t)
    var_b = np.einsum("kn,kn->k", db, db) / (h * t)
    cov = np.einsum("kn,kn->k", da, db) / (h * t)
    q = _index_from_moments(mu_a, mu_b, var_a, var_b, cov)
    return np.clip(q, 0.0, 1.0)


def uiqi(a: np.ndarray, b: np.ndarray) -> float:
    """Global UIQI of two equally shaped images (any ndim >= 1), clipped to [0, 1].

    Raises:
        ValueError: shapes differ, an image is empty, or values are NaN/inf.
    """
    fa = _as_float_array("uiqi: a", a)
    fb = _as_float_array("uiqi: b", b)
    if fa.shape != fb.shape:
        raise ValueError(f"uiqi: shapes differ, {fa.shape} vs {fb.shape}")
    if fa.size == 0:
        raise ValueError("uiqi: images must have at least one pixel")
    return float(uiqi_pairs(fa.reshape(1, 1, -1), fb.reshape(1, 1, -1))[0])


def _window_sums(x: np.ndarray, win_h: int, win_w: int) -> np.ndarray:
    """Sums of ``x`` (H, W) over every fully inside ``win_h x win_w`` window (integral image)."""
    s = np.zeros((x.shape[0] + 1, x.shape[1] + 1), dtype=np.float64)
    np.cumsum(np.cumsum(x, axis=0), axis=1, out=s[1:, 1:])
    return s[win_h:, win_w:] - s[:-win_h, win_w:] - s[win_h:, :-win_w] + s[:-win_h, :-win_w]


def windowed_uiqi(a: np.ndarray, b: np.ndarray, window_px: int = FRAME_WINDOW_PX) -> float:
    """Wang–Bovik's windowed UIQI of two (H, W) images, clipped to [0, 1].

    The local index is computed in every ``window_px x window_px`` window lying fully
    inside the image (stride 1; the window shrinks to the image's height or width when
    the image is smaller) and averaged; the mean is then clipped to [0, 1].

    Raises:
        ValueError: not 2-D, shapes differ, empty, NaN/inf, or ``window_px < 2``.
    """
    fa = _as_float_array("windowed_uiqi: a", a)
    fb = _as_float_array("windowed_uiqi: b", b)
    if fa.ndim != 2 or fa.shape != fb.shape:
        raise ValueError(f"windowed_uiqi expects two equal (H, W) images, got {fa.shape} and {fb.shape}")
    if fa.size == 0:
        raise ValueError("windowed_uiqi: images must have at least one pixel")
    if int(window_px) != window_px or window_px < 2:
        raise ValueError(f"windowed_uiqi: window_px must be an integer >= 2, got {window_px!r}")
    _check_finite("windowed_uiqi: a", fa)
    _check_finite("windowed_uiqi: b", fb)
    win_h = min(int(window_px), fa.shape[0])
    win_w = min(int(window_px), fa.shape[1])
    n = float(win_h * win_w)
    # Integer-valued strips (uint8) give exact integral images in float64.
    mu_a = _window_sums(fa, win_h, win_w) / n
    mu_b = _window_sums(fb, win_h, win_w) / n
    var_a = np.maximum(_window_sums(fa * fa, win_h, win_w) / n - mu_a * mu_a, 0.0)
    var_b = np.maximum(_window_sums(fb * fb, win_h, win_w) / n - mu_b * mu_b, 0.0)
    cov = _window_sums(fa * fb, win_h, win_w) / n - mu_a * mu_b
    q = _index_from_moments(mu_a, mu_b, var_a, var_b, cov)
    return float(np.clip(q.mean(), 0.0, 1.0))


def frame_quality(prev_strip: np.ndarray, strip: np.ndarray) -> float:
    """Image quality in [0, 1] of a camera strip against the previous frame.

    The similarity of consecutive frames (Kwok & Rad §5): Wang–Bovik's windowed UIQI
    (``FRAME_WINDOW_PX`` windows) between the two strips. Turning shifts the image and
    smears it by motion blur, both of which lower the local similarity, so the figure
    falls as the turn rate (and with it the blur) grows.

    Args:
        prev_strip: ``(H, W)`` previous frame, gray levels (any real dtype).
        strip: ``(H, W)`` current frame.

    Raises:
        ValueError: shapes differ or are not 2-D, or values are NaN/inf.
    """
    return windowed_uiqi(prev_strip, strip, FRAME_WINDOW_PX)
