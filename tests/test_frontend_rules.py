"""Front-end rules other tests leave open (mutation review, round 2): the template of a
sub-pixel edge is cut at the *rounded* column, the same rule as the oracle's, and
frame_quality refuses anything but two (H, W) strips."""

from __future__ import annotations

import numpy as np
import pytest

from envs.camera import CameraModel
from filter.vision import FrontEnd, FrontEndConfig
from filter.vision.quality import frame_quality
from scenarios.sources import cut_templates

CAMERA = CameraModel()  # 320 x 32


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


@pytest.mark.parametrize("shape", [(320,), (2, 32, 320)])
def test_frame_quality_refuses_anything_but_two_dimensional_strips(shape) -> None:
    a = np.zeros(shape, dtype=np.uint8)
    with pytest.raises(ValueError, match=r"frame_quality expects two equal \(H, W\) strips"):
        frame_quality(a, a)
