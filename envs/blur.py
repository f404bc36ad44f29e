"""Camera effects applied to a rendered strip: motion blur along rows and sensor noise.

Turning at ``omega`` rad/s during an exposure of ``exposure_s`` seconds sweeps the image
centre sideways by ``|omega| * exposure_s * focal_px`` pixels; the blur is a centred box of
that length along each row (fractional lengths weight the two end taps), so edges are
smeared but not shifted. The model takes the centre's length for the whole row: a pinhole
column at bearing ``b`` sweeps ``1 / cos(b)^2`` times as far (a third more at the border of
a 60° field of view), which it leaves out. Sensor noise is additive Gaussian in gray levels, drawn from the episode's
``numpy.random.Generator``.
"""

from __future__ import annotations

import cv2
import numpy as np


def blur_length_px(turn_rate_radps: float, exposure_s: float, focal_px: float) -> float:
    """Motion-blur length in pixels for a turn rate (rad/s), exposure (s) and focal length (px)."""
    return abs(float(turn_rate_radps)) * float(exposure_s) * float(focal_px)


def box_kernel(length_px: float) -> np.ndarray:
    """Centred 1-D box of total length ``length_px`` (>= 0), as float32 taps summing to 1.

    Tap ``k`` (offset ``k - m`` from the centre) weighs the overlap of ``[k - m - 1/2,
    k - m + 1/2]`` with ``[-length/2, length/2]``; lengths up to one pixel give ``[1]``.
    """
    half = 0.5 * max(float(length_px), 1.0)
    m = int(np.ceil(half - 0.5))
    offsets = np.arange(-m, m + 1, dtype=np.float64)
    weights = np.clip(np.minimum(offsets + 0.5, half) - np.maximum(offsets - 0.5, -half), 0.0, None)
    return (weights / weights.sum()).astype(np.float32)


def motion_blur(strip: np.ndarray, length_px: float) -> np.ndarray:
    """Blur a ``(H, W)`` float32 strip along its rows with :func:`box_kernel`; returns float32."""
    kernel = box_kernel(length_px)
    if kernel.size == 1:
        return strip.astype(np.float32, copy=True)
    return cv2.filter2D(strip.astype(np.float32), -1, kernel[None, :], borderType=cv2.BORDER_REPLICATE)


def add_sensor_noise(strip: np.ndarray, std: float, rng: np.random.Generator) -> np.ndarray:
    """``strip`` (float, gray levels) plus ``N(0, std^2)`` per pixel; returns float32."""
    if std <= 0.0:
        return strip.astype(np.float32, copy=True)
    return (strip + rng.normal(0.0, std, size=strip.shape)).astype(np.float32)


def to_uint8(strip: np.ndarray) -> np.ndarray:
    """Round and clip a float strip to ``uint8`` gray levels."""
    return np.clip(np.rint(strip), 0, 255).astype(np.uint8)
