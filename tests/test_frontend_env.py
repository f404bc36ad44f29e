"""The front-end on real env strips: columns and bearing signs agree with the env's truth."""

import gymnasium as gym
import numpy as np
import pytest

import envs  # noqa: F401  (registers the ids)
from filter.vision import FrontEnd
from scenarios.route import RouteController


@pytest.fixture(scope="module")
def frames():
    """A few route frames of Office without blur or noise: (strip, info) pairs."""
    env = gym.make("BearingSlam/Office-v0", motion_blur=False, sensor_noise=False)
    controller = RouteController(env.unwrapped.scenario)
    obs, info = env.reset(seed=0)
    out = [(obs["strip"], info)]
    for _ in range(30):
        obs, _, _, _, info = env.step(controller.action(info["pose"]))
        out.append((obs["strip"], info))
    camera = env.unwrapped.camera
    env.close()
    return camera, out


def test_detections_match_true_columns_and_bearing_signs(frames):
    camera, pairs = frames
    fe = FrontEnd(camera)
    errors, left, right = [], 0, 0
    for strip, info in pairs:
        d = fe.process(strip)
        cols = info["visible_columns_px"]
        others = np.abs(cols[:, None] - cols[None, :]) + np.diag(np.full(cols.size, np.inf))
        alone = others.min(axis=1, initial=np.inf) >= 3.0  # closer landmarks merge at this resolution
        strong = (info["visible_contrast"] >= fe.config.min_contrast_gray) & (cols > 2) & (cols < camera.width_px - 2)
        strong &= alone
        for c, b in zip(cols[strong], info["visible_bearings_rad"][strong]):
            j = int(np.argmin(np.abs(d.column_px - c)))
            assert abs(d.column_px[j] - c) < 1.0, (c, d.column_px)
            errors.append(d.column_px[j] - c)
            # Same sign convention as the env: left of centre (small column) is positive.
            assert np.sign(d.bearing_rad[j]) == np.sign(b)
            left += b > 0
            right += b < 0
    assert left > 10 and right > 10
    assert np.sqrt(np.mean(np.square(errors))) < 0.3


def test_frame_quality_on_env_strips_is_one_at_first_then_high_while_driving(frames):
    camera, pairs = frames
    fe = FrontEnd(camera)
    q = np.array([fe.process(strip).frame_quality for strip, _ in pairs])
    assert q[0] == 1.0
    # Driving straight at 0.5 m/s: consecutive frames stay similar. (A far wall popping in
    # at the renderer's far plane drops one frame to ~0.4, hence the median.)
    assert np.median(q[1:]) > 0.9 and np.all((q >= 0.0) & (q <= 1.0))


def test_frame_quality_falls_with_turn_rate_on_env_strips():
    env = gym.make("BearingSlam/Loop-v0")
    fe = FrontEnd(env.unwrapped.camera)
    means = []
    for omega in (0.0, 0.2, 1.5):
        obs, _ = env.reset(seed=1)
        fe.reset()
        fe.process(obs["strip"])
        qs = [fe.process(env.step(np.array([0.0, omega], np.float32))[0]["strip"]).frame_quality for _ in range(8)]
        means.append(np.mean(qs))
    env.close()
    assert means[0] > means[1] > means[2], means
