"""The world's physics: walls hold at full speed, and free motion follows the paper's eq. 2."""

from __future__ import annotations

import math

import numpy as np
import pytest

from envs import BearingSlamEnv
from envs.camera import wrap_angle
from envs.world import World
from scenarios.route import RouteController
from scenarios.schema import BUILTIN_NAMES, builtin_scenario
from scenarios.wall_geometry import point_segment_distance


def _crosses(p: np.ndarray, q: np.ndarray, walls: np.ndarray) -> bool:
    """Does the move p -> q cross any wall segment (zero thickness)?"""
    a, b = walls[:, :2], walls[:, 2:]

    def cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    s1 = cross(q - p, a - p) * cross(q - p, b - p)
    s2 = cross(b - a, p - a) * cross(b - a, q - a)
    return bool(np.any((s1 < 0) & (s2 < 0)))


@pytest.mark.parametrize("name", ["Office", "SymmetricRoom"])
def test_full_speed_into_walls_never_leaves_the_world(name: str) -> None:
    """5 000 steps at full speed, re-aimed at random headings, ramming walls at every angle."""
    s = builtin_scenario(name)
    walls = s.walls_array
    lo, hi = walls.reshape(-1, 2).min(axis=0), walls.reshape(-1, 2).max(axis=0)
    rng = np.random.default_rng(1)
    world = World(s)
    v_max, w_max = s.actions.max_speed_mps, s.actions.max_turn_rate_radps
    prev = world.pose
    collisions = 0
    for k in range(5000):
        if k % 50 == 0:  # a new heading: spin in place for a moment, then charge
            turn = rng.uniform(-w_max, w_max)
        omega = turn if k % 50 < 8 else rng.uniform(-0.1, 0.1)
        speed = v_max if k % 400 < 390 else -v_max
        collisions += world.step(speed, omega)
        pose = world.pose
        assert not _crosses(prev[:2], pose[:2], walls), f"step {k}: crossed a wall"
        assert np.all(pose[:2] > lo) and np.all(pose[:2] < hi), f"step {k}: left the world"
        # A contact may sink in by a few mm (solver slop), never by a large part of the radius.
        assert point_segment_distance(pose[:2], walls).min() > 0.8 * s.robot.radius_m, f"step {k}"
        prev = pose
    assert collisions > 1000  # the test really drove into walls


def test_free_motion_follows_eq2_exactly() -> None:
    s = builtin_scenario("Hall")
    world = World(s)
    rng = np.random.default_rng(2)
    pose = world.pose
    for _ in range(60):
        v, w = rng.uniform(-1.0, 1.0), rng.uniform(-1.5, 1.5)
        assert not world.step(v, w)
        phi = pose[2] + w * s.dt_s
        expected = np.array([pose[0] + v * s.dt_s * math.cos(phi), pose[1] + v * s.dt_s * math.sin(phi), phi])
        got = world.pose
        assert np.allclose(got[:2], expected[:2], atol=1e-9)
        assert abs(float(wrap_angle(got[2] - expected[2]))) < 1e-9
        pose = got


@pytest.mark.parametrize("name", BUILTIN_NAMES)
def test_route_completes_without_collision(name: str) -> None:
    """Each built-in route, driven by the controller on physics alone, ends in time and never touches a wall."""
    s = builtin_scenario(name)
    world = World(s)
    ctrl = RouteController(s)
    high = np.array([s.actions.max_speed_mps, s.actions.max_turn_rate_radps], dtype=np.float32)
    for step in range(s.max_episode_steps):
        a = ctrl.action(world.pose)
        assert a.dtype == np.float32 and a.shape == (2,) and np.all(np.abs(a) <= high)
        if ctrl.done:
            break
        assert not world.step(float(a[0]), float(a[1])), f"{name}: collision at step {step}"
    assert ctrl.done, f"{name}: route not finished in {s.max_episode_steps} steps"
    assert 400 <= step <= 1500, f"{name}: {step} steps"


def test_true_odometry_integrates_to_the_true_pose() -> None:
    """Eq. 2 applied to info['true_odometry'] reproduces info['pose'] on collision-free steps."""
    env = BearingSlamEnv("Loop", motion_blur=False, sensor_noise=False)
    _, info = env.reset(seed=0)
    ctrl = RouteController(env.scenario)
    est = info["pose"].copy()
    for _ in range(150):
        _, _, _, _, info = env.step(ctrl.action(info["pose"]))
        assert not info["collision"]
        v, w = info["true_odometry"]
        est[2] = float(wrap_angle(est[2] + w * env.dt_s))
        est[:2] += v * env.dt_s * np.array([math.cos(est[2]), math.sin(est[2])])
    assert np.allclose(est[:2], info["pose"][:2], atol=1e-9)
    assert abs(float(wrap_angle(est[2] - info["pose"][2]))) < 1e-9
    env.close()


def test_measured_odometry_noise_matches_the_scenario() -> None:
    env = BearingSlamEnv("Hall", motion_blur=False, sensor_noise=False)
    env.reset(seed=4)
    n = env.scenario.noise
    errors = []
    for _ in range(300):
        obs, _, _, _, info = env.step(np.array([0.5, 0.4]))
        errors.append(obs["odometry"] - info["true_odometry"])
    errors = np.array(errors)
    expected = np.array([n.speed_prop * 0.5 + n.speed_mps, n.turn_prop * 0.4 + n.turn_radps])
    assert np.allclose(errors.mean(axis=0), 0.0, atol=4 * expected / np.sqrt(300))
    assert np.allclose(errors.std(axis=0), expected, rtol=0.2)
    env.close()


def test_sub_steps_are_the_fewest_of_at_most_max_substep() -> None:
    """The module docstring: each control period is split into sub-steps of at most
    MAX_SUBSTEP_S, as few as that allows (0.07 s is seven, though 0.07 / 0.01 rounds above 7)."""
    from envs.world import MAX_SUBSTEP_S

    base = builtin_scenario("Hall")
    for dt_s, n in ((0.1, 10), (0.07, 7), (0.015, 2), (0.0101, 2), (0.01, 1), (0.004, 1)):
        world = World(base.model_copy(update={"dt_s": dt_s}))
        assert world.n_substeps == n, dt_s
        assert world.dt_s / world.n_substeps <= MAX_SUBSTEP_S * (1 + 1e-12)


def test_pose_heading_is_wrapped_to_keep_plus_pi() -> None:
    s = builtin_scenario("Hall")
    for heading in (np.pi, -np.pi, 3 * np.pi):
        assert World(s, np.array([3.0, 3.0, heading])).pose[2] == np.pi
    assert World(s, np.array([3.0, 3.0, 2 * np.pi + 0.5])).pose[2] == pytest.approx(0.5)
    world = World(s, np.array([3.0, 3.0, np.pi - 0.05]))
    world.step(0.0, 1.0)  # turns 0.1 rad past +pi: wraps to just above -pi
    assert world.pose[2] == pytest.approx(-np.pi + 0.05)


def test_a_wall_stops_the_robot_without_a_bounce_and_it_slides_along_it() -> None:
    """Walls are frictionless and inelastic: driven straight into one the robot stops at it
    (it does not bounce back); driven into it at 45 degrees it slides along it, heading held."""
    s = builtin_scenario("Hall")
    walls = s.walls_array
    x_wall = walls.reshape(-1, 2)[:, 0].min()  # the west wall, x = min
    r = s.robot.radius_m
    world = World(s, np.array([x_wall + 0.6, 3.0, np.pi]))
    touched = [world.step(1.0, 0.0) for _ in range(15)]
    assert any(touched)
    gap = world.pose[0] - x_wall
    assert 0.8 * r < gap < r + 0.02  # against the wall, not bounced off it
    assert world.pose[1] == pytest.approx(3.0, abs=1e-6) and world.pose[2] == pytest.approx(np.pi)
    world.step(0.0, 0.0)
    assert world.pose[0] - x_wall == pytest.approx(gap, abs=0.01)  # at rest: no rebound
    # 45 degrees into the wall: the wall takes the normal part, the robot keeps sliding north.
    world = World(s, np.array([x_wall + 0.4, 3.0, 0.75 * np.pi]))
    ys = []
    for _ in range(20):
        world.step(1.0, 0.0)
        ys.append(world.pose[1])
    assert world.pose[2] == pytest.approx(0.75 * np.pi, abs=1e-6)  # no spin from the contact
    slide = np.diff(ys[-10:]).mean() / s.dt_s
    assert slide == pytest.approx(np.sin(0.25 * np.pi), rel=0.1)  # the tangential part of 1 m/s


def test_collision_is_reported_on_contact_only() -> None:
    s = builtin_scenario("Hall")
    x_wall = s.walls_array.reshape(-1, 2)[:, 0].min()
    r = s.robot.radius_m
    near = World(s, np.array([x_wall + r + 0.015, 3.0, np.pi / 2]))  # 5 mm clear of the wall's 1 cm skin
    assert not near.in_contact() and not near.step(0.5, 0.0)  # driving along it, never touching
    # 0.12 m from the wall's skin at 0.05 m a step: the third step is the one that touches it.
    world = World(s, np.array([x_wall + r + 0.01 + 0.12, 3.0, np.pi]))
    hits = [world.step(0.5, 0.0) for _ in range(5)]
    assert hits == [False, False, True, True, True]
    # Backing off: the step that leaves the wall still touched it at its start; the next does not.
    assert [world.step(-0.5, 0.0) for _ in range(2)] == [True, False]


def test_against_a_wall_what_no_wall_opposes_is_carried_out_in_the_step_it_is_commanded() -> None:
    """A turn in place and a back-off from a wall follow eq. 2 in their own step, and a
    zero command then leaves the robot where it is: the command is not a sub-step late
    (a turn at 1 rad/s gave 0.9 rad/s, and 0.1 rad/s more under the next zero command)."""
    s = builtin_scenario("Hall")
    x_wall = s.walls_array.reshape(-1, 2)[:, 0].min()
    world = World(s, np.array([x_wall + 0.6, 3.0, np.pi]))
    for _ in range(15):
        world.step(1.0, 0.0)
    assert world.in_contact()
    (nx, ny), = world.contact_normals()
    assert (nx, ny) == pytest.approx((-1.0, 0.0), abs=1e-9)  # from the robot towards the west wall
    pinned = world.pose
    assert world.step(0.0, 1.0)
    assert world.pose[2] == pytest.approx(float(wrap_angle(pinned[2] + 1.0 * s.dt_s)), abs=1e-9)
    assert world.pose[:2] == pytest.approx(pinned[:2], abs=1e-9)
    turned = world.pose
    world.step(0.0, 0.0)
    assert world.pose == pytest.approx(turned, abs=1e-9)
    # Backing away along the new heading: eq. 2's displacement, all of it.
    world.step(-0.5, 0.0)
    step = world.pose[:2] - turned[:2]
    assert step == pytest.approx(-0.5 * s.dt_s * np.array([np.cos(turned[2]), np.sin(turned[2])]), abs=1e-9)


def _bare_world(walls: list[list[float]], start_pose: list[float]) -> World:
    """A ``World`` of these walls alone (what ``World`` reads of a scenario), radius 0.15 m."""
    from types import SimpleNamespace

    robot = SimpleNamespace(radius_m=0.15, start_pose=np.array(start_pose))
    return World(SimpleNamespace(walls_array=np.array(walls, dtype=float), dt_s=0.1, robot=robot))


@pytest.mark.parametrize("speed_mps", [0.3, 5.0])
def test_the_robot_never_squeezes_through_a_door_narrower_than_itself(speed_mps: float) -> None:
    """A door 0.28 m wide in a wall the robot (0.32 m with the walls' skin) drives at: its
    two jambs face each other, and the command's part that no wall opposes is then
    nothing (a slide along one jamb drove into the other, and 500 pushes took the robot
    through the door)."""
    half_gap = 0.14
    box = [[-5, -5, 5, -5], [-5, 5, 5, 5], [-5, -5, -5, 5], [5, -5, 5, 5]]
    world = _bare_world([[0, -5, 0, -half_gap], [0, half_gap, 0, 5], *box], [-1.0, 0.0, 0.0])
    for _ in range(500):
        world.step(speed_mps, 0.0)
        assert world.pose[0] < -0.03  # the centre stays ~5 cm short of the door's line
    assert len(world.contact_normals()) == 2


@pytest.mark.parametrize("speed_mps", [1.0, 5.0])
def test_pushed_into_an_acute_wedge_the_robot_stays_out_of_its_walls(speed_mps: float) -> None:
    """An 11-degree wedge: pushed into its apex 2000 times, the robot (radius 0.15 m) keeps
    more than 0.1 m from either wall (its own contacts, not the command, decide how far
    it sinks)."""
    walls = [[0, 0, 20, 0], [0, 0, 10, 2], [20, 0, 20, 15], [0, 0, 0, 15]]
    world = _bare_world(walls, [3.0, 0.3, np.pi])
    nearest = np.inf
    for _ in range(2000):
        world.step(speed_mps, 0.0)
        nearest = min(nearest, float(point_segment_distance(world.pose[:2], np.array(walls, float)).min()))
    assert nearest > 0.1
    assert 0.0 < world.pose[1] < 0.2 * world.pose[0]  # still inside the wedge
