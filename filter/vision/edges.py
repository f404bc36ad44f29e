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

With ``merge_ramps`` (off by default), steps 3 and 5 change for motion-blurred strips,
where a blur ramp of ``L`` px makes a gradient plateau ``L`` samples wide whose noise
gives several local maxima (one edge reported several times; beyond ``2 r`` px the
height across one maximum falls short of the step and the edge can be missed):

3b. *Ramp runs*: neighbouring candidates of one sign join into one run when the smaller
    peak is at least ``ramp_floor`` times the larger (a noise-level peak beside a step
    stays apart) and the gradient between them never falls below ``ramp_floor`` times
    the smaller. Between two sharp steps of one sign it dips, with the default
    smoothing, to 0.03-0.3 of the peaks at 4 px apart but only to ~0.4-0.55 at 3 px, so
    the default floor 0.25 joins same-sign steps up to ~3 px apart, and 0.6 keeps those
    apart (at the price of more broken runs under strong noise;
    ``benchmarks/frontend_blur.py``). A run whose peaks span more than ``max_ramp_px``
    is taken for a gradual shading, not a blurred step (the two look alike locally; only
    the length tells), and its peaks stay single; so is a run whose bump (step 5b) spans
    more, and it is measured as a sharp step. A lone candidate is a run of one.
4b. *Contrast* of a blurred step (a bump wider than ``SHARP_BUMP_SAMPLES``) is taken
    across the whole bump (step 5b): ``p[end + r] - p[start - 1 - r]``.
5b. *Column* of a blurred step: the first moment of the gradient magnitude over the
    run's bump: the run's samples and those around it of the run's sign above
    ``BUMP_TAIL`` of its highest peak. For a step blurred by a centred box the sampled
    gradient is symmetric about the step, so the moment lands on it; for a ramp the
    image border cuts, it does not (a step 4 px from the border blurred over 16 px is
    reported ~2 px inwards). A sharp step (a bump of at most ``SHARP_BUMP_SAMPLES``)
    keeps the contrast and the three-point fit at its highest peak, as without merging.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

ROW_COMBINE_MODES = ("mean", "median")

#: Share of a run's highest gradient peak below which its bump ends (``merge_ramps``):
#: low enough to take in nearly all of a bump, high enough that sensor noise beside it
#: does not (on single blurred steps, 0.1 gave a column RMS of 0.04-0.06 px at 2 gray
#: levels of noise for every blur length to 33 px, 0 gave 0.01-0.05, 0.2 gave 0.05-0.10;
#: ``benchmarks/frontend_blur.py``).
BUMP_TAIL = 0.1
#: Widest bump (samples above ``BUMP_TAIL``) still taken for a sharp step, whose column
#: the three-point fit at its peak gives best (a sharp step smoothed by 0.7 px spans 3-4).
SHARP_BUMP_SAMPLES = 5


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
    # float(): OpenCV refuses a numpy longdouble ("can not be safely parsed to 'double'").
    return cv2.getGaussianKernel(2 * half + 1, float(sigma_px), cv2.CV_64F).ravel()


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
    merge_ramps: bool,
    ramp_floor: float,
    max_ramp_px: int,
) -> Edges:
    """Vertical edges of a validated ``(H, W)`` uint8 strip; see the module docstring.

    Args:
        strip: ``(H, W)`` uint8, already validated by the caller.
        row_combine: ``"mean"`` or ``"median"`` of the rows.
        smoothing_sigma_px: Gaussian sigma of the gradient smoothing, pixels, >= 0.
        nms_radius_px: half-width of the non-maximum suppression window, pixels, >= 1.
        contrast_reach_px: pixels beyond the step on each side used for its height, >= 1.
        min_contrast_gray: least step height kept, gray levels.
        merge_ramps: one edge per run of gradient peaks (steps 3b-5b of the module
            docstring) instead of one per peak.
        ramp_floor: with ``merge_ramps``, in (0, 1]: the least share of the larger of
            two peaks of one run the smaller must reach, and the gradient between them
            of the smaller.
        max_ramp_px: with ``merge_ramps``, the widest run (first to last peak, pixels)
            taken for one blurred step; wider, its peaks stay single.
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
    peak = left = right = idx
    if merge_ramps:
        # A sharp step is measured as without merging; a blurred one over its whole bump.
        peak, wide, left, right, centroid = ramp_bumps(grad, *ramp_runs(grad, idx, ramp_floor, max_ramp_px), max_ramp_px)
    reach = int(contrast_reach_px)  # a numpy.uint64 would turn the int64 indices into floats
    hi = np.minimum(right + reach, width - 1)
    lo = np.maximum(left - 1 - reach, 0)
    step = profile[hi] - profile[lo]
    strong = np.abs(step) >= min_contrast_gray
    peak, step = peak[strong], step[strong]
    column = peak.astype(np.float64) + _subpixel_offsets(mag[peak - 1], mag[peak], mag[peak + 1])
    if merge_ramps:
        wide = wide[strong]
        column[wide] = centroid[strong][wide]
    return Edges(
        column_px=column,
        contrast=np.abs(step),
        polarity=np.where(step > 0.0, 1, -1).astype(np.int8),
    )


def ramp_runs(
    grad: np.ndarray, peaks: np.ndarray, floor: float, max_width: int
) -> tuple[np.ndarray, np.ndarray]:
    """``(first, last)``, each ``(R,)`` int64: the first and last peak sample of each run.

    Args:
        grad: ``(W + 1,)`` smoothed gradient.
        peaks: ``(K,)`` ascending candidate samples (non-maximum suppression's).
        floor: in (0, 1]: two neighbouring peaks of one sign join when the smaller is at
            least ``floor`` times the larger and ``|grad|`` between them never falls below
            ``floor`` times the smaller (so the sign holds within a run).
        max_width: a run whose first and last peaks lie more than this many samples
            apart is taken for a gradual shading, not a blurred step: its peaks stay
            single.

    The first condition keeps a noise-level peak beside a step from joining it (the
    step is then measured as without merging).
    """
    if peaks.size < 2:
        return peaks, peaks
    left, right = peaks[:-1], peaks[1:]
    # Lowest and highest gradient over [left, right) of each neighbouring pair.
    low = np.minimum.reduceat(grad[: peaks[-1]], left)
    high = np.maximum.reduceat(grad[: peaks[-1]], left)
    size_left, size_right = np.abs(grad[left]), np.abs(grad[right])
    smaller = np.minimum(size_left, size_right)
    alike = smaller >= floor * np.maximum(size_left, size_right)
    rising = (grad[left] > 0.0) & (grad[right] > 0.0)
    falling = (grad[left] < 0.0) & (grad[right] < 0.0)
    joined = alike & ((rising & (low >= floor * smaller)) | (falling & (-high >= floor * smaller)))
    starts = np.flatnonzero(np.concatenate([[True], ~joined]))
    ends = np.concatenate([starts[1:] - 1, [peaks.size - 1]])
    wide = peaks[ends] - peaks[starts] > max_width
    if np.any(wide):
        # Each peak of a run too wide becomes a run of its own.
        single = np.repeat(wide, ends - starts + 1)
        run_start = np.zeros(peaks.size, dtype=bool)
        run_start[starts] = True
        starts = np.flatnonzero(run_start | single)
        ends = np.concatenate([starts[1:] - 1, [peaks.size - 1]])
    return peaks[starts], peaks[ends]


def ramp_bumps(
    grad: np.ndarray, first: np.ndarray, last: np.ndarray, max_width: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The bump of gradient samples around each run: is it a blurred step, and where.

    Args:
        grad: ``(W + 1,)`` smoothed gradient (``grad[0] = grad[W] = 0``).
        first, last: ``(R,)`` ascending first and last peak samples of the runs.
        max_width: a bump spanning more than this many samples (first to last) is a
            gradual shading, not a blurred step: measured as a sharp one (``wide``
            False), whose contrast across its peak alone a shading does not reach.

    Returns:
        ``(peak, wide, start, end, centroid)``, each ``(R,)``: the sample of the run's
        highest ``|grad|`` (int64); whether it is a blurred step, its bump spanning more
        than ``SHARP_BUMP_SAMPLES`` samples and at most ``max_width`` apart (bool); and,
        where ``wide``, the bump's first and last sample (int64) and the first moment of
        ``|grad|`` over it (float64 column; elsewhere ``start = end = peak`` and the
        moment is NaN).

    The bump of the run ``first .. last`` is the run's samples and those around it whose
    gradient has the run's sign and exceeds ``BUMP_TAIL`` of the run's highest
    ``|grad|``; it stops short of the lowest ``|grad|`` between it and a neighbouring run
    of its sign (two runs never share a sample). A lone peak is first checked without a
    walk, all at once: most are noise or sharp steps, whose bump is narrow. The rest are
    walked in a loop on Python floats (a few samples each, where numpy calls per run
    would cost more).
    """
    g = grad.tolist()
    magnitude = [abs(v) for v in g]
    border = len(g) - 1
    count = first.size
    peak = first.copy()
    multi = np.flatnonzero(first != last)
    for t in multi.tolist():
        peak[t] = max(range(first[t], last[t] + 1), key=magnitude.__getitem__)
    # A lone peak's bump is narrow when, walking out from it, the gradient falls to the
    # cut (or changes sign) within the samples a narrow bump allows on each side.
    sign = np.where(grad[peak] > 0.0, 1.0, -1.0)
    cut = BUMP_TAIL * np.abs(grad[peak])
    steps = np.arange(1, SHARP_BUMP_SAMPLES + 1)
    reach = []
    for direction in (-1, 1):
        side = sign[:, None] * grad[np.clip(peak[:, None] + direction * steps, 0, border)] <= cut[:, None]
        reach.append(np.argmax(np.concatenate([side, np.ones((count, 1), bool)], axis=1), axis=1))
    narrow = (first == last) & (reach[0] + reach[1] + 1 <= SHARP_BUMP_SAMPLES)
    start, end = peak.copy(), peak.copy()
    centroid = np.full(count, np.nan)
    wide = np.zeros(count, dtype=bool)
    starts, ends = first.tolist(), last.tolist()
    for t in np.flatnonzero(~narrow).tolist():
        a, b = starts[t], ends[t]
        run_sign = 1.0 if g[a] > 0.0 else -1.0
        # Bounds no bump reaches: the lowest |grad| towards a neighbouring run of one sign
        # (between signs the sign bounds the bump), else the image borders.
        lo_bound, hi_bound = 0, border
        if t > 0 and (g[ends[t - 1]] > 0.0) == (run_sign > 0.0):
            lo_bound = min(range(ends[t - 1], a + 1), key=magnitude.__getitem__)
        if t + 1 < count and (g[starts[t + 1]] > 0.0) == (run_sign > 0.0):
            hi_bound = min(range(b, starts[t + 1] + 1), key=magnitude.__getitem__)
        run_cut = BUMP_TAIL * magnitude[peak[t]]
        while a - 1 > lo_bound and run_sign * g[a - 1] > run_cut:
            a -= 1
        while b + 1 < hi_bound and run_sign * g[b + 1] > run_cut:
            b += 1
        if SHARP_BUMP_SAMPLES < b - a + 1 and b - a <= max_width:
            weights = magnitude[a : b + 1]
            wide[t], start[t], end[t] = True, a, b
            centroid[t] = a + sum(i * w for i, w in enumerate(weights)) / sum(weights)
    return peak, wide, start, end, centroid
