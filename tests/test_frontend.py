"""Vision front-end on synthetic strips with known edges: columns, bearing sigmas, contrast,
templates (cut at the rounded column), input checks."""

import dataclasses

import cv2
import numpy as np
import pytest

from envs.camera import CameraModel
from filter.vision import FrontEnd, FrontEndConfig
from filter.vision.edges import _subpixel_offsets, detect_edges, gaussian_kernel, ramp_bumps, ramp_runs, row_profile
from scenarios.sources import cut_templates

CAMERA = CameraModel()  # 320 x 32
SUPERSAMPLE = 200


def render(
    edges_px, levels, *, grain_gray=0.0, ramp_px=0.0, rng=None, camera=CAMERA
) -> np.ndarray:
    """Area-sampled strip: ``levels[j]`` between ``edges_px[j-1]`` and ``edges_px[j]``.

    Each step is a linear ramp ``ramp_px`` wide centred on its edge (0: a sharp step);
    ``grain_gray`` is the std of per-pixel Gaussian grain. Rounded to uint8.
    """
    x = (np.arange(camera.width_px * SUPERSAMPLE) + 0.5) / SUPERSAMPLE
    value = np.full_like(x, float(levels[0]))
    for e, lo, hi in zip(edges_px, levels[:-1], levels[1:]):
        t = (x >= e).astype(float) if ramp_px == 0 else np.clip((x - e) / ramp_px + 0.5, 0.0, 1.0)
        value += (hi - lo) * t
    row = value.reshape(camera.width_px, SUPERSAMPLE).mean(axis=1)
    strip = np.repeat(row[None, :], camera.height_px, axis=0)
    if grain_gray:
        strip = strip + rng.normal(0.0, grain_gray, size=strip.shape)
    return np.clip(np.rint(strip), 0, 255).astype(np.uint8)


def test_sharp_integer_steps_are_found_exactly():
    edges = [40.0, 100.0, 101.0 + 60, 250.0]
    d = FrontEnd(CAMERA).process(render(edges, [60, 140, 90, 200, 30]))
    np.testing.assert_allclose(d.column_px, edges, atol=1e-9)
    np.testing.assert_array_equal(d.polarity, [1, -1, 1, -1])
    np.testing.assert_allclose(d.contrast, [80, 50, 110, 170], atol=1e-9)


@pytest.mark.parametrize("merge_ramps", [False, True])
@pytest.mark.parametrize("ramp_px", [0.0, 1.0, 2.0])
def test_subpixel_edges_within_a_tenth_of_a_pixel_under_grain(ramp_px, merge_ramps):
    rng = np.random.default_rng(11)
    errors = []
    for frac in np.linspace(0.0, 0.95, 20):
        edges = [30.3 + frac, 90.0 + frac, 170.7 + frac, 260.5 - frac]
        strip = render(edges, [70, 150, 80, 170, 100], grain_gray=6.0, ramp_px=ramp_px, rng=rng)
        d = FrontEnd(CAMERA, FrontEndConfig(merge_ramps=merge_ramps)).process(strip)
        assert len(d) == len(edges)
        errors.append(d.column_px - np.sort(edges))
    errors = np.abs(np.concatenate(errors))
    assert errors.max() < 0.1, errors.max()


def test_edges_one_pixel_from_the_border_are_kept_with_full_templates():
    strip = render([1.0, 319.0], [50, 150, 50])
    d = FrontEnd(CAMERA).process(strip)
    np.testing.assert_allclose(d.column_px, [1.0, 319.0], atol=1e-9)
    assert d.templates.shape == (2, CAMERA.height_px, 9)
    # Template of column 1 spans pixels -3..5: the border pixel 0 (gray 50) is repeated.
    np.testing.assert_array_equal(d.templates[0, 0], [50, 50, 50, 50, 150, 150, 150, 150, 150])
    np.testing.assert_array_equal(d.templates[1, 0], [150, 150, 150, 150, 50, 50, 50, 50, 50])


def test_templates_are_the_strip_patch_around_each_edge():
    rng = np.random.default_rng(12)
    strip = render([120.4], [40, 200], grain_gray=5.0, rng=rng)
    cfg = FrontEndConfig(template_width_px=8)
    d = FrontEnd(CAMERA, cfg).process(strip)
    assert d.templates.dtype == np.float32 and d.templates.shape == (1, 32, 8)
    np.testing.assert_array_equal(d.templates[0], strip[:, 116:124].astype(np.float32))


def test_grain_alone_and_weak_steps_give_no_detections():
    rng = np.random.default_rng(13)
    fe = FrontEnd(CAMERA)
    assert len(fe.process(render([], [128], grain_gray=8.0, rng=rng))) == 0
    weak = FrontEnd(CAMERA, FrontEndConfig(min_contrast_gray=12.0)).process(
        render([100.0, 200.0], [100, 108, 140], grain_gray=3.0, rng=rng)
    )
    np.testing.assert_allclose(weak.column_px, [200.0], atol=0.1)


def test_median_rows_reject_a_few_odd_rows():
    strip = render([150.2], [60, 160])
    strip[:3, 60:70] = 255  # a glint on three rows
    mean_cfg = FrontEndConfig()
    median_cfg = dataclasses.replace(mean_cfg, row_combine="median")
    assert len(FrontEnd(CAMERA, mean_cfg).process(strip)) == 3  # glint edges reach 12 gray
    d = FrontEnd(CAMERA, median_cfg).process(strip)
    assert len(d) == 1 and abs(d.column_px[0] - 150.0) <= 0.5  # integer medians: +-0.5 px


def test_bearing_and_sigma_come_from_the_camera_model():
    cfg = FrontEndConfig(column_sigma_px=0.4)
    d = FrontEnd(CAMERA, cfg).process(render([20.0, 300.0], [50, 150, 50]))
    np.testing.assert_allclose(d.bearing_rad, CAMERA.column_to_bearing(d.column_px))
    np.testing.assert_allclose(d.sigma_rad, CAMERA.bearing_sigma(d.column_px, 0.4))
    # Left of the image centre -> positive bearing (counter-clockwise), right -> negative.
    assert d.bearing_rad[0] > 0 > d.bearing_rad[1]
    assert np.all(d.sigma_rad > 0)


def test_output_dtypes_and_an_empty_frame():
    fe = FrontEnd(CAMERA)
    d = fe.process(render([100.5], [30, 230]))
    for name in ("bearing_rad", "sigma_rad", "column_px", "contrast"):
        assert getattr(d, name).dtype == np.float64, name
    assert d.polarity.dtype == np.int8 and d.templates.dtype == np.float32
    empty = fe.process(np.full((32, 320), 77, np.uint8))
    assert len(empty) == 0 and empty.templates.shape == (0, 32, 9)
    assert empty.bearing_rad.dtype == np.float64 and empty.polarity.dtype == np.int8


def test_frame_quality_is_one_first_and_after_reset_then_falls_with_blur():
    rng = np.random.default_rng(14)
    world = np.repeat(rng.uniform(40, 200, size=50), 10)[None, :].repeat(32, axis=0)
    world = world + rng.normal(0, 5, world.shape)
    frames = []
    for shift in (0, 1, 3, 6, 12):  # turning faster: larger shift and longer blur
        k = max(shift, 1)
        frames.append(cv2.blur(world[:, 40 + shift : 360 + shift], (k, 1)))
    fe = FrontEnd(CAMERA)
    quality = []
    for frame in frames:
        fe.reset()
        first = fe.process(np.clip(world[:, 40:360], 0, 255).astype(np.uint8))
        assert first.frame_quality == 1.0
        quality.append(fe.process(np.clip(frame, 0, 255).astype(np.uint8)).frame_quality)
    assert quality[0] > 0.99
    assert all(q1 > q2 for q1, q2 in zip(quality, quality[1:])), quality


def test_detect_edges_directly_matches_the_front_end():
    strip = render([64.25, 200.75], [30, 120, 60])
    c = FrontEndConfig()
    e = detect_edges(
        strip, row_combine=c.row_combine, smoothing_sigma_px=c.smoothing_sigma_px,
        nms_radius_px=c.nms_radius_px, contrast_reach_px=c.contrast_reach_px,
        min_contrast_gray=c.min_contrast_gray, merge_ramps=c.merge_ramps, ramp_floor=c.ramp_floor,
        max_ramp_px=c.max_ramp_px,
    )
    np.testing.assert_allclose(e.column_px, FrontEnd(CAMERA).process(strip).column_px)


@pytest.mark.parametrize(
    "strip, match",
    [
        (np.zeros((32, 320), np.float32), "dtype uint8"),
        (np.zeros((32, 320), np.int64), "dtype uint8"),
        (np.full((32, 320), np.nan), "NaN"),
        (np.zeros(320, np.uint8), "2-D"),
        (np.zeros((1, 32, 320), np.uint8), "2-D"),
        (np.zeros((32, 319), np.uint8), r"shape \(32, 320\)"),
        (np.zeros((320, 32), np.uint8), r"shape \(32, 320\)"),
    ],
)
def test_bad_strips_raise_naming_the_problem(strip, match):
    with pytest.raises(ValueError, match=match):
        FrontEnd(CAMERA).process(strip)


@pytest.mark.parametrize(
    "field, value",
    [
        ("min_contrast_gray", 0.0),
        ("column_sigma_px", -1.0),
        ("smoothing_sigma_px", float("nan")),
        ("nms_radius_px", 0),
        ("contrast_reach_px", 2.5),
        ("template_width_px", True),
        ("row_combine", "max"),
        ("smoothing_sigma_px", 1e300),
        ("nms_radius_px", 10**9),
        ("column_sigma_px", "0.5"),
        ("min_contrast_gray", True),
        ("min_contrast_gray", 10**400),  # beyond float64: was an OverflowError-like TypeError from numpy
        ("min_contrast_gray", float("inf")),  # a number > 0, but not finite
        ("column_sigma_px", np.inf),
        ("ramp_floor", -(10**400)),
    ],
)
def test_bad_config_raises_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        FrontEndConfig(**{field: value})


def test_bad_constructor_arguments():
    with pytest.raises(TypeError, match="CameraModel"):
        FrontEnd("camera")
    with pytest.raises(TypeError, match="FrontEndConfig"):
        FrontEnd(CAMERA, {"min_contrast_gray": 5})


def test_input_is_not_mutated_and_the_previous_frame_is_a_copy():
    strip = render([100.3, 200.6], [60, 160, 90])
    before = strip.copy()
    fe = FrontEnd(CAMERA)
    first = fe.process(strip)
    np.testing.assert_array_equal(strip, before)
    strip[:] = 0  # the caller reuses its buffer
    again = fe.process(before)
    assert again.frame_quality == pytest.approx(1.0)  # compared with the copy, not the zeroed buffer
    np.testing.assert_array_equal(again.column_px, first.column_px)


@pytest.mark.parametrize("field", ["nms_radius_px", "contrast_reach_px", "template_width_px"])
@pytest.mark.parametrize("kind", [np.uint64, np.uint8, np.int32])
def test_numpy_integer_config_values_give_the_same_detections(field, kind):
    """The config accepts any numpy integer; uint64 once turned the int64 indices into floats."""
    strip = render([100.3, 200.6], [60, 160, 90])
    want = FrontEnd(CAMERA, FrontEndConfig(**{field: 3})).process(strip)
    got = FrontEnd(CAMERA, FrontEndConfig(**{field: kind(3)})).process(strip)
    for name in ("column_px", "contrast", "polarity", "templates"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name))


def test_a_column_sigma_below_the_detections_floor_is_refused_at_construction():
    # 1e-12 px is a bearing sigma of ~4e-15 rad at the border: Detections would refuse the
    # first frame with an edge, so the front-end refuses it up front.
    with pytest.raises(ValueError, match=r"column_sigma_px = 1e-12 gives bearing sigmas down to .* MIN_SIGMA_RAD"):
        FrontEnd(CAMERA, FrontEndConfig(column_sigma_px=1e-12))
    assert FrontEnd(CAMERA, FrontEndConfig(column_sigma_px=1e-6)).config.column_sigma_px == 1e-6


def test_a_column_sigma_above_the_detections_ceiling_is_refused_at_construction():
    # A bearing sigma beyond a full turn at the image centre: Detections would refuse the
    # first frame with an edge there, naming its own field rather than the config's.
    big = 2.0 * np.pi * CAMERA.focal_px * 1.01
    with pytest.raises(ValueError, match=r"column_sigma_px = .* gives bearing sigmas up to .* MAX_SIGMA_RAD"):
        FrontEnd(CAMERA, FrontEndConfig(column_sigma_px=big))
    FrontEnd(CAMERA, FrontEndConfig(column_sigma_px=big / 1.02))


MERGING = FrontEndConfig(merge_ramps=True)


@pytest.mark.parametrize("ramp_px", [12.0, 24.0, 33.0])
def test_merge_ramps_reports_a_long_blurred_edge_once_and_on_it(ramp_px):
    """A step blurred over ``ramp_px`` (a box blur's linear ramp) under grain: one
    detection per edge within 0.4 px with ``merge_ramps``; without it the same strips give
    several detections per edge, or miss it (33 px): the limit ``merge_ramps`` is for."""
    rng = np.random.default_rng(5)
    counts, unmerged = [], []
    for frac in np.linspace(0.0, 0.95, 10):
        edges = [80.3 + frac, 240.6 - frac]
        strip = render(edges, [60, 180, 70], grain_gray=4.0, ramp_px=ramp_px, rng=rng)
        d = FrontEnd(CAMERA, MERGING).process(strip)
        counts.append(len(d))
        if len(d) == 2:
            np.testing.assert_allclose(d.column_px, edges, atol=0.4)  # measured: 0.16 / 0.22 / 0.31 px
            np.testing.assert_array_equal(d.polarity, [1, -1])
            np.testing.assert_allclose(d.contrast, [120, 110], atol=6.0)  # the whole step
        unmerged.append(len(FrontEnd(CAMERA).process(strip)))
    assert counts == [2] * 10
    assert np.mean(unmerged) > 3.0 or np.mean(unmerged) < 1.0, unmerged


def test_merge_ramps_keeps_sharp_edges_as_they_were():
    """Sharp steps, same-sign steps 5 px apart and a 3 px panel stay separate edges at the
    columns (and contrasts) the three-point fit gives without merging."""
    strips = [
        render([40.0, 100.25, 160.5, 250.75], [60, 140, 90, 200, 30]),
        render([100.0, 105.0], [60, 120, 180]),  # a staircase: two rising steps
        render([100.5, 105.5], [60, 120, 180]),
        render([200.2, 203.2], [60, 160, 60]),  # a narrow light panel
    ]
    for strip in strips:
        want = FrontEnd(CAMERA).process(strip)
        got = FrontEnd(CAMERA, MERGING).process(strip)
        for name in ("column_px", "contrast", "polarity", "templates"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name))


def test_same_sign_steps_3_px_apart_merge_at_the_default_floor_and_not_at_0_6():
    """The price of merging: two rising steps 3 px apart dip to ~0.4-0.55 of their peaks
    between them, one run at ``ramp_floor`` 0.25 (one edge between them), two at 0.6."""
    for frac in np.linspace(0.0, 0.9, 10):
        edges = [100.0 + frac, 103.0 + frac]
        strip = render(edges, [60, 120, 180])
        merged = FrontEnd(CAMERA, MERGING).process(strip)
        assert len(merged) == 1 and abs(merged.column_px[0] - np.mean(edges)) < 0.5
        kept = FrontEnd(CAMERA, dataclasses.replace(MERGING, ramp_floor=0.6)).process(strip)
        np.testing.assert_array_equal(kept.column_px, FrontEnd(CAMERA).process(strip).column_px)


def test_merge_ramps_joins_only_same_sign_peaks_with_no_valley_between():
    grad = np.zeros(30)
    grad[3:8] = [2.0, 5.0, 4.0, 5.0, 2.0]  # one plateau, two peaks: one run
    grad[10:13] = [3.0, 6.0, 3.0]  # a valley of 0 before it: a run of its own
    grad[13:16] = [-3.0, -6.0, -3.0]  # the other sign: its own run
    first, last = ramp_runs(grad, np.array([4, 6, 11, 14]), floor=0.6, max_width=40)
    np.testing.assert_array_equal(first, [4, 11, 14])
    np.testing.assert_array_equal(last, [6, 11, 14])
    peak, wide, start, end, centroid = ramp_bumps(grad, first, last, max_width=40)
    np.testing.assert_array_equal(peak, [4, 11, 14])
    # Only the plateau's bump (5 samples) is wider than a sharp step's... at 4 it is not.
    np.testing.assert_array_equal(wide, [False, False, False])
    # Too wide a run (its peaks 2 apart, the limit 1) keeps its peaks single.
    first, last = ramp_runs(grad, np.array([4, 6, 11, 14]), floor=0.6, max_width=1)
    np.testing.assert_array_equal(first, [4, 6, 11, 14])
    np.testing.assert_array_equal(first, last)


def test_merge_ramps_keeps_a_noise_peak_out_of_a_step_and_finds_the_plateau_centre():
    grad = np.zeros(40)
    grad[5:9] = [-0.2, -0.2, -14.5, -40.0]  # a noise-level peak at 5 beside a step at 8
    grad[9:11] = [-14.5, -1.0]
    grad[20:31] = [0.5, 4.0, 8.0, 9.0, 8.5, 9.5, 8.0, 9.0, 8.0, 4.0, 0.5]  # a blurred step
    first, last = ramp_runs(grad, np.array([5, 8, 23, 25, 27]), floor=0.25, max_width=40)
    np.testing.assert_array_equal(first, [5, 8, 23])
    np.testing.assert_array_equal(last, [5, 8, 27])
    peak, wide, start, end, centroid = ramp_bumps(grad, first, last, max_width=40)
    np.testing.assert_array_equal(peak, [5, 8, 25])
    np.testing.assert_array_equal(wide, [False, False, True])
    np.testing.assert_array_equal([start[2], end[2]], [21, 29])
    np.testing.assert_allclose(centroid[2], np.sum(np.arange(21, 30) * grad[21:30]) / grad[21:30].sum())


@pytest.mark.parametrize("field, value", [("ramp_floor", 0.0), ("ramp_floor", 1.5), ("ramp_floor", float("nan")),
                                          ("ramp_floor", "0.5"), ("merge_ramps", "yes"), ("merge_ramps", 1),
                                          ("max_ramp_px", 0), ("max_ramp_px", 2.5)])
def test_bad_merge_config_raises_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        FrontEndConfig(**{field: value})


def test_merge_ramps_takes_a_noise_free_shading_of_one_peak_for_no_edge():
    """An exactly linear shading gives one gradient peak, whose bump spans the whole
    shading: wider than ``max_ramp_px``, it is no blurred step (it was reported as one
    edge at its middle down to 0.03 gray levels per pixel)."""
    x = np.arange(CAMERA.width_px) + 0.5
    for slope in (0.25, 0.0625):
        row = 60 + slope * x
        # Rows dithered so that their mean is exactly the shading.
        strip = np.stack([np.floor(row + (k + 0.5) / CAMERA.height_px) for k in range(CAMERA.height_px)])
        strip = strip.astype(np.uint8)
        assert len(FrontEnd(CAMERA, MERGING).process(strip)) == len(FrontEnd(CAMERA).process(strip)) == 0


def test_merge_ramps_takes_a_gentle_shading_for_no_edge():
    """Locally a shading is a blurred step; only its length tells them apart. A wall
    shaded by 0.2 gray levels per pixel under grain gives no edge with merging (no run of
    it within ``max_ramp_px``, 40, climbs ``min_contrast_gray``, 12), and the step on it
    is reported as without merging."""
    x = np.arange(CAMERA.width_px) + 0.5
    rng = np.random.default_rng(0)
    shaded = 20 + 0.2 * x

    def noisy(row):
        return np.clip(np.rint(row + rng.normal(0, 1, (CAMERA.height_px, x.size))), 0, 255).astype(np.uint8)

    for _ in range(5):
        assert len(FrontEnd(CAMERA, MERGING).process(noisy(shaded))) == 0
        strip = noisy(shaded + 50 * (x >= 160.3))
        np.testing.assert_array_equal(FrontEnd(CAMERA, MERGING).process(strip).column_px,
                                      FrontEnd(CAMERA).process(strip).column_px)


# --- What the edge detector's and the config's docstrings state: kernel, sub-pixel fit,
# NMS, contrast threshold, ramps, defaults, config ranges, a strip with a non-finite value.


def test_gaussian_kernel_reaches_three_sigma_and_is_normalised():
    for sigma in (0.5, 0.7, 1.0, 2.0):
        k = gaussian_kernel(sigma)
        half = (k.size - 1) // 2
        assert k.size % 2 == 1 and half - 1 < 3.0 * sigma <= half, (sigma, k.size)
        x = np.arange(-half, half + 1)
        want = np.exp(-0.5 * (x / sigma) ** 2)
        np.testing.assert_allclose(k, want / want.sum(), rtol=1e-12)
    np.testing.assert_array_equal(gaussian_kernel(0.0), [1.0])


def test_no_smoothing_fits_the_parabola_to_the_raw_magnitudes():
    """``smoothing_sigma_px = 0``: the gradient is the plain difference. A sharp step's
    neighbours are 0 (not positive), so the parabola goes through the magnitudes: a step
    at 200.25 gives samples 120 and 40 at columns 200 and 201, vertex 200.1; one at 260.75
    gives 40 and 120 at 260 and 261, a right neighbour of 0, vertex 260.9."""
    cfg = FrontEndConfig(smoothing_sigma_px=0.0)
    d = FrontEnd(CAMERA, cfg).process(render([40.0, 100.5, 200.25, 260.75], [60, 160, 40, 200, 40]))
    assert len(d) == 4
    np.testing.assert_allclose(d.column_px, [40.0, 100.5, 200.1, 260.9], atol=1e-12)
    np.testing.assert_allclose(d.contrast, [100, 120, 160, 160], atol=1e-12)
    np.testing.assert_array_equal(d.polarity, [1, -1, 1, -1])


def test_a_flat_topped_peak_gives_one_candidate_its_leftmost_sample():
    # Smoothed, a step at 100.5 gives two equal samples (100, 101): one edge, at 100.5.
    d = FrontEnd(CAMERA).process(render([100.5], [60, 160]))
    assert len(d) == 1
    np.testing.assert_allclose(d.column_px, [100.5], atol=1e-12)
    # Unsmoothed, a 3-pixel ramp gives three equal samples 100..102: one candidate, the
    # leftmost, whose offset is clipped to +0.5.
    row = np.full(CAMERA.width_px, 60, np.uint8)
    row[100:] = [90, 120, 150] + [150] * (CAMERA.width_px - 103)
    d = FrontEnd(CAMERA, FrontEndConfig(smoothing_sigma_px=0.0)).process(np.repeat(row[None], 32, axis=0))
    assert len(d) == 1
    np.testing.assert_allclose(d.column_px, [100.5], atol=1e-12)


def test_subpixel_offsets_are_exact_for_a_gaussian_peak_and_clipped():
    d = np.array([-0.4, -0.1, 0.0, 0.23, 0.45])
    s = 1.3
    left, peak, right = (np.exp(-0.5 * ((x - d) / s) ** 2) for x in (-1.0, 0.0, 1.0))
    np.testing.assert_allclose(_subpixel_offsets(left, peak, right), d, atol=1e-12)
    # Still the logarithm's fit where a neighbour is tiny but positive (here ~3.5e-7).
    left, peak, right = (np.exp(-0.5 * ((x - 0.2) / 0.22) ** 2) for x in (-1.0, 0.0, 1.0))
    assert 0.0 < left < 1e-6
    np.testing.assert_allclose(_subpixel_offsets(np.array([left]), np.array([peak]), np.array([right])), [0.2], atol=1e-12)
    np.testing.assert_allclose(_subpixel_offsets(np.array([right]), np.array([peak]), np.array([left])), [-0.2], atol=1e-12)
    # A non-positive neighbour: the parabola through the magnitudes, vertex 0.1.
    np.testing.assert_allclose(_subpixel_offsets(np.array([0.0]), np.array([120.0]), np.array([40.0])), [0.1])
    # Vertices beyond a sample are clipped to +-0.5; a flat triple gives the centre.
    got = _subpixel_offsets(np.array([0.1, 3.0, 2.0]), np.array([1.0, 1.0, 2.0]), np.array([3.0, 0.1, 2.0]))
    np.testing.assert_array_equal(got, [0.5, -0.5, 0.0])


def test_nms_radius_merges_closer_edges_into_the_stronger():
    # Strong (100 gray) and weak (40 gray) steps 3 px apart, the strong one left, then right.
    strip = render([100.0, 103.0, 200.0, 203.0], [40, 140, 180, 140, 40])
    for radius, want in ((1, [100, 103, 200, 203]), (2, [100, 103, 200, 203]), (3, [100, 203])):
        d = FrontEnd(CAMERA, FrontEndConfig(nms_radius_px=radius)).process(strip)
        assert len(d) == len(want)
        np.testing.assert_allclose(d.column_px, want, atol=0.05)


def test_contrast_is_the_full_height_of_a_two_pixel_ramp_and_the_threshold_is_inclusive():
    # Blurred over 2 px (= 2 * contrast_reach_px): p[i + 1] - p[i - 2] is the whole step.
    d = FrontEnd(CAMERA).process(render([100.0, 200.0], [40, 120, 20], ramp_px=2.0))
    np.testing.assert_allclose(d.contrast, [80, 100], atol=1e-12)
    # Over 4 px (pixels 98..101 at 1/8, 3/8, 5/8, 7/8 of the step, peak at 100) the height
    # across reach 1 is p[101] - p[98] = 3/4 of it; reach 2 takes it all.
    strip = render([100.0], [40, 120], ramp_px=4.0)
    for reach, want in ((1, 60), (2, 80)):
        d = FrontEnd(CAMERA, FrontEndConfig(contrast_reach_px=reach)).process(strip)
        np.testing.assert_allclose(d.column_px, [100.0], atol=1e-9)
        np.testing.assert_allclose(d.contrast, [want], atol=1e-12)
    # Exactly min_contrast_gray is kept, one gray level less is dropped.
    strip = render([100.0, 200.0], [100, 112, 123])
    d = FrontEnd(CAMERA, FrontEndConfig(min_contrast_gray=12.0)).process(strip)
    assert len(d) == 1
    np.testing.assert_allclose(d.column_px, [100.0], atol=1e-9)


def test_row_profile_refuses_an_unknown_mode():
    with pytest.raises(ValueError, match="row_combine must be one of"):
        row_profile(np.zeros((4, 8), np.uint8), "max")


def test_merge_ramps_on_a_strip_without_candidates_or_with_one():
    flat = np.full((32, 320), 90, np.uint8)
    assert len(FrontEnd(CAMERA, MERGING).process(flat)) == 0
    one = FrontEnd(CAMERA, MERGING).process(render([150.0], [60, 160]))
    assert len(one) == 1
    np.testing.assert_allclose(one.column_px, [150.0], atol=1e-9)


@pytest.mark.parametrize("levels", [[40, 160, 50], [200, 80, 190]])
def test_merge_ramps_measures_a_noise_free_blurred_step_of_one_peak_on_its_bump(levels):
    """Without grain a 12 px ramp gives one gradient peak (a lone candidate, a run of one)
    whose bump is wide: measured by the bump's moment and height, either polarity."""
    strip = render([100.3, 220.6], levels, ramp_px=12.0)
    d = FrontEnd(CAMERA, MERGING).process(strip)
    assert len(d) == 2
    np.testing.assert_allclose(d.column_px, [100.3, 220.6], atol=0.1)
    np.testing.assert_allclose(d.contrast, np.abs(np.diff(levels)), atol=1.0)
    assert len(FrontEnd(CAMERA).process(strip)) > 2  # unmerged: reported several times


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_ramp_runs_floor_conditions_are_inclusive_and_of_one_sign(sign):
    """Peaks 10 and 5 at floor 0.5: the smaller is exactly the floor share of the larger;
    the gradient between them may fall to, not below, the floor share of the smaller."""
    for valley, joined in ((2.5, True), (2.0, False), (1.0, False)):
        grad = sign * np.array([0.0, 10.0, valley, 5.0, 0.0])
        first, last = ramp_runs(grad, np.array([1, 3]), floor=0.5, max_width=40)
        np.testing.assert_array_equal(last, [3] if joined else [1, 3])
    # floor 0.25: a valley of 2 is above a quarter of the smaller peak, though not of the larger.
    first, last = ramp_runs(sign * np.array([0.0, 10.0, 2.0, 5.0, 0.0]), np.array([1, 3]), floor=0.25, max_width=40)
    np.testing.assert_array_equal([first, last], [[1], [3]])
    # Peaks of opposite signs never join, even where the sign flips right at the second.
    first, last = ramp_runs(sign * np.array([0.0, 10.0, 5.0, -10.0, 0.0]), np.array([1, 3]), floor=0.25, max_width=40)
    np.testing.assert_array_equal(first, [1, 3])


def test_ramp_runs_a_run_exactly_max_width_long_stays_one():
    grad = np.zeros(30)
    grad[3:8] = [2.0, 5.0, 4.0, 5.0, 2.0]
    first, last = ramp_runs(grad, np.array([4, 6]), floor=0.6, max_width=2)
    np.testing.assert_array_equal([first, last], [[4], [6]])


def test_ramp_bumps_lone_peaks_at_the_end_of_a_six_sample_bump_are_blurred_steps():
    """A bump of 6 samples (> SHARP_BUMP_SAMPLES) is a blurred step wherever its peak is;
    one of 5 is a sharp step."""
    for samples, wide in (([10.0, 9.0, 8.0, 7.0, 6.0, 5.0], True), ([5.0, 6.0, 7.0, 8.0, 9.0, 10.0], True),
                          ([10.0, 9.0, 8.0, 7.0, 6.0], False), ([6.0, 7.0, 8.0, 9.0, 10.0], False)):
        for sign in (1.0, -1.0):
            grad = np.zeros(30)
            grad[10 : 10 + len(samples)] = sign * np.array(samples)
            peak = np.array([10 + int(np.argmax(samples))])
            p, w, start, end, centroid = ramp_bumps(grad, peak, peak, max_width=40)
            assert w[0] == wide, (samples, sign)
            if wide:
                np.testing.assert_array_equal([start[0], end[0]], [10, 15])
                np.testing.assert_allclose(centroid[0], np.sum(np.arange(10, 16) * samples) / np.sum(samples))
            else:
                assert start[0] == end[0] == p[0] == peak[0] and np.isnan(centroid[0])
    # A bump spanning exactly max_width (first to last sample) is still a blurred step.
    grad = np.zeros(30)
    grad[10:16] = [10.0, 9.0, 8.0, 7.0, 6.0, 5.0]
    for max_width, wide in ((5, True), (4, False)):
        assert ramp_bumps(grad, np.array([10]), np.array([10]), max_width=max_width)[1][0] == wide


def test_ramp_bumps_the_run_samples_are_its_bump_and_the_highest_peak_may_be_the_last():
    # Two peaks joined across a valley below the tail cut: the run's samples are still its
    # bump (7 samples: blurred), and its highest |grad| is its last peak.
    grad = np.zeros(30)
    grad[10:17] = [2.0, 5.0, 9.0, 0.8, 10.0, 5.0, 2.0]
    first, last = ramp_runs(grad, np.array([12, 14]), floor=0.05, max_width=40)
    np.testing.assert_array_equal([first, last], [[12], [14]])
    peak, wide, start, end, centroid = ramp_bumps(grad, first, last, max_width=40)
    np.testing.assert_array_equal([peak[0], wide[0], start[0], end[0]], [14, True, 10, 16])


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_ramp_bumps_of_neighbouring_runs_stop_short_of_the_valley_and_of_the_cut(sign):
    """Two same-sign blurred bumps (peaks 10) with a valley of 2 between them (above the
    tail cut, 1): neither takes the valley sample; a tail sample exactly at the cut stays out."""
    grad = np.zeros(40)
    grad[4:16] = [1.0, 2.0, 4.0, 6.0, 8.0, 10.0, 8.0, 6.0, 5.0, 4.0, 3.0, 2.5]
    grad[16] = 2.0  # the valley
    grad[17:29] = [2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 8.0, 6.0, 4.0, 2.0, 1.0]
    grad *= sign
    first = last = np.array([9, 23])
    peak, wide, start, end, centroid = ramp_bumps(grad, first, last, max_width=40)
    np.testing.assert_array_equal(wide, [True, True])
    np.testing.assert_array_equal(start, [5, 17])
    np.testing.assert_array_equal(end, [15, 27])


def test_documented_defaults():
    """The figures of scenarios/RESULTS.md and benchmarks/README.md are measured with these
    (FrontEndConfig, edges docstrings)."""
    assert FrontEndConfig() == FrontEndConfig(
        min_contrast_gray=12.0, smoothing_sigma_px=0.7, nms_radius_px=1, contrast_reach_px=1, row_combine="mean",
        column_sigma_px=0.5, merge_ramps=False, ramp_floor=0.25, max_ramp_px=40, template_width_px=9,
    )
    with pytest.raises(dataclasses.FrozenInstanceError):
        FrontEndConfig().min_contrast_gray = 5.0  # override with dataclasses.replace


@pytest.mark.parametrize(
    "field, ok, bad",
    [
        ("nms_radius_px", 8192, 8193),  # integers in [1, MAX_PX]
        ("max_ramp_px", 8192, 8193),
        ("smoothing_sigma_px", 0.0, -1e-9),  # [0, MAX_PX]
        ("smoothing_sigma_px", 8192.0, 8192.5),
        ("ramp_floor", 1.0, 1.005),  # (0, 1]
        ("ramp_floor", 1e-9, 0.0),
    ],
)
def test_config_range_ends_are_accepted(field, ok, bad):
    assert getattr(FrontEndConfig(**{field: ok}), field) == ok
    with pytest.raises(ValueError, match=field):
        FrontEndConfig(**{field: bad})


def test_a_strip_with_one_non_finite_value_is_refused():
    strip = np.full((32, 320), 50.0)
    strip[5, 7] = np.inf
    with pytest.raises(ValueError, match="NaN or inf"):
        FrontEnd(CAMERA).process(strip)


def test_ramp_bumps_reach_the_samples_next_to_the_image_borders():
    """Only samples 0 and W are the borders: a bump may take samples 1 and W - 1."""
    grad = np.zeros(30)  # W = 29
    grad[1:8] = [5.0, 6.0, 8.0, 10.0, 8.0, 6.0, 5.0]
    grad[22:29] = [-5.0, -6.0, -8.0, -10.0, -8.0, -6.0, -5.0]
    first = last = np.array([4, 25])
    peak, wide, start, end, centroid = ramp_bumps(grad, first, last, max_width=40)
    np.testing.assert_array_equal(wide, [True, True])
    np.testing.assert_array_equal([start, end], [[1, 22], [7, 28]])
    np.testing.assert_allclose(centroid, [4.0, 25.0], atol=1e-12)


# --- Templates, bearing sigmas and the strip's shape.


def _step_strip(edge_px: float, left: float, right: float) -> np.ndarray:
    """Noise-free area-sampled step at ``edge_px``: pixel ``floor(edge_px)`` is the mix."""
    row = np.full(CAMERA.width_px, left)
    i = int(np.floor(edge_px))
    frac = edge_px - i
    row[i + 1 :] = right
    row[i] = left * frac + right * (1.0 - frac)
    return np.repeat(np.rint(row)[None, :], CAMERA.height_px, axis=0).astype(np.uint8)


@pytest.mark.parametrize("edge_px, first", [(120.7, 117), (200.8, 197), (60.3, 56)])
def test_a_sub_pixel_edges_template_starts_at_its_rounded_column_minus_half_the_width(edge_px, first) -> None:
    # FrontEndConfig.template_width_px: pixels round(u) - T // 2 .. + T - 1 (T = 9): for
    # u ~ 120.7 that is 117..125 (truncating u would give 116..124, a pixel off for
    # every edge whose fraction is >= 0.5).
    strip = _step_strip(edge_px, 60, 180)
    d = FrontEnd(CAMERA, FrontEndConfig()).process(strip)
    assert d.column_px.size == 1 and abs(d.column_px[0] - edge_px) < 0.1
    assert int(np.rint(d.column_px[0])) - 4 == first
    np.testing.assert_array_equal(d.templates[0], strip[:, first : first + 9].astype(np.float32))
    # The oracle's templates follow the same rule: appearance matching compares like with like.
    np.testing.assert_array_equal(d.templates, cut_templates(strip, d.column_px, 9))


def test_a_sub_pixel_edges_bearing_sigma_is_the_cameras_at_its_own_column() -> None:
    # The sigma is CameraModel.bearing_sigma at the detected column (FrontEnd.process),
    # which varies with the column: 0.4 px away from the nearest integer column, 100 px
    # off the centre, it differs by 8.4e-4 relative, far above the 1e-12 asked here (both
    # sides are the same float64 formula).
    cfg = FrontEndConfig(column_sigma_px=0.4)
    d = FrontEnd(CAMERA, cfg).process(render([60.4, 259.6], [50, 150, 50]))
    assert d.column_px == pytest.approx([60.4, 259.6], abs=0.1)
    np.testing.assert_allclose(d.sigma_rad, CAMERA.bearing_sigma(d.column_px, 0.4), rtol=1e-12)
    rounded = CAMERA.bearing_sigma(np.rint(d.column_px), 0.4)
    assert np.all(np.abs(d.sigma_rad / rounded - 1.0) > 1e-5)  # so the check above can tell them apart


@pytest.mark.parametrize("shape", [(16, 320), (33, 320)])
def test_a_strip_of_the_cameras_width_but_another_height_is_refused(shape) -> None:
    # validate_strip: the strip must be the camera's (height_px, width_px); one of the
    # right width and another height would otherwise give templates of another height
    # than every landmark's, which uiqi_pairs then refuses mid-episode.
    with pytest.raises(ValueError, match=r"shape \(32, 320\)"):
        FrontEnd(CAMERA).process(np.zeros(shape, np.uint8))


@pytest.mark.parametrize("field", ["min_contrast_gray", "column_sigma_px"])
def test_a_python_integer_beyond_int64_is_a_number_for_the_positive_fields(field) -> None:
    # np.isfinite(10**20) is numpy's TypeError ("ufunc 'isfinite' not supported"), not the
    # field's ValueError nor a value: 10**20 is a finite number > 0 like 1e20.
    assert getattr(FrontEndConfig(**{field: 10**20}), field) == 10**20
    with pytest.raises(ValueError, match=field):
        FrontEndConfig(**{field: -(10**20)})
    assert len(FrontEnd(CAMERA, FrontEndConfig(min_contrast_gray=10**20)).process(render([100.3], [60, 160]))) == 0


def test_a_longdouble_smoothing_sigma_gives_the_float_sigmas_detections() -> None:
    # The config takes any numpy float; OpenCV's getGaussianKernel refused a longdouble at
    # the first frame ("Argument 'sigma' can not be safely parsed to 'double'").
    strip = render([100.3, 200.6], [60, 160, 90])
    want = FrontEnd(CAMERA, FrontEndConfig(smoothing_sigma_px=1.5)).process(strip)
    got = FrontEnd(CAMERA, FrontEndConfig(smoothing_sigma_px=np.longdouble(1.5))).process(strip)
    np.testing.assert_array_equal(got.column_px, want.column_px)
