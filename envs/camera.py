"""The camera model: the one place where image columns and bearings meet.

Conventions (used by the renderer, the ground truth and the vision front-end alike):

* Bearings are measured in the robot frame, in radians, **positive to the left**
  (counter-clockwise, as the world's heading), zero straight ahead, wrapped to (-pi, pi].
* Image columns are continuous pixel coordinates ``u`` in ``[0, width_px]``; pixel ``i``
  covers ``[i, i + 1)`` so its centre is ``i + 0.5``. Column 0 is the left edge of the
  image, so a landmark to the left (positive bearing) has a *small* column.
* The camera is a pinhole at the robot's centre, looking along the robot's heading, with
  focal length ``f = (width_px / 2) / tan(hfov / 2)`` pixels and principal point
  ``cx = width_px / 2``::

      u = cx - f * tan(bearing)          bearing = atan((cx - u) / f)
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np

ArrayLike = np.ndarray | float


def wrap_angle(angle: ArrayLike) -> np.ndarray:
    """Wrap angles (radians) to the half-open interval (-pi, pi]; any shape."""
    wrapped = np.mod(np.asarray(angle, dtype=np.float64) + np.pi, 2.0 * np.pi) - np.pi
    # np.mod maps +pi to -pi; the convention keeps +pi.
    return np.where(wrapped == -np.pi, np.pi, wrapped)


def wrap_heading(heading_rad: float) -> float:
    """One finite heading (radians) wrapped to (-pi, pi] exactly: the remainder of 2 pi.
    ``wrap_angle``'s ``heading + pi`` rounds first (0.1 comes back 0.10000000000000009, and
    1e17 rad loses every digit); the env's true pose and the headings a caller gives it (a
    start pose, ``visible_from``'s pose) use this one."""
    h = math.remainder(float(heading_rad), 2.0 * math.pi)
    return math.pi if h == -math.pi else h


def holds_boolean(value: object) -> bool:
    """True when ``value`` is a boolean (Python's or numpy's) or a list or tuple with one
    among its entries. numpy casts ``[True, 1.5, 0]`` to float64 ``[1.0, 1.5, 0.0]``, so
    the array's dtype shows only an all-boolean one; the pose and action checks refuse both."""
    if isinstance(value, (list, tuple)):
        return any(np.asarray(v).dtype.kind == "b" for v in value)
    return isinstance(value, (bool, np.bool_)) or (isinstance(value, np.ndarray) and value.dtype.kind == "b")


def finite_pose(value: object) -> np.ndarray | None:
    """``value`` as a finite ``(3,)`` float64 pose ``[x_m, y_m, phi_rad]``, or None when it
    is none: ragged, not of real numbers (strings such as ``"1"``, booleans, also one
    among numbers, objects), another shape, NaN or inf. The pose check of the env's
    ``start_pose`` and ``visible_from`` and of the runner's frame conversions."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):  # ragged nesting
        return None
    if raw.dtype.kind not in "iuf":
        return None
    pose = raw.astype(np.float64)
    if pose.shape != (3,) or holds_boolean(value):
        return None
    return pose if np.all(np.isfinite(pose)) else None


def is_real_number(value: object) -> bool:
    """A Python or numpy integer or float: the type check of the config and measurement
    validators (a ``bool`` is an ``int`` to Python, but no number here; nor is a string).
    A Python integer beyond float64's range (``10**400``) is none either: every such value
    is used as a float, and ``float()`` or ``np.isfinite`` of it raises ``OverflowError``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        return False
    return not isinstance(value, int) or abs(value) <= sys.float_info.max


def is_finite_number(value: object) -> bool:
    """``is_real_number`` and finite (not NaN, not inf). ``math.isfinite``, not numpy's,
    which raises TypeError on a Python int beyond int64 (``10**20``)."""
    return is_real_number(value) and math.isfinite(value)  # type: ignore[arg-type]


@dataclass(frozen=True)
class CameraModel:
    """A forward-looking pinhole camera that renders a thin horizontal strip.

    Attributes:
        width_px: strip width in pixels.
        height_px: strip height in pixels.
        hfov_rad: horizontal field of view in radians, in (0, pi).
        mount_height_m: height of the optical centre above the floor, metres.
        max_range_m: the far plane's depth, metres: nothing farther along the optical
            axis is rendered or reported visible (``envs.visibility``), so a point at
            bearing ``b`` is seen out to a range of ``max_range_m / cos(b)``, up to
            ``max_range_m / cos(hfov / 2)`` at the image border. ``sees`` tests the
            range, a little stricter off the axis.
    """

    width_px: int = 320
    height_px: int = 32
    hfov_rad: float = float(np.deg2rad(60.0))
    mount_height_m: float = 0.4
    max_range_m: float = 10.0

    def __post_init__(self) -> None:
        for name, least in (("width_px", 8), ("height_px", 1)):
            value = getattr(self, name)
            if not (is_finite_number(value) and int(value) == value and value >= least):
                raise ValueError(f"camera {name} must be an integer >= {least}, got {value!r}")
        if not (is_finite_number(self.hfov_rad) and 0.0 < self.hfov_rad < np.pi):
            raise ValueError(f"camera hfov_rad must lie in (0, pi), got {self.hfov_rad!r}")
        for name in ("mount_height_m", "max_range_m"):
            value = getattr(self, name)
            if not (is_finite_number(value) and value > 0.0):
                raise ValueError(f"camera {name} must be a finite number > 0, got {value!r}")

    @property
    def focal_px(self) -> float:
        """Focal length in pixels."""
        return 0.5 * self.width_px / float(np.tan(0.5 * self.hfov_rad))

    @property
    def cx_px(self) -> float:
        """Principal point column in pixels (the image centre)."""
        return 0.5 * self.width_px

    @property
    def vfov_rad(self) -> float:
        """Vertical field of view in radians implied by the strip's aspect ratio."""
        return 2.0 * float(np.arctan(np.tan(0.5 * self.hfov_rad) * self.height_px / self.width_px))

    def bearing_to_column(self, bearing_rad: ArrayLike) -> np.ndarray:
        """Continuous column (pixels) of robot-frame bearings (radians); any shape.

        Bearings outside the field of view map outside ``[0, width_px]``; bearings at or
        beyond +-pi/2 have no image and give NaN.
        """
        b = np.asarray(bearing_rad, dtype=np.float64)
        behind = np.abs(b) >= 0.5 * np.pi
        with np.errstate(invalid="ignore"):
            u = self.cx_px - self.focal_px * np.tan(np.where(behind, 0.0, b))
        return np.where(behind, np.nan, u)

    def column_to_bearing(self, column_px: ArrayLike) -> np.ndarray:
        """Robot-frame bearing (radians, positive left) of continuous columns; any shape."""
        u = np.asarray(column_px, dtype=np.float64)
        return np.arctan((self.cx_px - u) / self.focal_px)

    def bearing_sigma(self, column_px: ArrayLike, column_sigma_px: ArrayLike) -> np.ndarray:
        """Standard deviation (radians) of the bearing given a column's std (pixels).

        First-order propagation through ``column_to_bearing``:
        ``|d bearing / d u| = f / (f^2 + (cx - u)^2)``.
        """
        u = np.asarray(column_px, dtype=np.float64)
        f = self.focal_px
        return np.asarray(column_sigma_px, dtype=np.float64) * f / (f * f + (self.cx_px - u) ** 2)

    def sees(self, bearing_rad: np.ndarray, range2_m2: np.ndarray) -> np.ndarray:
        """Boolean mask: a point at robot-frame bearing ``bearing_rad`` (wrapped) and squared
        range ``range2_m2`` is in the field of view (``in_view`` without margin: ``|bearing|
        <= hfov / 2``) and within ``max_range_m`` of *range*; two comparisons, for large
        arrays. The env reports by depth (``max_range_m`` along the optical axis), so off
        the axis it sees a little farther than this: of the env's reported sightings on
        the first 400 route steps (seed 0) this refuses 0.2 % in Office, 0.6 % in Corridor
        and 2.7 % in Hall (60° field of view, far plane at 14 m)."""
        return (np.abs(bearing_rad) <= 0.5 * self.hfov_rad) & (range2_m2 <= self.max_range_m**2)

    def in_view(self, bearing_rad: ArrayLike, margin_px: float = 0.0) -> np.ndarray:
        """Boolean mask: bearing projects inside the image, ``margin_px`` from each border."""
        u = self.bearing_to_column(bearing_rad)
        with np.errstate(invalid="ignore"):
            return (u >= margin_px) & (u <= self.width_px - margin_px)
