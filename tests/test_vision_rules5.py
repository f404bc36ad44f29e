"""Vision and measurement-source rules other tests leave open (mutation review, round 5):
a sub-pixel edge's bearing sigma is the camera's at the edge's own column, not a rounded
one; a strip of the camera's width but another height is refused; a landmark without an
edge labels no detection; and a front-end source's reset forgets the previous frame.
Synthetic strips only."""

from __future__ import annotations

import numpy as np
import pytest

from envs.camera import CameraModel
from filter.vision import FrontEnd, FrontEndConfig
from scenarios.sources import SPURIOUS, FrontEndSource, label_by_nearest_column
from tests.test_frontend import render
from tests.test_sources import CAMERA as SMALL_CAMERA, _info, _strip_with_step

CAMERA = CameraModel()  # 320 x 32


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
    source = FrontEndSource(SMALL_CAMERA)
    info = {**_info([3], [20.0]), "visible_polarity": np.array([1], dtype=np.int8)}
    assert source.measure(_strip_with_step(20), info).detections.frame_quality == 1.0
    assert source.measure(_strip_with_step(30), info).detections.frame_quality < 0.9
    source.reset()
    assert source.measure(_strip_with_step(40), info).detections.frame_quality == 1.0
