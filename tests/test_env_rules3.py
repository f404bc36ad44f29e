"""Rules of the ground truth other tests leave open (mutation review, round 3): the
contrast probes reach the renderer's far plane, which is a depth, at the image borders."""

from __future__ import annotations

import numpy as np
import pytest

from envs.camera import wrap_angle
from envs.textures import PANEL_EDGE, build_textures
from envs.visibility import VisibilityOracle
from envs.world import World
from scenarios.schema import parse_scenario


@pytest.mark.parametrize("texture_seed", [0, 1, 2])
def test_contrast_at_the_image_border_reads_walls_up_to_the_far_plane_depth(texture_seed: int) -> None:
    # A 10 m deep room seen from 9.5 m before its far wall: that wall is drawn (depth 9.5 m
    # <= max_range_m = 10) across the whole image, also at the borders, where it is 10.1-
    # 10.9 m away along the ray (bearings 20-29 degrees). Its panel edges there are visible
    # and their contrast is the panel step either side (>= min_contrast), read by probe
    # rays that reach max_range_m / cos(bearing); rays cut at max_range_m would see the
    # background on both sides, contrast 0. Texture seeds 0-2: 3-5 such edges.
    s = parse_scenario({
        "name": "Deep", "dt_s": 0.1, "max_episode_steps": 10,
        "walls": [[-1.0, -8.0, 10.0, -8.0], [10.0, -8.0, 10.0, 8.0], [10.0, 8.0, -1.0, 8.0], [-1.0, 8.0, -1.0, -8.0]],
        "robot": {"start_xy_m": [0.5, 0.0]}, "route": {"waypoints": [[2.0, 0.0]]},
        "texture": {"seed": texture_seed},
    }, "deep")  # fmt: skip
    assert s.camera_model.max_range_m == 10.0
    tex = build_textures(s)
    pose = np.array([0.5, 0.0, 0.0])
    vis = VisibilityOracle(s.camera_model, tex, s.walls_array, s.texture.background_gray).visible(World(s, pose).space, pose)
    rel = tex.landmark_positions - pose[:2]
    bearing = np.abs(wrap_angle(np.arctan2(rel[:, 1], rel[:, 0])))
    far_edges = np.flatnonzero((tex.landmark_kinds == PANEL_EDGE) & np.isclose(tex.landmark_positions[:, 0], 10.0)
                               & (bearing > np.deg2rad(20.0)) & (bearing < np.deg2rad(29.0)))  # fmt: skip
    assert far_edges.size >= 2  # panels are at most 1.4 m wide: some on either side
    row = {int(i): k for k, i in enumerate(vis.ids)}
    for i in far_edges:
        assert int(i) in row, i
        assert vis.ranges_m[row[int(i)]] > s.camera_model.max_range_m
        assert vis.contrast[row[int(i)]] >= s.texture.min_contrast, (texture_seed, i)
        assert vis.polarity[row[int(i)]] != 0
