"""Vectorised envs: async sub-processes each build their own world and GL context;
``pad_visible=True`` gives every sub-env's ``visible_*`` arrays one shape, and
``gym.make_vec``'s default mode (the ids' vector entry point) sets it."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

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


#: Two sub-envs driven apart: env 0 drives straight, env 1 turns, so they see different
#: numbers of landmarks (K differs) after a few steps.
_APART = np.array([[0.5, 0.0], [0.5, 1.2]], dtype=np.float32)
_VISIBLE_KEYS = ("visible_ids", "visible_bearings_rad", "visible_columns_px", "visible_ranges_m",
                 "visible_contrast", "visible_polarity")


def _single_env_infos(seed: int, action: np.ndarray, steps: int) -> list[dict]:
    """What one plain env (default info) reports at reset and after each of ``steps``."""
    env = envs.BearingSlamEnv("Office")
    try:
        _, info = env.reset(seed=seed)
        infos = [info]
        for _ in range(steps):
            infos.append(env.step(action)[4])
        return infos
    finally:
        env.close()


@pytest.mark.parametrize("mode", ["sync", "async", None])
def test_make_vec_with_pad_visible_reports_each_sub_env_exactly(mode: str | None) -> None:
    steps, seeds = 6, [0, 1]
    expected = [_single_env_infos(seed, _APART[i], steps) for i, seed in enumerate(seeds)]
    n_landmarks = envs.BearingSlamEnv("Office").landmark_ids.size
    # No mode: the id's vector entry point, which pads without being asked.
    padding = {} if mode is None else {"vectorization_mode": mode, "pad_visible": True}
    vec = gym.make_vec("BearingSlam/Office-v0", num_envs=2, **padding)
    try:
        _, info = vec.reset(seed=seeds)
        infos = [info]
        for _ in range(steps):
            infos.append(vec.step(_APART)[4])
    finally:
        vec.close()
    counts_differ = False
    for t, info in enumerate(infos):
        counts_differ |= info["visible_count"][0] != info["visible_count"][1]
        for i in range(2):
            k = int(info["visible_count"][i])
            assert k == expected[i][t]["visible_ids"].size
            for key in _VISIBLE_KEYS:
                assert info[key].shape == (2, n_landmarks)
                np.testing.assert_array_equal(info[key][i, :k], expected[i][t][key])
            assert np.all(info["visible_ids"][i, k:] == -1) and np.all(info["visible_polarity"][i, k:] == 0)
            for key in ("visible_bearings_rad", "visible_columns_px", "visible_ranges_m", "visible_contrast"):
                assert np.all(np.isnan(info[key][i, k:]))
    assert counts_differ, "the two sub-envs should see different numbers of landmarks"


def test_pad_visible_through_gym_make_and_default_unpadded() -> None:
    padded = gym.make("BearingSlam/Office-v0", pad_visible=True)
    plain = gym.make("BearingSlam/Office-v0")
    try:
        _, a = padded.reset(seed=0)
        _, b = plain.reset(seed=0)
        n_landmarks = padded.unwrapped.landmark_ids.size
        assert a["visible_ids"].shape == (n_landmarks,) and a["visible_ids"].dtype == np.int64
        assert a["visible_polarity"].dtype == np.int8 and a["visible_contrast"].dtype == np.float64
        assert a["visible_count"] == b["visible_ids"].size
        assert "visible_count" not in b  # the default info is unchanged
        assert set(a) - set(b) == {"visible_count"}
    finally:
        padded.close()
        plain.close()
    with pytest.raises(TypeError, match="pad_visible must be a bool"):
        envs.BearingSlamEnv("Office", pad_visible="yes")


def test_default_make_vec_keeps_the_time_limit_and_takes_custom_scenarios() -> None:
    vec = gym.make_vec("BearingSlam/Office-v0", num_envs=2)
    try:
        limit = envs.BearingSlamEnv("Office").scenario.max_episode_steps
        assert [env.spec.max_episode_steps for env in vec.envs] == [limit, limit]
        assert isinstance(vec.envs[0], gym.wrappers.TimeLimit)
    finally:
        vec.close()
    custom = gym.make_vec("BearingSlam/Custom-v0", num_envs=2, scenario="Loop", pad_visible=False)
    try:
        _, info = custom.reset(seed=0)
        assert [env.unwrapped.scenario.name for env in custom.envs] == ["Loop", "Loop"]
        assert "visible_count" not in info  # pad_visible=False is the caller's to choose
    finally:
        custom.close()


@pytest.mark.parametrize("num_envs", [0, -2, 2.0, True])
def test_default_make_vec_refuses_a_bad_num_envs(num_envs: object) -> None:
    with pytest.raises(ValueError, match="num_envs must be a positive integer"):
        gym.make_vec("BearingSlam/Office-v0", num_envs=num_envs)


def test_the_vector_entry_point_keeps_specs_serialisable_and_takes_numpy_counts() -> None:
    # A callable entry point made EnvSpec.to_json fail for every id, gym.make's too.
    for env_id in (*envs.registered_ids(), "BearingSlam/Custom-v0"):
        assert json.loads(gym.spec(env_id).to_json())["vector_entry_point"] == "envs.registration:make_vector"
    vec = gym.make_vec("BearingSlam/Office-v0", num_envs=np.int64(2))
    try:
        assert vec.num_envs == 2
    finally:
        vec.close()


def test_wrappers_need_an_explicit_mode_and_then_padding_by_hand() -> None:
    # Gymnasium refuses wrappers= on the vector entry point; sync/async take them, and
    # pad only when told.
    wrapper = [gym.wrappers.RecordEpisodeStatistics]
    with pytest.raises(gym.error.Error, match="vector_entry_point.* wrappers"):
        gym.make_vec("BearingSlam/Office-v0", num_envs=2, wrappers=wrapper)
    vec = gym.make_vec("BearingSlam/Office-v0", num_envs=2, vectorization_mode="sync", wrappers=wrapper,
                       pad_visible=True)
    try:
        _, info = vec.reset(seed=[0, 1])
        assert isinstance(vec.envs[0], gym.wrappers.RecordEpisodeStatistics) and "visible_count" in info
    finally:
        vec.close()
