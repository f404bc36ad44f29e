"""The waypoint controller: actions inside the box, turns toward the route, finishes."""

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
