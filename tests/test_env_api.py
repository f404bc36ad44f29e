"""BearingSlamEnv's Gymnasium contract: registration, check_env, determinism, bad input, pickling."""

from __future__ import annotations

import copy
import math
import pickle
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import envs
from envs import BearingSlamEnv, registered_ids
from envs.camera import wrap_angle
from scenarios.route import RouteController
from scenarios.schema import BUILTIN_DIR, ScenarioError, builtin_scenario, parse_scenario
from scenarios.wall_geometry import WALL_RADIUS_M

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.mark.parametrize("env_id", registered_ids())
def test_check_env_with_render(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array")
    try:
        check_env(env.unwrapped, skip_render_check=False)
        env.reset(seed=0)
        frame = env.render()
        assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[1:] == (480, 3)
    finally:
        env.close()


def test_registration_is_idempotent_and_complete() -> None:
    before = set(gym.registry)
    envs.register_envs()
    assert set(gym.registry) == before
    names = ("Corridor", "Office", "Loop", "Hall", "SymmetricRoom")
    assert registered_ids() == tuple(f"BearingSlam/{n}-v0" for n in names)
    assert gym.spec("BearingSlam/Office-v0").max_episode_steps == builtin_scenario("Office").max_episode_steps
    assert "BearingSlam/Custom-v0" in gym.registry


@pytest.mark.parametrize("env_id", ["BearingSlam/Office-v0", "BearingSlam/Custom-v0"])
def test_a_refused_reset_leaves_the_made_env_usable(env_id: str) -> None:
    kwargs = {"scenario": "Loop"} if env_id.endswith("Custom-v0") else {}
    env = gym.make(env_id, **kwargs)
    try:
        with pytest.raises(ValueError, match="start_pose"):
            env.reset(seed=0, options={"start_pose": [100.0, 100.0, 0.0]})
        with pytest.raises(RuntimeError, match=r"reset\(\) before step"):
            env.step(np.zeros(2))
        env.reset(seed=0)
        obs, _, terminated, truncated, _ = env.step(np.array([0.1, 0.0]))
        assert obs["strip"].shape == (32, 320) and not (terminated or truncated)
    finally:
        env.close()
    # Gymnasium's PassiveEnvChecker stays on request (and is what failed that sequence).
    checked = gym.make(env_id, disable_env_checker=False, **kwargs)
    try:
        assert "PassiveEnvChecker" in str(checked)
    finally:
        checked.close()


def test_module_prefixed_make_in_a_fresh_interpreter() -> None:
    code = (
        "import gymnasium as gym\n"
        "env = gym.make('envs:BearingSlam/Office-v0')\n"
        "obs, info = env.reset(seed=1)\n"
        "print(obs['strip'].shape, info['pose'].shape)\n"
        "env.close()\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "(32, 320) (3,)"


def test_custom_scenario_from_path_and_object() -> None:
    path = BUILTIN_DIR / "Loop.toml"
    by_path = gym.make("BearingSlam/Custom-v0", scenario=str(path))
    by_obj = gym.make("BearingSlam/Custom-v0", scenario=builtin_scenario("Loop"))
    try:
        assert by_path.unwrapped.scenario == by_obj.unwrapped.scenario
        a, _ = by_path.reset(seed=3)
        b, _ = by_obj.reset(seed=3)
        assert np.array_equal(a["strip"], b["strip"])
    finally:
        by_path.close()
        by_obj.close()


def test_custom_scenario_by_variant_name() -> None:
    env = gym.make("BearingSlam/Custom-v0", scenario="Office-images-x8")
    try:
        assert env.unwrapped.scenario == builtin_scenario("Office-images-x8")
        assert env.unwrapped.scenario.noise.pixel_std == 16.0
        obs, _ = env.reset(seed=0)
        assert obs["strip"].shape == (32, 320)
    finally:
        env.close()


def test_custom_scenario_errors_are_clear(tmp_path: Path) -> None:
    bad = tmp_path / "Mine.toml"
    bad.write_text("name = 'x'\n")
    with pytest.raises(ScenarioError, match=r"Mine\.toml: dt_s: missing required field"):
        BearingSlamEnv(bad)
    with pytest.raises(TypeError, match="scenario must be a Scenario"):
        BearingSlamEnv(42)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="render_mode must be None or one of"):
        BearingSlamEnv("Office", render_mode="human")


def test_a_custom_scenario_that_is_a_folder_or_empty_is_named_as_such(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=rf"^{re.escape(str(tmp_path))} is a folder, not a scenario file"):
        gym.make("BearingSlam/Custom-v0", scenario=str(tmp_path))
    with pytest.raises(ScenarioError, match="^scenario must not be empty"):
        gym.make("BearingSlam/Custom-v0", scenario="")


def test_public_attributes() -> None:
    env = BearingSlamEnv("Office")
    s = env.scenario
    assert env.camera == s.camera_model and env.dt_s == s.dt_s
    assert env.walls.shape == (len(s.walls), 4)
    assert env.landmark_ids.dtype == np.int64 and np.array_equal(env.landmark_ids, np.arange(env.landmark_ids.size))
    assert env.landmark_positions.shape == (env.landmark_ids.size, 2)
    assert env.action_space.shape == (2,) and env.action_space.dtype == np.float32
    assert env.observation_space["strip"].shape == (32, 320)
    env.close()


def _rollout(env: gym.Env, seed: int, actions: np.ndarray) -> list:
    obs, info = env.reset(seed=seed)
    out = [(obs, info)]
    for a in actions:
        obs, _, _, _, info = env.step(a)
        out.append((obs, info))
    return out


def _same(a: list, b: list) -> bool:
    for (oa, ia), (ob, ib) in zip(a, b):
        if not (np.array_equal(oa["strip"], ob["strip"]) and np.array_equal(oa["odometry"], ob["odometry"])):
            return False
        for k in ia:
            if not np.array_equal(np.asarray(ia[k]), np.asarray(ib[k])):
                return False
    return True


def test_same_seed_same_episode_different_seed_differs() -> None:
    rng = np.random.default_rng(0)
    actions = rng.uniform([-0.3, -1.0], [1.0, 1.0], size=(200, 2)).astype(np.float32)
    e1, e2 = gym.make("BearingSlam/Office-v0"), gym.make("BearingSlam/Office-v0")
    try:
        r1, r2 = _rollout(e1, 7, actions), _rollout(e2, 7, actions)
        assert _same(r1, r2)
        r3 = _rollout(e2, 8, actions)
        assert not np.array_equal(r1[-1][0]["strip"], r3[-1][0]["strip"])
        assert not np.array_equal(r1[50][0]["odometry"], r3[50][0]["odometry"])
        # Re-seeding the same env reproduces the first episode: nothing leaks across resets.
        assert _same(r1, _rollout(e2, 7, actions))
    finally:
        e1.close()
        e2.close()


def test_observations_are_fresh_arrays() -> None:
    env = gym.make("BearingSlam/Office-v0")
    obs0, _ = env.reset(seed=0)
    keep = obs0["strip"].copy()
    env.step(np.array([0.5, 1.0], dtype=np.float32))
    assert np.array_equal(obs0["strip"], keep)
    env.close()


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.array([np.nan, 0.0]), r"action contains NaN or inf"),
        (np.array([0.1, np.inf]), r"action contains NaN or inf"),
        (np.zeros(3), r"action must have shape \(2,\) \[v_mps, omega_radps\], got shape \(3,\)"),
        (np.zeros((2, 1)), r"action must have shape \(2,\) \[v_mps, omega_radps\], got shape \(2, 1\)"),
        (0.5, r"got shape \(\)"),
        (np.array(["a", "b"]), r"action must be numeric"),
    ],
    ids=["nan", "inf", "len3", "2x1", "scalar", "strings"],
)
def test_bad_actions_raise_value_error(action: object, message: str) -> None:
    env = BearingSlamEnv("Office")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)
    env.close()


def test_out_of_box_actions_raise_and_rounding_is_clipped() -> None:
    env = BearingSlamEnv("Hall")  # open floor: the first steps touch nothing
    env.reset(seed=0)
    for action in ([50.0, 0.0], [0.0, -40.0], [1.01, 0.0]):
        with pytest.raises(ValueError, match=r"outside the action space: v_mps must be in \[-1, 1\] and omega_radps in \[-1.5, 1.5\]"):
            env.step(np.array(action))
    high = env.action_space.high.astype(np.float64)
    _, _, _, _, info = env.step(np.array([high[0] * (1 + 5e-7), -high[1] * (1 + 5e-7)]))
    assert not info["collision"]
    assert np.allclose(info["true_odometry"], [high[0], -high[1]], atol=1e-6)
    env.close()


def test_step_before_reset_and_bad_start_pose() -> None:
    env = BearingSlamEnv("Office")
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match=r"options\['start_pose'\] must be a finite \(3,\)"):
        env.reset(options={"start_pose": [1.0, 2.0]})
    with pytest.raises(ValueError, match=r"is 0.050 m from walls\[3\]; the robot needs 0.160 m"):
        env.reset(options={"start_pose": [0.05, 4.0, 0.0]})
    with pytest.raises(ValueError, match=r"options must be a dict"):
        env.reset(options=[1, 2])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"options\['start_pose'\] \[50.0, 50.0\] lies outside the walls' extent"):
        env.reset(options={"start_pose": [50.0, 50.0, 0.0]})
    _, info = env.reset(seed=0, options={"start_pose": [9.0, 4.0, 4.0]})
    assert np.allclose(info["pose"], [9.0, 4.0, 4.0 - 2 * np.pi])
    env.close()


def test_a_start_pose_on_the_outer_wall_names_the_wall() -> None:
    env = BearingSlamEnv("Office")
    with pytest.raises(ValueError, match=r"options\['start_pose'\] \[1.0, 0.0\] is 0.000 m from walls\[0\]"):
        env.reset(options={"start_pose": [1.0, 0.0, 0.0]})
    env.close()


def test_a_start_pose_in_a_closed_pillar_is_refused() -> None:
    env = BearingSlamEnv("Hall")  # pillar west: x 6.7..7.3, y 7.2..7.8
    with pytest.raises(ValueError, match=r"options\['start_pose'\] \[7.0, 7.5\] lies in another enclosed region "
                                         r"than the scenario's start \[3.0, 3.0\]"):
        env.reset(options={"start_pose": [7.0, 7.5, 0.0]})
    env.close()


def test_a_start_pose_outside_an_l_shaped_room_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "L.toml"
    path.write_text(
        'name = "L"\ndt_s = 0.1\nmax_episode_steps = 50\n'
        "walls = [[0.0, 0.0, 6.0, 0.0], [6.0, 0.0, 6.0, 2.0], [6.0, 2.0, 2.0, 2.0], [2.0, 2.0, 2.0, 6.0],\n"
        "         [2.0, 6.0, 0.0, 6.0], [0.0, 6.0, 0.0, 0.0]]\n"
        "[robot]\nstart_xy_m = [1.0, 1.0]\n[route]\nwaypoints = [[5.0, 1.0]]\n"
    )
    env = BearingSlamEnv(str(path))
    with pytest.raises(ValueError, match=r"options\['start_pose'\] \[4.0, 4.0\] is not enclosed by the walls"):
        env.reset(options={"start_pose": [4.0, 4.0, 0.0]})  # inside the walls' extent, outside the L
    _, info = env.reset(seed=0, options={"start_pose": [1.0, 5.0, 0.0]})  # the L's other leg
    assert np.allclose(info["pose"], [1.0, 5.0, 0.0])
    env.close()


def test_a_start_pose_behind_a_gap_narrower_than_the_robot_is_refused() -> None:
    """A closet off Office's corridor whose door is 0.2 m: the same free region as the
    start, but the 0.15 m robot (0.32 m between the walls' lines) cannot drive out."""
    data = builtin_scenario("Office").model_dump()
    closet = [[10.5, 3.5, 11.5, 3.5], [11.5, 3.5, 11.5, 4.5], [11.5, 4.5, 10.5, 4.5]]
    for door_m, refused in ((0.2, True), (0.4, False)):
        walls = [*data["walls"], *closet, [10.5, 4.5, 10.5, 4.0 + door_m / 2], [10.5, 4.0 - door_m / 2, 10.5, 3.5]]
        env = BearingSlamEnv(parse_scenario({**data, "walls": walls}, "closet"))
        if refused:
            with pytest.raises(ValueError, match=r"options\['start_pose'\] \[11.0, 4.0\] cannot reach the scenario's "
                                                 r"start \[1.0, 4.0\]: every path passes a gap narrower than the "
                                                 r"0.320 m the robot needs"):
                env.reset(options={"start_pose": [11.0, 4.0, 0.0]})
        else:
            _, info = env.reset(seed=0, options={"start_pose": [11.0, 4.0, 0.0]})
            assert np.allclose(info["pose"], [11.0, 4.0, 0.0])
        env.close()


@pytest.mark.parametrize(
    ("name", "pose"),
    [("Office", [4.5, 1.5, 0.0]),  # rooms off the corridor
     ("Office", [9.0, 7.0, 0.0]),
     ("SymmetricRoom", [6.8, 7.8, 0.0]),  # behind the stub
     ("Hall", [8.0, 8.5, 0.0])],  # behind a pillar
)
def test_a_start_pose_reachable_around_walls_is_accepted(name: str, pose: list) -> None:
    """The straight line from the scenario's start to each pose crosses walls (an odd
    number of them for the first and third: a crossing-parity test would refuse them)."""
    env = BearingSlamEnv(name)
    _, info = env.reset(seed=0, options={"start_pose": pose})
    assert np.allclose(info["pose"], pose)
    env.close()


def test_info_keys_and_shapes() -> None:
    env = gym.make("BearingSlam/Office-v0")
    _, info = env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(np.array([0.5, 0.2], dtype=np.float32))
    k = info["visible_ids"].size
    assert k > 0
    for key, dtype in [
        ("visible_bearings_rad", np.float64),
        ("visible_columns_px", np.float64),
        ("visible_ranges_m", np.float64),
        ("visible_contrast", np.float64),
        ("visible_polarity", np.int8),
    ]:
        assert info[key].shape == (k,) and info[key].dtype == dtype, key
    assert info["visible_ids"].dtype == np.int64 and np.all(np.diff(info["visible_ids"]) > 0)
    assert info["pose"].shape == (3,) and info["true_odometry"].shape == (2,)
    assert info["step"] == 1 and isinstance(info["collision"], bool) and reward == 0.0
    assert not terminated and not truncated
    cam = env.unwrapped.camera
    assert np.allclose(cam.bearing_to_column(info["visible_bearings_rad"]), info["visible_columns_px"])
    assert np.all(info["visible_ranges_m"] * np.cos(info["visible_bearings_rad"]) <= cam.max_range_m)
    env.close()


def test_visibility_respects_occlusion() -> None:
    """From the Office corridor, no landmark of the closed-off rooms' far walls is visible."""
    env = BearingSlamEnv("Office")
    _, info = env.reset(seed=0, options={"start_pose": [6.0, 4.0, -np.pi / 2]})  # facing the y = 3 wall
    pos = env.landmark_positions[info["visible_ids"]]
    assert pos.size > 0 and np.all(pos[:, 1] >= 3.0 - 1e-9)
    env.close()


def test_episode_terminates_when_route_done() -> None:
    env = gym.make("BearingSlam/Corridor-v0")
    _, info = env.reset(seed=0)
    ctrl = RouteController(env.unwrapped.scenario)
    for _ in range(env.unwrapped.scenario.max_episode_steps):
        _, _, terminated, truncated, info = env.step(ctrl.action(info["pose"]))
        if terminated or truncated:
            break
    assert terminated and not truncated
    ctrl.action(info["pose"])
    assert ctrl.done and info["route_index"] == env.unwrapped.scenario.waypoints_array.shape[0]
    env.close()


def test_terminate_on_collision_and_truncation() -> None:
    env = BearingSlamEnv("Corridor", terminate_on_collision=True)
    env.reset(seed=0, options={"start_pose": [1.0, 1.0, np.pi / 2]})
    for _ in range(30):
        _, reward, terminated, _, info = env.step(np.array([1.0, 0.0]))
        if terminated:
            break
    assert terminated and info["collision"] and reward == -1.0
    env.close()
    env = gym.make("BearingSlam/Corridor-v0", max_episode_steps=5)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2, dtype=np.float32))[3] for _ in range(5)]
    assert flags == [False] * 4 + [True]
    env.close()


def test_scenario_truncation_holds_under_a_larger_gym_time_limit(tmp_path: Path) -> None:
    """As the docstring's Episode End says: the env truncates at the scenario's
    max_episode_steps itself; gym.make's max_episode_steps adds a TimeLimit on top, and
    the earlier of the two ends the episode."""
    path = tmp_path / "Short.toml"
    path.write_text('extends = "Office"\nname = "Short"\nmax_episode_steps = 4\n')
    for limit, ends_after in ((10, 4), (2, 2)):
        env = gym.make("BearingSlam/Custom-v0", scenario=str(path), max_episode_steps=limit)
        assert env.spec.max_episode_steps == limit
        env.reset(seed=0)
        flags = [env.step(np.zeros(2, dtype=np.float32))[3] for _ in range(ends_after)]
        assert flags == [False] * (ends_after - 1) + [True]
        env.close()


@pytest.mark.parametrize("copy_env", [lambda e: pickle.loads(pickle.dumps(e)), copy.deepcopy], ids=["pickle", "deepcopy"])
def test_a_pickled_or_deep_copied_env_continues_identically(copy_env) -> None:
    # The documented way to save an episode and carry it on, away from walls (pymunk does
    # not copy its contacts: a copy made against a wall parts from the original by ~1 cm).
    env = BearingSlamEnv("Office")
    env.reset(seed=5)
    for _ in range(3):
        env.step(np.array([0.4, 0.3]))
    clone = copy_env(env)
    assert clone._renderer is None  # a GL context never travels; the clone makes its own
    for _ in range(3):
        a = env.step(np.array([0.4, -0.2]))
        b = clone.step(np.array([0.4, -0.2]))
        assert np.array_equal(a[0]["strip"], b[0]["strip"])
        assert np.array_equal(a[0]["odometry"], b[0]["odometry"])
        assert np.array_equal(a[4]["pose"], b[4]["pose"])
    env.close()
    clone.close()


def test_close_is_safe_twice_and_env_reusable() -> None:
    env = BearingSlamEnv("Office", render_mode="rgb_array")
    env.reset(seed=0)
    env.close()
    env.close()
    obs, _ = env.reset(seed=0)  # a new GL context is created on demand
    assert obs["strip"].shape == (32, 320)
    env.close()


def test_render_without_mode_warns_and_returns_none() -> None:
    env = BearingSlamEnv("Office")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode=None"):
        assert env.render() is None
    env.close()


def test_closing_one_env_leaves_the_others_rendering() -> None:
    a, b = BearingSlamEnv("Office"), BearingSlamEnv("Loop")
    a.reset(seed=0)
    b.reset(seed=0)
    a.close()
    obs, *_ = b.step(np.array([0.3, 0.1]))
    assert obs["strip"].std() > 5.0
    b.close()


def test_an_env_dropped_without_close_leaves_the_others_rendering() -> None:
    import gc

    keep = BearingSlamEnv("Loop")
    keep.reset(seed=0)
    dropped = BearingSlamEnv("Office")
    dropped.reset(seed=0)
    del dropped
    gc.collect()
    obs, *_ = keep.step(np.array([0.3, 0.1]))
    assert obs["strip"].std() > 5.0
    keep.close()


@pytest.mark.parametrize(
    "options",
    [{"start": [6.0, 4.0, 0.0]}, {"start_pose": [6.0, 4.0, 0.0], "seed": 3}, {1: 2}],
    ids=["typo", "extra", "non-str"],
)
def test_reset_refuses_unknown_option_keys(options: dict) -> None:
    env = BearingSlamEnv("Office")
    with pytest.raises(ValueError, match=r"options has unknown key\(s\) .*; the keys reset\(\) takes are \['start_pose'\]"):
        env.reset(seed=0, options=options)
    env.close()


@pytest.mark.parametrize(
    "start_pose",
    ["abc", {"x": 1.0}, [[6.0], [4.0, 0.0]], [6.0, 4.0, 1j], ["6", "4", "0"], [True, True, False]],
    ids=["str", "dict", "ragged", "complex", "strings", "bools"],
)
def test_reset_start_pose_of_wrong_type_names_the_option(start_pose: object) -> None:
    env = BearingSlamEnv("Office")
    with pytest.raises(ValueError, match=r"options\['start_pose'\] must be a finite \(3,\) \[x_m, y_m, phi_rad\], got"):
        env.reset(seed=0, options={"start_pose": start_pose})
    env.close()


def test_rejected_reset_leaves_the_episode_untouched() -> None:
    env, twin = BearingSlamEnv("Office"), BearingSlamEnv("Office")
    for e in (env, twin):
        e.reset(seed=3)
        e.step(np.array([0.5, 0.1]))
    with pytest.raises(ValueError):
        env.reset(seed=99, options={"start_pose": [0.0, 0.0]})
    a, b = env.step(np.array([0.5, 0.1])), twin.step(np.array([0.5, 0.1]))
    assert np.array_equal(a[0]["odometry"], b[0]["odometry"]) and np.array_equal(a[0]["strip"], b[0]["strip"])
    env.close()
    twin.close()


def test_ragged_action_names_the_action() -> None:
    env = BearingSlamEnv("Office")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must be numeric \[v_mps, omega_radps\] of shape \(2,\), got \[\[0.5\], \[0.1, 0.0\]\]"):
        env.step([[0.5], [0.1, 0.0]])
    env.close()


@pytest.mark.parametrize("flag", ["motion_blur", "sensor_noise", "terminate_on_collision"])
def test_effect_flags_must_be_bools(flag: str) -> None:
    with pytest.raises(TypeError, match=rf"{flag} must be a bool, got 'False'"):
        BearingSlamEnv("Office", **{flag: "False"})
    with pytest.raises(TypeError, match=rf"{flag} must be a bool, got 1"):
        gym.make("BearingSlam/Office-v0", **{flag: 1})
    assert BearingSlamEnv("Office", **{flag: np.bool_(False)}).__dict__[flag] is False


def test_custom_id_without_a_scenario_says_what_it_needs() -> None:
    with pytest.raises(TypeError, match=r"^BearingSlam/Custom-v0 needs scenario=: a scenario name"):
        gym.make("BearingSlam/Custom-v0")


def test_builtin_id_refuses_another_scenario() -> None:
    with pytest.raises(ValueError, match=r"BearingSlam/Office-v0 is the Office scenario.*Custom-v0"):
        gym.make("BearingSlam/Office-v0", scenario="Loop")
    env = gym.make("BearingSlam/Office-v0", disable_env_checker=True)
    try:
        assert env.unwrapped.scenario == builtin_scenario("Office")
    finally:
        env.close()


def test_a_scenario_object_is_validated_again() -> None:
    # model_copy(update=...) skips pydantic validation; the env must not trust it.
    office = builtin_scenario("Office")
    bad = office.model_copy(update={"noise": office.noise.model_copy(update={"exposure_s": 5.0})})
    with pytest.raises(ScenarioError, match=r"Scenario 'Office': noise.exposure_s: 5.0 s is longer than a step"):
        BearingSlamEnv(bad)


def test_changing_info_arrays_does_not_change_the_render() -> None:
    env = BearingSlamEnv("Office", render_mode="rgb_array")
    try:
        _, info = env.reset(seed=0)
        assert info["visible_ids"].size > 0
        before = env.render()
        for key in ("visible_ids", "visible_bearings_rad", "visible_columns_px", "visible_ranges_m"):
            info[key][...] = 0
        assert np.array_equal(env.render(), before)
    finally:
        env.close()


@pytest.mark.parametrize("env_id, kwargs", [("BearingSlam/Corridor-v0", {}), ("BearingSlam/Custom-v0", {"scenario": "Loop"})])
def test_gym_make_wraps_render_modes_the_env_lacks(env_id: str, kwargs: dict) -> None:
    # The entry points carry the env's render modes, so gym.make wraps as for the class.
    from gymnasium.wrappers import RenderCollection

    env = gym.make(env_id, render_mode="rgb_array_list", disable_env_checker=True, **kwargs)
    try:
        assert isinstance(env, RenderCollection) and env.unwrapped.render_mode == "rgb_array"
        env.reset(seed=0)
        env.step(np.zeros(2, dtype=np.float32))
        frames = env.render()
        assert len(frames) == 2 and frames[0].ndim == 3
    finally:
        env.close()


def test_lighting_gain_is_one_draw_per_frame_floored_and_applied_before_rounding() -> None:
    """With pixel_std = 0 and no blur, a frame is exactly to_uint8(clean * max(1 + gain_std * z,
    0.1)), z the episode generator's first normal draw after reset (the docstring's Observation
    Space); with sensor_noise=False neither gain nor noise."""
    from gymnasium.utils.seeding import np_random

    from envs.blur import to_uint8

    base = builtin_scenario("Office")
    noisy = base.model_copy(update={"noise": base.noise.model_copy(update={"gain_std": 0.5, "pixel_std": 0.0})})
    env = BearingSlamEnv(noisy, motion_blur=False)
    floored = 0
    for seed in (0, 1, 2, 26):  # seed 26 draws z < -1.8: a negative gain, floored
        obs, _ = env.reset(seed=seed)
        clean = env.strip_without_effects().astype(np.float32)
        gain = 1.0 + 0.5 * np_random(seed)[0].standard_normal()
        floored += gain < 0.1
        np.testing.assert_array_equal(obs["strip"], to_uint8(clean * np.float32(max(gain, 0.1))))
    assert floored == 1
    plain = BearingSlamEnv(noisy, motion_blur=False, sensor_noise=False)
    obs, _ = plain.reset(seed=26)
    np.testing.assert_array_equal(obs["strip"], plain.strip_without_effects())
    env.close()
    plain.close()


def test_blur_px_is_zero_without_motion_blur_and_at_reset() -> None:
    env = BearingSlamEnv("Office", motion_blur=False, sensor_noise=False)
    _, info = env.reset(seed=0, options={"start_pose": [9.0, 1.5, 0.0]})
    assert info["blur_px"] == 0.0
    obs, _, _, _, info = env.step(np.array([0.0, 1.5]))
    assert info["blur_px"] == 0.0 and np.array_equal(obs["strip"], env.strip_without_effects())
    env.close()
    blurred = BearingSlamEnv("Office", sensor_noise=False)
    _, info = blurred.reset(seed=0, options={"start_pose": [9.0, 1.5, 0.0]})
    assert info["blur_px"] == 0.0  # at reset the robot is not turning
    _, _, _, _, info = blurred.step(np.array([0.0, -1.5]))  # a clockwise turn blurs as much
    assert info["blur_px"] == pytest.approx(1.5 * blurred.scenario.noise.exposure_s * blurred.camera.focal_px, rel=1e-6)
    blurred.close()


def test_reset_with_no_start_pose_uses_the_scenario_start() -> None:
    env = BearingSlamEnv("Office")
    start = env.scenario.robot.start_pose
    for options in (None, {}, {"start_pose": None}):
        _, info = env.reset(seed=0, options=options)
        assert np.allclose(info["pose"], start), options
    _, info = env.reset(seed=0, options={"start_pose": [9, 4, 0]})  # integers are numbers too
    assert np.array_equal(info["pose"], [9.0, 4.0, 0.0]) and info["pose"].dtype == np.float64
    env.close()


def test_a_route_listing_the_start_first_passes_it_at_reset(tmp_path: Path) -> None:
    """The schema's docstring: a tour may list the start as its first waypoint; the route
    progress passes it at reset, so route_index starts at 1."""
    office = builtin_scenario("Office")
    tour = office.model_dump()
    tour["route"]["waypoints"] = [list(office.robot.start_xy_m), *tour["route"]["waypoints"]]
    env = BearingSlamEnv(parse_scenario(tour, "tour"))
    _, info = env.reset(seed=0)
    assert info["route_index"] == 1
    env.close()


def test_odometry_noise_std_uses_the_magnitude_of_backward_and_clockwise_motion() -> None:
    env = BearingSlamEnv("Hall", motion_blur=False, sensor_noise=False)
    env.reset(seed=4, options={"start_pose": [15.0, 10.0, 0.0]})
    n = env.scenario.noise
    errors = []
    for _ in range(200):
        obs, _, _, _, info = env.step(np.array([-0.5, -0.4]))
        assert not info["collision"]
        errors.append(obs["odometry"] - info["true_odometry"])
    expected = np.array([n.speed_prop * 0.5 + n.speed_mps, n.turn_prop * 0.4 + n.turn_radps])
    assert np.allclose(np.std(errors, axis=0), expected, rtol=0.2)
    env.close()


def test_termination_on_the_last_step_is_not_also_truncation(tmp_path: Path) -> None:
    """Episode End: the route's end terminates; truncation is only for an episode not
    otherwise ended, also when the route ends exactly at max_episode_steps."""
    path = tmp_path / "Short.toml"
    path.write_text('extends = "Corridor"\nname = "Short"\n[route]\nwaypoints = [[2.0, 1.0]]\n')
    env = BearingSlamEnv(str(path), motion_blur=False, sensor_noise=False)
    _, info = env.reset(seed=0)
    ctrl = RouteController(env.scenario)
    for steps in range(1, 100):
        _, _, terminated, truncated, info = env.step(ctrl.action(info["pose"]))
        if terminated or truncated:
            break
    assert terminated and not truncated and 5 < steps < 50
    env.close()
    path.write_text(path.read_text().replace('name = "Short"', f'name = "Short"\nmax_episode_steps = {steps}'))
    env = BearingSlamEnv(str(path), motion_blur=False, sensor_noise=False)
    _, info = env.reset(seed=0)
    ctrl = RouteController(env.scenario)
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(ctrl.action(info["pose"]))
    assert info["step"] == steps == env.scenario.max_episode_steps and terminated and not truncated
    env.close()


def test_a_collision_ends_the_episode_only_when_asked() -> None:
    """terminate_on_collision defaults to False: the step is flagged (and costs -1) but the
    episode goes on."""
    env = BearingSlamEnv("Corridor", motion_blur=False, sensor_noise=False)
    env.reset(seed=0, options={"start_pose": [1.0, 1.0, np.pi / 2]})
    flags = [env.step(np.array([1.0, 0.0]))[1:5] for _ in range(12)]
    hits = [(reward, terminated) for reward, terminated, _, info in flags if info["collision"]]
    assert hits and all(h == (-1.0, False) for h in hits)
    env.close()


def test_without_a_lighting_gain_the_noise_is_the_first_draws_of_the_episode_generator() -> None:
    """gain_std = 0 draws no gain (the same streams as before the gain existed): the reset frame
    is exactly to_uint8(clean + pixel_std * normals), the normals the seed's generator's first."""
    from gymnasium.utils.seeding import np_random

    from envs.blur import to_uint8

    env = BearingSlamEnv("Office", motion_blur=False)
    assert env.scenario.noise.gain_std == 0.0
    obs, _ = env.reset(seed=5)
    clean = env.strip_without_effects().astype(np.float32)
    noise = np_random(5)[0].normal(0.0, env.scenario.noise.pixel_std, size=clean.shape)
    np.testing.assert_array_equal(obs["strip"], to_uint8((clean + noise).astype(np.float32)))
    env.close()


def test_a_start_pose_exactly_clear_of_a_wall_is_accepted_and_a_non_finite_one_refused() -> None:
    env = BearingSlamEnv("Office")  # walls[3] is x = 0
    need = env.scenario.robot.radius_m + WALL_RADIUS_M
    _, info = env.reset(seed=0, options={"start_pose": [need, 4.0, 0.0]})
    assert info["pose"][0] == pytest.approx(need)
    for bad in ([np.nan, 4.0, 0.0], [1.0, np.inf, 0.0], [1.0, 4.0, -np.inf]):
        with pytest.raises(ValueError, match=r"options\['start_pose'\] must be a finite \(3,\)"):
            env.reset(seed=0, options={"start_pose": bad})
    env.close()


def test_the_top_down_view_marks_the_visible_landmarks_in_red() -> None:
    """render(): visible landmarks in red (the class docstring), from the last step's info."""
    env = BearingSlamEnv("Office", render_mode="rgb_array", motion_blur=False, sensor_noise=False)
    try:
        red = np.array([230, 30, 30])
        _, info = env.reset(seed=0)
        assert info["visible_ids"].size > 0
        frame = env.render()
        assert np.all(frame == red, axis=2).sum() > 10 * info["visible_ids"].size
    finally:
        env.close()


def test_measured_odometry_is_the_true_one_plus_std_times_the_generator_normals() -> None:
    """Without sensor noise nothing else draws: step k's odometry is exactly float32(true + std *
    z_k), z_k the seed generator's k-th pair of standard normals, std = prop * |value| + const."""
    from gymnasium.utils.seeding import np_random

    env = BearingSlamEnv("Hall", motion_blur=False, sensor_noise=False)
    env.reset(seed=3)
    n, gen = env.scenario.noise, np_random(3)[0]
    for action in ([0.5, 0.4], [-0.3, -1.0], [0.0, 0.0]):
        obs, _, _, _, info = env.step(np.array(action))
        v, w = info["true_odometry"]
        std = np.array([n.speed_prop * abs(v) + n.speed_mps, n.turn_prop * abs(w) + n.turn_radps])
        np.testing.assert_array_equal(obs["odometry"], (info["true_odometry"] + std * gen.standard_normal(2)).astype(np.float32))
    env.close()


def test_the_action_box_is_symmetric_about_zero() -> None:
    """Action Space: Box([-v_max, -omega_max], [v_max, omega_max]) from the scenario's [actions]."""
    env = BearingSlamEnv("Office")
    a = env.scenario.actions
    assert env.action_space.low.tolist() == [-a.max_speed_mps, -a.max_turn_rate_radps]
    assert env.action_space.high.tolist() == [a.max_speed_mps, a.max_turn_rate_radps]
    env.close()


def test_reset_info_reports_no_collision_and_zero_odometry_and_integer_actions_are_numbers() -> None:
    env = BearingSlamEnv("Hall", motion_blur=False, sensor_noise=False)
    obs, info = env.reset(seed=0)
    assert info["collision"] is False and info["step"] == 0
    assert info["true_odometry"].shape == (2,) and np.array_equal(info["true_odometry"], [0.0, 0.0])
    assert np.array_equal(obs["odometry"], np.zeros(2, dtype=np.float32))
    _, _, _, _, info = env.step(np.array([1, 0]))  # an integer action is numeric too
    assert info["true_odometry"][0] == pytest.approx(1.0, abs=1e-6)
    env.close()


def test_render_fps_is_the_worlds_own_step_rate() -> None:
    """A video recorded from ``rgb_array`` frames plays in real time: a world stepping
    every 0.25 s renders at 4 fps (it said 10 whatever ``dt_s``), and the class's own
    metadata is left as it was."""
    data = builtin_scenario("Office").model_dump()
    slow = BearingSlamEnv(parse_scenario({**data, "dt_s": 0.25}, "slow"))
    assert BearingSlamEnv.metadata["render_fps"] == 10
    office = BearingSlamEnv("Office")
    assert slow.metadata["render_fps"] == 4.0 and slow.metadata["render_modes"] == ["rgb_array"]
    assert office.metadata["render_fps"] == 10.0


def test_visible_from_a_pose_is_what_info_reports_there_and_draws_nothing() -> None:
    """``visible_from`` is the env's own visibility (occlusion included) for a pose of the
    caller's choosing: at the robot's pose it equals ``info``'s arrays, it moves nothing
    and draws no noise (the next step is the one an untouched twin takes)."""
    env, twin = BearingSlamEnv("Office"), BearingSlamEnv("Office")
    with pytest.raises(RuntimeError, match=r"call reset\(\) before visible_from\(\)"):
        env.visible_from([1.0, 4.0, 0.0])
    _, info = env.reset(seed=3)
    twin.reset(seed=3)
    # As reset's start_pose: strings and booleans are no coordinates (they were read as 1, 2, 3).
    for bad in (["1", "2", "3"], [True, False, True], np.array([1, 2, 3], dtype=object)):
        with pytest.raises(ValueError, match=r"pose must be three finite numbers"):
            env.visible_from(bad)
    seen = env.visible_from(info["pose"])
    assert set(seen) == {k for k in info if k.startswith("visible_")}
    for key, values in seen.items():
        np.testing.assert_array_equal(values, info[key])
    # From the south-west room, looking east along the south wall: its panel edges 28-31
    # east of the divider (walls[10], x = 6 m) are in view and within depth, but hidden.
    pose = np.array([1.0, 0.5, -0.5])
    rel = env.landmark_positions[28:32] - pose[:2]
    bearing = wrap_angle(np.arctan2(rel[:, 1], rel[:, 0]) - pose[2])
    assert np.all(np.abs(bearing) < env.camera.hfov_rad / 2)
    assert np.all(np.hypot(rel[:, 0], rel[:, 1]) * np.cos(bearing) < env.camera.max_range_m)
    from_room = env.visible_from(pose)
    assert from_room["visible_ids"].size > 0 and not set(range(28, 32)) & set(from_room["visible_ids"].tolist())
    # Any finite heading, wrapped exactly before the bearings are taken off it.
    huge = 1e17
    for key, values in env.visible_from([1.0, 0.5, huge]).items():
        np.testing.assert_array_equal(values, env.visible_from([1.0, 0.5, math.remainder(huge, 2 * math.pi)])[key])
    a, b = env.step([0.3, 0.1]), twin.step([0.3, 0.1])
    np.testing.assert_array_equal(a[0]["strip"], b[0]["strip"])
    np.testing.assert_array_equal(a[0]["odometry"], b[0]["odometry"])
    for bad in ([1.0, 2.0], [1.0, np.nan, 0.0], "pose"):
        with pytest.raises(ValueError, match=r"^pose must be"):
            env.visible_from(bad)
    env.close()
    twin.close()


def test_an_action_past_the_box_by_float32_rounding_drives_at_the_bound() -> None:
    # Action Space: one "beyond the box by no more than float32 rounding (a relative
    # 1e-6) is clipped to it". In free space the robot achieves the command exactly (eq.
    # 2; pymunk to ~1e-12 here), so the achieved speed and turn rate are the bounds to
    # 1e-9 relative: unclipped they would be 5e-7 relative beyond them.
    env = BearingSlamEnv("Hall", motion_blur=False, sensor_noise=False)  # open floor at the start
    try:
        env.reset(seed=0)
        high = env.action_space.high.astype(np.float64)
        _, _, _, _, info = env.step(np.array([high[0] * (1 + 5e-7), -high[1] * (1 + 5e-7)]))
        assert not info["collision"]
        np.testing.assert_allclose(info["true_odometry"], [high[0], -high[1]], rtol=1e-9)
    finally:
        env.close()


def test_a_start_pose_nearer_a_wall_than_the_robot_radius_plus_the_walls_is_refused() -> None:
    # _start_pose: the robot needs radius_m + WALL_RADIUS_M (the walls are segments of
    # that radius) from every wall. Half a wall radius short of it, the robot's circle
    # already overlaps the wall's, and the start is refused, naming the wall.
    env = BearingSlamEnv("Office")  # walls[3] is x = 0
    try:
        need = env.scenario.robot.radius_m + WALL_RADIUS_M
        with pytest.raises(ValueError, match=r"from walls\[3\]; the robot needs"):
            env.reset(seed=0, options={"start_pose": [need - 0.5 * WALL_RADIUS_M, 4.0, 0.0]})
    finally:
        env.close()


def test_a_boolean_among_the_numbers_of_an_action_or_a_start_pose_is_refused() -> None:
    """``[True, 0.0]`` is no speed: numpy would read it as ``[1.0, 0.0]`` and drive at 1 m/s.
    As an all-boolean action, it is refused; so is a start pose or a pose with one."""
    env = BearingSlamEnv("Office")
    env.reset(seed=0)
    for bad in ([True, 0.0], (0.5, np.False_)):
        with pytest.raises(ValueError, match=r"action must be numeric \[v_mps, omega_radps\], got a boolean"):
            env.step(bad)
    with pytest.raises(ValueError, match=r"options\['start_pose'\] must be a finite \(3,\)"):
        env.reset(seed=0, options={"start_pose": [1.5, True, 0.0]})
    with pytest.raises(ValueError, match=r"pose must be three finite numbers"):
        env.visible_from([1.5, 1.5, False])
    _, _, _, _, info = env.step([0, 0])  # integers are numbers
    assert info["step"] == 1
    env.close()


def test_a_start_pose_heading_is_wrapped_exactly_as_visible_from_wraps_it() -> None:
    """reset's ``start_pose`` and ``visible_from`` take the same ``[x, y, heading]`` to the
    same heading: the remainder of 2 pi, exact (a heading already in (-pi, pi] unchanged;
    ``heading + pi - pi`` would round 0.1 to 0.10000000000000009 and lose 1e17's digits)."""
    env = BearingSlamEnv("Office", motion_blur=False, sensor_noise=False)
    for heading in (0.1, -3.0, math.pi, -math.pi, 1e10, 1e17):
        _, info = env.reset(seed=0, options={"start_pose": [1.5, 1.5, heading]})
        exact = math.remainder(heading, 2 * math.pi)
        assert info["pose"][2] == (math.pi if exact == -math.pi else exact), heading
        for key, values in env.visible_from([1.5, 1.5, heading]).items():
            np.testing.assert_array_equal(values, info[key])
    env.close()


def test_a_scenario_name_given_as_a_path_says_a_name_is_a_str() -> None:
    """``Path("Office")`` is a path (no file of that name here), not the built-in name: the
    error says so, where it said "unknown scenario 'Office' (did you mean 'Office'?)"."""
    for made in (lambda: BearingSlamEnv(Path("Office")), lambda: gym.make("BearingSlam/Custom-v0", scenario=Path("Office-images-x8"))):
        with pytest.raises(ScenarioError, match=r"no scenario file 'Office(-images-x8)?' here; the built-in scenario 'Office(-images-x8)?' is named by a str") as err:
            made()
        assert "did you mean" not in str(err.value)
