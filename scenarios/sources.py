"""Measurement sources: turn one env frame into the ``Detections`` a filter consumes.

Two sources, one interface (``reset()`` then ``measure(strip, info)`` once per frame):

* ``FrontEndSource`` runs the vision front-end on the camera strip, exactly what a
  filter on a real robot would see. Each detection is *labelled* afterwards with the
  true id of the nearest truly visible landmark column within ``gate_px`` whose edge has
  the detection's polarity (``-1`` when none is that close: a spurious edge, e.g. where
  a wall is cut off by the far plane). The labels go to scoring (association accuracy),
  to ``bearing-slam compare``'s smoother, and to the filter only under
  ``association="known"``.
* ``OracleSource`` skips vision: the environment's true bearings of the visible
  landmarks plus Gaussian noise of ``bearing_sigma_rad`` (independent in every frame, or
  AR(1) over the frames a landmark stays in view), wrapped, with templates cut
  from the strip at the true columns so appearance matching still has real pixels. The
  labels are the true ids themselves.

Both return a ``LabelledDetections``: the filter's ``Detections`` plus ``true_ids``
``(K,)`` int64 aligned with them. Bearings are robot-frame radians, positive left
(``envs.camera``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Protocol

import numpy as np

from envs.camera import CameraModel, is_finite_number, is_real_number, wrap_angle
from filter.measurements import MAX_SIGMA_RAD, MIN_SIGMA_RAD, Detections


def _scalar(value: object) -> object:
    """The element of a 0-d numpy array (``np.array(0.01)`` is a number here), else
    ``value`` itself, for ``is_real_number``."""
    return value.item() if isinstance(value, np.ndarray) and value.shape == () else value


def _template_width(value: object) -> int | None:
    """``value`` as a template width in pixels, an integer >= 1 (an integral float such as
    9.0 counts), or None when it is none: inf, NaN, None, a bool, a fraction (``int()`` of
    the first three had raised its own OverflowError, ValueError or TypeError)."""
    width = _scalar(value)
    if is_finite_number(width) and int(width) == width and width >= 1:
        return int(width)
    return None


#: ``true_ids`` label of a detection that matches no truly visible landmark.
SPURIOUS = -1


@dataclass(frozen=True)
class LabelledDetections:
    """One frame's detections and, for scoring only, the true landmark id of each.

    Attributes:
        detections: what the filter sees.
        true_ids: ``(K,)`` int64, the env landmark id behind detection ``k``, or
            ``SPURIOUS`` (-1) when no truly visible landmark is near it.
    """

    detections: Detections
    true_ids: np.ndarray

    def __post_init__(self) -> None:
        if np.shape(self.true_ids) != (len(self.detections),):
            raise ValueError(
                f"true_ids must have shape ({len(self.detections)},), got {np.shape(self.true_ids)}"
            )


class MeasurementSource(Protocol):
    """What the runner needs of a measurement source."""

    def reset(self) -> None:
        """Forget the previous frame (call at the start of every episode)."""

    def measure(self, strip: np.ndarray, info: Mapping[str, Any]) -> LabelledDetections:
        """Detections of one frame (``strip`` ``(H, W)`` uint8, the env's ``info``)."""


def _check_strip(strip: np.ndarray, camera: CameraModel) -> np.ndarray:
    strip = np.asarray(strip)
    if strip.dtype != np.uint8 or strip.shape != (camera.height_px, camera.width_px):
        raise ValueError(
            f"strip must be uint8 of shape {(camera.height_px, camera.width_px)}, "
            f"got {strip.dtype} {strip.shape}"
        )
    return strip


def _truth_array(info: Mapping[str, Any], key: str, dtype: type) -> np.ndarray:
    """The env ground truth ``info[key]`` as a flat ``dtype`` array (``ValueError`` naming a
    missing key).

    With ``info["visible_count"]`` (an env made with ``pad_visible=True``, as its vector
    entry point makes them) only the first ``visible_count`` entries are the landmarks;
    the rest is padding (ids -1, NaN bearings and columns), which the oracle had turned
    into detections of NaN bearing.
    """
    try:
        raw = info[key]
    except KeyError:
        raise ValueError(f"env info lacks the ground-truth key {key!r}") from None
    except TypeError:  # None, a list: not subscriptable by a key
        raise ValueError(f"env info must be a mapping (the env's info dict), got {type(info).__name__}") from None
    try:
        arr = np.asarray(raw, dtype=dtype).reshape(-1)
    except (TypeError, ValueError):  # int("a") had named neither the key nor the info
        raise ValueError(f"env info {key!r} must be an array of {np.dtype(dtype).name}, got {raw!r}") from None
    if "visible_count" not in info:
        return arr
    count = _scalar(info["visible_count"])
    if not (isinstance(count, (int, np.integer)) and not isinstance(count, bool) and 0 <= count <= arr.size):
        raise ValueError(
            f"env info visible_count must be an integer in [0, {arr.size}] (the length of {key!r}), "
            f"got {info['visible_count']!r}"
        )
    return arr[: int(count)]


def _visible(info: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(ids, bearings, columns, contrast)`` of the truly visible landmarks in ``info``."""
    ids = _truth_array(info, "visible_ids", np.int64)
    bearings = _truth_array(info, "visible_bearings_rad", np.float64)
    columns = _truth_array(info, "visible_columns_px", np.float64)
    contrast = _truth_array(info, "visible_contrast", np.float64)
    if not (ids.shape == bearings.shape == columns.shape == contrast.shape):
        raise ValueError(
            "env info visible_* arrays differ in length: "
            f"{ids.shape}, {bearings.shape}, {columns.shape}, {contrast.shape}"
        )
    return ids, bearings, columns, contrast


def cut_templates(strip: np.ndarray, columns_px: np.ndarray, width_px: int) -> np.ndarray:
    """Patches ``(K, H, width_px)`` float32 of ``strip`` centred on continuous columns.

    The patch around column ``u`` spans pixels ``round(u) - width_px // 2`` onwards;
    pixels beyond the strip's border repeat the border column (edge padding).

    Raises:
        ValueError: ``width_px`` is no integer >= 1, or a column is NaN or inf (a NaN
            had been cast to the most negative int64, its patch silently column 0's).
    """
    width = _template_width(width_px)  # a float width had made float indices (IndexError)
    if width is None:
        raise ValueError(f"template width_px must be an integer >= 1, got {width_px!r}")
    h, w = strip.shape
    columns_px = np.asarray(columns_px, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(columns_px)):
        raise ValueError(f"template columns must be finite pixels, got {columns_px[~np.isfinite(columns_px)][:3]}")
    start = np.rint(columns_px).astype(np.int64) - width // 2
    idx = np.clip(start[:, None] + np.arange(width)[None, :], 0, w - 1)  # (K, T)
    # strip[:, idx] is (H, K, T); the filter wants (K, H, T).
    return np.ascontiguousarray(np.transpose(strip[:, idx], (1, 0, 2)).astype(np.float32))


def _polarity(templates: np.ndarray) -> np.ndarray:
    """+1 where the patch brightens left to right, -1 where it darkens (int8)."""
    t = templates.shape[2]
    if t < 2:
        return np.ones(templates.shape[0], dtype=np.int8)
    left = templates[:, :, : t // 2].mean(axis=(1, 2))
    right = templates[:, :, t - t // 2 :].mean(axis=(1, 2))
    return np.where(right >= left, 1, -1).astype(np.int8)


class OracleSource:
    """True bearings of the visible landmarks plus Gaussian noise.

    Every landmark the env reports visible (``info["visible_ids"]``: in view, in range,
    not occluded) is detected, also one seen without an edge (``visible_contrast`` 0,
    which the front-end cannot detect: 2.1 % of the landmark sightings on Office's
    whole route, seed 0), and two landmarks at one point (a panel boundary on a
    T-junction's corner, Office ids 16 and 27) give two detections.

    Args:
        camera: the env's camera model.
        bearing_sigma_rad: standard deviation of the added bearing noise (radians,
            in [``filter.measurements.MIN_SIGMA_RAD``, ``MAX_SIGMA_RAD``]);
            also reported as each detection's ``sigma_rad``.
        rng: the only source of randomness.
        template_width_px: width ``T`` of the template patches cut at the true columns.
        correlation: ``rho`` in [0, 1): a landmark seen in consecutive frames keeps its
            noise as a stationary AR(1) process, ``e_t = rho e_(t-1) + sqrt(1 - rho^2) s_t``
            with white ``s_t ~ N(0, sigma^2)`` (the std stays ``sigma``; the correlation
            ``lag`` frames later is ``rho^lag``). A landmark not seen in the frame before
            starts afresh. 0 (default): independent noise in every frame.
    """

    def __init__(
        self,
        camera: CameraModel,
        bearing_sigma_rad: float,
        rng: np.random.Generator,
        template_width_px: int = 9,
        correlation: float = 0.0,
    ) -> None:
        sigma, rho = _scalar(bearing_sigma_rad), _scalar(correlation)
        # A bool is no number (True had been a 1 rad sigma), a string or None no TypeError.
        if not (is_real_number(sigma) and MIN_SIGMA_RAD <= sigma <= MAX_SIGMA_RAD):
            raise ValueError(
                f"bearing_sigma_rad must lie in [{MIN_SIGMA_RAD:g}, {MAX_SIGMA_RAD:.6g}] (finite), got {bearing_sigma_rad!r}"
            )
        if not (is_real_number(rho) and 0.0 <= rho < 1.0):
            raise ValueError(f"correlation must be in [0, 1), got {correlation!r}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        if not isinstance(camera, CameraModel):
            raise TypeError(f"camera must be an envs.camera.CameraModel, got {type(camera).__name__}")
        width = _template_width(template_width_px)
        if width is None:
            raise ValueError(f"template_width_px must be an integer >= 1, got {template_width_px!r}")
        self.camera = camera
        self.bearing_sigma_rad = float(bearing_sigma_rad)
        self.template_width_px = width
        self.correlation = float(correlation)
        self._rng = rng
        self._previous: np.ndarray | None = None
        # The last frame's landmark ids (ascending) and their noise, for the AR(1) noise.
        self._noise_ids = np.zeros(0, dtype=np.int64)
        self._noise = np.zeros(0)

    def reset(self) -> None:
        """Forget the previous frame and the AR(1) noise (call at the start of every episode)."""
        self._previous = None
        self._noise_ids, self._noise = np.zeros(0, dtype=np.int64), np.zeros(0)

    def _bearing_noise(self, ids: np.ndarray) -> np.ndarray:
        """``(K,)`` noise of this frame's landmarks ``ids`` (radians)."""
        fresh = self._rng.normal(0.0, self.bearing_sigma_rad, size=ids.shape[0])
        if self.correlation == 0.0:
            return fresh
        noise = fresh
        if self._noise_ids.size:
            at = np.minimum(np.searchsorted(self._noise_ids, ids), self._noise_ids.size - 1)
            seen = self._noise_ids[at] == ids
            rho = self.correlation
            noise[seen] = rho * self._noise[at[seen]] + np.sqrt(1.0 - rho * rho) * fresh[seen]
        order = np.argsort(ids, kind="stable")
        self._noise_ids, self._noise = ids[order], noise[order]
        return noise

    def measure(self, strip: np.ndarray, info: Mapping[str, Any]) -> LabelledDetections:
        """Noisy true bearings (radians, robot frame) of ``info``'s visible landmarks, with
        templates cut from ``strip`` ``(H, W)`` uint8 at their true columns."""
        strip = _check_strip(strip, self.camera)
        ids, bearings, columns, contrast = _visible(info)
        k = ids.shape[0]
        noisy = wrap_angle(bearings + self._bearing_noise(ids))
        templates = cut_templates(strip, columns, self.template_width_px)
        detections = Detections(
            bearing_rad=noisy,
            sigma_rad=np.full(k, self.bearing_sigma_rad),
            # The column the noisy bearing projects to, so bearing and column agree.
            column_px=self.camera.bearing_to_column(noisy),
            contrast=np.maximum(contrast, 0.0),
            polarity=_polarity(templates),
            templates=templates,
            frame_quality=self._frame_quality(strip),
        )
        return LabelledDetections(detections=detections, true_ids=ids.copy())

    def _frame_quality(self, strip: np.ndarray) -> float:
        """The front-end's frame quality of this strip against the previous one (1 at first)."""
        from filter.vision.quality import frame_quality  # one definition, shared with vision

        # A copy, as the front-end keeps: a caller that reuses its frame buffer (a camera
        # driver's) would otherwise overwrite the previous frame with this one (Q = 1).
        previous, self._previous = self._previous, strip.copy()
        return 1.0 if previous is None else float(frame_quality(previous, strip))


class FrontEndSource:
    """The vision front-end, with ground-truth labels attached for scoring.

    Args:
        camera: the env's camera model.
        frontend_config: a ``filter.vision.FrontEndConfig`` (``None``: its defaults).
        gate_px: a detection is labelled with the id of the nearest truly visible
            landmark whose true column lies within this many pixels and whose edge has
            the detection's polarity (``info["visible_polarity"]``); else ``SPURIOUS``.
            Labels are not one to one: two detections can take one landmark's id.
    """

    def __init__(self, camera: CameraModel, frontend_config: Any = None, gate_px: float = 3.0) -> None:
        gate = _scalar(gate_px)
        # A bool is no number (True had been a 1 px gate), a string or None no numpy TypeError.
        if not (is_finite_number(gate) and gate > 0.0):
            raise ValueError(f"gate_px must be finite and > 0, got {gate_px!r}")
        self.camera = camera
        self.frontend_config = frontend_config
        self.gate_px = float(gate_px)
        self._frontend = self._make_frontend()

    def _make_frontend(self) -> Any:
        from filter.vision import FrontEnd, FrontEndConfig

        config = FrontEndConfig() if self.frontend_config is None else self.frontend_config
        return FrontEnd(self.camera, config)

    def reset(self) -> None:
        """Forget the previous frame (call at the start of every episode)."""
        # A fresh front-end forgets the previous frame used for frame quality.
        self._frontend = self._make_frontend()

    def measure(self, strip: np.ndarray, info: Mapping[str, Any]) -> LabelledDetections:
        """The front-end's detections of ``strip`` ``(H, W)`` uint8, labelled from ``info``."""
        strip = _check_strip(strip, self.camera)
        detections = self._frontend.process(strip)
        ids, _, columns, _ = _visible(info)
        polarity = _truth_array(info, "visible_polarity", np.int64)
        if polarity.shape != ids.shape:
            raise ValueError(f"env info visible_polarity has shape {polarity.shape}, visible_ids {ids.shape}")
        labels = label_by_nearest_column(
            detections.column_px, ids, columns, self.gate_px, detections.polarity, polarity
        )
        return LabelledDetections(detections=detections, true_ids=labels)


def label_by_nearest_column(
    detected_px: np.ndarray,
    true_ids: np.ndarray,
    true_px: np.ndarray,
    gate_px: float,
    detected_polarity: np.ndarray | None = None,
    true_polarity: np.ndarray | None = None,
) -> np.ndarray:
    """For each detected column, the id of the nearest true column within ``gate_px``.

    With polarities (``(K,)`` and ``(V,)``, +1 / -1, 0: no edge; give both or neither),
    a true column is a candidate only for detections of its own polarity, so a landmark
    without an edge is never a label: an edge of the opposite sign near a landmark (the
    far plane cutting a wall off just beside it, a landmark reported hidden but drawn)
    is not that landmark.

    A NaN column (detected or true) is near nothing.

    Returns ``(K,)`` int64, ``SPURIOUS`` where no (candidate) true column is within the gate.

    Raises:
        ValueError: ``gate_px`` is not a number > 0 (NaN had labelled every detection
            spurious without a word), or polarities are given for one side alone or
            do not match the columns' shapes.
    """
    gate = _scalar(gate_px)
    if not (is_real_number(gate) and gate > 0.0):
        raise ValueError(f"gate_px must be a number > 0, got {gate_px!r}")
    detected_px = np.asarray(detected_px, dtype=np.float64).reshape(-1)
    true_px = np.asarray(true_px, dtype=np.float64).reshape(-1)
    if (detected_polarity is None) != (true_polarity is None):
        raise ValueError("give both detected_polarity and true_polarity, or neither")
    labels = np.full(detected_px.shape[0], SPURIOUS, dtype=np.int64)
    if detected_px.size == 0 or true_px.size == 0:
        return labels
    # NaN is no distance: argmin takes the first NaN for the nearest, which had hidden the
    # true column beside it.
    dist = np.abs(detected_px[:, None] - true_px[None, :])  # (K, V)
    dist = np.where(np.isnan(dist), np.inf, dist)
    if detected_polarity is not None:
        det_pol = np.asarray(detected_polarity, dtype=np.int64).reshape(-1)
        true_pol = np.asarray(true_polarity, dtype=np.int64).reshape(-1)
        if det_pol.shape != detected_px.shape or true_pol.shape != true_px.shape:
            raise ValueError(
                f"polarities of shapes {det_pol.shape}, {true_pol.shape} for columns {detected_px.shape}, {true_px.shape}"
            )
        dist = np.where((det_pol[:, None] == true_pol[None, :]) & (true_pol[None, :] != 0), dist, np.inf)
    nearest = np.argmin(dist, axis=1)
    close = dist[np.arange(detected_px.shape[0]), nearest] <= gate_px
    labels[close] = np.asarray(true_ids, dtype=np.int64)[nearest[close]]
    return labels
