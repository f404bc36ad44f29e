"""The plot functions: ellipse geometry, the time series' rolling mean and seed lines, PNG
size and validity, input checks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_rgba
from matplotlib.image import imread
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from scenarios import plots


def test_covariance_ellipse_points_lie_at_two_sigma() -> None:
    means = np.array([[1.0, 2.0], [-3.0, 0.5]])
    a = np.array([[0.3, 0.1], [0.1, 0.2]])
    covs = np.stack([np.diag([0.04, 0.01]), a])
    outline = plots.covariance_ellipses(means, covs)
    assert outline.shape[0] == 2 and outline.shape[2] == 2
    for m, c, pts in zip(means, covs, outline):
        d = pts - m
        maha = np.einsum("pi,ij,pj->p", d, np.linalg.inv(c), d)
        np.testing.assert_allclose(maha, 4.0, rtol=1e-9)
    # Axis-aligned case: semi-axes 2 * sigma = 0.4 along x and 0.2 along y.
    np.testing.assert_allclose(np.ptp(outline[0][:, 0]), 0.8, rtol=1e-3)
    np.testing.assert_allclose(np.ptp(outline[0][:, 1]), 0.4, rtol=3e-3)  # 48 outline points


def test_ellipse_input_checks() -> None:
    with pytest.raises(ValueError, match=r"landmark covariances must have shape"):
        plots.covariance_ellipses(np.zeros((2, 2)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="2 landmark means but 1 covariances"):
        plots.covariance_ellipses(np.zeros((2, 2)), np.zeros((1, 2, 2)))
    assert plots.covariance_ellipses(np.zeros((0, 2)), np.zeros((0, 2, 2))).shape[0] == 0


def _pixels(path: Path) -> np.ndarray:
    image = imread(path)  # raises on anything that is not a valid PNG
    return image


def test_map_png_size_and_content(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 1.0, 20)
    path = np.column_stack([t * 4.0, t * 2.0, np.zeros_like(t)])
    out = plots.plot_trajectory_map(
        tmp_path / "map.png",
        walls=np.array([[0.0, 0.0, 5.0, 0.0], [5.0, 0.0, 5.0, 3.0]]),
        true_landmarks=np.array([[5.0, 0.0], [5.0, 3.0]]),
        true_poses=path, est_poses=path + [0.1, 0.1, 0.0],  # inside the walls' frame
        landmark_means=np.array([[4.9, 0.1]]), landmark_covs=np.eye(2)[None] * 0.01,
        particle_poses=path[-1] + rng.normal(0.0, 0.1, (50, 3)),
        particle_landmarks=rng.normal(5.0, 0.1, (50, 1, 2)),
        title="map",
    )
    image = _pixels(out)
    # World 5 x 3 m (+5 % padding, at least 0.05 m a side): height from the aspect.
    w_in, h_in = plots.map_size_in(np.array([5.0 + 2 * 0.25, 3.0 + 2 * 0.15]))
    assert image.shape[:2] == (round(h_in * plots.DPI), round(w_in * plots.DPI))
    assert image.shape[1] == 1000 and 400 < image.shape[0] < 900
    assert image[..., :3].std() > 0.05  # something was drawn
    with pytest.raises(ValueError, match=r"true poses must have shape"):
        plots.plot_trajectory_map(tmp_path / "bad.png", walls=np.zeros((0, 4)), true_landmarks=np.zeros((0, 2)),
                                  true_poses=np.zeros((5, 2)), est_poses=np.zeros((5, 3)),
                                  landmark_means=np.zeros((0, 2)), landmark_covs=np.zeros((0, 2, 2)),
                                  title="bad")


def test_map_size_follows_the_world_aspect() -> None:
    square = plots.map_size_in(np.array([4.0, 4.0]))
    assert square == (plots.MAP_WIDTH_IN, pytest.approx(6.6 + 1.05))
    assert plots.map_size_in(np.array([20.0, 1.0]))[1] == plots.MAP_HEIGHT_BOUNDS_IN[0]
    assert plots.map_size_in(np.array([1.0, 20.0]))[1] == plots.MAP_HEIGHT_BOUNDS_IN[1]


def test_series_handles_ragged_nan_curves(tmp_path: Path) -> None:
    a = plots.EpisodeSeries(0, np.linspace(0, 1, 10), np.zeros(10), np.ones(10),
                            np.concatenate([[np.nan] * 3, np.linspace(1, 0.5, 7)]), np.arange(1, 11) * 0.1)
    b = plots.EpisodeSeries(1, np.linspace(0, 2, 6), np.zeros(6), np.full(6, 0.5), np.full(6, np.nan))
    out = plots.plot_time_series(tmp_path / "s.png", {"standard": [a, b], "modified": [a]},
                                 title="series", dt_s=0.1)
    assert _pixels(out).shape[:2] == (round(plots.SERIES_SIZE_IN[1] * plots.DPI),
                                      round(plots.SERIES_SIZE_IN[0] * plots.DPI))
    mean = plots._column_nanmean(plots._ragged_stack([a.ess_ratio, b.ess_ratio]))
    np.testing.assert_allclose(mean, [0.75] * 6 + [1.0] * 4)
    assert np.isnan(plots._column_nanmean(plots._ragged_stack([b.landmark_diversity]))).all()


def test_comparison_png_and_label_check(tmp_path: Path) -> None:
    values = {("A", "f"): plots.BarValue(1.0, 0.2, 3), ("A", "g"): plots.BarValue(2.0, None, 1),
              ("B", "f"): plots.BarValue(None, None, 0)}
    out = plots.plot_comparison(tmp_path / "c.png", values, scenarios=["A", "B"], filters=["f", "g"],
                                ylabel="position RMSE [m]", title="position RMSE")
    assert _pixels(out).shape[:2] == (round(plots.COMPARISON_SIZE_IN[1] * plots.DPI),
                                      round(plots.COMPARISON_SIZE_IN[0] * plots.DPI))
    with pytest.raises(ValueError, match="1 scenario labels for 2 scenarios"):
        plots.plot_comparison(tmp_path / "d.png", values, scenarios=["A", "B"], filters=["f"],
                              ylabel="y", title="t", scenario_labels=["A"])


def _capture_figures(monkeypatch: pytest.MonkeyPatch) -> list:
    """Keep every figure the plot functions save, to read its texts and legend."""
    figures = []
    save = plots._save

    def keep(fig, path):
        figures.append(fig)
        return save(fig, path)

    monkeypatch.setattr(plots, "_save", keep)
    return figures


_BOX = np.array([[0.0, 0.0, 10.0, 0.0], [10.0, 0.0, 10.0, 10.0], [10.0, 10.0, 0.0, 10.0], [0.0, 10.0, 0.0, 0.0]])


def test_a_far_estimated_landmark_does_not_shrink_the_world() -> None:
    t = np.linspace(1.0, 9.0, 10)
    poses = np.column_stack([t, t, np.zeros_like(t)])
    means = np.array([[5.0, 5.0], [1003.0, 5.0], [5.0, -400.0]])
    lo, hi = plots._map_limits(_BOX, np.array([[5.0, 10.0]]), poses, poses, means)
    # The 10 m world fills >= 60 % of the frame on each axis (it was 32 %: widened by its size a side).
    assert np.all(10.0 / (hi - lo) >= 0.6)
    assert np.all(lo >= -2.5 - 0.75) and np.all(hi <= 12.5 + 0.75)  # 25 % a side, 5 % padding
    # An estimated landmark a little outside the world still widens the frame to show it.
    lo2, hi2 = plots._map_limits(_BOX, np.zeros((0, 2)), poses, poses, np.array([[11.5, 5.0]]))
    assert hi2[0] > 11.5 and hi2[1] < 10.6


def test_map_marks_and_counts_landmarks_outside_the_view(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    figures = _capture_figures(monkeypatch)
    t = np.linspace(1.0, 9.0, 10)
    poses = np.column_stack([t, t, np.zeros_like(t)])
    means = np.array([[5.0, 5.0], [1013.0, 5.0], [5.0, -30.0]])
    covs = np.stack([np.eye(2) * 0.01, np.eye(2) * 1e4, np.eye(2) * 0.01])  # the far one: a 400 m ellipse
    plots.plot_trajectory_map(tmp_path / "m.png", walls=_BOX, true_landmarks=np.array([[5.0, 10.0]]),
                              true_poses=poses, est_poses=poses, landmark_means=means, landmark_covs=covs,
                              title="far")
    ax = figures[-1].axes[0]
    texts = [t.get_text() for t in ax.texts]
    assert "2 estimated landmarks outside the view, farthest 1e+03 m from the world" in texts
    # One edge triangle per outside landmark, inside the frame and pointing at its landmark.
    edge = [line for line in ax.lines if isinstance(line.get_marker(), plots.MarkerPath)]
    assert len(edge) == 2
    # Each arrow's apex (its farthest vertex from the centroid) points at its landmark.
    for line, direction in zip(edge, ([1.0, 0.0], [0.0, -1.0])):
        verts = line.get_marker().vertices[:3]
        apex = verts[np.argmax(np.linalg.norm(verts - verts.mean(axis=0), axis=1))] - verts.mean(axis=0)
        assert np.dot(apex / np.linalg.norm(apex), direction) > 0.99
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    xy = np.array([line.get_xydata()[0] for line in edge])
    assert np.all((xy[:, 0] > x0) & (xy[:, 0] < x1) & (xy[:, 1] > y0) & (xy[:, 1] < y1))
    assert xy[0, 0] > 0.95 * x1 and xy[1, 1] < 0.95 * y0  # right edge (x = 1013), bottom edge (y = -30)
    # Only the inside landmark's ellipse is drawn: none slashes across the frame.
    (ellipses,) = [c for c in ax.collections if c.get_label().startswith("2-sigma")]
    assert len(ellipses.get_segments()) == 1


def test_map_ellipse_legend_says_what_the_ellipses_are(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert "particles' landmarks" in plots.ellipse_label("standard")
    assert plots.ellipse_label("modified-no-pair") == plots.ellipse_label("modified")
    assert plots.ellipse_label("modified [particles=100]") == plots.ellipse_label("modified")
    assert "EKF covariance" in plots.ellipse_label("fastslam2")
    assert plots.ellipse_label("my_pkg.filters:make") == plots.GENERIC_ELLIPSE_LABEL
    figures = _capture_figures(monkeypatch)
    rng = np.random.default_rng(0)
    poses = np.column_stack([np.linspace(1, 9, 5), np.full(5, 5.0), np.zeros(5)])
    plots.plot_trajectory_map(
        tmp_path / "m.png", walls=_BOX, true_landmarks=np.array([[5.0, 10.0]]), true_poses=poses, est_poses=poses,
        landmark_means=np.array([[5.0, 9.9]]), landmark_covs=np.eye(2)[None] * 0.01,
        particle_poses=poses[-1] + np.column_stack([rng.normal(0.0, 0.003 / np.sqrt(2), (400, 2)), np.zeros(400)]),
        particle_landmarks=np.full((400, 1, 2), 5.0), title="t", ellipse_label=plots.ellipse_label("fastslam2"))
    labels = [t.get_text() for t in figures[-1].axes[0].get_legend().get_texts()]
    assert plots.ellipse_label("fastslam2") in labels
    # A collapsed cloud cannot be seen: its legend entry gives its size.
    assert "pose particles (spread 3.0 mm)" in labels
    assert "landmark particles\n(spread median 0 m, max 0 m)" in labels
    assert [plots.length_text(v) for v in (2.5, 0.11, 0.999, 0.0123, 0.0036, 3e-7, 0.0)] == [
        "2.5 m", "0.11 m", "1.00 m", "12 mm", "3.6 mm", "3e-07 m", "0 m"]  # never "1.1e+02 mm"


def test_comparison_axis_follows_the_data_and_domain_not_a_huge_ci(tmp_path: Path,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    figures = _capture_figures(monkeypatch)
    # n = 2: t = 12.7, so the CI of two shares 0.80 and 0.96 runs from -0.14 to 1.9.
    share = {("A", "f"): plots.BarValue(0.88, 12.706 * 0.08, 2, (0.80, 0.96)),
             ("A", "g"): plots.BarValue(0.50, 0.05, 2, (0.48, 0.52))}
    plots.plot_comparison(tmp_path / "s.png", share, scenarios=["A"], filters=["f", "g"],
                          ylabel="association accuracy [share]", title="association accuracy", domain=(0.0, 1.0))
    ax = figures[-1].axes[0]
    lo, hi = ax.get_ylim()
    assert 0.0 <= lo and hi <= 1.0 and hi >= 0.96
    # Each episode is a dot on its bar; n is on the figure; the cut whisker is marked.
    dots = np.concatenate([c.get_offsets() for c in ax.collections if len(c.get_offsets())])
    np.testing.assert_allclose(sorted(dots[:, 1]), [0.48, 0.52, 0.80, 0.96])
    assert "n = 2 seeds" in ax.get_title()
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "CI cut at the axis" in labels and "one episode (seed)" in labels
    # A non-negative score: the axis stops at 0 and at the data (plus a margin), not at the CI.
    rmse = {("A", "f"): plots.BarValue(0.12, 0.78, 2, (0.06, 0.18))}
    plots.plot_comparison(tmp_path / "r.png", rmse, scenarios=["A"], filters=["f"], ylabel="landmark RMSE [m]",
                          title="landmark RMSE", domain=(0.0, None))
    lo, hi = figures[-1].axes[0].get_ylim()
    assert lo == 0.0 and 0.18 < hi < 0.25
    assert plots.comparison_ylim(rmse) == (0.0, pytest.approx(0.18 * 1.08))
    # Different n per bar: written under each bar instead of in the title.
    mixed = {("A", "f"): plots.BarValue(1.0, 0.5, 3, (0.5, 1.0, 1.5)), ("A", "g"): plots.BarValue(2.0, None, 1, (2.0,))}
    plots.plot_comparison(tmp_path / "m.png", mixed, scenarios=["A"], filters=["f", "g"], ylabel="y [m]", title="y")
    ax = figures[-1].axes[0]
    assert {"n=3", "n=1"} <= {t.get_text() for t in ax.texts} and "n = " not in ax.get_title()


def test_comparison_gaps_keep_their_place_on_the_axis(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # The x range was autoscaled to the drawn bars: with the first filter's value n/a the
    # other bar filled the whole axes, its group's label at the edge and the "n/a" outside
    # the figure; with every value n/a (a short episode with no revisit) the group sat on
    # the axes' left edge and one "n/a" lay off the figure.
    figures = _capture_figures(monkeypatch)
    gap, bar = plots.BarValue(None, None, 0), plots.BarValue(0.5, 0.1, 3, (0.4, 0.5, 0.6))
    for values in ({("A", "f"): gap, ("A", "g"): bar}, {("A", "f"): bar, ("A", "g"): gap},
                   {("A", "f"): gap, ("A", "g"): gap}):
        plots.plot_comparison(tmp_path / "c.png", values, scenarios=["A"], filters=["f", "g"],
                              ylabel="revisit recognition [share]", title="revisit recognition", domain=(0.0, 1.0))
        fig = figures[-1]
        ax = fig.axes[0]
        x0, x1 = ax.get_xlim()
        edge = 0.4 - 0.4 * 0.025  # two bars 0.4 apart at x = -0.2 and 0.2, drawn 0.38 wide
        assert x0 <= -edge and edge <= x1
        renderer = fig.canvas.get_renderer()
        axes_box = ax.get_window_extent(renderer)
        gaps = [t for t in ax.texts if t.get_text() == "n/a"]
        assert gaps and all(axes_box.x0 <= t.get_window_extent(renderer).x0
                            and t.get_window_extent(renderer).x1 <= axes_box.x1 for t in gaps)
        (label,) = ax.get_xticklabels()
        box = label.get_window_extent(renderer)
        assert axes_box.x0 < box.x0 and box.x1 < axes_box.x1  # under its group, not at the edge
    # Every bar drawn: the range is the bars' with matplotlib's margin, as it always was.
    plots.plot_comparison(tmp_path / "d.png", {("A", "f"): bar, ("A", "g"): bar}, scenarios=["A"], filters=["f", "g"],
                          ylabel="y [share]", title="y", domain=(0.0, 1.0))
    np.testing.assert_allclose(figures[-1].axes[0].get_xlim(), (-edge - 0.05 * 2 * edge, edge + 0.05 * 2 * edge))


def test_comparison_legend_makes_room_for_long_names(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    figures = _capture_figures(monkeypatch)
    # 27 and more filters: one column beside the axes ran past the figure's bottom.
    for names in (["modified", "modified-no-map-management", "standard"],
                  [f"a-very-long-filter-name-number-{i} [particles=100, overrides=x=1]" for i in range(6)],
                  [f"f{i}" for i in range(27)], [f"modified-no-variant-{i}" for i in range(27)],
                  [f"modified [particles={100 * (i + 1)}, overrides=resample_threshold=0.5]" for i in range(60)]):
        values = {("A", n): plots.BarValue(0.5, 0.1, 3, (0.4, 0.5, 0.6)) for n in names}
        plots.plot_comparison(tmp_path / "c.png", values, scenarios=["A"], filters=names, ylabel="y [m]", title="y")
        fig = figures[-1]
        renderer = fig.canvas.get_renderer()
        legend = fig.axes[0].get_legend() or fig.legends[0]
        box = legend.get_window_extent(renderer)
        width, height = fig.get_size_inches() * fig.dpi
        assert 0 <= box.x0 and box.x1 <= width and 0 <= box.y0 and box.y1 <= height
        # The legend does not overlap the axes.
        axes_box = fig.axes[0].get_window_extent(renderer)
        assert box.x0 >= axes_box.x1 or box.y1 <= axes_box.y0
        assert {t.get_text() for t in legend.get_texts()} >= set(names)


def test_rolling_mean_is_centred_shrinks_at_the_ends_and_skips_nan() -> None:
    np.testing.assert_allclose(plots.rolling_mean(np.array([0.0, 3.0, 6.0, 9.0]), 3), [1.5, 3.0, 6.0, 7.5])
    out = plots.rolling_mean(np.array([np.nan, np.nan, 1.0, np.nan, 3.0]), 3)
    assert np.isnan(out[0]) and list(out[1:]) == [1.0, 1.0, 2.0, 3.0]
    np.testing.assert_array_equal(plots.rolling_mean(np.arange(4.0), 1), np.arange(4.0))


def test_series_with_many_filters_draw_means_and_bands_with_the_legend_outside(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    figures = _capture_figures(monkeypatch)
    rng = np.random.default_rng(2)

    def episode(seed: int) -> plots.EpisodeSeries:
        t = 400
        return plots.EpisodeSeries(seed, rng.random(t), rng.random(t), rng.random(t), rng.random(t), rng.random(t))

    by_filter = {f"modified-no-variant-{i}": [episode(s) for s in range(6)] for i in range(9)}
    plots.plot_time_series(tmp_path / "s.png", by_filter, title="many", dt_s=0.1)
    fig = figures[-1]
    axes = fig.axes
    # One mean line per filter (not 54 seed lines) and one min-max band per filter in every panel.
    assert all(len(ax.lines) == 9 and len(ax.collections) == 9 for ax in axes)
    assert "1 s rolling mean" in axes[2].get_ylabel()
    # The ESS/N curve drawn is the 1 s (10-step) rolling mean of the seeds' mean.
    mean = plots._column_nanmean(plots._ragged_stack([plots.rolling_mean(ep.ess_ratio, 10) for ep in by_filter["modified-no-variant-0"]]))
    np.testing.assert_allclose(axes[2].lines[0].get_ydata(), mean)
    # The legend lies outside every panel (below the lowest), inside the figure.
    assert all(ax.get_legend() is None for ax in axes)
    renderer = fig.canvas.get_renderer()
    box = fig.legends[0].get_window_extent(renderer)
    lowest = min(ax.get_window_extent(renderer).y0 for ax in axes)
    assert box.y1 < lowest and box.y0 >= 0 and box.x0 >= 0 and box.x1 <= fig.get_figwidth() * fig.dpi
    assert len(fig.legends[0].get_texts()) == 9

    # With few filters each seed stays a thin line under the mean.
    plots.plot_time_series(tmp_path / "f.png", {"a": by_filter["modified-no-variant-0"]}, title="few", dt_s=0.1)
    assert len(figures[-1].axes[0].lines) == 6 + 1


def _inside_figure(fig, box) -> bool:
    width, height = fig.get_size_inches() * fig.dpi
    return 0 <= box.x0 and box.x1 <= width and 0 <= box.y0 and box.y1 <= height


def test_series_with_sixty_variant_labels_grow_the_figure_and_name_every_filter(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Sixty labels this long take one column each: the legend was taller than the figure,
    # and subplots_adjust raised "bottom cannot be >= top".
    figures = _capture_figures(monkeypatch)
    rng = np.random.default_rng(4)
    names = [f"modified [particles={100 * (i + 1)}, overrides=resample_threshold=0.5]" for i in range(60)]
    by_filter = {name: [plots.EpisodeSeries(0, *rng.random((5, 20)))] for name in names}
    out = plots.plot_time_series(tmp_path / "s.png", by_filter, title="sixty", dt_s=0.1)
    fig = figures[-1]
    renderer = fig.canvas.get_renderer()
    legend = fig.legends[0]
    box = legend.get_window_extent(renderer)
    assert _inside_figure(fig, box)
    panels = [ax.get_window_extent(renderer) for ax in fig.axes]
    assert box.y1 < min(p.y0 for p in panels)
    # The panels keep their room; the figure is taller instead, in whole pixels.
    assert (max(p.y1 for p in panels) - min(p.y0 for p in panels)) / fig.dpi >= plots.SERIES_PANELS_MIN_IN
    assert _pixels(out).shape[:2] == (round(fig.get_figheight() * fig.dpi), round(plots.SERIES_SIZE_IN[0] * fig.dpi))
    assert fig.get_figheight() > plots.SERIES_SIZE_IN[1]
    assert [t.get_text() for t in legend.get_texts()] == [f"{name} (1 seed)" for name in names]


def test_a_legend_below_wraps_a_label_wider_than_the_figure_and_counts_what_it_cannot_show() -> None:
    fig = plots._new_figure(plots.COMPARISON_SIZE_IN)
    fig.add_subplot(1, 1, 1)
    long = "my_package.filters:make [" + ", ".join(f"overrides=parameter_{i}=0.{i}" for i in range(8)) + "]"
    plots._legend_below(fig, [Patch(label=long), Patch(label="short")], left=0.1, right=0.97, top=0.9,
                        gap_in=0.6, axes_in=plots.COMPARISON_AXES_MIN_IN)
    renderer = fig.canvas.get_renderer()
    legend = fig.legends[0]
    assert _inside_figure(fig, legend.get_window_extent(renderer))
    texts = [t.get_text() for t in legend.get_texts()]
    assert texts[0].count("\n") >= 1 and texts[0].replace("\n", " ") == long
    # More filters than LEGEND_ROWS_MAX rows hold: the last are counted, the marks' keys kept.
    fig = plots._new_figure(plots.COMPARISON_SIZE_IN)
    fig.add_subplot(1, 1, 1)
    handles = [Patch(label=f"filter number {i} with a long name [particles=100, x=1]") for i in range(250)]
    key = Line2D([], [], ls="none", marker="o", label="one episode (seed)")
    plots._legend_below(fig, [*handles, key], keys=1, left=0.1, right=0.97, top=0.9, gap_in=0.6,
                        axes_in=plots.COMPARISON_AXES_MIN_IN)
    legend = fig.legends[0]
    texts = [t.get_text() for t in legend.get_texts()]
    assert len(texts) == legend._ncols * plots.LEGEND_ROWS_MAX
    assert texts[-2] == f"+{250 - len(texts) + 2} more filters" and texts[-1] == "one episode (seed)"
    assert _inside_figure(fig, legend.get_window_extent(fig.canvas.get_renderer()))


def test_comparison_texts_under_many_bars_never_overlap_and_the_title_stays_in_the_figure(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    figures = _capture_figures(monkeypatch)
    names = [f"f{i}" for i in range(27)]
    for scenarios in (["A"], ["A", "B", "C"]):
        # Different n per bar, so each bar carries "n=..." (and the gap "n/a"): at 7 pt the
        # 81 texts of three groups overlapped their neighbours.
        values = {(s, f): plots.BarValue(0.5, 0.1, 3 + i % 2, (0.4, 0.5, 0.6))
                  for s in scenarios for i, f in enumerate(names)}
        values[("A", "f3")] = plots.BarValue(None, None, 0)
        plots.plot_comparison(tmp_path / "c.png", values, scenarios=scenarios, filters=names, ylabel="y [m]",
                              title="association accuracy of landmarks younger than 3 s, matched within 1 m")
        fig = figures[-1]
        ax = fig.axes[0]
        renderer = fig.canvas.get_renderer()
        boxes = sorted((t.get_window_extent(renderer) for t in ax.texts), key=lambda b: b.x0)
        assert all(b.x0 >= a.x1 for a, b in zip(boxes, boxes[1:]))
        assert all(t.get_fontsize() >= plots._BAR_TEXT_MIN_PT for t in ax.texts)
        title = ax.title.get_window_extent(renderer)
        assert 0 <= title.x0 and title.x1 <= fig.get_figwidth() * fig.dpi and title.y1 <= fig.get_figheight() * fig.dpi
        texts = {t.get_text() for t in ax.texts}
        if scenarios == ["A"]:  # room for every label
            assert {"n=3", "n=4", "n/a"} <= texts and "n per bar)" in ax.get_title()
        else:  # too narrow to label: the title says where n is
            assert not texts and "n per bar in the tables" in ax.get_title().replace("\n", " ")


def test_map_legend_and_title_stay_in_the_figure(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # The legend hung from the axes' top right: on a long, low world (whose figure is
    # MAP_HEIGHT_BOUNDS_IN[0] tall, the equal-aspect axes a strip in its middle) it ran past
    # the bottom, and the landmark cloud's spread label past the right edge.
    figures = _capture_figures(monkeypatch)
    rng = np.random.default_rng(5)
    for width, height in ((10.0, 10.0), (30.0, 3.0), (60.0, 2.0)):
        box = np.array([[0, 0, width, 0], [width, 0, width, height], [width, height, 0, height], [0, height, 0, 0]])
        t = np.linspace(0.5, width - 0.5, 20)
        poses = np.column_stack([t, np.full(20, height / 2), np.zeros(20)])
        means = np.array([[1.0, height - 0.2], [width + 1000.0, 1.0], [2.0, 0.5]])
        plots.plot_trajectory_map(
            tmp_path / "m.png", walls=box, true_landmarks=means[:1], true_poses=poses, est_poses=poses + 0.1,
            landmark_means=means, landmark_covs=np.stack([np.eye(2) * 0.01, np.eye(2) * 0.01, np.eye(2) * 1e6]),
            particle_poses=poses[-1] + rng.normal(0.0, 0.05, (100, 3)),
            particle_landmarks=means[None] + rng.normal(0.0, 0.012, (100, 3, 2)),
            title="Office-with-a-long-scenario-name / modified [particles=100, overrides=x=1] / seed 0: final map",
            ellipse_label=plots.ellipse_label("fastslam2"))
        fig = figures[-1]
        ax = fig.axes[0]
        renderer = fig.canvas.get_renderer()
        legend = ax.get_legend().get_window_extent(renderer)
        assert _inside_figure(fig, legend), (width, height, legend)
        assert legend.x0 >= ax.get_window_extent(renderer).x1  # beside the map, not over it
        assert _inside_figure(fig, ax.title.get_window_extent(renderer))
        labels = [t.get_text().replace("\n", " ") for t in ax.get_legend().get_texts()]
        assert "EKF covariance + particles' spread" in labels[-1] and labels[0] == "walls"


def test_a_value_past_its_score_bound_is_shown_not_cut_off(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # The domain cut the axis at 0: a negative "non-negative" mean drew no bar, its dots sat
    # on 0 and its whisker claimed "CI cut at the axis". The axis extends to the values now.
    figures = _capture_figures(monkeypatch)
    values = {("A", "f"): plots.BarValue(-0.05, 0.02, 3, (-0.07, -0.05, -0.03)),
              ("A", "g"): plots.BarValue(0.3, 0.02, 3, (0.28, 0.3, 0.32))}
    lo, hi = plots.comparison_ylim(values, (0.0, None))
    assert lo == pytest.approx(-0.07 - 0.08 * 0.39) and hi == pytest.approx(0.32 + 0.08 * 0.39)
    plots.plot_comparison(tmp_path / "n.png", values, scenarios=["A"], filters=["f", "g"], ylabel="position RMSE [m]",
                          title="position RMSE", domain=(0.0, None))
    ax = figures[-1].axes[0]
    assert ax.get_ylim() == (lo, hi)
    dots = np.concatenate([c.get_offsets() for c in ax.collections if len(c.get_offsets())])
    np.testing.assert_allclose(sorted(dots[:, 1]), [-0.07, -0.05, -0.03, 0.28, 0.30, 0.32])
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "CI cut at the axis" not in labels and "bound of the score\n(values past it are invalid)" in labels
    # A share above 1: the axis runs past 1, which is marked; within the domain it still stops there.
    share = {("A", "f"): plots.BarValue(1.1, 0.02, 3, (1.08, 1.1, 1.12))}
    assert plots.comparison_ylim(share, (0.0, 1.0))[1] > 1.12
    assert plots.comparison_ylim({("A", "f"): plots.BarValue(0.9, 0.02, 3, (0.98,))}, (0.0, 1.0)) == (0.0, 1.0)
    plots.plot_comparison(tmp_path / "s.png", share, scenarios=["A"], filters=["f"], ylabel="map precision [share]",
                          title="map precision", domain=(0.0, 1.0))
    ax = figures[-1].axes[0]
    assert [line.get_ydata()[0] for line in ax.lines if line.get_linestyle() == "--"] == [1.0]
    # Every value past the bound: the bound still lies inside the range, and is drawn.
    below = {("A", "f"): plots.BarValue(-1.0, 0.5, 2, (-2.0, 0.0))}
    lo, hi = plots.comparison_ylim(below, (0.0, None))
    assert lo < -2.0 and hi > 0.0
    plots.plot_comparison(tmp_path / "b.png", below, scenarios=["A"], filters=["f"], ylabel="position RMSE [m]",
                          title="position RMSE", domain=(0.0, None))
    ax = figures[-1].axes[0]
    assert [line.get_ydata()[0] for line in ax.lines if line.get_linestyle() == "--"] == [0.0]
    # The time series' share panels: 0 to 1, unless a value lies past it.
    a = plots.EpisodeSeries(0, np.zeros(10), np.zeros(10), np.full(10, 1.3), np.linspace(-0.2, 1.0, 10))
    plots.plot_time_series(tmp_path / "t.png", {"f": [a]}, title="t")
    ess, diversity = figures[-1].axes[2:4]
    assert ess.get_ylim()[1] > 1.3 and ess.get_ylim()[0] == -0.02
    assert diversity.get_ylim()[0] < -0.2 and diversity.get_ylim()[1] == 1.02
    plots.plot_time_series(tmp_path / "u.png", {"f": [plots.EpisodeSeries(0, *np.full((4, 10), 0.5))]}, title="u")
    assert figures[-1].axes[2].get_ylim() == (-0.02, 1.02)


def test_colours_follow_the_filters_place_in_the_colour_order(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    figures = _capture_figures(monkeypatch)
    order = ["fastslam2", "modified", "standard"]  # fastslam2: no data in these charts
    assert plots.colour_indices(["modified", "standard"], order) == [1, 2]
    assert plots.colour_indices(["modified", "standard"]) == [0, 1]
    with pytest.raises(ValueError, match="filter 'mine' is not in the colour order"):
        plots.colour_indices(["mine"], order)
    a = plots.EpisodeSeries(0, np.zeros(5), np.zeros(5), np.ones(5), np.ones(5))
    plots.plot_time_series(tmp_path / "s.png", {"modified": [a], "standard": [a]}, title="s", colour_order=order)
    assert [h.get_color() for h in figures[-1].legends[0].legend_handles] == [plots.colour_for(1), plots.colour_for(2)]
    values = {("A", "modified"): plots.BarValue(1.0, 0.1, 3), ("A", "standard"): plots.BarValue(1.0, 0.1, 3)}
    plots.plot_comparison(tmp_path / "c.png", values, scenarios=["A"], filters=["modified", "standard"], ylabel="y [m]",
                          title="y", colour_order=order)
    bars = figures[-1].axes[0].patches
    assert [b.get_facecolor() for b in bars] == [to_rgba(plots.colour_for(1)), to_rgba(plots.colour_for(2))]


def test_filters_past_ten_share_a_colour_but_not_a_hatch_or_a_dash(tmp_path: Path,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    # Tab10 comes round at the 11th filter: f0, f10 and f20 were three identical legend entries.
    figures = _capture_figures(monkeypatch)
    names = [f"f{i}" for i in range(27)]
    values = {("A", n): plots.BarValue(0.5, None, 1, (0.5,)) for n in names}  # n = 1: hatched "//" too
    plots.plot_comparison(tmp_path / "c.png", values, scenarios=["A"], filters=names, ylabel="y [m]", title="y")
    ax = figures[-1].axes[0]
    legend = ax.get_legend() or figures[-1].legends[0]
    keys = [(to_rgba(h.get_facecolor()), h.get_hatch()) for h in legend.legend_handles[:27]]
    assert len(set(keys)) == 27 and keys[0][1] is None and keys[10][1] == plots.hatch_for(10) != keys[20][1]
    assert [b.get_hatch() for b in ax.patches][:11:10] == ["//", "//" + plots.hatch_for(10)]
    a = plots.EpisodeSeries(0, np.zeros(5), np.zeros(5), np.ones(5), np.ones(5))
    plots.plot_time_series(tmp_path / "s.png", {n: [a] for n in names}, title="s")
    styles = [(h.get_color(), h.get_linestyle()) for h in figures[-1].legends[0].legend_handles]
    assert len(set(styles)) == 27 and styles[0][1] == "-" and styles[10][1] != "-"
    assert [line.get_linestyle() for line in figures[-1].axes[0].lines] == [s for _, s in styles]


def _label_outlines(fig, labels) -> list[np.ndarray]:
    """The ``(4, 2)`` corners, pixels, of each tick label's rotated text box (its axis-aligned
    window extent is wider: neighbouring slanted labels' extents overlap though their text does not)."""
    renderer = fig.canvas.get_renderer()
    outlines = []
    for label in labels:
        box, angle = label.get_window_extent(renderer), np.radians(label.get_rotation())
        probe = fig.text(0.0, 0.0, label.get_text(), fontsize=label.get_fontsize())
        flat = probe.get_window_extent(renderer)
        probe.remove()
        w, h, c, s = flat.width, flat.height, np.cos(angle), np.sin(angle)
        # A w x h box turned by angle (0 to 90 degrees) has its lowest corner h sin from the extent's left.
        outlines.append(np.array([[box.x0 + h * s, box.y0], [box.x0 + h * s + w * c, box.y0 + w * s],
                                  [box.x0 + w * c, box.y0 + w * s + h * c], [box.x0, box.y0 + h * c]]))
    return outlines


def _apart(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two convex outlines are disjoint (an edge's normal separates them)."""
    for poly in (a, b):
        for k in range(len(poly)):
            edge = poly[(k + 1) % len(poly)] - poly[k]
            normal = np.array([-edge[1], edge[0]])
            pa, pb = a @ normal, b @ normal
            if pa.max() <= pb.min() or pb.max() <= pa.min():
                return True
    return False


@pytest.mark.parametrize("count", [3, 5, 8, 15, 30])
@pytest.mark.parametrize("names", [[f"f{i}" for i in range(2)], [f"f{i}" for i in range(27)],
                                   [f"a-very-long-filter-name-number-{i} [particles=100, overrides=x=1]" for i in range(6)]],
                         ids=["2 filters", "27 filters", "legend below"])
def test_comparison_scenario_labels_never_overlap_nor_leave_the_figure(
        count: int, names: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Flat, five names like "SymmetricRoom-odometry-x4" (the stored images-x8 runs' charts)
    # ran into each other; under 15 and 30 groups they were one smear of overprinted text.
    from scenarios.schema import SCENARIO_NAMES

    figures = _capture_figures(monkeypatch)
    scenarios = [name for name in SCENARIO_NAMES if "-" in name][-count:]
    scenarios += [f"SymmetricRoom-images-x{16 * k}" for k in range(1, count - len(scenarios) + 1)]  # past the 24
    values = {(s, f): plots.BarValue(0.5, 0.1, 3, (0.4, 0.5, 0.6)) for s in scenarios for f in names}
    out = plots.plot_comparison(tmp_path / "c.png", values, scenarios=scenarios, filters=names,
                                ylabel="position RMSE [m]", title="position RMSE")
    fig = figures[-1]
    ax = fig.axes[0]
    renderer = fig.canvas.get_renderer()
    labels = ax.get_xticklabels()
    # Every name whole (a label broken onto lines after its hyphens reads the same).
    assert [t.get_text().replace("-\n", "-").replace("\n", " ") for t in labels] == scenarios
    outlines = _label_outlines(fig, labels)
    assert all(_apart(a, b) for a, b in zip(outlines, outlines[1:])), count
    assert max(o[:, 1].max() for o in outlines) <= ax.get_window_extent(renderer).y0 + 0.5  # under the axes
    width, height = fig.get_size_inches() * fig.dpi
    for outline in outlines:
        assert np.all((outline >= -0.5) & (outline <= [width + 0.5, height + 0.5])), (count, outline)
    assert min(t.get_fontsize() for t in labels) >= plots._SCENARIO_LABEL_MIN_PT
    # The x label stays in the figure, under the scenario labels, above a legend below the axes.
    xlabel = ax.xaxis.label.get_window_extent(renderer)
    assert 0 <= xlabel.y0 and xlabel.y1 <= min(o[:, 1].min() for o in outlines) + 0.5
    legend = ax.get_legend() or fig.legends[0]  # placed again for the new axes, not lost
    assert _inside_figure(fig, legend.get_window_extent(renderer))
    if fig.legends:
        assert legend.get_window_extent(renderer).y1 <= xlabel.y0
    if count == 3:  # where they fit flat, they lie as they always did
        assert {(t.get_rotation(), t.get_fontsize()) for t in labels} == {(0.0, 10.0)}
        assert tuple(fig.get_size_inches()) == plots.COMPARISON_SIZE_IN or fig.legends
    # The axes keep their room; the PNG is the figure's size, in whole pixels.
    assert ax.get_window_extent(renderer).height / fig.dpi >= plots.COMPARISON_AXES_MIN_IN - 1e-9
    assert _pixels(out).shape[:2] == (round(height), round(width))


def test_a_rolling_mean_of_an_even_window_averages_exactly_that_many_steps() -> None:
    # The time series' ESS/N curve is a rolling mean of ESS_SMOOTHING_S / dt_s steps: 10
    # at the built-in dt_s = 0.1, an even window. Inside the curve each value averages
    # exactly `window` steps, so an impulse spreads over `window` values of 1 / window
    # (centred as far as an even window can be: one step more ahead than behind).
    impulse = np.zeros(40)
    impulse[20] = 1.0
    for window in (2, 4, 10):
        out = plots.rolling_mean(impulse, window)
        np.testing.assert_allclose(out[out > 0], np.full(window, 1.0 / window), rtol=1e-12)
        assert np.flatnonzero(out).tolist() == list(range(20 - window // 2, 20 + (window - 1) // 2 + 1))


def test_three_filters_still_draw_every_seed_and_four_draw_bands(tmp_path, monkeypatch) -> None:
    # plot_time_series: "with up to SERIES_SEED_LINES_MAX (3) filters every seed is also a
    # thin line; with more, a light band". Exactly 3 filters of 2 seeds: per panel 3 x
    # (2 seed lines + 1 mean) lines and no band; 4 filters: 4 mean lines and 4 bands.
    assert plots.SERIES_SEED_LINES_MAX == 3
    figures = _capture_figures(monkeypatch)
    rng = np.random.default_rng(5)

    def episode(seed):
        return plots.EpisodeSeries(seed, rng.random(20), rng.random(20), rng.random(20), rng.random(20), rng.random(20))

    three = {f"f{i}": [episode(0), episode(1)] for i in range(3)}
    plots.plot_time_series(tmp_path / "three.png", three, title="three", dt_s=0.1)
    assert all(len(ax.lines) == 9 and len(ax.collections) == 0 for ax in figures[-1].axes[:5])
    four = {**three, "f3": [episode(0), episode(1)]}
    plots.plot_time_series(tmp_path / "four.png", four, title="four", dt_s=0.1)
    assert all(len(ax.lines) == 4 and len(ax.collections) == 4 for ax in figures[-1].axes[:5])
