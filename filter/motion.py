"""The process model of Kwok & Rad eq. 2, applied to every particle at once."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from envs.camera import wrap_angle


@dataclass(frozen=True)
class OdometryNoise:
    """Standard deviations of the controls each particle uses (proportional + constant).

    Attributes:
        speed_frac: std of the speed per unit of ``|v|`` (dimensionless).
        speed_mps: constant std of the speed, m/s.
        turn_frac: std of the turn rate per unit of ``|omega|``.
        turn_radps: constant std of the turn rate, rad/s.
    """

    speed_frac: float
    speed_mps: float
    turn_frac: float
    turn_radps: float

    @classmethod
    def of(cls, config: Any) -> "OdometryNoise":
        """The noise of a filter config with fields ``speed_noise_frac``, ``speed_noise_mps``,
        ``turn_noise_frac`` and ``turn_noise_radps`` (``FilterConfig``, ``FastSlam2Config``)."""
        return cls(config.speed_noise_frac, config.speed_noise_mps, config.turn_noise_frac, config.turn_noise_radps)


#: Largest accepted odometry magnitude (m/s, rad/s) and step (s): far beyond any robot,
#: small enough that poses and their covariances stay finite (a 1e300 m/s reading would
#: overflow the squares).
MAX_ODOMETRY = 1e6
MAX_DT_S = 1e6


def check_odometry(odometry: object, dt_s: object) -> tuple[float, float, float]:
    """``(v, omega, dt)`` as floats, or ``ValueError`` naming the bad input."""
    odo = np.asarray(odometry, dtype=np.float64) if _numeric(odometry) else None
    if odo is None or odo.shape != (2,):
        raise ValueError(f"odometry must be a (2,) array (v m/s, omega rad/s), got {odometry!r}")
    if not np.all(np.isfinite(odo)):
        raise ValueError(f"odometry contains NaN or inf: {odo}")
    if np.any(np.abs(odo) > MAX_ODOMETRY):
        raise ValueError(f"odometry {odo} exceeds {MAX_ODOMETRY:g} (m/s, rad/s) in magnitude")
    try:
        # float(True) is 1.0: a flag, not a time step; float("0.1") a string, not a number.
        if isinstance(dt_s, (bool, np.bool_, str, bytes)) or (isinstance(dt_s, np.ndarray) and dt_s.dtype.kind not in "iuf"):
            raise TypeError
        dt = float(dt_s)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"dt_s must be a number, got {dt_s!r}") from None
    if not (np.isfinite(dt) and 0.0 < dt <= MAX_DT_S):
        raise ValueError(f"dt_s must be finite, > 0 and <= {MAX_DT_S:g} s, got {dt_s!r}")
    return float(odo[0]), float(odo[1]), dt


def _numeric(x: object) -> bool:
    try:
        return np.asarray(x).dtype.kind in "iuf"  # not bool: True is no speed
    except (TypeError, ValueError):
        return False


def propagate(
    pose: np.ndarray,
    v_mps: float,
    omega_radps: float,
    dt_s: float,
    noise: OdometryNoise,
    rng: np.random.Generator,
) -> None:
    """Move every particle in place by eq. 2 with per-particle noisy controls.

    ``phi' = phi + omega dt``; ``x' = x + v dt cos(phi')``; ``y' = y + v dt sin(phi')``
    (the *new* heading drives the translation), with ``v`` and ``omega`` drawn per
    particle from Gaussians around the measured odometry, std ``frac * |value| + const``.

    Args:
        pose: ``(N, 3)`` particle poses ``[x m, y m, phi rad]``, filter frame; modified.
        v_mps: measured speed, m/s.
        omega_radps: measured turn rate, rad/s (counter-clockwise positive).
        dt_s: time step, seconds.
        noise: the control noise stds.
        rng: the source of the control noise.
    """
    n = pose.shape[0]
    sv = noise.speed_frac * abs(v_mps) + noise.speed_mps
    sw = noise.turn_frac * abs(omega_radps) + noise.turn_radps
    v = v_mps + sv * rng.standard_normal(n)
    w = omega_radps + sw * rng.standard_normal(n)
    phi = wrap_angle(pose[:, 2] + w * dt_s)
    step = v * dt_s
    pose[:, 0] += step * np.cos(phi)
    pose[:, 1] += step * np.sin(phi)
    pose[:, 2] = phi
