"""Measurement sources: oracle noise, templates at true columns, front-end labelling (never
by a landmark without an edge), the front-end source's gate check and its reset."""

from __future__ import annotations

import numpy as np
import pytest

from envs.camera import CameraModel
from scenarios.sources import SPURIOUS, FrontEndSource, OracleSource, cut_templates, label_by_nearest_column

CAMERA = CameraModel(width_px=64, height_px=4)


def _strip_with_step(column: int, low: int = 40, high: int = 200) -> np.ndarray:
    strip = np.full((CAMERA.height_px, CAMERA.width_px), low, dtype=np.uint8)
    strip[:, column:] = high
    return strip


def _info(ids, columns, contrast=None):
    columns = np.asarray(columns, dtype=np.float64)
    return {
        "visible_ids": np.asarray(ids, dtype=np.int64),
        "visible_bearings_rad": CAMERA.column_to_bearing(columns),
        "visible_columns_px": columns,
        "visible_contrast": np.full(len(ids), 160.0) if contrast is None else np.asarray(contrast),
    }


def test_oracle_noise_matches_sigma_and_keeps_true_ids() -> None:
    sigma = 0.01
    source = OracleSource(CAMERA, sigma, np.random.default_rng(3), template_width_px=5)
    strip = _strip_with_step(20)
    info = _info([7, 11], [20.0, 40.0])
    errors = []
    for _ in range(2000):
        out = source.measure(strip, info)
        assert out.true_ids.tolist() == [7, 11]
        errors.append(out.detections.bearing_rad - info["visible_bearings_rad"])
    errors = np.concatenate(errors)
    # 4000 draws: the sample std is within 5 % of sigma and the mean within 4 standard errors.
    assert abs(errors.std() / sigma - 1.0) < 0.05
    assert abs(errors.mean()) < 4 * sigma / np.sqrt(errors.size)
    assert np.all(out.detections.sigma_rad == sigma)


def test_correlated_oracle_noise_is_ar1_with_the_stated_std() -> None:
    sigma, rho = 0.01, 0.8
    source = OracleSource(CAMERA, sigma, np.random.default_rng(4), template_width_px=5, correlation=rho)
    strip = _strip_with_step(20)
    both, only_7 = _info([11, 7], [40.0, 20.0]), _info([7], [20.0])
    errors = []  # (frame, landmark 7's error, landmark 11's error or NaN)
    for frame in range(3000):
        # Landmark 11 leaves the view every 10th frame and starts afresh after.
        info = only_7 if frame % 10 == 9 else both
        out = source.measure(strip, info)
        e = dict(zip(out.true_ids.tolist(), (out.detections.bearing_rad - info["visible_bearings_rad"]).tolist()))
        errors.append((e[7], e.get(11, np.nan)))
    e7, e11 = np.array(errors).T
    # 3000 AR(1) draws with rho = 0.8 are worth ~330 independent ones: std within 15 %.
    assert abs(e7.std() / sigma - 1.0) < 0.15
    # The lag-1 and lag-2 correlations are rho and rho^2 (standard error ~0.02).
    assert np.corrcoef(e7[:-1], e7[1:])[0, 1] == pytest.approx(rho, abs=0.06)
    assert np.corrcoef(e7[:-2], e7[2:])[0, 1] == pytest.approx(rho**2, abs=0.08)
    # Across a gap (frame 8 to frame 10) landmark 11's noise is fresh: uncorrelated.
    before, after = e11[8::10][:-1], e11[10::10]
    assert abs(np.corrcoef(before, after)[0, 1]) < 0.2
    with pytest.raises(ValueError, match="correlation"):
        OracleSource(CAMERA, sigma, np.random.default_rng(0), correlation=1.0)


def test_uncorrelated_oracle_is_the_plain_oracle() -> None:
    strip, info = _strip_with_step(20), _info([3, 5], [20.0, 40.0])
    plain = OracleSource(CAMERA, 0.01, np.random.default_rng(9))
    zero = OracleSource(CAMERA, 0.01, np.random.default_rng(9), correlation=0.0)
    for _ in range(3):
        assert np.array_equal(plain.measure(strip, info).detections.bearing_rad,
                              zero.measure(strip, info).detections.bearing_rad)


def test_oracle_templates_are_cut_at_true_columns_with_polarity() -> None:
    source = OracleSource(CAMERA, 1e-6, np.random.default_rng(0), template_width_px=4)
    strip = _strip_with_step(20)
    falling = 255 - strip
    out = source.measure(strip, _info([1], [20.0]))
    t = out.detections.templates
    assert t.shape == (1, CAMERA.height_px, 4) and t.dtype == np.float32
    assert t[0, 0].tolist() == [40.0, 40.0, 200.0, 200.0]
    assert out.detections.polarity.tolist() == [1]
    assert source.measure(falling, _info([1], [20.0])).detections.polarity.tolist() == [-1]
    # First frame has quality 1; a changed frame has less.
    source.reset()
    assert source.measure(strip, _info([1], [20.0])).detections.frame_quality == 1.0
    assert source.measure(_strip_with_step(40), _info([1], [40.0])).detections.frame_quality < 1.0


def test_templates_at_the_border_repeat_the_edge_column() -> None:
    strip = np.tile(np.arange(CAMERA.width_px, dtype=np.uint8), (CAMERA.height_px, 1))
    t = cut_templates(strip, np.array([0.2, 63.6]), 4)
    assert t[0, 0].tolist() == [0.0, 0.0, 0.0, 1.0]
    assert t[1, 0].tolist() == [62.0, 63.0, 63.0, 63.0]


def test_oracle_with_nothing_visible_gives_an_empty_frame() -> None:
    source = OracleSource(CAMERA, 0.01, np.random.default_rng(0), template_width_px=5)
    out = source.measure(_strip_with_step(20), _info([], []))
    assert len(out.detections) == 0 and out.true_ids.shape == (0,)
    assert out.detections.templates.shape == (0, CAMERA.height_px, 5)


def test_label_by_nearest_column_gates_spurious_edges() -> None:
    labels = label_by_nearest_column(
        np.array([10.4, 30.0, 49.0, 12.0]), np.array([5, 6]), np.array([10.0, 50.0]), gate_px=2.0
    )
    assert labels.tolist() == [5, SPURIOUS, 6, 5]


def test_a_front_end_edge_is_labelled_only_with_a_landmark_of_its_polarity() -> None:
    # An edge of the opposite sign beside a landmark (the far plane cutting a wall off
    # next to it, on the Corridor 1.3% of the labels) is not that landmark.
    from scenarios.sources import FrontEndSource

    source = FrontEndSource(CAMERA, gate_px=3.0)
    strip = _strip_with_step(30)  # dark to bright: polarity +1
    info = {**_info([7, 8], [31.0, 32.5]), "visible_polarity": np.array([-1, 1], dtype=np.int8)}
    out = source.measure(strip, info)
    assert out.detections.polarity.tolist() == [1]
    assert out.true_ids.tolist() == [8]
    alone = {**_info([7], [31.0]), "visible_polarity": np.array([-1], dtype=np.int8)}
    assert source.measure(strip, alone).true_ids.tolist() == [SPURIOUS]
    # A landmark seen without an edge (polarity 0, contrast 0) is no label either.
    flat = {**_info([9], [30.0], contrast=[0.0]), "visible_polarity": np.array([0], dtype=np.int8)}
    assert source.measure(strip, flat).true_ids.tolist() == [SPURIOUS]
    with pytest.raises(ValueError, match="visible_polarity"):
        source.measure(strip, _info([7], [31.0]))


def test_label_by_nearest_column_with_polarities() -> None:
    labels = label_by_nearest_column(
        np.array([10.4, 10.4, 49.0]), np.array([5, 6, 7]), np.array([10.0, 11.0, 50.0]), gate_px=2.0,
        detected_polarity=np.array([1, -1, 1]), true_polarity=np.array([1, -1, 0]),
    )
    assert labels.tolist() == [5, 6, SPURIOUS]
    with pytest.raises(ValueError, match="both"):
        label_by_nearest_column(np.array([1.0]), np.array([1]), np.array([1.0]), 2.0, detected_polarity=np.array([1]))


@pytest.mark.parametrize("field, value", [
    ("bearing_sigma_rad", True), ("bearing_sigma_rad", "0.01"), ("bearing_sigma_rad", None),
    ("bearing_sigma_rad", np.array([0.01])), ("bearing_sigma_rad", 0.01 + 0j), ("bearing_sigma_rad", np.array(True)),
    ("correlation", True), ("correlation", "0.5"), ("correlation", None),
])
def test_a_sigma_or_correlation_that_is_no_number_is_a_value_error_naming_it(field: str, value: object) -> None:
    """``bearing_sigma_rad`` (rad) and ``correlation`` must be real numbers: ``True`` had
    been a 1 rad sigma, a string, ``None`` or a 1-element array a bare TypeError."""
    args = {"bearing_sigma_rad": 0.01, "correlation": 0.0, field: value}
    with pytest.raises(ValueError, match=rf"^{field} must "):
        OracleSource(CAMERA, args["bearing_sigma_rad"], np.random.default_rng(0), correlation=args["correlation"])
    # A numpy scalar or 0-d array is a number, as before.
    assert OracleSource(CAMERA, np.array(0.01), np.random.default_rng(0), correlation=np.float32(0.5)).bearing_sigma_rad == 0.01


def test_bad_arguments_are_named() -> None:
    for sigma in (0.0, 7.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match=r"bearing_sigma_rad must lie in \[1e-12, 6.28319\]"):
            OracleSource(CAMERA, sigma, np.random.default_rng(0))
    with pytest.raises(TypeError, match="Generator"):
        OracleSource(CAMERA, 0.01, 1)  # type: ignore[arg-type]
    source = OracleSource(CAMERA, 0.01, np.random.default_rng(0))
    with pytest.raises(ValueError, match="strip must be uint8"):
        source.measure(np.zeros((4, 64), dtype=np.float32), _info([], []))
    with pytest.raises(ValueError, match="visible_contrast"):
        info = _info([1], [20.0])
        del info["visible_contrast"]
        source.measure(_strip_with_step(20), info)


def test_correlated_noise_follows_the_ar1_recursion_exactly_and_reset_starts_afresh() -> None:
    sigma, rho = 0.01, 0.6
    c = np.sqrt(1.0 - rho**2)
    strip = _strip_with_step(20)
    both, only_7 = _info([11, 7], [40.0, 20.0]), _info([7], [20.0])
    draws = np.random.default_rng(5)  # the same stream as the source's: its only randomness
    source = OracleSource(CAMERA, sigma, np.random.default_rng(5), template_width_px=5, correlation=rho)

    def errors(info):
        out = source.measure(strip, info)
        return dict(zip(out.true_ids.tolist(), (out.detections.bearing_rad - info["visible_bearings_rad"]).tolist()))

    e1, s1 = errors(both), draws.normal(0.0, sigma, 2)  # first frame: the white draws, in detection order
    assert e1 == pytest.approx({11: s1[0], 7: s1[1]}, abs=1e-12)
    e2, s2 = errors(both), draws.normal(0.0, sigma, 2)
    assert e2 == pytest.approx({11: rho * e1[11] + c * s2[0], 7: rho * e1[7] + c * s2[1]}, abs=1e-12)
    e3, s3 = errors(only_7), draws.normal(0.0, sigma, 1)
    assert e3 == pytest.approx({7: rho * e2[7] + c * s3[0]}, abs=1e-12)
    # 11 was out of view in the frame before: afresh; 7 carries on.
    e4, s4 = errors(both), draws.normal(0.0, sigma, 2)
    assert e4 == pytest.approx({11: s4[0], 7: rho * e3[7] + c * s4[1]}, abs=1e-12)
    source.reset()  # a new episode forgets the noise
    e5, s5 = errors(both), draws.normal(0.0, sigma, 2)
    assert e5 == pytest.approx({11: s5[0], 7: s5[1]}, abs=1e-12)


def test_oracle_detections_agree_with_their_noisy_bearing() -> None:
    # A huge sigma pushes bearings past +-pi: they come back wrapped, and each column is
    # the one its noisy bearing projects to; negative contrast reads as none.
    source = OracleSource(CAMERA, 3.0, np.random.default_rng(2), template_width_px=5)
    info = _info([1, 2, 3], [10.0, 32.0, 50.0], contrast=[-5.0, 0.0, 80.0])
    bearings = np.concatenate([source.measure(_strip_with_step(20), info).detections.bearing_rad for _ in range(20)])
    assert np.all((bearings >= -np.pi) & (bearings <= np.pi)) and np.max(np.abs(bearings)) > 2.0
    quiet = OracleSource(CAMERA, 0.01, np.random.default_rng(2), template_width_px=5)
    d = quiet.measure(_strip_with_step(20), info).detections
    np.testing.assert_allclose(d.column_px, CAMERA.bearing_to_column(d.bearing_rad))
    assert np.abs(d.column_px - [10.0, 32.0, 50.0]).max() > 1e-3  # not the true columns
    assert d.contrast.tolist() == [0.0, 0.0, 80.0]


def test_polarity_of_flat_odd_width_and_single_column_patches() -> None:
    # Odd width 5: left = columns 0-1, right = columns 3-4; the centre column is neither.
    strip = np.full((CAMERA.height_px, CAMERA.width_px), 100, dtype=np.uint8)
    strip[:, 30] = 0  # a dark line at the centre
    strip[:, 31:] = 110  # slightly brighter on the right
    source = OracleSource(CAMERA, 1e-6, np.random.default_rng(0), template_width_px=5)
    out = source.measure(strip, _info([1], [30.0]))
    assert out.detections.templates[0, 0].tolist() == [100.0, 100.0, 0.0, 110.0, 110.0]
    assert out.detections.polarity.tolist() == [1]
    flat = np.full((CAMERA.height_px, CAMERA.width_px), 90, dtype=np.uint8)
    assert source.measure(flat, _info([1], [30.0])).detections.polarity.tolist() == [1]  # a tie reads +1
    narrow = OracleSource(CAMERA, 1e-6, np.random.default_rng(0), template_width_px=1)
    assert narrow.measure(255 - _strip_with_step(20), _info([1], [20.0])).detections.polarity.tolist() == [1]


@pytest.mark.parametrize("gate", [0.0, -1.0, float("nan"), float("inf")])
def test_the_front_end_source_refuses_a_gate_that_is_not_finite_and_positive(gate: float) -> None:
    # gate_px <= 0 would label every detection spurious without a word.
    with pytest.raises(ValueError, match="gate_px must be finite and > 0"):
        FrontEndSource(CameraModel(), gate_px=gate)


def test_a_landmark_without_an_edge_labels_no_detection_even_one_without_an_edge() -> None:
    # label_by_nearest_column: polarities are +1 / -1 or 0 (no edge), and "a landmark
    # without an edge is never a label". The pipeline's detections always have an edge
    # (+1 or -1), but the function is public: a 0 beside a 0 must not match either.
    labels = label_by_nearest_column(
        np.array([10.0, 30.0, 30.5]), np.array([4, 5]), np.array([10.2, 30.2]), gate_px=2.0,
        detected_polarity=np.array([0, 1, 0]), true_polarity=np.array([0, 1]),
    )
    assert labels.tolist() == [SPURIOUS, 5, SPURIOUS]


def test_a_front_end_source_reset_forgets_the_previous_frame() -> None:
    # FrontEndSource.reset: "forget the previous frame (call at the start of every
    # episode)". The first frame after it scores frame_quality 1, as the front-end's own
    # first frame does, however unlike the last frame of the episode before it was.
    # Without the reset the last two step strips below (edges 10 px apart) score 0.71.
    source = FrontEndSource(CAMERA)
    info = {**_info([3], [20.0]), "visible_polarity": np.array([1], dtype=np.int8)}
    assert source.measure(_strip_with_step(20), info).detections.frame_quality == 1.0
    assert source.measure(_strip_with_step(30), info).detections.frame_quality < 0.9
    source.reset()
    assert source.measure(_strip_with_step(40), info).detections.frame_quality == 1.0


@pytest.mark.parametrize("make", [
    lambda: OracleSource(CAMERA, 0.01, np.random.default_rng(0), template_width_px=5),
    lambda: FrontEndSource(CAMERA),
])
def test_frame_quality_compares_with_the_previous_frame_even_when_the_caller_reuses_its_buffer(make) -> None:
    # A camera driver may hand over one buffer refilled every frame. The oracle kept a
    # reference to it, so the "previous" frame was the current one: Q = 1.0 (0.9999...)
    # against 0.71 for these two strips, whatever the image did.
    info = {**_info([3], [20.0]), "visible_polarity": np.array([1], dtype=np.int8)}
    source = make()
    buffer = _strip_with_step(20)
    source.measure(buffer, info)
    buffer[:] = _strip_with_step(30)
    reused = source.measure(buffer, info).detections.frame_quality
    fresh = make()
    fresh.measure(_strip_with_step(20), info)
    assert reused == fresh.measure(_strip_with_step(30), info).detections.frame_quality < 0.9


def test_padded_env_info_is_read_up_to_its_visible_count() -> None:
    # pad_visible=True (the env's vector layout) pads every visible_* array to the world's
    # landmark count: ids -1, bearings and columns NaN, polarity 0, and visible_count says
    # how many are real. The oracle made detections of the padding ("Detections.bearing_rad
    # contains NaN or inf"); both sources read the real entries alone, as unpadded.
    plain = {**_info([3, 5], [20.0, 40.0]), "visible_polarity": np.array([1, 1], dtype=np.int8)}
    pad = {key: np.concatenate([value, np.full(3, -1 if key == "visible_ids" else np.nan)]).astype(value.dtype)
           for key, value in plain.items() if key != "visible_polarity"}
    padded = {**pad, "visible_polarity": np.array([1, 1, 0, 0, 0], dtype=np.int8), "visible_count": 2}
    strip = _strip_with_step(20)
    for make in (lambda: OracleSource(CAMERA, 0.01, np.random.default_rng(0), template_width_px=5), lambda: FrontEndSource(CAMERA)):
        a, b = make().measure(strip, plain), make().measure(strip, padded)
        assert a.true_ids.tolist() == b.true_ids.tolist() and len(a.detections) > 0
        np.testing.assert_array_equal(a.detections.bearing_rad, b.detections.bearing_rad)
        np.testing.assert_array_equal(a.detections.templates, b.detections.templates)
    for count in (6, -1, 1.0, True, np.array([2, 2])):
        with pytest.raises(ValueError, match="visible_count must be an integer in"):
            OracleSource(CAMERA, 0.01, np.random.default_rng(0)).measure(strip, {**padded, "visible_count": count})
    assert len(FrontEndSource(CAMERA).measure(strip, {**padded, "visible_count": np.int64(0)}).detections) == 1


@pytest.mark.parametrize("width", [float("inf"), float("nan"), None, "9", True, 2.5, 0, np.array([9])])
def test_an_oracle_template_width_that_is_no_integer_is_a_value_error_naming_it(width: object) -> None:
    # inf, NaN and None had escaped as int()'s OverflowError, ValueError and TypeError, and
    # True had been a width of 1.
    with pytest.raises(ValueError, match="template_width_px must be an integer >= 1"):
        OracleSource(CAMERA, 0.01, np.random.default_rng(0), template_width_px=width)  # type: ignore[arg-type]
    assert OracleSource(CAMERA, 0.01, np.random.default_rng(0), template_width_px=np.int64(7)).template_width_px == 7
    assert OracleSource(CAMERA, 0.01, np.random.default_rng(0), template_width_px=9.0).template_width_px == 9


def test_an_oracle_without_a_camera_model_is_a_type_error_at_construction() -> None:
    # It had been built, to fail at the first measure() with an AttributeError on None.
    with pytest.raises(TypeError, match="camera must be an envs.camera.CameraModel, got NoneType"):
        OracleSource(None, 0.01, np.random.default_rng(0))  # type: ignore[arg-type]


@pytest.mark.parametrize("gate", [None, "3", True, [3.0], 3.0 + 0j])
def test_a_front_end_gate_that_is_no_number_is_a_value_error_naming_it(gate: object) -> None:
    # None, a string or a list had raised numpy's "ufunc 'isfinite' not supported", True
    # had been a gate of 1 px.
    with pytest.raises(ValueError, match="gate_px must be finite and > 0"):
        FrontEndSource(CameraModel(), gate_px=gate)  # type: ignore[arg-type]
    assert FrontEndSource(CameraModel(), gate_px=np.float32(2.0)).gate_px == 2.0


def test_a_nan_true_column_is_near_nothing_and_hides_no_other() -> None:
    # argmin takes a NaN distance for the smallest: the detection at the exact column of
    # landmark 7 had been labelled spurious beside a NaN column (padding, a landmark
    # without an image).
    assert label_by_nearest_column([10.0, np.nan], [5, 7], [np.nan, 10.0], 3.0).tolist() == [7, SPURIOUS]


@pytest.mark.parametrize("gate", [float("nan"), 0.0, -1.0, None, True])
def test_label_by_nearest_column_refuses_a_gate_that_is_no_positive_number(gate: object) -> None:
    # NaN had labelled every detection spurious without a word.
    with pytest.raises(ValueError, match="gate_px must be a number > 0"):
        label_by_nearest_column([10.0], [7], [10.0], gate)  # type: ignore[arg-type]
    assert label_by_nearest_column([10.0], [7], [10.0], np.float64(0.5)).tolist() == [7]


def test_cut_templates_refuses_non_finite_columns_and_takes_an_integral_float_width() -> None:
    strip = _strip_with_step(20)
    # A NaN column had become int64's minimum, its patch silently the border column's.
    for column in (np.nan, np.inf):
        with pytest.raises(ValueError, match="template columns must be finite"):
            cut_templates(strip, [20.0, column], 5)
    # A float width had made float indices: numpy's IndexError.
    np.testing.assert_array_equal(cut_templates(strip, [20.0], 5.0), cut_templates(strip, [20.0], 5))
    for width in (0, 2.5, float("nan"), True):
        with pytest.raises(ValueError, match="template width_px must be an integer >= 1"):
            cut_templates(strip, [20.0], width)  # type: ignore[arg-type]


def test_an_info_that_is_no_mapping_or_holds_no_numbers_is_a_value_error_naming_it() -> None:
    # None had raised "'NoneType' object is not subscriptable"; ids of strings int()'s
    # "invalid literal for int() with base 10: 'a'", naming neither the key nor the info.
    strip = _strip_with_step(20)
    for source in (OracleSource(CAMERA, 0.01, np.random.default_rng(0)), FrontEndSource(CAMERA)):
        with pytest.raises(ValueError, match="env info must be a mapping"):
            source.measure(strip, None)  # type: ignore[arg-type]
        for ids in (["a"], None, {"a": 1}):  # int()'s ValueError; numpy's TypeError for the others
            with pytest.raises(ValueError, match="env info 'visible_ids' must be an array of int64"):
                source.measure(strip, {**_info([1], [20.0]), "visible_ids": ids, "visible_polarity": [1]})


def test_python_integers_beyond_int64_are_numbers_for_the_gate_and_the_template_width() -> None:
    # np.isfinite(10**20) is numpy's TypeError: math.isfinite reads them.
    assert FrontEndSource(CameraModel(), gate_px=10**20).gate_px == 1e20
    with pytest.raises(ValueError, match="gate_px must be finite and > 0"):
        FrontEndSource(CameraModel(), gate_px=-(10**20))
    with pytest.raises(ValueError, match="template_width_px must be an integer >= 1"):
        OracleSource(CAMERA, 0.01, np.random.default_rng(0), template_width_px=-(10**20))
    with pytest.raises(ValueError, match="template width_px must be an integer >= 1"):
        cut_templates(_strip_with_step(20), [20.0], -(10**20))
