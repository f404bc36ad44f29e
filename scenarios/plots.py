"""PNG plots of scored episodes: the map over the true world, time series, comparisons.

Every function takes plain arrays in the **world frame** (metres, radians), draws one
figure with matplotlib's Agg canvas (no pyplot, so no global figure state and no
display), writes one PNG of a fixed pixel size (a map's height follows its world; a chart
grows taller only when its legend of many filters, or the upright labels under many
groups, need the room) and returns its path.
Nothing here is random: the same arrays give the same file.
"""

from __future__ import annotations

import itertools
import math
import re
import textwrap
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.path import Path as MarkerPath

#: Dots per inch of every PNG; figure sizes below are in inches, so pixels = inches * DPI.
DPI = 100
#: Map figures are this wide; their height follows the world's aspect within the bounds.
MAP_WIDTH_IN = 10.0
MAP_HEIGHT_BOUNDS_IN = (3.5, 9.0)
# Map axes geometry, inches: left margin, axes width (the legend takes the rest on the
# right), bottom margin (ticks, x label) and top margin (title).
_MAP_LEFT_IN, _MAP_AXES_W_IN, _MAP_BOTTOM_IN, _MAP_TOP_IN = 0.8, 6.6, 0.6, 0.45
SERIES_SIZE_IN = (9.0, 9.5)
COMPARISON_SIZE_IN = (9.0, 5.0)
#: A legend below the axes never leaves them less than this height (all the time series'
#: panels together, a comparison chart's axes), inches: the figure grows taller instead.
SERIES_PANELS_MIN_IN = 6.5
COMPARISON_AXES_MIN_IN = 2.5
#: A legend below the axes has at most this many rows; the filters past them are counted
#: in one entry (``+k more filters``), so that no number of filters makes an unbounded PNG.
LEGEND_ROWS_MAX = 100

_ELLIPSE_POINTS = 48
# Tab10 cycled in a fixed order so a filter keeps its colour across all figures of a report.
_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple",
            "tab:brown", "tab:pink", "tab:gray", "tab:olive", "tab:cyan")


#: Past ten filters the colours come round again: each further round is told apart by a
#: hatch on its bars and a dash pattern on its lines ("//" is taken: CI undefined).
_ROUND_HATCHES = ("", "..", "xx", "oo", "++", "**", "||", "--")
_ROUND_LINESTYLES = ("-", "--", ":", "-.", (0, (6, 1, 1, 1, 1, 1)), (0, (1, 3)), (0, (8, 3)), (0, (3, 1, 1, 1)))


def colour_for(index: int) -> str:
    """The colour of the ``index``-th filter in a report (cycled)."""
    return _COLOURS[index % len(_COLOURS)]


def hatch_for(index: int) -> str:
    """The bars' hatch of the ``index``-th filter: none for the first ten, then one per
    round of the colours, so that filters sharing a colour differ."""
    return _ROUND_HATCHES[index // len(_COLOURS) % len(_ROUND_HATCHES)]


def linestyle_for(index: int) -> str | tuple:
    """The mean line's style of the ``index``-th filter: solid for the first ten, then a
    dash pattern per round of the colours (as ``hatch_for``)."""
    return _ROUND_LINESTYLES[index // len(_COLOURS) % len(_ROUND_LINESTYLES)]


def colour_indices(names: Sequence[str], colour_order: Sequence[str] | None = None) -> list[int]:
    """Each of ``names``' place in ``colour_order`` (default: ``names`` itself), for
    ``colour_for``. A report passes all its filters, in one order, to every chart: a
    filter then keeps its colour where another has no data (all its episodes failed).

    Raises:
        ValueError: a name that ``colour_order`` lacks.
    """
    order = {name: k for k, name in enumerate(names if colour_order is None else colour_order)}
    missing = [name for name in names if name not in order]
    if missing:
        raise ValueError(f"filter {missing[0]!r} is not in the colour order {list(order)}")
    return [order[name] for name in names]


def _new_figure(size_in: tuple[float, float]) -> Figure:
    fig = Figure(figsize=size_in, dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # No bbox_inches="tight": it would change the pixel size with the content.
    # No Software metadata: the file then depends only on the drawing.
    fig.savefig(path, dpi=DPI, format="png", metadata={"Software": None})
    return path


def _as_array(name: str, value: object, trailing: tuple[int, ...]) -> np.ndarray:
    """``value`` as float64 with shape ``(*, *trailing)``; a clear error otherwise."""
    arr = np.asarray(value, dtype=np.float64)
    lead = arr.ndim - len(trailing)
    if lead < 0 or arr.shape[lead:] != trailing:
        want = ", ".join(["*"] * max(lead, 1) + [str(t) for t in trailing])
        raise ValueError(f"{name} must have shape ({want}), got {arr.shape}")
    return arr


def covariance_ellipses(means: np.ndarray, covs: np.ndarray, n_sigma: float = 2.0) -> np.ndarray:
    """Outline points of the ``n_sigma`` ellipse of each 2-D Gaussian.

    Args:
        means: ``(M, 2)`` centres, metres.
        covs: ``(M, 2, 2)`` symmetric covariances, square metres.
        n_sigma: the ellipse is ``{x : (x - m)^T C^-1 (x - m) = n_sigma^2}``.

    Returns:
        ``(M, P, 2)`` closed outlines (first point repeated last).
    """
    means = _as_array("landmark means", means, (2,)).reshape(-1, 2)
    covs = _as_array("landmark covariances", covs, (2, 2)).reshape(-1, 2, 2)
    if len(means) != len(covs):
        raise ValueError(f"{len(means)} landmark means but {len(covs)} covariances")
    sym = 0.5 * (covs + np.swapaxes(covs, 1, 2))
    eigval, eigvec = np.linalg.eigh(sym)
    # Clip tiny negative eigenvalues from round-off; an ellipse cannot have imaginary axes.
    radii = n_sigma * np.sqrt(np.clip(eigval, 0.0, None))  # (M, 2)
    t = np.linspace(0.0, 2.0 * np.pi, _ELLIPSE_POINTS)
    unit = np.stack([np.cos(t), np.sin(t)], axis=-1)  # (P, 2)
    # Point p of ellipse m: V_m @ diag(r_m) @ unit_p.
    outline = np.einsum("mij,mj,pj->mpi", eigvec, radii, unit)
    return outline + means[:, None, :]


#: Estimated landmarks may widen the map's frame by at most this share of the world's size
#: on each side; those farther out are marked at the frame's edge and counted in a note.
ESTIMATE_WIDEN = 0.25
#: Legend label of the landmark ellipses when the filter is not known (``ellipse_label``).
GENERIC_ELLIPSE_LABEL = "2-sigma ellipses:\nthe filter's landmark covariance"


def ellipse_label(filter_name: str) -> str:
    """What the 2-sigma landmark ellipses of ``filter_name``'s map mean, as a legend label.

    The particle filters (``standard``, ``modified`` and their variants) carry no
    per-particle landmark covariance, so their ellipse is the spread of the particles'
    landmark points (it collapses with the diversity); ``fastslam2``'s is the
    moment-matched Gaussian: the particles' EKF covariances plus their spread. A name the
    runner does not know (e.g. a user's ``module:function``) gets a generic label. A
    report's variant label (``modified [particles=100]``) is read by its filter name.
    """
    from scenarios.runner import FILTER_VARIANTS

    base = FILTER_VARIANTS.get(str(filter_name).split(" [", 1)[0], (None, {}))[0]
    if base in ("standard", "modified"):
        return "2-sigma ellipses:\nspread of the particles' landmarks"
    if base == "fastslam2":
        return "2-sigma ellipses:\nEKF covariance + particles' spread"
    return GENERIC_ELLIPSE_LABEL


def length_text(metres: float) -> str:
    """A length for a label: ``1.2 m``, ``0.11 m``, ``35 mm``, ``3.6 mm``, ``3e-07 m``, ``0 m``."""
    if not np.isfinite(metres):
        return "n/a"
    if metres == 0.0:
        return "0 m"
    if metres >= 1.0:
        return f"{metres:.3g} m"
    if metres >= 0.1:
        return f"{metres:.2f} m"
    if metres >= 0.01:
        return f"{metres * 1e3:.0f} mm"
    if metres >= 1e-3:
        return f"{metres * 1e3:.1f} mm"
    return f"{metres:.0e} m"


def cloud_spreads_m(points: np.ndarray) -> np.ndarray:
    """RMS distance of particle points ``(N, ..., 2)`` from their mean over the particles
    (axis 0), metres: one value per point of a particle (per landmark), finite ones only."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim < 2 or pts.shape[0] == 0:
        return np.zeros(0)
    pts = pts.reshape(pts.shape[0], -1, 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns
        dev = pts - np.nanmean(pts, axis=0)
        rms = np.sqrt(np.nanmean(np.sum(dev * dev, axis=-1), axis=0))
    return rms[np.isfinite(rms)]


def plot_trajectory_map(
    path: Path,
    *,
    walls: np.ndarray,
    true_landmarks: np.ndarray,
    true_poses: np.ndarray,
    est_poses: np.ndarray,
    landmark_means: np.ndarray,
    landmark_covs: np.ndarray,
    particle_poses: np.ndarray | None = None,
    particle_landmarks: np.ndarray | None = None,
    title: str,
    ellipse_label: str = GENERIC_ELLIPSE_LABEL,
) -> Path:
    """Top-down map: true world, true vs estimated path, estimated map, particle clouds.

    The frame holds the world (walls, true landmarks, true path; the estimated path
    within one world size of it) and widens for estimated landmarks by at most
    ``ESTIMATE_WIDEN`` of the world's size a side. Estimated landmarks beyond are marked
    by a triangle at the frame's edge pointing towards them, and a note in the axes says
    how many and how far the farthest lies from the world; their ellipses, and ellipses
    larger than the frame, are not drawn (the note counts the latter). The particle
    clouds' legend entries give their spread (``cloud_spreads_m``), since a collapsed
    cloud is too small to see.

    Args:
        path: PNG to write (``map_size_in(...) * DPI`` pixels: ``MAP_WIDTH_IN`` wide, as
            tall as the world's aspect asks within ``MAP_HEIGHT_BOUNDS_IN``).
        walls: ``(W, 4)`` wall segments ``[x0, y0, x1, y1]``, metres.
        true_landmarks: ``(L, 2)`` true landmark positions, metres.
        true_poses: ``(T, 3)`` true ``[x, y, phi]`` per step.
        est_poses: ``(T, 3)`` estimated pose means per step.
        landmark_means: ``(M, 2)`` estimated landmark means (final map).
        landmark_covs: ``(M, 2, 2)`` their covariances; drawn as 2-sigma ellipses.
        particle_poses: ``(N, 3)`` final particle poses, or None.
        particle_landmarks: ``(N, M', 2)`` final particle landmark positions, or None.
        title: figure title.
        ellipse_label: legend label of the ellipses, saying what they are
            (``ellipse_label(filter_name)``; default generic).
    """
    walls = _as_array("walls", walls, (4,)).reshape(-1, 4)
    true_landmarks = _as_array("true landmarks", true_landmarks, (2,)).reshape(-1, 2)
    true_poses = _as_array("true poses", true_poses, (3,)).reshape(-1, 3)
    est_poses = _as_array("estimated poses", est_poses, (3,)).reshape(-1, 3)
    ellipses = covariance_ellipses(landmark_means, landmark_covs)
    landmark_means = np.asarray(landmark_means, dtype=np.float64).reshape(-1, 2)

    lo, hi = _map_limits(walls, true_landmarks, true_poses, est_poses, landmark_means)
    size = map_size_in(hi - lo)
    fig = _new_figure(size)
    ax = fig.add_axes((_MAP_LEFT_IN / size[0], _MAP_BOTTOM_IN / size[1], _MAP_AXES_W_IN / size[0],
                       (size[1] - _MAP_BOTTOM_IN - _MAP_TOP_IN) / size[1]))
    ax.add_collection(LineCollection(walls.reshape(-1, 2, 2), colors="0.2", linewidths=2.0,
                                     label="walls"))
    if particle_landmarks is not None:
        pl = _as_array("particle landmarks", particle_landmarks, (2,))
        spreads = cloud_spreads_m(pl)
        spread = (f"spread median {length_text(float(np.median(spreads)))}, max "
                  f"{length_text(float(spreads.max()))}") if spreads.size else "no landmark"
        pl = pl.reshape(-1, 2)
        ax.scatter(pl[:, 0], pl[:, 1], s=2.0, c="tab:purple", alpha=0.25, linewidths=0,
                   rasterized=True, label=f"landmark particles\n({spread})")
    if particle_poses is not None:
        pp = _as_array("particle poses", particle_poses, (3,)).reshape(-1, 3)
        spreads = cloud_spreads_m(pp[:, :2])  # one value: the position cloud's RMS radius
        spread = length_text(float(spreads[0])) if spreads.size else "n/a"
        ax.scatter(pp[:, 0], pp[:, 1], s=2.0, c="tab:orange", alpha=0.3, linewidths=0,
                   rasterized=True, label=f"pose particles (spread {spread})")
    ax.plot(true_poses[:, 0], true_poses[:, 1], "-", color="tab:green", lw=1.5, label="true path")
    ax.plot(est_poses[:, 0], est_poses[:, 1], "--", color="tab:blue", lw=1.5,
            label="estimated path")
    if len(true_poses):
        ax.plot(true_poses[0, 0], true_poses[0, 1], "o", color="tab:green", ms=5, label="start")
    ax.scatter(true_landmarks[:, 0], true_landmarks[:, 1], marker="x", s=40, c="k",
               linewidths=1.5, label="true landmarks", zorder=4)
    ax.scatter(landmark_means[:, 0], landmark_means[:, 1], marker="+", s=50, c="tab:red",
               linewidths=1.5, label="estimated landmarks", zorder=5)
    inside = np.all((landmark_means >= lo) & (landmark_means <= hi), axis=1)
    outside = ~inside & np.all(np.isfinite(landmark_means), axis=1)
    notes = []
    if outside.any():
        world_lo, world_hi = _world_box(walls, true_landmarks, true_poses)
        if world_lo is None:  # no true world: distances from the frame
            world_lo, world_hi = lo, hi
        far = landmark_means[outside]
        gap = np.maximum(np.maximum(world_lo - far, far - world_hi), 0.0)
        farthest = float(np.max(np.linalg.norm(gap, axis=1)))
        count = int(outside.sum())
        notes.append(f"{count} estimated landmark{'s' if count != 1 else ''} outside the view, "
                     f"farthest {farthest:.3g} m from the world")
        for k, (edge, angle) in enumerate(_edge_markers(far, lo, hi)):
            ax.plot(edge[0], edge[1], marker=arrow_marker(angle), ms=9, color="tab:red", mec="k", mew=0.5,
                    ls="none", clip_on=False, zorder=8,
                    label="estimated landmark outside\nthe view (towards it)" if k == 0 else None)
    if len(ellipses):
        extent = np.ptp(ellipses, axis=1)  # (M, 2) width and height of each outline
        fits = np.all(extent <= hi - lo, axis=1) & np.all(np.isfinite(extent), axis=1)
        too_big = int(np.sum(inside & ~fits))
        if too_big:
            notes.append(f"{too_big} ellipse{'s' if too_big != 1 else ''} larger than the view not drawn")
        drawn = ellipses[inside & fits]
        if len(drawn):
            ax.add_collection(LineCollection(drawn, colors="tab:red", linewidths=0.8, alpha=0.8,
                                             label=ellipse_label))
    if not any(h.get_label() == ellipse_label for h in ax.collections) and len(landmark_means):
        # No ellipse drawn: keep its legend entry, so the reader knows what would be shown.
        ax.plot([], [], "-", color="tab:red", lw=0.8, alpha=0.8, label=ellipse_label)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    if notes:
        ax.text(0.01, 0.01, "\n".join(notes), transform=ax.transAxes, ha="left", va="bottom", fontsize=8,
                zorder=7, bbox={"facecolor": "white", "edgecolor": "0.5", "alpha": 0.85, "pad": 2})
    _map_legend(fig, ax)
    _fit_title(fig, ax, title)
    return _save(fig, path)


#: Type sizes the map's legend tries, largest first, until it fits the strip beside the map.
_MAP_LEGEND_PT = (8.0, 7.0, 6.0)


def _map_legend(fig: Figure, ax) -> None:
    """The map's legend in the strip right of the map, from the map's top down. If it
    would run past the figure's edge it starts higher, up to the figure's top, then takes
    smaller type (``_MAP_LEGEND_PT``), and only then are its labels wrapped to the strip:
    the figure's size follows the world (``map_size_in``), not the legend."""
    renderer = fig.canvas.get_renderer()
    ax.apply_aspect()  # the equal aspect shrinks the axes inside their box: the legend follows
    axes_box = ax.get_window_extent(renderer)
    width_px, height_px = fig.get_figwidth() * fig.dpi, fig.get_figheight() * fig.dpi
    margin = 0.05 * fig.dpi
    handles, labels = ax.get_legend_handles_labels()
    x0 = (axes_box.x1 + 0.02 * axes_box.width) / width_px

    def place(texts: Sequence[str], size: float, top_px: float):
        return ax.legend(handles, texts, loc="upper left", bbox_to_anchor=(x0, top_px / height_px),
                         bbox_transform=fig.transFigure, fontsize=size, markerscale=1.5)

    tries = [(size, top, wrap) for wrap in (False, True) for size in _MAP_LEGEND_PT
             for top in (axes_box.y1, height_px - margin)]
    for k, (size, top, wrap) in enumerate(tries):
        legend = place(labels, size, top)
        over = legend.get_window_extent(renderer).x1 - (width_px - margin)
        if wrap and over > 0:  # the widest label gives up what is over; the handles and frame keep theirs
            widest = max(t.get_window_extent(renderer).width for t in legend.get_texts())
            legend.remove()
            legend = place([_wrapped(fig, label, widest - over, size) for label in labels], size, top)
        box = legend.get_window_extent(renderer)
        if (box.x1 <= width_px - margin and box.y0 >= margin) or k == len(tries) - 1:
            return
        legend.remove()


def map_size_in(extent_m: np.ndarray) -> tuple[float, float]:
    """Figure size (inches) of a map whose axes span ``extent_m`` = ``(dx, dy)`` metres."""
    dx, dy = (float(v) for v in np.maximum(np.asarray(extent_m, dtype=np.float64), 1e-9))
    height = _MAP_AXES_W_IN * dy / dx + _MAP_BOTTOM_IN + _MAP_TOP_IN
    lo, hi = MAP_HEIGHT_BOUNDS_IN
    # Whole pixels, so the PNG's size is exactly size * DPI.
    return MAP_WIDTH_IN, round(min(max(height, lo), hi) * DPI) / DPI


def _finite_rows(points: np.ndarray) -> np.ndarray:
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return points[np.all(np.isfinite(points), axis=1)]


def _world_box(walls, true_landmarks, true_poses) -> tuple[np.ndarray, np.ndarray] | tuple[None, None]:
    """Bounding box of the true world (walls, true landmarks, true path), or ``(None, None)``."""
    world = _finite_rows(np.concatenate([walls.reshape(-1, 2), true_landmarks.reshape(-1, 2),
                                         true_poses[:, :2]]))
    if len(world) == 0:
        return None, None
    return world.min(axis=0), world.max(axis=0)


def _map_limits(walls, true_landmarks, true_poses, est_poses, landmark_means) -> tuple[np.ndarray, np.ndarray]:
    """The map's frame ``(lo, hi)``: the true world and the estimated path, 5 % padded.

    The estimated path widens the world's box by at most the world's size a side, the
    estimated landmarks by at most ``ESTIMATE_WIDEN`` of it: an estimate flung far away
    (an inverse-depth point at 1000 m) must not shrink the world to a corner.
    """
    lo, hi = _world_box(walls, true_landmarks, true_poses)
    if lo is None:
        return np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    size = np.maximum(hi - lo, 1.0)
    for points, widen in ((est_poses[:, :2], 1.0), (landmark_means, ESTIMATE_WIDEN)):
        est = _finite_rows(points)
        if len(est):
            lo, hi = (np.maximum(np.minimum(lo, est.min(axis=0)), lo - widen * size),
                      np.minimum(np.maximum(hi, est.max(axis=0)), hi + widen * size))
    pad = 0.05 * np.maximum(hi - lo, 1.0)
    return lo - pad, hi + pad


def _edge_markers(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """For points outside the frame ``[lo, hi]``: where the ray from the frame's centre to
    each point leaves the frame (just inside it), and the ray's direction in degrees
    (counter-clockwise from +x), for ``arrow_marker``."""
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * 0.98
    out = []
    for p in np.asarray(points, dtype=np.float64).reshape(-1, 2):
        d = p - centre
        with np.errstate(divide="ignore"):
            t = np.min(np.where(np.abs(d) > 0, half / np.abs(d), np.inf))
        out.append((centre + min(t, 1.0) * d, float(np.degrees(np.arctan2(d[1], d[0])))))
    return out


def arrow_marker(direction_deg: float) -> MarkerPath:
    """A narrow triangle marker whose apex points along ``direction_deg`` (an equilateral
    triangle turned by 60 degrees looks like one pointing the other way)."""
    a = np.radians(direction_deg)
    c, s = np.cos(a), np.sin(a)
    shape = np.array([[1.0, 0.0], [-0.6, 0.45], [-0.6, -0.45], [1.0, 0.0]])  # apex along +x
    return MarkerPath(shape @ np.array([[c, s], [-s, c]]), closed=True)


@dataclass(frozen=True)
class EpisodeSeries:
    """Per-step curves of one episode, for the time-series figure.

    Attributes:
        seed: the episode's seed (for nothing but bookkeeping).
        position_error_m: ``(T,)`` distance between estimated and true position, metres.
        heading_error_rad: ``(T,)`` absolute wrapped heading error, radians.
        ess_ratio: ``(T,)`` effective sample size / N.
        landmark_diversity: ``(T,)`` distinct landmark particle values / N (NaN before
            the first landmark).
        ancestry_depth_s: ``(T,)`` how far back every particle shares one ancestor,
            seconds (``filter.genealogy``); None for a log from before it was recorded.
    """

    seed: int
    position_error_m: np.ndarray
    heading_error_rad: np.ndarray
    ess_ratio: np.ndarray
    landmark_diversity: np.ndarray
    ancestry_depth_s: np.ndarray | None = None


_SERIES_PANELS = (
    ("position_error_m", "position error [m]"),
    ("heading_error_rad", "heading error [rad]"),
    ("ess_ratio", "ESS / N [-]"),
    ("landmark_diversity", "landmark diversity [-]"),
    ("ancestry_depth_s", "ancestry depth [s]"),
)
#: With more filters than this, each filter is drawn as its mean over seeds with a min-max
#: band; with this many or fewer, every seed is a thin line under the mean.
SERIES_SEED_LINES_MAX = 3
#: ESS/N jumps between resampling steps; its panel shows a centred rolling mean this long.
ESS_SMOOTHING_S = 1.0


def rolling_mean(values: np.ndarray, window: int) -> np.ndarray:
    """Centred rolling mean over ``window`` steps, ignoring NaN; the window shrinks at the
    ends (so the curve keeps its length) and a step with no finite value stays NaN."""
    values = np.asarray(values, dtype=np.float64).ravel()
    if window <= 1 or values.size == 0:
        return values.copy()
    finite = np.isfinite(values)
    total = np.concatenate([[0.0], np.cumsum(np.where(finite, values, 0.0))])
    count = np.concatenate([[0], np.cumsum(finite)])
    idx = np.arange(values.size)
    lo = np.clip(idx - (window - 1) // 2, 0, values.size)
    hi = np.clip(idx + window // 2 + 1, 0, values.size)
    n = count[hi] - count[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, (total[hi] - total[lo]) / np.maximum(n, 1), np.nan)


def plot_time_series(
    path: Path,
    series_by_filter: Mapping[str, Sequence[EpisodeSeries]],
    *,
    title: str,
    dt_s: float | None = None,
    colour_order: Sequence[str] | None = None,
) -> Path:
    """Errors, ESS/N, landmark diversity and ancestry depth over time, one colour per filter
    (past ten filters, a colour and a dash pattern: ``linestyle_for``).

    The thick line is each filter's mean over seeds at each step (over the seeds still
    running, so episodes of different lengths are fine). With up to
    ``SERIES_SEED_LINES_MAX`` filters every seed is also a thin line; with more, a light
    band spans the seeds' minimum to maximum instead (dozens of seed lines fill the panel
    solid). ESS/N is smoothed by an ``ESS_SMOOTHING_S`` rolling mean (per seed, before
    the mean and band) when ``dt_s`` is given; its label says so. The legend is below
    the panels, in as many columns as its longest label allows; a legend too long for
    the figure makes it taller (``_legend_below``).

    Args:
        path: PNG to write (``SERIES_SIZE_IN * DPI`` pixels; taller if the legend leaves
            the panels less than ``SERIES_PANELS_MIN_IN``).
        series_by_filter: filter name -> its episodes' curves (in legend order).
        title: figure title.
        dt_s: step length in seconds; the time axis is in seconds when given, else steps.
        colour_order: the filters whose places fix the colours (``colour_indices``;
            default: ``series_by_filter``'s order).
    """
    fig = _new_figure(SERIES_SIZE_IN)
    axes = fig.subplots(len(_SERIES_PANELS), 1, sharex=True)
    bands = len(series_by_filter) > SERIES_SEED_LINES_MAX
    window = max(1, int(round(ESS_SMOOTHING_S / dt_s))) if dt_s else 1
    handles = []
    indices = colour_indices(list(series_by_filter), colour_order)
    for index, (name, episodes) in zip(indices, series_by_filter.items()):
        colour, style = colour_for(index), linestyle_for(index)
        seeds = 0
        for (field, _), ax in zip(_SERIES_PANELS, axes):
            curves = [
                np.asarray(getattr(ep, field), dtype=np.float64).ravel()
                for ep in episodes
                if getattr(ep, field) is not None
            ]
            if not curves:
                continue
            if field == "ess_ratio":
                curves = [rolling_mean(curve, window) for curve in curves]
            seeds = max(seeds, len(curves))
            stack = _ragged_stack(curves)
            t = _time_axis(stack.shape[1], dt_s)
            if bands:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN steps
                    low, high = np.nanmin(stack, axis=0), np.nanmax(stack, axis=0)
                ax.fill_between(t, low, high, color=colour, alpha=0.1, linewidth=0)
            else:
                for curve in curves:
                    ax.plot(_time_axis(len(curve), dt_s), curve, color=colour, lw=0.6, alpha=0.35)
            ax.plot(t, _column_nanmean(stack), color=colour, ls=style, lw=1.4 if bands else 1.8)
        handles.append(Line2D([], [], color=colour, ls=style, lw=1.8,
                              label=f"{name} ({seeds} seed{'s' if seeds != 1 else ''})"))
    for (field, label), ax in zip(_SERIES_PANELS, axes):
        if field == "ess_ratio" and window > 1:
            label += f"\n({ESS_SMOOTHING_S:g} s rolling mean)"
        ax.set_ylabel(label, fontsize=9)
        ax.grid(True, alpha=0.3)
        if field in ("ess_ratio", "landmark_diversity"):
            # A share: 0 to 1, widened to a value past it (one it cannot take, shown, not cut off).
            lo, hi = ax.dataLim.intervaly
            ax.set_ylim(min(-0.02, lo - 0.02), max(1.02, hi + 0.02))
    axes[-1].set_xlabel("time [s]" if dt_s else "step [-]")
    axes[0].set_title(title)
    if handles:
        key = ("line: mean over seeds; band: min-max over seeds" if bands
               else "thick line: mean over seeds; thin lines: each seed")
        _legend_below(fig, handles, title=key, left=0.1, right=0.97, top=0.95, gap_in=0.55,
                      axes_in=SERIES_PANELS_MIN_IN, hspace=0.12)
    else:
        fig.subplots_adjust(left=0.1, right=0.97, bottom=0.07, top=0.95, hspace=0.12)
    return _save(fig, path)


def _time_axis(n: int, dt_s: float | None) -> np.ndarray:
    steps = np.arange(n, dtype=np.float64)
    return steps * dt_s if dt_s else steps


def _ragged_stack(curves: Sequence[np.ndarray]) -> np.ndarray:
    """Curves of different lengths as rows of one array, NaN-padded at the end."""
    length = max(len(c) for c in curves)
    stack = np.full((len(curves), length), np.nan)
    for row, curve in enumerate(curves):
        stack[row, : len(curve)] = curve
    return stack


def _column_nanmean(stack: np.ndarray) -> np.ndarray:
    """Per-step mean over the rows of ``_ragged_stack``, ignoring NaN (NaN where none)."""
    finite = np.isfinite(stack)
    count = finite.sum(axis=0)
    total = np.where(finite, stack, 0.0).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


@dataclass(frozen=True)
class BarValue:
    """One bar of the comparison chart.

    Attributes:
        mean: the mean over the episodes (None if undefined).
        ci_half_width: its 95 % CI half-width (None if undefined, ``n < 2``).
        n: number of episodes with a value.
        values: those episodes' values, drawn as dots on the bar (empty: no dots).
    """

    mean: float | None
    ci_half_width: float | None
    n: int
    values: tuple[float, ...] = ()


#: Share of the data's span added above and below it on a comparison chart's y axis.
_COMPARISON_MARGIN = 0.08


def comparison_ylim(values: Mapping[tuple[str, str], BarValue],
                    domain: tuple[float | None, float | None] = (None, None)) -> tuple[float, float]:
    """The y range of a comparison chart: the means, the episodes' values and the bars'
    base 0, with a margin that stops at the bounds of ``domain`` (``(0, 1)`` for a share,
    ``(0, None)`` for a non-negative score). A value past a bound is one the score cannot
    take (a bug to see, not to hide): the range then extends past that bound to show it,
    margin included. The CI whiskers do not widen it: at ``n = 2`` (t = 12.7) they would
    run far past the quantity's range and squash the bars."""
    data = [0.0]
    for bar in values.values():
        if bar.mean is not None and np.isfinite(bar.mean):
            data.append(float(bar.mean))
        data.extend(float(v) for v in bar.values if np.isfinite(v))
    data_lo, data_hi = min(data), max(data)
    span = data_hi - data_lo if data_hi > data_lo else max(abs(data_hi), 1.0)
    lo = data_lo - _COMPARISON_MARGIN * span if data_lo < 0.0 else 0.0
    hi = data_hi + _COMPARISON_MARGIN * span if data_hi > 0.0 or lo == 0.0 else 0.0
    d_lo, d_hi = domain
    if d_lo is not None and data_lo >= d_lo:
        lo = max(lo, float(d_lo))
    if d_hi is not None and data_hi <= d_hi:
        hi = min(hi, float(d_hi))
    # A bound that values lie past is drawn: keep it inside the range, not on its edge.
    if d_lo is not None and data_lo < d_lo:
        hi = max(hi, float(d_lo) + _COMPARISON_MARGIN * span)
    if d_hi is not None and data_hi > d_hi:
        lo = min(lo, float(d_hi) - _COMPARISON_MARGIN * span)
    return lo, hi


def plot_comparison(
    path: Path,
    values: Mapping[tuple[str, str], BarValue],
    *,
    scenarios: Sequence[str],
    filters: Sequence[str],
    ylabel: str,
    title: str,
    scenario_labels: Sequence[str] | None = None,
    domain: tuple[float | None, float | None] = (None, None),
    colour_order: Sequence[str] | None = None,
) -> Path:
    """Grouped bars: one group per scenario, one bar per filter (its colour, and past ten
    filters a hatch: ``hatch_for``), 95 % CI error bars, and each episode's value as a dot
    on its bar.

    The y range is ``comparison_ylim``: the data and the valid ``domain``, not the
    whiskers; a whisker that runs past it is cut at the axis and ends in an arrowhead. A
    bound of the domain that values lie past is drawn as a dashed red line.
    The number of episodes is in the title when every bar has the same, else under each
    bar (in type as small as the bars are narrow; with too many bars to label, the title
    says n is in the tables). A bar with ``n = 1`` has no error bar (its CI is undefined)
    and is hatched; a missing or undefined mean leaves a gap labelled ``n/a``. The legend
    is beside the axes, in columns when it is taller than the figure, with room for its
    longest label (below the axes if it would leave the bars too little). The scenario
    labels lie flat under their groups where they fit; else broken after hyphens, slanted
    or upright (``_turn_scenario_labels``), with the room below the axes they then need.

    Args:
        path: PNG to write (``COMPARISON_SIZE_IN * DPI`` pixels; taller if a legend below
            or turned scenario labels leave the axes less than ``COMPARISON_AXES_MIN_IN``).
        values: ``(scenario, filter) -> BarValue``.
        scenarios: group order.
        filters: bar order within a group (and legend order).
        ylabel: y-axis label, with units.
        title: figure title.
        scenario_labels: tick labels of the groups (default: the scenario keys).
        domain: ``(low, high)`` bounds of the quantity (None: unbounded), e.g. ``(0, 1)``.
        colour_order: the filters whose places fix the colours (``colour_indices``;
            default: ``filters``).
    """
    labels = list(scenarios if scenario_labels is None else scenario_labels)
    if len(labels) != len(scenarios):
        raise ValueError(f"{len(labels)} scenario labels for {len(scenarios)} scenarios")
    if not scenarios or not filters:
        raise ValueError(f"a comparison chart needs a scenario and a filter, got {len(scenarios)} and {len(filters)}")
    fig = _new_figure(COMPARISON_SIZE_IN)
    ax = fig.add_subplot(1, 1, 1)
    width = 0.8 / max(len(filters), 1)
    x = np.arange(len(scenarios), dtype=np.float64)
    shown = {key: bar for key, bar in values.items()
             if key[0] in scenarios and key[1] in filters}
    y_lo, y_hi = comparison_ylim(shown, domain)
    drawn = [bar for bar in shown.values() if bar.mean is not None and np.isfinite(bar.mean)]
    ns = {bar.n for bar in drawn}
    any_single = any_clipped = any_dots = False
    bar_texts = []  # "n/a" and "n=..." under the bars, sized to the bars' width once laid out
    indices = colour_indices(list(filters), colour_order)
    colours, hatches = [colour_for(k) for k in indices], [hatch_for(k) for k in indices]
    for index, name in enumerate(filters):
        offsets = x - 0.4 + width * (index + 0.5)
        for pos, scenario in zip(offsets, scenarios):
            bar = values.get((scenario, name))
            if bar is None or bar.mean is None or not np.isfinite(bar.mean):
                bar_texts.append(ax.text(pos, max(y_lo, 0.0), "n/a", ha="center", va="bottom", rotation=90))
                continue
            single = bar.ci_half_width is None
            any_single |= single
            ax.bar(pos, bar.mean, width=width * 0.95, color=colours[index],
                   hatch=("//" if single else "") + hatches[index] or None, edgecolor="k", linewidth=0.5)
            if not single:
                any_clipped |= _whisker(ax, pos, bar.mean, bar.ci_half_width, (y_lo, y_hi))
            dots = np.array([v for v in bar.values if np.isfinite(v)], dtype=np.float64)
            if dots.size:
                any_dots = True
                spread = np.linspace(-0.22, 0.22, dots.size) * width if dots.size > 1 else np.zeros(1)
                ax.scatter(pos + spread, dots, s=14, c="k", edgecolors="white", linewidths=0.5, zorder=4,
                           clip_on=False)
            if len(ns) > 1:
                bar_texts.append(ax.text(pos, y_lo + 0.02 * (y_hi - y_lo), f"n={bar.n}", ha="center",
                                         va="bottom", rotation=90, zorder=5,
                                         bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1}))
    # Every bar's place in the x range, drawn or not (the outer bars' edges: a chart whose
    # bars are all drawn keeps its range): autoscaled to the drawn bars alone, a gap at a
    # group's end fell outside the axes, its neighbour's bar filling them, and a chart of
    # gaps only sat on the axes' left edge.
    half_bar = width * 0.95 / 2.0
    ax.update_datalim([(x[0] - 0.4 + width * 0.5 - half_bar, y_lo), (x[-1] + 0.4 - width * 0.5 + half_bar, y_lo)])
    ax.autoscale_view(scaley=False)
    handles = [Patch(facecolor=colour, hatch=hatch or None, edgecolor="k", label=name)
               for colour, hatch, name in zip(colours, hatches, filters)]
    if any_dots:
        handles.append(Line2D([], [], ls="none", marker="o", ms=4, mfc="k", mec="white", mew=0.5,
                              label="one episode (seed)"))
    if any_clipped:
        handles.append(Line2D([], [], color="k", lw=1.0, marker="^", ms=5,
                              label="CI cut at the axis"))
    if any_single:
        handles.append(Patch(facecolor="white", hatch="//", edgecolor="k", label="CI undefined (n < 2)"))
    if y_lo < 0.0 < y_hi:
        ax.axhline(0.0, color="k", lw=0.5)
    crossed = [float(b) for b in domain if b is not None and y_lo < b < y_hi]  # values lie past it
    for bound in crossed:
        ax.axhline(bound, color="tab:red", lw=1.0, ls="--", zorder=2)
    if crossed:
        handles.append(Line2D([], [], color="tab:red", lw=1.0, ls="--",
                              label="bound of the score\n(values past it are invalid)"))
    ax.set_ylim(y_lo, y_hi)
    ax.set_xticks(x)
    ax.set_xticklabels(labels)
    ax.set_xlabel("scenario")
    ax.set_ylabel(ylabel)
    ax.grid(True, axis="y", alpha=0.3)
    _lay_out_comparison(fig, ax, handles, keys=len(handles) - len(filters))
    labelled = _fit_to_bars(fig, ax, bar_texts, width * 0.95)
    n_text = ("; n per bar" if labelled else "; n per bar in the tables") if len(ns) > 1 else ""
    if len(ns) == 1:
        (n,) = ns
        n_text = f"; n = {n} seed{'s' if n != 1 else ''}"
    _fit_title(fig, ax, title + f"  (mean, 95 % CI over seeds{n_text})")
    return _save(fig, path)


#: Smallest type of the scenario labels under the groups (upright ones shrink to their
#: spacing down to it: past ~70 groups they overlap), smallest of labels broken onto
#: lines (1 pt steps from the axes' type), and the gap kept between neighbours, points.
_SCENARIO_LABEL_MIN_PT, _SCENARIO_LABEL_BROKEN_MIN_PT, _SCENARIO_LABEL_GAP_PT = 6.0, 8.0, 3.0
#: Most lines a scenario label is broken onto before it is turned instead.
_SCENARIO_LABEL_LINES = 3
#: Margins of a comparison chart, inches: above the axes (title), the least below them
#: (flat labels and the x label), and along the figure's edges kept clear of labels.
_COMPARISON_TOP_IN, _COMPARISON_BOTTOM_IN, _FIGURE_MARGIN_IN = 0.5, 0.6, 0.05


def _hyphen_lines(fig: Figure, text: str, max_px: float, fontsize: float) -> str | None:
    """``text`` broken after its hyphens and at its spaces into as few lines no wider than
    ``max_px`` at ``fontsize`` as can be, at most ``_SCENARIO_LABEL_LINES``, the widest as
    narrow as can be (``Corridor-`` over ``images-x8``, not ``Corridor-images-`` over
    ``x8``); None if it does not fit so."""
    renderer = fig.canvas.get_renderer()
    probe = fig.text(0.0, 0.0, "", fontsize=fontsize)

    def width(line: str) -> float:
        probe.set_text(line)
        return probe.get_window_extent(renderer).width

    # Pieces: up to a hyphen inside a word, or a word; a line break replaces only a space.
    matches = list(re.finditer(r"\S+?-(?=\S)|\S+", text))
    pieces = [(" " if text[m.start() - 1:m.start()] == " " else "") + m.group() for m in matches]
    best: tuple[tuple[int, float], list[str]] | None = None
    for breaks in range(min(_SCENARIO_LABEL_LINES, len(pieces))):
        for cuts in itertools.combinations(range(1, len(pieces)), breaks):
            bounds = (0, *cuts, len(pieces))
            lines = ["".join(pieces[a:b]).lstrip(" ") for a, b in zip(bounds, bounds[1:])]
            widest = max(width(line) for line in lines)
            if widest <= max_px and (best is None or (breaks, widest) < best[0]):
                best = (breaks, widest), lines
        if best is not None:
            break
    probe.remove()
    return None if best is None else "\n".join(best[1])


def _turn_scenario_labels(fig: Figure, ax, texts: Sequence[str], fontsize: float) -> None:
    """Set the labels under the groups (``texts`` at ``fontsize`` points, as laid flat):
    flat when neighbours leave ``_SCENARIO_LABEL_GAP_PT`` between them and all lie in the
    figure; else flat on a few lines, broken after hyphens (``Corridor-`` over
    ``images-x8``), when each then fits its group (in type down to
    ``_SCENARIO_LABEL_BROKEN_MIN_PT``); else slanted at 45 degrees, each ending
    at its tick; else upright, centred on it, in smaller type if the groups are narrower
    than a line of it."""
    # Every setting named: set_xticklabels keeps those of an earlier turn it is not given.
    ax.set_xticklabels(texts, fontsize=fontsize, rotation=0.0, ha="center", rotation_mode="default")
    renderer = fig.canvas.get_renderer()
    boxes = [label.get_window_extent(renderer) for label in ax.get_xticklabels()]
    gap = _SCENARIO_LABEL_GAP_PT / 72.0 * fig.dpi
    if (all(b.x0 >= a.x1 + gap for a, b in zip(boxes, boxes[1:]))
            and all(b.x0 >= 0 and b.x1 <= fig.get_figwidth() * fig.dpi for b in boxes)):
        return
    x0, x1 = ax.get_xlim()
    pitch = ax.get_window_extent(renderer).width / (x1 - x0)  # between neighbouring ticks, pixels
    # Centred on ticks a pitch apart, labels at most pitch - gap wide keep the gap.
    for size in np.arange(fontsize, _SCENARIO_LABEL_BROKEN_MIN_PT - 0.5, -1.0):
        broken = [_hyphen_lines(fig, text, pitch - gap, size) for text in texts]
        if all(text is not None for text in broken):
            ax.set_xticklabels(broken, fontsize=size, rotation=0.0, ha="center", rotation_mode="default")
            return
    line = max(b.height for b in boxes)
    # Parallel slanted lines of text lie pitch * sin(angle) apart across their direction.
    if pitch * math.sin(math.radians(45.0)) >= line + gap:
        ax.set_xticklabels(texts, fontsize=fontsize, rotation=45.0, ha="right", rotation_mode="anchor")
    else:
        size = max(_SCENARIO_LABEL_MIN_PT, min(fontsize, fontsize * (pitch - gap) / line))
        ax.set_xticklabels(texts, fontsize=size, rotation=90.0, ha="center", rotation_mode="default")


def _lay_out_comparison(fig: Figure, ax, handles, *, keys: int) -> None:
    """Place the legend (``_legend_beside``: ``handles``, the last ``keys`` of them marks'
    keys) and the scenario labels under the groups, turned so that neighbours do not
    overlap (``_turn_scenario_labels``; flat, five names like ``SymmetricRoom-images-x8``
    ran into each other). Labels that need more room than flat ones move the axes up
    (and right, for slanted ones reaching past the figure's left edge), and the figure
    grows taller rather than leave the axes less than ``COMPARISON_AXES_MIN_IN``; the
    legend is then placed again for the new axes, whose width may turn the labels
    otherwise. A chart whose labels lie flat is laid out as it always was."""
    texts = [label.get_text() for label in ax.get_xticklabels()]
    fontsize = ax.get_xticklabels()[0].get_fontsize()
    renderer, dpi = fig.canvas.get_renderer(), fig.dpi
    margin = _FIGURE_MARGIN_IN * dpi
    left, bottom_in = 0.1, _COMPARISON_BOTTOM_IN
    for attempt in range(4):  # the room only grows, so this settles in a pass or two
        if attempt:
            for legend in [*fig.legends, *filter(None, [ax.get_legend()])]:
                legend.remove()
        # Whole pixels, so the PNG's size is exactly size * DPI.
        height_in = max(COMPARISON_SIZE_IN[1],
                        math.ceil((_COMPARISON_TOP_IN + COMPARISON_AXES_MIN_IN + bottom_in) * dpi) / dpi)
        fig.set_size_inches(COMPARISON_SIZE_IN[0], height_in)
        _legend_beside(fig, ax, handles, keys=keys, top=1.0 - _COMPARISON_TOP_IN / height_in,
                       bottom=bottom_in / height_in, left=left)
        _turn_scenario_labels(fig, ax, texts, fontsize)
        # How far the labels and the x label reach past the figure's edge or into a legend
        # below, pixels (measured: _legend_below keeps a little less than its gap_in).
        labels_box = ax.xaxis.get_tightbbox(renderer)
        floor = max([0.0, *(legend.get_window_extent(renderer).y1 for legend in fig.legends)])
        low, wide = floor + margin - labels_box.y0, margin - labels_box.x0
        if low <= 0.5 and wide <= 0.5:  # half a pixel: the layout's own rounding
            return
        bottom_in += max(low, 0.0) / dpi
        left += max(wide, 0.0) / (fig.get_figwidth() * dpi)


#: Type size of the texts under the bars (``n/a``, ``n=3``) and width of the whiskers'
#: caps, points; both shrink to narrow bars, and the texts are left out below the smallest.
_BAR_TEXT_PT, _BAR_TEXT_MIN_PT, _CAP_PT = 7.0, 6.0, 7.0


def _fit_to_bars(fig: Figure, ax, texts: Sequence, bar_width: float) -> bool:
    """Size the vertical texts under the bars and the whiskers' caps to the bars' drawn
    width (``bar_width`` in data units, known once the legend has its room), so that
    neighbours never overlap; remove the texts where they would be smaller than
    ``_BAR_TEXT_MIN_PT``. Returns whether the texts are shown."""
    x0, x1 = ax.get_xlim()
    bar_pt = ax.get_window_extent(fig.canvas.get_renderer()).width / fig.dpi * 72.0 * bar_width / (x1 - x0)
    for line in ax.lines:
        if line.get_marker() == "_":
            line.set_markersize(min(_CAP_PT, bar_pt))
    # A line of text is ~1.2 times its type size across, and its white box pads it by 1 pt a side.
    size = min(_BAR_TEXT_PT, (bar_pt - 2.0) / 1.2)
    for text in texts:
        if size < _BAR_TEXT_MIN_PT:
            text.remove()
        else:
            text.set_fontsize(size)
    return size >= _BAR_TEXT_MIN_PT


#: Type size of a wrapped title (the top margins hold two lines of it).
_WRAPPED_TITLE_PT = 10.0


def _fit_title(fig: Figure, ax, title: str) -> None:
    """Set ``ax``'s title, centred over it; one too wide for the figure there (a long
    label over axes a wide legend pushed left) is wrapped, in smaller type."""
    ax.set_title(title)
    renderer = fig.canvas.get_renderer()
    box, width_px = ax.title.get_window_extent(renderer), fig.get_figwidth() * fig.dpi
    margin = 0.05 * fig.dpi
    if box.x0 >= margin and box.x1 <= width_px - margin:
        return
    centre = 0.5 * (box.x0 + box.x1)
    room = 2.0 * min(centre - margin, width_px - margin - centre)
    ax.set_title(_wrapped(fig, title, room, _WRAPPED_TITLE_PT), fontsize=_WRAPPED_TITLE_PT)


def _whisker(ax, pos: float, mean: float, half: float, ylim: tuple[float, float]) -> bool:
    """Draw the CI whisker ``mean ± half`` cut to ``ylim``: a cap at an end inside it, an
    arrowhead at an end cut off. Returns whether an end was cut."""
    lo, hi = mean - half, mean + half
    y0, y1 = max(lo, ylim[0]), min(hi, ylim[1])
    cut = False
    if y1 > y0:
        ax.plot([pos, pos], [y0, y1], color="k", lw=1.0, zorder=3, clip_on=False)
    for end, inside, marker in ((lo, lo >= ylim[0], "v"), (hi, hi <= ylim[1], "^")):
        if inside:
            ax.plot(pos, end, marker="_", ms=_CAP_PT, mew=1.0, color="k", zorder=3)
        else:
            cut = True
            ax.plot(pos, ylim[0] if marker == "v" else ylim[1], marker=marker, ms=5, color="k",
                    zorder=3, clip_on=False)
    return cut


def _legend_beside(fig: Figure, ax, handles, *, keys: int = 0, top: float, bottom: float, left: float) -> None:
    """Put the legend right of ``ax``, in as few columns as keep it above the figure's
    bottom edge, and make room for its width; if that would leave the axes under half the
    figure's width, put it below the axes instead (``_legend_below``; ``keys``: the
    trailing entries that explain marks, not filters)."""
    renderer = fig.canvas.get_renderer()
    room_px = (top * fig.get_figheight() - 0.05) * fig.dpi  # from the axes' top down
    for ncol in range(1, len(handles) + 1):
        legend = ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
                           borderaxespad=0.0, ncol=ncol)
        box = legend.get_window_extent(renderer)
        right = 1.0 - (box.width / fig.dpi + 0.15) / fig.get_figwidth()
        if right - left < 0.5:
            legend.remove()
            break
        if box.height <= room_px:
            fig.subplots_adjust(left=left, right=right, bottom=bottom, top=top)
            return
        legend.remove()
    _legend_below(fig, handles, keys=keys, left=left, right=0.97, top=top, gap_in=bottom * fig.get_figheight(),
                  axes_in=COMPARISON_AXES_MIN_IN)


def _legend_below(fig: Figure, handles, *, title: str | None = None, keys: int = 0, left: float, right: float,
                  top: float, gap_in: float, axes_in: float, hspace: float | None = None) -> None:
    """A figure legend along the bottom, in as many columns as its widest entry allows
    (a label wider than the figure is wrapped), and the axes raised above it by its height
    plus ``gap_in`` (ticks and x label). The axes keep at least ``axes_in`` inches of
    height: a legend of many entries makes the figure taller rather than squash them.
    Past ``LEGEND_ROWS_MAX`` rows, the last filters (the entries before the final
    ``keys``, which explain the marks) are counted in one ``+k more filters`` entry."""
    renderer = fig.canvas.get_renderer()
    width_in, dpi = fig.get_figwidth(), fig.dpi
    # Each entry: its handle (~0.45 in) and its text; the frame takes ~0.3 in.
    labels = [_wrapped(fig, h.get_label(), (width_in - 0.85) * dpi, 8) for h in handles]
    probe = fig.legend(handles=handles, labels=labels, fontsize=8, ncol=1)
    widest = max(t.get_window_extent(renderer).width for t in probe.get_texts()) / dpi
    probe.remove()
    ncol = max(1, min(len(handles), int((width_in - 0.3) // (widest + 0.55))))
    if len(handles) > ncol * LEGEND_ROWS_MAX:
        named = len(handles) - keys
        keep = max(ncol * LEGEND_ROWS_MAX - keys - 1, 0)
        handles = [*handles[:keep], Line2D([], [], ls="none"), *handles[named:]]
        labels = [*labels[:keep], f"+{named - keep} more filters", *labels[named:]]
    legend = fig.legend(handles=handles, labels=labels, loc="lower center", bbox_to_anchor=(0.5, 0.005), fontsize=8,
                        ncol=ncol, title=title, title_fontsize=8)
    legend_in = legend.get_window_extent(renderer).height / dpi
    top_in = (1.0 - top) * fig.get_figheight()
    # Whole pixels, so the PNG's size is exactly size * DPI.
    height_in = max(fig.get_figheight(), math.ceil((top_in + axes_in + gap_in + legend_in) * dpi) / dpi)
    fig.set_size_inches(width_in, height_in)
    fig.subplots_adjust(left=left, right=right, top=1.0 - top_in / height_in,
                        bottom=(legend_in + gap_in) / height_in, hspace=hspace)


def _wrapped(fig: Figure, label: str, max_px: float, fontsize: float) -> str:
    """``label`` with each line wider than ``max_px`` at ``fontsize`` broken at spaces (a
    word longer than the line is cut), so that no legend entry runs past its room."""
    renderer = fig.canvas.get_renderer()
    probe = fig.text(0.0, 0.0, "", fontsize=fontsize)

    def width(text: str) -> float:
        probe.set_text(text)
        return probe.get_window_extent(renderer).width

    lines = []
    for line in label.split("\n"):
        # A number keeps its unit on its line ("17 mm", "3 seeds"): textwrap does not break at a no-break space.
        line = re.sub(r"(\d) (?=[^\W\d_])", "\\1\N{NO-BREAK SPACE}", line)
        parts, chars = [line], len(line)
        while chars > 1 and max(width(part) for part in parts) > max_px:
            chars -= max(1, chars // 8)
            parts = textwrap.wrap(line, chars) or [line]
        lines += parts
    probe.remove()
    return "\n".join(lines).replace("\N{NO-BREAK SPACE}", " ")
