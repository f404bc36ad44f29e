"""The vision front-end: one camera strip in, one frame of bearing ``Detections`` out.

``FrontEnd.process`` finds vertical edges (``filter.vision.edges``), turns their columns
into bearings and bearing sigmas through the shared ``envs.camera.CameraModel`` (never a
projection of its own), cuts a template patch around each edge, and scores the frame
against the previous one with the Wang–Bovik index
(``filter.vision.quality.frame_quality``). A landmark's template is compared with a new
detection's by the filter, with ``filter.vision.quality.uiqi_pairs``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from envs.camera import CameraModel, is_finite_number, is_real_number
from filter.config import require
from filter.measurements import MAX_SIGMA_RAD, MIN_SIGMA_RAD, Detections
from filter.vision.edges import ROW_COMBINE_MODES, detect_edges
from filter.vision.quality import frame_quality

#: Bound on every pixel length of the config: no strip is wider (the env's limit,
#: ``scenarios.schema.MAX_TEXTURE_TEXELS``); larger values would only build huge kernels.
MAX_PX = 8192


@dataclass(frozen=True)
class FrontEndConfig:
    """Parameters of the front-end; override with ``dataclasses.replace``.

    Attributes:
        min_contrast_gray: least step height of an edge, gray levels (0..255).
        smoothing_sigma_px: Gaussian sigma of the gradient smoothing, pixels (>= 0; 0 =
            none). 0.7 px keeps the sub-pixel fit within 0.08 px on sharp and one-pixel
            ramp steps under grain, while edges 2-3 px apart still give separate peaks
            (first 400 route steps of every built-in scenario: recall of all contrasted
            landmarks 0.975 at 0.7 px against 0.967 at 1.0 px, same bearing RMS).
        nms_radius_px: an edge must be the strongest gradient within this many pixels
            on each side (>= 1); closer edges merge into the stronger. 1 resolves
            crowded far walls seen at a slant.
        contrast_reach_px: the step height is measured between the pixels this far
            beyond the edge on each side (>= 1); steps blurred over up to twice this
            width are measured at full height. 1 keeps a narrow panel's two opposite
            steps from cancelling each other.
        row_combine: how the strip's rows make one profile, ``"mean"`` (best against
            uncorrelated grain) or ``"median"`` (robust to a few odd rows).
        column_sigma_px: standard deviation of a detected column, pixels (> 0); turned
            into each bearing's sigma by ``CameraModel.bearing_sigma``. The measured
            column error on the built-in routes is 0.18 px RMS (largest 1.9 px, where
            landmarks crowd on far walls), so 0.5 px is deliberately conservative.
        merge_ramps: report one edge per run of gradient peaks rather than one per peak
            (``filter.vision.edges``, steps 3b-5b): for motion-blurred strips, where one
            edge blurred over more than ~8 px is otherwise reported several times and
            beyond ~30 px missed. Off by default (the results in scenarios/RESULTS.md are
            without it).
        ramp_floor: with ``merge_ramps``, two neighbouring gradient peaks of one sign are
            one run when the smaller is at least this share of the larger and the
            gradient between them stays above this share of the smaller, in (0, 1].
        max_ramp_px: with ``merge_ramps``, the widest run of peaks (pixels, first to
            last) taken for one blurred edge; a wider one is a gradual shading, its
            peaks kept single. Make it longer than the longest motion blur of the images
            (``|omega| * exposure_s * focal_px``: 33 px in the ``images-x8`` variants at
            1.5 rad/s), in [1, MAX_PX]. A smooth shading steeper than about
            ``min_contrast_gray / max_ramp_px`` (0.3 gray levels per pixel) can be
            reported as blurred edges.
        template_width_px: columns ``T`` of each template patch (>= 1). The patch around
            column ``u`` spans pixels ``round(u) - T // 2`` to ``round(u) - T // 2 + T -
            1`` (all rows); beyond the strip's border the border column is repeated,
            so edges near the border keep full-size templates (the same rule as
            ``scenarios.sources.cut_templates``).
    """

    min_contrast_gray: float = 12.0
    smoothing_sigma_px: float = 0.7
    nms_radius_px: int = 1
    contrast_reach_px: int = 1
    row_combine: str = "mean"
    column_sigma_px: float = 0.5
    merge_ramps: bool = False
    ramp_floor: float = 0.25
    max_ramp_px: int = 40
    template_width_px: int = 9

    def __post_init__(self) -> None:
        def positive(name: str) -> None:
            value = getattr(self, name)
            require(self, name, is_finite_number(value) and value > 0.0, "a finite number > 0")

        def integer_in_range(name: str) -> None:
            value = getattr(self, name)
            ok = not isinstance(value, bool) and isinstance(value, (int, np.integer)) and 1 <= value <= MAX_PX
            require(self, name, ok, f"an integer in [1, {MAX_PX}]")

        positive("min_contrast_gray")
        positive("column_sigma_px")
        sigma = self.smoothing_sigma_px
        require(self, "smoothing_sigma_px", is_real_number(sigma) and bool(0.0 <= sigma <= MAX_PX), f"a number in [0, {MAX_PX}]")
        integer_in_range("nms_radius_px")
        integer_in_range("contrast_reach_px")
        integer_in_range("template_width_px")
        integer_in_range("max_ramp_px")
        require(self, "row_combine", self.row_combine in ROW_COMBINE_MODES, f"one of {ROW_COMBINE_MODES}")
        require(self, "merge_ramps", isinstance(self.merge_ramps, (bool, np.bool_)), "True or False")
        floor = self.ramp_floor
        require(self, "ramp_floor", is_real_number(floor) and bool(0.0 < floor <= 1.0), "a number in (0, 1]")


def validate_strip(strip: object, camera: CameraModel) -> np.ndarray:
    """The strip as a ``(H, W)`` uint8 array, or a ``ValueError`` naming what is wrong."""
    arr = np.asarray(strip)
    expected = (camera.height_px, camera.width_px)
    if arr.ndim != 2:
        raise ValueError(f"strip must be 2-D {expected} (H, W), got ndim {arr.ndim} with shape {arr.shape}")
    if arr.dtype.kind in "fc" and not np.all(np.isfinite(arr)):
        raise ValueError(f"strip contains NaN or inf (dtype {arr.dtype}); expected uint8 gray levels")
    if arr.dtype != np.uint8:
        raise ValueError(f"strip must have dtype uint8, got {arr.dtype}")
    if arr.shape != expected:
        raise ValueError(f"strip must have shape {expected} (H, W) for this camera, got {arr.shape}")
    return arr


def cut_patches(strip: np.ndarray, column_px: np.ndarray, width_px: int) -> np.ndarray:
    """``(K, H, width_px)`` float32 patches around columns (border column repeated)."""
    width_px = int(width_px)  # a numpy.uint64 would turn the int64 columns into floats
    start = np.rint(column_px).astype(np.int64) - width_px // 2
    cols = np.clip(start[:, None] + np.arange(width_px)[None, :], 0, strip.shape[1] - 1)  # (K, T)
    return np.ascontiguousarray(np.moveaxis(strip[:, cols], 1, 0), dtype=np.float32)


class FrontEnd:
    """Camera strip -> bearing detections, templates and frame quality.

    Args:
        camera: the camera model the strips were rendered with.
        config: detection parameters.

    The front-end keeps the previous strip for the frame quality; call ``reset()`` at the
    start of every episode (the first frame after it has ``frame_quality == 1``).
    """

    def __init__(self, camera: CameraModel, config: FrontEndConfig = FrontEndConfig()) -> None:
        if not isinstance(camera, CameraModel):
            raise TypeError(f"camera must be an envs.camera.CameraModel, got {type(camera).__name__}")
        if not isinstance(config, FrontEndConfig):
            raise TypeError(f"config must be a FrontEndConfig, got {type(config).__name__}")
        # The smallest bearing sigma it reports is at the image border, the largest at its
        # centre: outside Detections' range, the first frame with an edge would fail.
        border_sigma = float(camera.bearing_sigma(0.0, config.column_sigma_px))
        centre_sigma = float(camera.bearing_sigma(camera.cx_px, config.column_sigma_px))
        if not border_sigma >= MIN_SIGMA_RAD:
            raise ValueError(
                f"FrontEndConfig.column_sigma_px = {config.column_sigma_px!r} gives bearing sigmas down to "
                f"{border_sigma:.3g} rad at the image border with this camera, below Detections' "
                f"MIN_SIGMA_RAD = {MIN_SIGMA_RAD:g} rad"
            )
        if not centre_sigma <= MAX_SIGMA_RAD:
            raise ValueError(
                f"FrontEndConfig.column_sigma_px = {config.column_sigma_px!r} gives bearing sigmas up to "
                f"{centre_sigma:.3g} rad at the image centre with this camera, above Detections' "
                f"MAX_SIGMA_RAD = {MAX_SIGMA_RAD:.6g} rad"
            )
        self.camera = camera
        self.config = config
        self._previous: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the previous frame (a new episode starts)."""
        self._previous = None

    def process(self, strip: np.ndarray) -> Detections:
        """Detections of one ``(H, W)`` uint8 strip, sorted by column (left to right).

        Raises:
            ValueError: the strip is not 2-D, not uint8, holds NaN/inf, or does not match
                the camera's ``(height_px, width_px)``.
        """
        strip = validate_strip(strip, self.camera)
        cfg = self.config
        edges = detect_edges(
            strip,
            row_combine=cfg.row_combine,
            smoothing_sigma_px=cfg.smoothing_sigma_px,
            nms_radius_px=cfg.nms_radius_px,
            contrast_reach_px=cfg.contrast_reach_px,
            min_contrast_gray=cfg.min_contrast_gray,
            merge_ramps=bool(cfg.merge_ramps),
            ramp_floor=float(cfg.ramp_floor),
            max_ramp_px=int(cfg.max_ramp_px),
        )
        previous, self._previous = self._previous, strip.copy()
        quality = 1.0 if previous is None else frame_quality(previous, strip)
        return Detections(
            bearing_rad=self.camera.column_to_bearing(edges.column_px),
            sigma_rad=self.camera.bearing_sigma(edges.column_px, cfg.column_sigma_px),
            column_px=edges.column_px,
            contrast=edges.contrast,
            polarity=edges.polarity,
            templates=cut_patches(strip, edges.column_px, cfg.template_width_px),
            frame_quality=quality,
        )
