"""The physical world: static wall segments and a unicycle robot in a pymunk space.

The robot is a circle driven through a kinematic *control body* joined by a
``PivotJoint`` (``max_bias = 0``, bounded ``max_force``) and a ``GearJoint``, the
pattern of pymunk's ``examples/tank.py``: the joints only match velocities with bounded
force, so contacts with the (infinitely heavy) walls always win. Each control period is
split into sub-steps of at most :data:`MAX_SUBSTEP_S`; within one, a robot pushed into a
wall sinks into it by up to ~5 cm at the top speed (5 m/s), which is why the schema asks
for a radius of at least ``MIN_ROBOT_RADIUS_M`` (0.1 m): then it never tunnels, at any
speed in the action box.

Within a control period the commanded motion follows the paper's eq. 2: the heading turns
by ``omega * dt`` and the translation ``v * dt`` is along the *new* heading. In free space
the robot achieves this exactly; against a wall it slides or stops.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from envs.camera import wrap_heading
from scenarios.schema import Scenario
from scenarios.wall_geometry import WALL_RADIUS_M

#: Longest physics sub-step, seconds (1 cm per sub-step at 1 m/s, far below the radius).
MAX_SUBSTEP_S = 0.01
#: Shape categories for queries: walls answer ray queries, the robot never does.
WALL_CATEGORY = 0b01
ROBOT_CATEGORY = 0b10
#: The walls' own filter: they collide with the robot.
WALL_SHAPE_FILTER = pymunk.ShapeFilter(categories=WALL_CATEGORY, mask=ROBOT_CATEGORY | WALL_CATEGORY)
#: Pass to every ray query (pymunk 7 queries see sensors too): walls only.
WALL_QUERY_FILTER = pymunk.ShapeFilter(categories=WALL_CATEGORY, mask=WALL_CATEGORY)

_ROBOT_MASS_KG = 1.0
# Bounded so that wall contacts beat the drive; large enough to reach any commanded
# speed within one sub-step (1000 N on 1 kg: 10 m/s per 10 ms sub-step).
_DRIVE_MAX_FORCE_N = 1000.0
_TURN_MAX_TORQUE_NM = 1000.0


def _clear_of_walls(velocity: tuple[float, float], normals: list[tuple[float, float]]) -> tuple[float, float]:
    """``velocity`` (m/s, world frame) less what would drive into the walls of the unit
    contact ``normals`` (from the robot towards each wall): itself when it drives into
    none, else its slide along the one wall whose slide leaves every other wall alone,
    else zero (wedged between walls that face each other, as in a door narrower than the
    robot: the drive's bounded force, which the walls beat, moves it from there)."""

    def clear(v: tuple[float, float]) -> bool:
        return all(v[0] * nx + v[1] * ny <= 1e-12 for nx, ny in normals)

    if clear(velocity):
        return velocity
    for nx, ny in normals:
        into = velocity[0] * nx + velocity[1] * ny
        if into > 0.0:
            slide = (velocity[0] - into * nx, velocity[1] - into * ny)
            if clear(slide):
                return slide
    return (0.0, 0.0)


class World:
    """A fresh pymunk space for one episode.

    Args:
        scenario: the validated scenario (walls, robot radius, ``dt_s``).
        start_pose: ``(3,)`` ``[x_m, y_m, heading_rad]`` world frame; defaults to the
            scenario's start pose.

    Attributes:
        space: the ``pymunk.Space``.
        wall_shapes: one static ``pymunk.Segment`` per scenario wall, in order; each
            shape's ``wall_index`` attribute names its wall.
    """

    def __init__(self, scenario: Scenario, start_pose: np.ndarray | None = None) -> None:
        pose = scenario.robot.start_pose if start_pose is None else np.asarray(start_pose, float)
        self.dt_s = float(scenario.dt_s)
        self.n_substeps = max(1, math.ceil(self.dt_s / MAX_SUBSTEP_S - 1e-9))
        self.radius_m = float(scenario.robot.radius_m)

        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        self.wall_shapes: list[pymunk.Segment] = []
        for i, (x0, y0, x1, y1) in enumerate(scenario.walls_array):
            seg = pymunk.Segment(space.static_body, (x0, y0), (x1, y1), WALL_RADIUS_M)
            seg.friction = 0.0  # frictionless: the robot slides along walls, never spins
            seg.elasticity = 0.0
            seg.filter = WALL_SHAPE_FILTER
            seg.wall_index = i
            self.wall_shapes.append(seg)
        space.add(*self.wall_shapes)

        robot = pymunk.Body(_ROBOT_MASS_KG, pymunk.moment_for_circle(_ROBOT_MASS_KG, 0.0, self.radius_m))
        robot.position = (float(pose[0]), float(pose[1]))
        robot.angle = float(pose[2])
        circle = pymunk.Circle(robot, self.radius_m)
        circle.friction = 0.0
        circle.elasticity = 0.0
        circle.filter = pymunk.ShapeFilter(categories=ROBOT_CATEGORY, mask=WALL_CATEGORY)
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        control.position = robot.position
        control.angle = robot.angle
        pivot = pymunk.PivotJoint(control, robot, (0.0, 0.0), (0.0, 0.0))
        pivot.max_bias = 0.0
        pivot.max_force = _DRIVE_MAX_FORCE_N
        gear = pymunk.GearJoint(control, robot, 0.0, 1.0)
        gear.max_bias = 0.0
        gear.max_force = _TURN_MAX_TORQUE_NM
        space.add(robot, circle, control, pivot, gear)

        self.space = space
        self._robot = robot
        self._control = control

    @property
    def pose(self) -> np.ndarray:
        """``(3,)`` float64 true pose ``[x_m, y_m, heading_rad]``, heading wrapped to (-pi, pi]."""
        x, y = self._robot.position
        return np.array([x, y, wrap_heading(self._robot.angle)], dtype=np.float64)

    def in_contact(self) -> bool:
        """True when the robot touches a wall."""
        return len(self.contact_normals()) > 0

    def contact_normals(self) -> list[tuple[float, float]]:
        """Unit normals ``(nx, ny)`` of the robot's wall contacts, from the robot towards
        the wall (world frame); empty when it touches none."""
        normals = []

        def collect(arb: pymunk.Arbiter) -> None:
            if arb.contact_point_set.points:
                n = arb.contact_point_set.normal
                normals.append((float(n.x), float(n.y)))

        self._robot.each_arbiter(collect)
        return normals

    def step(self, speed_mps: float, turn_rate_radps: float) -> bool:
        """Advance one control period ``dt_s`` under command ``(v, omega)``; True if a wall was touched."""
        heading_new = self._robot.angle + turn_rate_radps * self.dt_s
        velocity = (speed_mps * math.cos(heading_new), speed_mps * math.sin(heading_new))
        self._control.position = self._robot.position
        self._control.angle = self._robot.angle
        self._control.velocity = velocity
        self._control.angular_velocity = turn_rate_radps
        normals = self.contact_normals()
        collided = len(normals) > 0
        # pymunk integrates positions with the previous sub-step's velocity; starting the
        # period at the commanded velocity makes it follow eq. 2 exactly. Against walls,
        # the part of it that no wall opposes: turning, sliding and backing away are then
        # carried out at once, not a sub-step late, and nothing drives into a wall before
        # the contacts can stop it.
        self._robot.velocity = _clear_of_walls(velocity, normals)
        self._robot.angular_velocity = turn_rate_radps  # frictionless: no wall opposes a turn
        h = self.dt_s / self.n_substeps
        for _ in range(self.n_substeps):
            self.space.step(h)
            collided = collided or self.in_contact()
        return collided
