"""What the filters consume from one camera frame: a batch of bearing detections.

Both measurement sources produce this: the vision front-end (edges found in the camera
strip) and the oracle (the environment's true bearings plus noise, for development and
ablations). The filters know nothing else about the world.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from envs.camera import CameraModel, is_real_number, wrap_angle

#: Smallest accepted bearing sigma, radians: far below any camera's (a pixel of a
#: 320-column strip is ~3e-3 rad), far above where ``sigma**2`` underflows (~1e-154).
MIN_SIGMA_RAD = 1e-12

#: Largest accepted bearing sigma, radians: a full turn, beyond which a bearing says
#: nothing (and far below where a filter's ``(sigma * scale)**2`` overflows, ~1e154).
MAX_SIGMA_RAD = 2.0 * np.pi


#: How far past the field of view's edge, in the detection's own sigma, a bearing is
#: still taken as in view (noise on an edge at the border).
FOV_TOLERANCE_SIGMAS = 6.0


def check_in_field_of_view(bearing_rad: np.ndarray, sigma_rad: np.ndarray, camera: CameraModel) -> None:
    """``ValueError`` for a bearing (``(K,)`` radians, wrapped) outside the camera's field
    of view by more than ``FOV_TOLERANCE_SIGMAS`` of its sigma: a filter predicts no
    landmark visible there (the particle filter would start another landmark at every
    sighting of it, which map management never charges). Raised for a sensor wider than
    ``camera.hfov_rad`` says."""
    half = 0.5 * camera.hfov_rad
    outside = np.flatnonzero(np.abs(bearing_rad) > half + FOV_TOLERANCE_SIGMAS * sigma_rad)
    if outside.size:
        k = int(outside[0])
        raise ValueError(
            f"detection {k} has bearing {bearing_rad[k]:.4f} rad, outside the camera's field of view "
            f"(|bearing| <= hfov_rad / 2 = {half:.4f} rad, plus {FOV_TOLERANCE_SIGMAS:g} sigma = "
            f"{FOV_TOLERANCE_SIGMAS * sigma_rad[k]:.2g}); {outside.size} of {bearing_rad.size} detections are: "
            f"give the filter a CameraModel as wide as the sensor"
        )


def _frozen(values: np.ndarray, dtype: type) -> np.ndarray:
    """A read-only copy of ``values`` as ``dtype``: what ``Detections`` checked is what the
    filters read, whatever the caller does later with the array it passed."""
    out = np.array(values, dtype=dtype)
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class Detections:
    """Bearing detections of one frame, as fixed-dtype, read-only arrays of length ``K``
    (copies of those given, checked once here).

    Attributes:
        bearing_rad: ``(K,)`` float64, robot frame, positive left, wrapped to (-pi, pi]
            (a bearing given outside it is wrapped).
        sigma_rad: ``(K,)`` float64 in [``MIN_SIGMA_RAD``, ``MAX_SIGMA_RAD``], standard
            deviation of each bearing, radians.
        column_px: ``(K,)`` float64, sub-pixel image column of each edge (see
            ``envs.camera``), NaN where the source has no image (never for the front-end).
        contrast: ``(K,)`` float64 >= 0, edge strength in gray levels (0..255 scale).
        polarity: ``(K,)`` int8, +1 when intensity rises left to right, -1 when it falls.
        templates: ``(K, H, T)`` float32 (other real dtypes are cast), the strip's patch
            of ``T`` columns around each edge (all ``H`` rows), gray levels 0..255; used
            for appearance matching.
        frame_quality: scalar in [0, 1], image quality of the whole frame against the
            previous frame (1 for the first frame); low when motion blur is strong.
    """

    bearing_rad: np.ndarray
    sigma_rad: np.ndarray
    column_px: np.ndarray
    contrast: np.ndarray
    polarity: np.ndarray
    templates: np.ndarray
    frame_quality: float = 1.0

    def __post_init__(self) -> None:
        for name in ("bearing_rad", "sigma_rad", "column_px", "contrast", "polarity", "templates"):
            try:
                np.shape(getattr(self, name))
            except ValueError:  # ragged nesting: numpy's "inhomogeneous shape" from deep inside
                raise ValueError(f"Detections.{name} must be an array, got a ragged sequence {getattr(self, name)!r}") from None
        k = np.shape(self.bearing_rad)
        if len(k) != 1:
            raise ValueError(f"Detections.bearing_rad must be 1-D, got shape {k}")
        for name in ("sigma_rad", "column_px", "contrast", "polarity"):
            if np.shape(getattr(self, name)) != k:
                raise ValueError(
                    f"Detections.{name} must have shape {k}, got {np.shape(getattr(self, name))}"
                )
        if np.ndim(self.templates) != 3 or np.shape(self.templates)[0] != k[0]:
            raise ValueError(
                f"Detections.templates must have shape ({k[0]}, H, T), got {np.shape(self.templates)}"
            )
        # Booleans are refused: True would pass for a bearing of 1 rad or a polarity of +1.
        templates = np.asarray(self.templates)
        if templates.dtype.kind not in "iuf":
            raise ValueError(f"Detections.templates must be real numbers, got dtype {templates.dtype}")
        # Checked after the cast: a float64 beyond float32's range becomes inf there.
        with np.errstate(over="ignore"):
            templates = _frozen(templates, np.float32)
        if not np.all(np.isfinite(templates)):
            raise ValueError("Detections.templates must be finite gray levels (float32), without NaN or inf")
        object.__setattr__(self, "templates", templates)
        for name in ("bearing_rad", "sigma_rad", "column_px", "contrast"):
            values = np.asarray(getattr(self, name))
            if values.dtype.kind not in "iuf":
                raise ValueError(f"Detections.{name} must be real numbers, got dtype {values.dtype}")
            object.__setattr__(self, name, _frozen(values, np.float64))
        polarity = np.asarray(self.polarity)
        if polarity.dtype.kind not in "iuf" or not np.all((polarity == 1) | (polarity == -1)):
            raise ValueError("Detections.polarity must be +1 or -1")
        object.__setattr__(self, "polarity", _frozen(polarity, np.int8))
        if not np.all(np.isfinite(self.bearing_rad)):
            raise ValueError("Detections.bearing_rad contains NaN or inf")
        # Only bearings outside (-pi, pi] are wrapped: the others stay bit for bit.
        outside = (self.bearing_rad <= -np.pi) | (self.bearing_rad > np.pi)
        if np.any(outside):
            wrapped = np.where(outside, wrap_angle(self.bearing_rad), self.bearing_rad)
            object.__setattr__(self, "bearing_rad", _frozen(wrapped, np.float64))
        # A sigma whose square underflows to 0 would make every likelihood -inf or NaN.
        if not np.all((self.sigma_rad >= MIN_SIGMA_RAD) & (self.sigma_rad <= MAX_SIGMA_RAD)):
            raise ValueError(f"Detections.sigma_rad must lie in [{MIN_SIGMA_RAD:g}, {MAX_SIGMA_RAD:.6g}] rad (finite)")
        if np.any(np.isinf(self.column_px)):
            raise ValueError("Detections.column_px contains inf (NaN marks a detection without an image)")
        if not np.all(np.isfinite(self.contrast)) or np.any(self.contrast < 0.0):
            raise ValueError("Detections.contrast must be finite and >= 0")
        q = self.frame_quality
        if not is_real_number(q) or not 0.0 <= q <= 1.0:
            raise ValueError(f"Detections.frame_quality must be a number in [0, 1], got {q!r}")
        object.__setattr__(self, "frame_quality", float(q))

    def __len__(self) -> int:
        return int(np.shape(self.bearing_rad)[0])

    @classmethod
    def empty(cls, height_px: int, template_width_px: int, frame_quality: float = 1.0) -> "Detections":
        """A frame with no detections (templates shaped ``(0, height_px, template_width_px)``).

        Raises:
            ValueError: ``height_px`` or ``template_width_px`` not an integer >= 1, or
                ``frame_quality`` not a number in [0, 1].
        """
        for name, value in (("height_px", height_px), ("template_width_px", template_width_px)):
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"Detections.empty: {name} must be an integer >= 1, got {value!r}")
        z = np.zeros(0, dtype=np.float64)
        return cls(
            bearing_rad=z,
            sigma_rad=z.copy(),
            column_px=z.copy(),
            contrast=z.copy(),
            polarity=np.zeros(0, dtype=np.int8),
            templates=np.zeros((0, height_px, template_width_px), dtype=np.float32),
            frame_quality=frame_quality,
        )
