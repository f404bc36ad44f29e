"""Turn a scenario's waypoint route into actions: a pure-pursuit style follower.

:class:`envs.route_progress.RouteProgress` (re-exported here) is the bookkeeping shared
with the environment, which terminates an episode when the route is done: the current
waypoint advances once the robot's true position comes within ``route.arrival_radius_m``
of it, strictly in order.

:class:`RouteController` steers toward a look-ahead point on the current leg of the
route: the heading error ``alpha`` gives ``omega = clip(2 v_route / lookahead * alpha)``
(the pure-pursuit curvature for small ``alpha``) and ``v = v_route * max(cos alpha, 0)``,
so it slows down for sharp turns and turns on the spot when the target is behind.
"""

from __future__ import annotations

import numpy as np

from envs.camera import wrap_angle
from envs.route_progress import RouteProgress
from scenarios.schema import Scenario

__all__ = ["RouteController", "RouteProgress"]


class RouteController:
    """Pure-pursuit style waypoint follower on the true pose.

    Args:
        scenario: supplies the route (waypoints, speed, arrival radius, look-ahead), the
            start position (the first leg starts there) and the action limits.

    ``action(true_pose)`` returns a ``(2,)`` float32 ``[v_mps, omega_radps]`` inside the
    action box; ``[0, 0]`` once :attr:`done`.
    """

    def __init__(self, scenario: Scenario) -> None:
        self._route = scenario.route
        self._progress = RouteProgress(scenario.waypoints_array, scenario.route.arrival_radius_m)
        self._start = np.asarray(scenario.robot.start_xy_m, dtype=np.float64)
        self._high = np.array(
            [scenario.actions.max_speed_mps, scenario.actions.max_turn_rate_radps], dtype=np.float32
        )
        self._turn_gain = 2.0 * self._route.speed_mps / self._route.lookahead_m

    @property
    def done(self) -> bool:
        """True once the last waypoint has been reached."""
        return self._progress.done

    @property
    def waypoint_index(self) -> int:
        """Index of the waypoint being driven to (``P`` when done)."""
        return self._progress.index

    def _target(self, xy: np.ndarray) -> np.ndarray:
        i = self._progress.index
        goal = self._progress.waypoints[i]
        origin = self._progress.waypoints[i - 1] if i > 0 else self._start
        leg = goal - origin
        length = float(np.hypot(*leg))
        if length < 1e-9:
            return goal
        along = float(np.dot(xy - origin, leg)) / length + self._route.lookahead_m
        return goal if along >= length else origin + max(along, 0.0) / length * leg

    def action(self, true_pose: np.ndarray) -> np.ndarray:
        """``(2,)`` float32 action for the true pose ``(3,)`` ``[x_m, y_m, heading_rad]``."""
        pose = np.asarray(true_pose, dtype=np.float64)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"true_pose must be a finite (3,) [x, y, phi], got {pose!r}")
        self._progress.update(pose[:2])
        if self.done:
            return np.zeros(2, dtype=np.float32)
        target = self._target(pose[:2])
        alpha = float(wrap_angle(np.arctan2(target[1] - pose[1], target[0] - pose[0]) - pose[2]))
        v = self._route.speed_mps * max(np.cos(alpha), 0.0)
        omega = self._turn_gain * alpha
        return np.clip(np.array([v, omega], dtype=np.float32), -self._high, self._high)
