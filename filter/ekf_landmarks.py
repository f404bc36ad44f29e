"""Bearing-only EKF algebra shared by FastSLAM 2.0 (and usable by any Gaussian estimator).

All functions are vectorised over arbitrary leading batch dimensions ``...`` (for
FastSLAM: particles, or particles x landmarks). Frames: poses ``[x, y, phi]``, anchors
and landmark points are in the same (filter) frame, metres and radians; the bearing is
robot-frame, positive left (counter-clockwise), as ``envs.camera``.

Measurement model (paper eq. 3): ``theta = atan2(yf - y, xf - x) - phi``, here with the
landmark in inverse-depth form (``inverse_depth_bearing``).
"""

from __future__ import annotations

import numpy as np

from envs.camera import wrap_angle

#: Smallest measurement noise variance an EKF update applies, relative to the prior's
#: ``h P h^T``: at 1e-9 the posterior keeps seven digits above double round-off.
REL_NOISE_FLOOR = 1e-9

#: ``|u|^2`` below this is clamped (``inverse_depth_bearing``) so a landmark on top of the
#: robot gives a large but finite Jacobian rather than a division by zero. Dimensionless:
#: ``|u| = rho d`` is the robot-to-point distance ``d`` in units of the point's distance
#: ``1 / rho`` from its anchor, so the clamp acts within ``1e-3 / rho`` of the point
#: (1 cm for a landmark 10 m from its anchor); the bearing itself is not clamped.
_MIN_SCALED_RANGE_SQ = 1e-6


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
    """One scalar EKF update, ``P' = P - (P h^T)(P h^T)^T / s``, symmetrised, with
    ``s = h P h^T + max(noise_var, REL_NOISE_FLOOR h P h^T)``.

    Args:
        mean: ``(..., d)`` prior means.
        cov: ``(..., d, d)`` prior covariances.
        innovation: ``(...)`` wrapped measured-minus-predicted bearing, radians.
        h: ``(..., d)`` measurement Jacobian row.
        noise_var: ``(...)`` measurement noise variance (everything in the innovation
            variance except ``h cov h^T``), rad^2, > 0; ``inf`` leaves that mean and
            covariance unchanged (how the callers skip an outlier).

    Returns:
        Posterior ``(mean, cov)`` with the input shapes.
    """
    ph = _mat_vec(cov, h)
    hph = np.sum(h * ph, axis=-1)
    # A measurement far more precise than the prior (noise below REL_NOISE_FLOOR of
    # h P h^T) would cancel P to round-off and leave it indefinite.
    s = hph + np.maximum(noise_var, REL_NOISE_FLOOR * hph)
    new_mean = mean + ph * (innovation / s)[..., None]
    new_cov = cov - ph[..., :, None] * (ph / s[..., None])[..., None, :]
    new_cov = 0.5 * (new_cov + np.swapaxes(new_cov, -1, -2))
    return new_mean, new_cov


def inverse_depth_bearing(
    pose: np.ndarray, anchor: np.ndarray, landmark: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Predicted bearing of an inverse-depth landmark and its Jacobians.

    The landmark is ``[theta, rho]``: the world-frame direction of the ray from its
    ``anchor`` (the position it was first seen from) and the inverse of its distance
    along that ray, so the point is ``anchor + (cos theta, sin theta) / rho``. With
    ``u = rho (anchor - p) + (cos theta, sin theta)`` (the direction from the robot,
    scaled by ``rho``; reversed for ``rho < 0``, a point "beyond infinity") the bearing
    is ``atan2(u_y, u_x) - phi``: smooth through ``rho = 0`` (a point at infinity) and
    nearly linear in ``rho`` (Civera, Davison, Montiel 2008), which a Cartesian EKF is
    not while the depth is unknown.

    Args:
        pose: ``(..., 3)`` robot poses.
        anchor: ``(..., 2)`` ray origins.
        landmark: ``(..., 2)`` ``[theta, rho]`` (rad, 1/m).

    Returns:
        ``bearing (...)`` wrapped, ``H_pose (..., 3)``, ``H_landmark (..., 2)``.
    """
    theta, rho = landmark[..., 0], landmark[..., 1]
    c, s = np.cos(theta), np.sin(theta)
    ax = anchor[..., 0] - pose[..., 0]
    ay = anchor[..., 1] - pose[..., 1]
    ux, uy = rho * ax + c, rho * ay + s
    q = np.maximum(ux * ux + uy * uy, _MIN_SCALED_RANGE_SQ)
    gx, gy = -uy / q, ux / q  # d bearing / d u
    bearing = wrap_angle(np.arctan2(uy, ux) - pose[..., 2])
    h_lm = np.stack([gx * -s + gy * c, gx * ax + gy * ay], axis=-1)
    h_pose = np.stack([-rho * gx, -rho * gy, -np.ones_like(q)], axis=-1)
    return bearing, h_pose, h_lm


def inverse_depth_point(anchor: np.ndarray, landmark: np.ndarray, min_rho: float) -> np.ndarray:
    """Cartesian point ``(..., 2)`` of inverse-depth landmarks (``rho`` clamped to ``min_rho``)."""
    rho = np.maximum(landmark[..., 1], min_rho)
    return anchor + np.stack([np.cos(landmark[..., 0]), np.sin(landmark[..., 0])], axis=-1) / rho[..., None]


def inverse_depth_to_point(
    anchor: np.ndarray, landmark: np.ndarray, cov: np.ndarray, min_rho: float
) -> tuple[np.ndarray, np.ndarray]:
    """Cartesian point ``(..., 2)`` and first-order covariance ``(..., 2, 2)`` of
    inverse-depth landmarks; ``rho`` is clamped to ``min_rho`` (> 0) so a landmark whose
    depth is still unknown (``rho <= 0``) lands far away rather than behind its anchor.
    The Jacobian is the unclamped point's, taken at the clamped ``rho`` (not the clamp's
    zero derivative in ``rho``): such a landmark's covariance stays huge along its ray."""
    theta = landmark[..., 0]
    rho = np.maximum(landmark[..., 1], min_rho)
    c, s = np.cos(theta), np.sin(theta)
    point = inverse_depth_point(anchor, landmark, min_rho)
    jac = np.empty(np.shape(theta) + (2, 2))
    jac[..., 0, 0], jac[..., 0, 1] = -s / rho, -c / rho**2
    jac[..., 1, 0], jac[..., 1, 1] = c / rho, -s / rho**2
    return point, jac @ cov @ np.swapaxes(jac, -1, -2)
