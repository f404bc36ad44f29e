"""Route bookkeeping shared by the environment and :class:`scenarios.route.RouteController`.

The current waypoint advances once the robot's true position comes within
``route.arrival_radius_m`` of it, strictly in order; the route is done after the last.
The environment terminates an episode on that event.
"""

from __future__ import annotations

import numpy as np


class RouteProgress:
    """Which waypoint of the route is next.

    Args:
        waypoints: ``(P, 2)`` world metres, ``P >= 1``.
        arrival_radius_m: distance at which a waypoint counts as reached.
    """

    def __init__(self, waypoints: np.ndarray, arrival_radius_m: float) -> None:
        self.waypoints = np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
        self.arrival_radius_m = float(arrival_radius_m)
        self.index = 0

    @property
    def done(self) -> bool:
        """True once the last waypoint has been reached."""
        return self.index >= self.waypoints.shape[0]

    def update(self, xy: np.ndarray) -> int:
        """Advance past every waypoint (in order) within the arrival radius of ``xy (2,)``."""
        while not self.done and np.hypot(*(self.waypoints[self.index] - xy)) <= self.arrival_radius_m:
            self.index += 1
        return self.index
