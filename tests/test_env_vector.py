"""Vectorised envs: async sub-processes each build their own world and GL context."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import envs  # noqa: F401  (registers the ids)


def test_make_vec_async_steps_and_resets() -> None:
    vec = gym.make_vec("BearingSlam/Office-v0", num_envs=4, vectorization_mode="async")
    try:
        obs, info = vec.reset(seed=[0, 1, 2, 3])
        assert obs["strip"].shape == (4, 32, 320) and obs["strip"].dtype == np.uint8
        assert obs["odometry"].shape == (4, 2)
        actions = np.tile(np.array([[0.5, 0.3]], dtype=np.float32), (4, 1))
        for _ in range(5):
            obs, reward, terminated, truncated, info = vec.step(actions)
        assert obs["strip"].shape == (4, 32, 320) and reward.shape == (4,)
        assert np.allclose(info["pose"][:, :2], info["pose"][0, :2])  # same actions, same world
        assert not np.array_equal(obs["strip"][0], obs["strip"][1])  # different noise seeds
        again, _ = vec.reset(seed=[0, 1, 2, 3])
        first, _ = vec.reset(seed=[0, 1, 2, 3])
        assert np.array_equal(again["strip"], first["strip"])
    finally:
        vec.close()
