"""Vertical intensity edges in a camera strip, at sub-pixel columns.

Column convention (``envs.camera``): pixel ``i`` covers ``[i, i + 1)``, so a step between
pixel ``i - 1`` and pixel ``i`` lies at column ``i``. The gradient sample ``g[i] = p[i] -
p[i - 1]`` of the row profile ``p`` therefore sits exactly at column ``i``; ``g`` has
``W + 1`` samples, with ``g[0] = g[W] = 0`` because the image borders are not edges.

Steps:

1. *Row profile*: the strip's rows combined (mean or median) into one ``(W,)`` profile;
   averaging 32 rows divides uncorrelated grain by ~5.7.
2. *Gradient*: the difference above, smoothed by a Gaussian of ``smoothing_sigma_px``
   (OpenCV ``filter2D``; zero outside the image, i.e. the image continues its border
   value). Smoothing makes the peak of a sharp step three samples wide, which the
   sub-pixel fit needs, and suppresses grain.
3. *Non-maximum suppression*: a sample is a candidate when its magnitude is the largest
   within ``+-nms_radius_px`` (OpenCV ``dilate``) and strictly larger than its left
   neighbour (so a flat-topped peak yields one candidate, its leftmost sample).
4. *Contrast*: the step height ``p[i + r] - p[i - 1 - r]`` (gray levels) across the
   candidate, ``r = contrast_reach_px``; it is exact for a step blurred over up to ``2 r``
   pixels. Candidates below ``min_contrast_gray`` are dropped.
5. *Sub-pixel column*: a parabola through the logarithm of the three gradient magnitudes
   around the peak (the exact three-point fit of a Gaussian-shaped peak, which a
   Gaussian-smoothed step is to within a few hundredths of a pixel); where a neighbour is
   not positive the parabola is fitted to the magnitudes themselves. The offset is
   clipped to +-0.5 px.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

ROW_COMBINE_MODES = ("mean", "median")


@dataclass(frozen=True)
class Edges:
    """Edges of one strip, sorted by column, as ``(K,)`` arrays.

    Attributes:
        column_px: float64 sub-pixel columns (``envs.camera`` convention).
        contrast: float64 step height in gray levels, > 0.
        polarity: int8, +1 where intensity rises left to right, -1 where it falls.
    """

    column_px: np.ndarray
    contrast: np.ndarray
    polarity: np.ndarray


def row_profile(strip: np.ndarray, row_combine: str) -> np.ndarray:
    """``(W,)`` float64 profile of an ``(H, W)`` strip: rows combined by mean or median."""
    if row_combine == "mean":
        return cv2.reduce(strip, 0, cv2.REDUCE_AVG, dtype=cv2.CV_64F).ravel()
    if row_combine == "median":
        return np.median(strip, axis=0).astype(np.float64)
    raise ValueError(f"row_combine must be one of {ROW_COMBINE_MODES}, got {row_combine!r}")


def gaussian_kernel(sigma_px: float) -> np.ndarray:
    """Normalised 1-D Gaussian taps reaching 3 sigma (a single 1 when ``sigma_px == 0``)."""
    if sigma_px == 0.0:
        return np.ones(1, dtype=np.float64)
    half = int(np.ceil(3.0 * sigma_px))
    return cv2.getGaussianKernel(2 * half + 1, sigma_px, cv2.CV_64F).ravel()


def profile_gradient(profile: np.ndarray, smoothing_sigma_px: float) -> np.ndarray:
    """``(W + 1,)`` smoothed gradient; sample ``i`` is the step at column ``i``."""
    g = np.zeros(profile.shape[0] + 1, dtype=np.float64)
    g[1:-1] = np.diff(profile)
    kernel = gaussian_kernel(smoothing_sigma_px)
    if kernel.size == 1:
        return g
    return cv2.filter2D(
        g[None, :], cv2.CV_64F, kernel[None, :], borderType=cv2.BORDER_CONSTANT
    ).ravel()


def _subpixel_offsets(left: np.ndarray, peak: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Vertex offsets in [-0.5, 0.5] of a parabola through (-1, 0, +1) samples."""
    positive = (left > 0.0) & (right > 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ll = np.log(np.where(positive, left, 1.0))
        lp = np.log(np.where(positive, peak, 1.0))
        lr = np.log(np.where(positive, right, 1.0))
    a = np.where(positive, ll, left)
    b = np.where(positive, lp, peak)
    c = np.where(positive, lr, right)
    curvature = a - 2.0 * b + c
    # A peak (strict on the left, >= on the right) has curvature < 0 except on a
    # perfectly flat triple, where the centre is the best guess.
    safe = curvature < 0.0
    offset = np.where(safe, 0.5 * (a - c) / np.where(safe, curvature, -1.0), 0.0)
    return np.clip(offset, -0.5, 0.5)


def detect_edges(
    strip: np.ndarray,
    *,
    row_combine: str,
    smoothing_sigma_px: float,
    nms_radius_px: int,
    contrast_reach_px: int,
    min_contrast_gray: float,
) -> Edges:
    """Vertical edges of a validated ``(H, W)`` uint8 strip; see the module docstring.

    Args:
        strip: ``(H, W)`` uint8, already validated by the caller.
        row_combine: ``"mean"`` or ``"median"`` of the rows.
        smoothing_sigma_px: Gaussian sigma of the gradient smoothing, pixels, >= 0.
        nms_radius_px: half-width of the non-maximum suppression window, pixels, >= 1.
        contrast_reach_px: pixels beyond the step on each side used for its height, >= 1.
        min_contrast_gray: least step height kept, gray levels.
    """
    profile = row_profile(strip, row_combine)
    width = profile.shape[0]
    grad = profile_gradient(profile, smoothing_sigma_px)
    mag = np.abs(grad)
    kernel = np.ones((1, 2 * nms_radius_px + 1), dtype=np.uint8)
    local_max = cv2.dilate(mag[None, :], kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0.0).ravel()
    idx = np.arange(1, width)  # columns 0 and W are the image borders
    keep = (mag[idx] == local_max[idx]) & (mag[idx] > mag[idx - 1]) & (mag[idx] > 0.0)
    idx = idx[keep]
    reach = int(contrast_reach_px)  # a numpy.uint64 would turn the int64 indices into floats
    hi = np.minimum(idx + reach, width - 1)
    lo = np.maximum(idx - 1 - reach, 0)
    step = profile[hi] - profile[lo]
    strong = np.abs(step) >= min_contrast_gray
    idx, step = idx[strong], step[strong]
    offset = _subpixel_offsets(mag[idx - 1], mag[idx], mag[idx + 1])
    return Edges(
        column_px=idx.astype(np.float64) + offset,
        contrast=np.abs(step),
        polarity=np.where(step > 0.0, 1, -1).astype(np.int8),
    )
