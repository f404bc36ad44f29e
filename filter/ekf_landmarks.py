"""Bearing-only EKF algebra shared by FastSLAM 2.0 (and usable by any Gaussian estimator).

All functions are vectorised over arbitrary leading batch dimensions ``...`` (for
FastSLAM: particles, or particles x landmarks). Frames: poses ``[x, y, phi]`` and
landmark positions ``[x, y]`` are in the same (filter) frame, metres and radians; the
bearing is robot-frame, positive left (counter-clockwise), as ``envs.camera``.

Measurement model (paper eq. 3): ``theta = atan2(yf - y, xf - x) - phi``.
"""

from __future__ import annotations

import numpy as np

from envs.camera import wrap_angle

#: Squared distances below this (m^2) are clamped so a landmark on top of the robot
#: gives a large but finite Jacobian rather than a division by zero.
_MIN_RANGE_SQ_M2 = 1e-6


def bearing_and_jacobians(
    pose: np.ndarray, landmark: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Predicted bearing and its Jacobians w.r.t. the pose and the landmark.

    Args:
        pose: ``(..., 3)`` robot poses ``[x, y, phi]``.
        landmark: ``(..., 2)`` landmark positions, broadcastable against ``pose[..., :2]``.

    Returns:
        ``bearing (...)`` wrapped radians, ``H_pose (..., 3)``, ``H_landmark (..., 2)``.
    """
    dx = landmark[..., 0] - pose[..., 0]
    dy = landmark[..., 1] - pose[..., 1]
    q = np.maximum(dx * dx + dy * dy, _MIN_RANGE_SQ_M2)
    bearing = wrap_angle(np.arctan2(dy, dx) - pose[..., 2])
    h_lm = np.stack([-dy / q, dx / q], axis=-1)
    h_pose = np.stack([dy / q, -dx / q, -np.ones_like(q)], axis=-1)
    return bearing, h_pose, h_lm


def _mat_vec(cov: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``cov h^T`` as ``(..., d)``; spelled out over the d <= 3 components because batched
    matmul and einsum are several times slower on such tiny matrices."""
    d = h.shape[-1]
    return np.stack([sum(cov[..., i, j] * h[..., j] for j in range(d)) for i in range(d)], axis=-1)


def quad_form(h: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """``h cov h^T`` for row vectors ``h (..., d)`` and covariances ``cov (..., d, d)``."""
    d = h.shape[-1]
    return sum(h[..., i] * sum(cov[..., i, j] * h[..., j] for j in range(d)) for i in range(d))


def gaussian_log_pdf(innovation: np.ndarray, variance: np.ndarray) -> np.ndarray:
    """Log density of a scalar zero-mean Gaussian with ``variance`` at ``innovation``."""
    return -0.5 * (innovation * innovation / variance + np.log(2.0 * np.pi * variance))


def ekf_bearing_update(
    mean: np.ndarray,
    cov: np.ndarray,
    innovation: np.ndarray,
    h: np.ndarray,
    noise_var: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """One scalar EKF update, ``P' = P - (P h^T)(P h^T)^T / s``, symmetrised.

    Args:
        mean: ``(..., d)`` prior means.
        cov: ``(..., d, d)`` prior covariances.
        innovation: ``(...)`` wrapped measured-minus-predicted bearing, radians.
        h: ``(..., d)`` measurement Jacobian row.
        noise_var: ``(...)`` measurement noise variance (everything in the innovation
            variance except ``h cov h^T``), rad^2, > 0.

    Returns:
        Posterior ``(mean, cov)`` with the input shapes.
    """
    ph = _mat_vec(cov, h)
    s = np.sum(h * ph, axis=-1) + noise_var
    new_mean = mean + ph * (innovation / s)[..., None]
    new_cov = cov - ph[..., :, None] * (ph / s[..., None])[..., None, :]
    new_cov = 0.5 * (new_cov + np.swapaxes(new_cov, -1, -2))
    return new_mean, new_cov


def ray_gaussian(
    origin: np.ndarray,
    direction_rad: np.ndarray,
    range_m: np.ndarray,
    along_sigma_m: np.ndarray,
    across_sigma_m: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """A Gaussian at ``range_m`` along a ray, elongated along it.

    Args:
        origin: ``(..., 2)`` ray origins.
        direction_rad: ``(...)`` world-frame ray directions.
        range_m: ``(...)`` distances along the ray.
        along_sigma_m, across_sigma_m: ``(...)`` standard deviations along and across.

    Returns:
        ``mean (..., 2)`` and ``cov (..., 2, 2)``.
    """
    c, s = np.cos(direction_rad), np.sin(direction_rad)
    mean = origin + range_m[..., None] * np.stack([c, s], axis=-1)
    a2, b2 = along_sigma_m**2, across_sigma_m**2
    cov = np.empty(np.shape(direction_rad) + (2, 2))
    cov[..., 0, 0] = a2 * c * c + b2 * s * s
    cov[..., 1, 1] = a2 * s * s + b2 * c * c
    cov[..., 0, 1] = cov[..., 1, 0] = (a2 - b2) * c * s
    return mean, cov
