"""Collectors, motion, initialisation and measurements: the edges the filter runs do not reach."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from envs.camera import CameraModel
from filter.collectors import Collector, HeadingSpread, PositionSpread, StepRecord, collectors_with
from filter.initialisation import RangeGuess
from filter.measurements import FOV_TOLERANCE_SIGMAS, Detections, check_in_field_of_view
from filter.motion import MAX_DT_S, MAX_ODOMETRY, OdometryNoise, check_odometry


def _record(pose: np.ndarray, weights: np.ndarray) -> StepRecord:
    return StepRecord(
        ess_ratio=1.0, unique_ancestor_ratio=1.0, landmark_diversity=np.zeros(0),
        pose=pose, weights=weights, resampled=False, weight_underflow=False,
    )  # fmt: skip


def _good_fields() -> dict[str, np.ndarray]:
    """Fresh arrays of two valid detections, each in its documented dtype."""
    return dict(bearing_rad=np.array([0.1, -0.2]), sigma_rad=np.array([0.01, 0.01]), column_px=np.array([150.0, 80.0]),
                contrast=np.array([10.0, 3.0]), polarity=np.array([1, -1], np.int8),
                templates=np.zeros((2, 4, 3), np.float32))  # fmt: skip


def _detections(**changes: object) -> Detections:
    """Two valid detections, with ``changes`` to their fields."""
    return Detections(**{**_good_fields(), **changes})


# ------------------------------------------------------------------ collectors
def test_a_collapsed_cloud_has_zero_position_and_heading_spread():
    # 20 copies of one pose, uniform weights: 20 * (1/20) rounds to 1 + 2e-16, and so does
    # the heading resultant; the circular std is still exactly 0 (not a math domain error).
    n = 20
    pose = np.tile([1.5, -2.0, 0.3], (n, 1))
    w = np.full(n, 1.0 / n)
    assert abs(w @ np.exp(1j * pose[:, 2])) > 1.0
    record = _record(pose, w)
    assert PositionSpread().fetch(record) == pytest.approx(0.0, abs=1e-12)
    assert HeadingSpread().fetch(record) == 0.0


def test_the_base_collector_has_no_figure_of_its_own():
    with pytest.raises(NotImplementedError):
        Collector().collect(_record(np.zeros((2, 3)), np.full(2, 0.5)))


def test_records_settings_and_detections_are_immutable():
    # Detections are validated once, in __post_init__: a field set afterwards would skip that.
    for obj, name in (
        (_record(np.zeros((2, 3)), np.full(2, 0.5)), "ess_ratio"),
        (OdometryNoise(0.1, 0.05, 0.2, 0.01), "speed_frac"),
        (RangeGuess(1.0, 0.5), "centre_m"),
        (_detections(), "frame_quality"),
    ):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(obj, name, 0.5)


# ---------------------------------------------------------------------- motion
def test_odometry_and_step_bounds_are_inclusive():
    # The largest magnitudes are accepted, one ulp beyond is refused; any step > 0 is
    # accepted, however short, and a step of 0 is not.
    assert check_odometry(np.array([MAX_ODOMETRY, -MAX_ODOMETRY]), MAX_DT_S) == (MAX_ODOMETRY, -MAX_ODOMETRY, MAX_DT_S)
    assert check_odometry(np.zeros(2), 1e-9)[2] == 1e-9
    above = float(np.nextafter(MAX_ODOMETRY, np.inf))
    for odometry in ([above, 0.0], [0.0, -above]):
        with pytest.raises(ValueError, match="exceeds"):
            check_odometry(np.array(odometry), 0.1)
    for dt in (float(np.nextafter(MAX_DT_S, np.inf)), 0.0):
        with pytest.raises(ValueError, match="dt_s must be finite, > 0"):
            check_odometry(np.zeros(2), dt)


def test_odometry_that_is_no_array_of_numbers_names_the_expected_shape():
    # A ragged list cannot even become an array: the same message as a wrong shape.
    for odometry in ([[0.5, 0.1], [0.2]], [0.5, None]):
        with pytest.raises(ValueError, match=r"odometry must be a \(2,\) array"):
            check_odometry(odometry, 0.1)


# ---------------------------------------------------------------- measurements
def test_the_field_of_view_takes_bearings_up_to_the_tolerance_and_refuses_beyond():
    # "Outside by more than FOV_TOLERANCE_SIGMAS of its sigma": exactly at the limit is in
    # view, on either side; 1e-5 rad past it (a tenth of sigma) is not.
    camera = CameraModel(hfov_rad=1.0)
    sigma = np.full(2, 1e-4)
    edge = 0.5 * camera.hfov_rad + FOV_TOLERANCE_SIGMAS * sigma[0]
    check_in_field_of_view(np.array([edge, -edge]), sigma, camera)
    for beyond in (edge + 1e-5, -edge - 1e-5):
        with pytest.raises(ValueError, match="detection 1 has bearing .* outside the camera's field of view"):
            check_in_field_of_view(np.array([0.0, beyond]), sigma, camera)


def test_only_the_bearings_outside_the_interval_are_wrapped_in_a_mixed_frame():
    d = _detections(
        bearing_rad=np.array([0.1, 4.0, -0.2, -np.pi]), sigma_rad=np.full(4, 0.01), column_px=np.zeros(4),
        contrast=np.ones(4), polarity=np.ones(4, np.int8), templates=np.zeros((4, 4, 3)),
    )  # fmt: skip
    np.testing.assert_allclose(d.bearing_rad, [0.1, 4.0 - 2 * np.pi, -0.2, np.pi], atol=1e-12)
    assert d.bearing_rad[0] == 0.1 and d.bearing_rad[2] == -0.2


def test_contrast_zero_is_accepted_and_frame_quality_just_above_one_is_not():
    # contrast ">= 0" and frame_quality "in [0, 1]", both inclusive at their bounds.
    assert _detections(contrast=np.array([0.0, 3.0])).contrast[0] == 0.0
    assert _detections(frame_quality=1.0).frame_quality == 1.0
    with pytest.raises(ValueError, match=r"frame_quality must be a number in \[0, 1\]"):
        _detections(frame_quality=float(np.nextafter(1.0, 2.0)))


def test_the_arrays_are_read_only_copies_so_what_was_checked_is_what_is_read():
    given = _good_fields()
    d = Detections(**given)
    before = {name: np.array(getattr(d, name)) for name in given}
    given["bearing_rad"][1] = np.nan  # the caller changes its arrays after the checks
    given["sigma_rad"][0] = 0.0
    given["templates"][:] = np.inf
    for name in given:
        np.testing.assert_array_equal(getattr(d, name), before[name], err_msg=name)
        with pytest.raises(ValueError, match="read-only"):
            getattr(d, name)[0] = 0


def test_booleans_are_no_bearings_polarities_odometry_or_time_steps():
    from filter.motion import check_odometry

    for name, value in (("bearing_rad", np.array([True, False])), ("polarity", np.array([True, True])),
                        ("templates", np.ones((2, 4, 3), dtype=bool))):
        with pytest.raises(ValueError, match=f"Detections.{name} must be"):
            _detections(**{name: value})
    with pytest.raises(ValueError, match="odometry must be a"):
        check_odometry(np.array([True, False]), 0.1)
    for dt in (True, np.bool_(True)):
        with pytest.raises(ValueError, match="dt_s must be a number"):
            check_odometry(np.array([0.1, 0.0]), dt)


@dataclasses.dataclass
class _LeastDiversity(Collector):
    """The least per-landmark diversity of a step (NaN with no landmark)."""

    name: str = "least_landmark_diversity"

    def fetch(self, record: StepRecord) -> float:
        d = record.landmark_diversity
        return float(d.min()) if d.size else float("nan")


@pytest.mark.parametrize("filter_name", ["modified", "fastslam2"])
def test_a_collector_of_your_own_is_a_diagnostic_and_a_logged_array(filter_name: str) -> None:
    """Both filters take collectors beside the default ones; the runner logs each as
    ``diag_<name>``, one value per update, and the default diagnostics are unchanged."""
    from filter.fastslam2 import FastSlam2, FastSlam2Config
    from filter.particle_filter import ParticleFilter
    from scenarios.runner import EpisodeSpec, filter_config, make_filter, run_episode

    def instrumented(spec, scenario, camera, rng):
        config = filter_config(spec.filter, spec.particles, spec.overrides, scenario)
        kind = FastSlam2 if isinstance(config, FastSlam2Config) else ParticleFilter
        return kind(config, camera, rng, collectors=[_LeastDiversity()])

    spec = EpisodeSpec(scenario="Corridor", filter=filter_name, particles=30, source="oracle", max_steps=15)
    record, log = run_episode(spec, filter_factory=instrumented)
    plain, plain_log = run_episode(spec, filter_factory=make_filter)
    least, mean = log["diag_least_landmark_diversity"], log["diag_landmark_diversity"]
    assert least.shape == mean.shape == (16,)
    seen = np.isfinite(mean)
    assert seen.sum() >= 10 and np.all(least[seen] <= mean[seen] + 1e-12) and np.all(np.isnan(least[~seen]))
    for key in plain_log.arrays:
        if key.startswith("diag_"):
            assert np.array_equal(log[key], plain_log[key], equal_nan=True), key


def test_collectors_of_your_own_are_checked() -> None:
    with pytest.raises(TypeError, match="must be a filter.collectors.Collector, got str"):
        collectors_with(["ess"])
    # Not a sequence at all: None was "'NoneType' object is not iterable", a string read
    # letter by letter.
    for bad in (None, "ess", 3):
        with pytest.raises(TypeError, match=r"collectors must be a sequence of filter.collectors.Collector, got"):
            collectors_with(bad)  # type: ignore[arg-type]
    # An iterator is read once: its collectors are marked as given, as a list's are.
    mine = _LeastDiversity()
    assert collectors_with(iter([mine]))[-1] is mine
    with pytest.raises(ValueError, match="is already another filter's"):
        collectors_with([mine])
    with pytest.raises(ValueError, match="collector name 'ess_ratio' is taken"):
        collectors_with([_LeastDiversity(name="ess_ratio")])
    with pytest.raises(ValueError, match="needs a non-empty name"):
        collectors_with([_LeastDiversity(name="")])
    with pytest.raises(ValueError, match="'least_landmark_diversity' is taken"):
        collectors_with([_LeastDiversity(), _LeastDiversity()])
    used = _LeastDiversity(values=[0.5])
    with pytest.raises(ValueError, match="already holds 1 values: give each filter a fresh one"):
        collectors_with([used])
    assert [c.name for c in collectors_with([_LeastDiversity()])][-1] == "least_landmark_diversity"


def test_a_collector_given_to_two_filters_before_either_ran_is_refused() -> None:
    # Both filters would append to one list: each step counted twice, the two mixed.
    shared = _LeastDiversity()
    collectors_with([shared])
    with pytest.raises(ValueError, match="is already another filter's: give each filter a fresh one"):
        collectors_with([shared])
    assert collectors_with([_LeastDiversity()])[-1].name == "least_landmark_diversity"  # a fresh one is fine


def test_a_collector_subclass_that_is_no_dataclass_keeps_its_class_attribute_name() -> None:
    # README: "subclasses of filter.collectors.Collector, each with a name and a fetch";
    # Collector's dataclass __init__ set every instance's name to "", so a plain subclass
    # with `name = "mine"` was refused as needing a non-empty name.
    class Mine(Collector):
        name = "mine"

        def fetch(self, record: StepRecord) -> float:
            return 1.0

    assert Mine().name == "mine" and collectors_with([Mine()])[-1].name == "mine"
    assert _LeastDiversity(name="other").name == "other"  # a name given still wins
