"""The waypoint controller and the route's progress: waypoints reached in order (several at
once, one exactly at the arrival radius), actions inside the box, turns toward the route,
finishes."""

from __future__ import annotations

import numpy as np
import pytest

from envs.route_progress import RouteProgress
from scenarios.route import RouteController
from scenarios.schema import builtin_scenario


def test_progress_advances_in_order_only() -> None:
    p = RouteProgress(np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]), 0.2)
    assert p.update(np.array([2.0, 0.0])) == 0  # the second waypoint does not count first
    assert p.update(np.array([1.1, 0.0])) == 1
    assert p.update(np.array([2.0, 0.1])) == 2 and not p.done
    assert p.update(np.array([3.0, 0.0])) == 3 and p.done


def test_controller_turns_toward_the_target_and_stays_in_the_box() -> None:
    s = builtin_scenario("Corridor")  # first waypoint straight ahead (+x) of the start
    ctrl = RouteController(s)
    high = np.array([s.actions.max_speed_mps, s.actions.max_turn_rate_radps], dtype=np.float32)
    ahead = ctrl.action(np.array([1.0, 1.0, 0.0]))
    assert ahead.dtype == np.float32 and ahead.shape == (2,)
    assert ahead[0] == pytest.approx(s.route.speed_mps, rel=0.05) and abs(ahead[1]) < 0.2
    left = ctrl.action(np.array([1.0, 1.0, -1.0]))  # target is to the left: turn CCW
    assert left[1] > 0.5 and left[0] < ahead[0]
    behind = ctrl.action(np.array([1.0, 1.0, np.pi]))  # target behind: turn on the spot
    assert behind[0] == 0.0 and abs(behind[1]) == pytest.approx(high[1])
    assert np.all(np.abs(behind) <= high)


def test_controller_done_returns_zero_action_and_rejects_bad_pose() -> None:
    s = builtin_scenario("Corridor")
    ctrl = RouteController(s)
    for w in s.waypoints_array:
        ctrl.action(np.array([w[0], w[1], 0.0]))
    assert ctrl.done and ctrl.waypoint_index == s.waypoints_array.shape[0]
    assert np.array_equal(ctrl.action(np.array([1.0, 1.0, 0.0])), np.zeros(2, dtype=np.float32))
    with pytest.raises(ValueError, match=r"true_pose must be a finite \(3,\)"):
        ctrl.action(np.array([1.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match=r"true_pose must be a finite \(3,\)"):
        ctrl.action(np.zeros(2))


def _pure_pursuit(pose, origin, goal, speed=0.5, lookahead=0.6, turn_max=1.5):
    """The module docstring's law, written out: look-ahead point on the leg, then
    omega = clip(2 v / lookahead * alpha), v = v_route * max(cos alpha, 0)."""
    origin, goal = np.asarray(origin, float), np.asarray(goal, float)
    leg = goal - origin
    length = np.hypot(*leg)
    along = np.dot(pose[:2] - origin, leg) / length + lookahead
    target = goal if along >= length else origin + max(along, 0.0) / length * leg
    alpha = np.angle(np.exp(1j * (np.arctan2(target[1] - pose[1], target[0] - pose[0]) - pose[2])))
    return speed * max(np.cos(alpha), 0.0), float(np.clip(2.0 * speed / lookahead * alpha, -turn_max, turn_max))


@pytest.mark.parametrize(
    ("pose", "note"),
    [
        ((1.0, 1.0, 0.0), "on the leg at its start"),
        ((4.0, 0.5, 0.3), "off the leg: aims at the look-ahead point, unclipped turn"),
        ((0.0, 1.5, 0.0), "before the leg's start: aims at the start, not behind it"),
        ((7.8, 1.3, 0.0), "look-ahead beyond the goal: aims at the goal"),
        ((4.0, 0.5, -3.0), "target 3.75 rad to the left is 2.53 rad to the right: turns clockwise"),
    ],
)
def test_controller_follows_the_pure_pursuit_law(pose, note) -> None:
    s = builtin_scenario("Corridor")  # speed 0.5 m/s, look-ahead 0.6 m, start (1, 1), first waypoint (8, 1.1)
    assert (s.route.speed_mps, s.route.lookahead_m, s.actions.max_turn_rate_radps) == (0.5, 0.6, 1.5)
    pose = np.array(pose)
    v, omega = RouteController(s).action(pose)
    want_v, want_omega = _pure_pursuit(pose, s.robot.start_xy_m, s.waypoints_array[0])
    assert (v, omega) == (pytest.approx(want_v, abs=1e-6), pytest.approx(want_omega, abs=1e-6)), note


def test_controller_hand_values_and_the_second_leg() -> None:
    s = builtin_scenario("Corridor")
    ctrl = RouteController(s)
    # Aiming at the goal (8, 1.1) from (7.8, 1.3): 45 degrees to the right.
    v, omega = ctrl.action(np.array([7.8, 1.3, 0.0]))
    assert v == pytest.approx(0.5 * np.cos(np.pi / 4), abs=1e-6)
    assert omega == pytest.approx(-2.0 * 0.5 / 0.6 * np.pi / 4, abs=1e-6)
    assert ctrl.action(np.array([4.0, 0.5, -3.0]))[1] == pytest.approx(-1.5)  # clipped, clockwise
    # At the first waypoint the next leg starts there: (8, 1.1) -> (14.8, 0.9).
    pose = np.array([8.0, 1.1, 0.2])
    v, omega = ctrl.action(pose)
    assert ctrl.waypoint_index == 1
    want_v, want_omega = _pure_pursuit(pose, s.waypoints_array[0], s.waypoints_array[1])
    assert (v, omega) == (pytest.approx(want_v, abs=1e-6), pytest.approx(want_omega, abs=1e-6))


def test_route_progress_passes_every_waypoint_within_the_radius_at_once() -> None:
    # Waypoints 0 and 1 lie 0.05 m and 0.05 m from (1.05, 0), both inside the 0.2 m radius:
    # one update passes both ("every waypoint (in order) within the arrival radius").
    p = RouteProgress(np.array([[1.0, 0.0], [1.1, 0.0], [3.0, 0.0]]), 0.2)
    assert p.update(np.array([1.05, 0.0])) == 2
    # The last two at once end the route.
    q = RouteProgress(np.array([[1.0, 0.0], [3.0, 0.0], [3.1, 0.0]]), 0.2)
    assert q.update(np.array([1.0, 0.0])) == 1
    assert q.update(np.array([3.05, 0.0])) == 3 and q.done


def test_route_progress_counts_a_waypoint_exactly_at_the_radius_as_reached() -> None:
    # hypot(0.5, 0) is exactly 0.5: "within" is <=, the same rule as the schema's
    # route.arrival_radius_m check ("reach <= arrival_radius_m" counts as done at reset).
    p = RouteProgress(np.array([[1.0, 0.0], [5.0, 0.0]]), 0.5)
    assert p.update(np.array([0.5, 0.0])) == 1
