"""The Gymnasium environment: a unicycle robot seeing a textured indoor world through a strip."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import cv2
import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike

from envs.blur import add_sensor_noise, blur_length_px, motion_blur, to_uint8
from envs.camera import CameraModel, finite_pose, holds_boolean, wrap_angle, wrap_heading
from envs.route_progress import RouteProgress
from envs.textures import WorldTextures, build_textures
from envs.visibility import Visible, VisibilityOracle
from envs.world import World
from scenarios.schema import (
    Scenario,
    parse_scenario,
    scenario_file,
    scenario_for,
)
from scenarios.wall_geometry import (
    WALL_RADIUS_M,
    free_space_unbounded,
    outside_walls_extent,
    point_segment_distance,
    robot_can_reach,
    same_free_region,
)

_TOPDOWN_WIDTH_PX = 480
_TOPDOWN_MARGIN_PX = 12
#: Relative slack past the action box still accepted (and clipped): float32 rounding.
_ACTION_ROUNDING = 1e-6
#: Floor of the per-frame lighting gain: a draw of N(1, gain_std^2) can be negative,
#: which would black the frame out.
MIN_LIGHTING_GAIN = 0.1
#: The keys ``reset(options=...)`` understands; any other key is refused.
RESET_OPTIONS = ("start_pose",)
#: ``info``'s ``visible_*`` arrays: ``(key, envs.visibility.Visible field, pad_visible's fill)``.
VISIBLE_FIELDS = (
    ("visible_ids", "ids", -1),
    ("visible_bearings_rad", "bearings_rad", np.nan),
    ("visible_columns_px", "columns_px", np.nan),
    ("visible_ranges_m", "ranges_m", np.nan),
    ("visible_contrast", "contrast", np.nan),
    ("visible_polarity", "polarity", 0),
)


def resolve_scenario(scenario: Scenario | str | Path) -> Scenario:
    """A :class:`Scenario` from itself, a name (``"Office"``, ``"Office-images-x8"``:
    :data:`scenarios.schema.SCENARIO_NAMES`) or a TOML path.

    A ``Scenario`` object is validated again (``ScenarioError`` naming the field): one
    made by ``model_copy(update=...)`` or ``model_construct`` skipped validation."""
    if isinstance(scenario, Scenario):
        return parse_scenario(scenario.model_dump(), f"Scenario {scenario.name!r}")
    if isinstance(scenario, (str, Path)):
        return scenario_for(scenario)
    raise TypeError(
        f"scenario must be a Scenario, a scenario name (scenarios.schema.SCENARIO_NAMES) or a TOML path, "
        f"got {type(scenario).__name__}"
    )


class BearingSlamEnv(gym.Env):
    """
    ## Description

    A unicycle robot drives through a 2-D indoor world (pymunk) whose walls carry
    procedural gray panels, and sees it through a forward-looking camera that renders a
    thin grayscale strip (pyrender, headless). Every vertical panel boundary and every wall
    corner is a landmark with a known world position. The environment simulates the sensing
    of bearing-only SLAM after Kwok & Rad (2006): the observation is only what a robot
    would have, a camera strip and noisy odometry; the ground truth is in `info`.

    The true motion follows the paper's eq. 2 (the translation uses the *new* heading):
    `phi' = phi + omega dt`, `x' = x + v dt cos(phi')`, `y' = y + v dt sin(phi')`, with
    walls stopping the robot. The reported odometry is the motion the robot *achieved* over
    the step, inverted through eq. 2, plus noise; integrating noise-free odometry
    (`info["true_odometry"]`) with eq. 2 reproduces the true pose except on collision steps.

    ## Action Space

    `Box([-v_max, -omega_max], [v_max, omega_max], (2,), float32)`: commanded speed
    `v` (m/s, along the heading) and turn rate `omega` (rad/s, counter-clockwise). Limits
    come from the scenario's `[actions]`. An action outside the box, NaN or inf entries,
    or a shape other than `(2,)` raise `ValueError`; one beyond the box by no more than
    float32 rounding (a relative 1e-6) is clipped to it.

    ## Observation Space

    A `Dict`:

    | Key        | Space                                   | Meaning                                                  |
    |------------|-----------------------------------------|----------------------------------------------------------|
    | `strip`    | `Box(0, 255, (H, W), uint8)`            | grayscale camera strip, row 0 on top, column 0 left      |
    | `odometry` | `Box(-inf, inf, (2,), float32)`         | measured `(v m/s, omega rad/s)` over the last step       |

    `H x W` is the scenario camera's `height_px x width_px` (default 32 x 320). The strip
    carries motion blur along rows (a centred box of `|omega| * exposure_s * focal_px`
    pixels), a per-frame lighting gain `N(1, noise.gain_std^2)` floored at 0.1 (off by
    default) and additive Gaussian sensor noise (`noise.pixel_std` gray levels), unless
    disabled by the arguments below (`sensor_noise=False` removes gain and noise).
    Odometry noise std is `prop * |value| + const` for each of speed and turn rate
    (`[noise]`). At reset the odometry is `(0, 0)`.

    ## Info

    | Key                    | Shape / type  | Meaning                                                          |
    |------------------------|---------------|------------------------------------------------------------------|
    | `pose`                 | `(3,)` f64    | true world pose `[x_m, y_m, phi_rad]`, phi wrapped to (-pi, pi] |
    | `visible_ids`          | `(K,)` int64  | landmarks in view, depth <= max range, not occluded (by id)      |
    | `visible_bearings_rad` | `(K,)` f64    | their true robot-frame bearings (positive left)                  |
    | `visible_columns_px`   | `(K,)` f64    | their continuous image columns (`envs.camera` convention)        |
    | `visible_ranges_m`     | `(K,)` f64    | their distances from the camera                                  |
    | `visible_contrast`     | `(K,)` f64    | gray step across each edge at camera height (0: seen, no edge)   |
    | `visible_polarity`     | `(K,)` int8   | +1 brighter to the right of the edge, -1 darker, 0 none          |
    | `collision`            | `bool`        | the robot touched a wall during the step                         |
    | `true_odometry`        | `(2,)` f64    | achieved `(v, omega)` inverted through eq. 2, noise-free         |
    | `blur_px`              | `float`       | motion-blur length applied to this strip, pixels                 |
    | `route_index`          | `int`         | next waypoint of the scenario's route (`P` when done)            |
    | `step`                 | `int`         | steps since reset                                                |
    | `visible_count`        | `int`         | `K`; only with `pad_visible=True`                                |

    `K` varies from step to step, so by default the `visible_*` arrays change length, and
    Gymnasium's vector envs cannot stack them (`could not broadcast`, or, when a later
    sub-env sees a single landmark, its entry silently repeated to the first's length). With
    `pad_visible=True` every `visible_*` array has the fixed shape `(L,)` (`L` landmarks
    in the world, `K <= L`): the first `K` entries as above, the rest padding (ids `-1`,
    bearings, columns, ranges and contrast NaN, polarity 0), and `info["visible_count"]`
    is `K`. `gym.make_vec(id, num_envs)` sets it (the ids' vector entry point); with
    `vectorization_mode="sync"` or `"async"` (which `wrappers=` and `vector_kwargs=`
    need) pass `pad_visible=True` yourself. Read
    sub-env `i`'s landmarks as `info["visible_ids"][i, :info["visible_count"][i]]`.

    ## Rewards

    The environment is a sensing simulator, not a task: the reward is `0.0` per step, and
    `-1.0` on a step with a collision.

    ## Starting State

    The scenario's start pose (`[robot]`), or `options={"start_pose": [x, y, phi]}` in
    `reset` (the only option; any other key raises `ValueError`). A start pose must leave
    the robot clear of every wall and lie in the scenario start's region: one outside the
    walls, where the free space is not enclosed, one that walls separate from the
    scenario's start (inside a closed pillar or room), or one the robot cannot drive out
    of to the scenario's start (behind gaps narrower than the robot) raises `ValueError`.
    "Clear" is the robot's radius plus the walls' 1 cm skin; driven into a wall the robot
    comes to rest a little nearer (0.14 m from Office's north wall at 1 m/s, radius
    0.15 m), so such a pose is refused as a start. To save an episode and carry it on,
    `copy.deepcopy` or `pickle` the env: the copy continues bit for bit as the original
    would, unless the robot touches a wall when it is copied (pymunk does not copy its
    contacts; the continuations then part by about 1 cm). The textures (the map)
    are fixed by the scenario's `texture.seed`; the seed given to `reset` drives all
    noise, so it fully determines the episode.

    ## Episode End

    * Termination: the robot's true position has reached every waypoint of the scenario's
      route in order (the same rule as `scenarios.route.RouteController.done`); or, with
      `terminate_on_collision=True`, a collision.
    * Truncation: `scenario.max_episode_steps` steps. The env itself always truncates
      there, whatever id or wrapper made it; a built-in id also registers it as its
      `max_episode_steps` (Gymnasium's `TimeLimit`, same count). `Custom-v0` cannot (its
      scenario is given to `make`), so its `spec.max_episode_steps` is None: read the
      horizon as `env.unwrapped.scenario.max_episode_steps`. A `max_episode_steps=`
      given to `gym.make` sets Gymnasium's own `TimeLimit` (and `spec.max_episode_steps`)
      on top of the env's: the earlier of the two ends the episode, so a larger value
      does not lengthen it (`spec.max_episode_steps` then overstates the episode). To run
      longer, use a scenario (variant) with a larger `max_episode_steps`.

    ## Arguments

    ```python
    import gymnasium as gym
    import envs  # registers BearingSlam/<Name>-v0 for Corridor, Office, Loop, Hall, SymmetricRoom
    env = gym.make("BearingSlam/Office-v0", render_mode="rgb_array")
    env = gym.make("BearingSlam/Custom-v0", scenario="path/to/world.toml")
    ```

    `BearingSlamEnv(scenario, render_mode=None, *, motion_blur=True, sensor_noise=True,
    terminate_on_collision=False, pad_visible=False)`: `scenario` is a `Scenario`, a
    built-in name or a TOML path; `render_mode="rgb_array"` makes `render()` return a
    top-down view (walls in their panel grays, landmarks, visible ones in red, robot, field
    of view, route) above the current strip, at `metadata["render_fps"]` = 1 / `dt_s`
    frames a second (Gymnasium's `RecordVideo` wrapper needs `moviepy`, which this
    project does not install; `bearing-slam video` writes MP4 without it). `motion_blur=False` / `sensor_noise=False`
    give effect-free strips; `strip_without_effects()` renders the current pose without
    either. `pad_visible=True` gives the `visible_*` arrays a fixed length (see Info), for
    vector envs (`gym.make_vec`'s default mode sets it): without it the sub-envs' arrays
    differ in length, and a sync or async vector env fails at the first step where they
    do ("could not broadcast input array from shape ..."). `gym.make` and `gym.make_vec`
    pass these keywords on. A vector env's sub-envs
    each need a front-end of their own (`filter.vision.FrontEnd`), reset where a sub-env
    starts an episode (its `info["step"]` is 0).

    ## Attributes

    `scenario` (the validated `Scenario`), `camera` (`envs.camera.CameraModel`), `dt_s`,
    `walls` `(W, 4)` `[x0, y0, x1, y1]` metres, `landmark_ids` `(L,)` int64,
    `landmark_positions` `(L, 2)` world metres, `landmark_kinds` `(L,)` int8
    (`envs.textures.CORNER` / `PANEL_EDGE`), `textures` (the walls' panels).
    `visible_from(pose)` gives `info`'s `visible_*` arrays for any world-frame pose
    (occlusion included), for an estimator of your own.

    ## Version History

    * v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        scenario: Scenario | str | Path,
        render_mode: str | None = None,
        *,
        motion_blur: bool = True,
        sensor_noise: bool = True,
        terminate_on_collision: bool = False,
        pad_visible: bool = False,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        flags = {
            "motion_blur": motion_blur,
            "sensor_noise": sensor_noise,
            "terminate_on_collision": terminate_on_collision,
            "pad_visible": pad_visible,
        }
        for name, value in flags.items():
            # bool("False") is True: a string from a config file must not switch an effect on.
            if not isinstance(value, (bool, np.bool_)):
                raise TypeError(f"{name} must be a bool, got {value!r}")
        self.scenario: Scenario = resolve_scenario(scenario)
        self.render_mode = render_mode
        self.motion_blur = bool(motion_blur)
        self.sensor_noise = bool(sensor_noise)
        self.terminate_on_collision = bool(terminate_on_collision)
        self.pad_visible = bool(pad_visible)

        s = self.scenario
        self.camera: CameraModel = s.camera_model
        self.dt_s: float = float(s.dt_s)
        # A recorded video plays at the world's own rate (the class's 10 fps is dt_s = 0.1 s).
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.dt_s}
        self.walls: np.ndarray = s.walls_array
        source = scenario_file(scenario) if isinstance(scenario, (str, Path)) else None
        self.textures: WorldTextures = build_textures(s, None if source is None else str(source))
        self.landmark_ids: np.ndarray = self.textures.landmark_ids
        self.landmark_positions: np.ndarray = self.textures.landmark_positions
        self.landmark_kinds: np.ndarray = self.textures.landmark_kinds
        self._oracle = VisibilityOracle(self.camera, self.textures, self.walls, s.texture.background_gray)

        high = np.array([s.actions.max_speed_mps, s.actions.max_turn_rate_radps], dtype=np.float32)
        self.action_space = spaces.Box(-high, high, dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "strip": spaces.Box(0, 255, (self.camera.height_px, self.camera.width_px), dtype=np.uint8),
                "odometry": spaces.Box(-np.inf, np.inf, (2,), dtype=np.float32),
            }
        )
        self._renderer: Any = None  # created on first use, in the process that renders
        self._world: World | None = None
        self._progress: RouteProgress | None = None
        self._step = 0
        self._strip = np.zeros((self.camera.height_px, self.camera.width_px), dtype=np.uint8)
        self._visible: Visible | None = None
        self._topdown_base: np.ndarray | None = None

    # --- rendering -------------------------------------------------------------------

    def _clean_strip(self, pose: np.ndarray) -> np.ndarray:
        if self._renderer is None:
            from envs.renderer import StripRenderer  # lazy: pyrender/OpenGL load only when rendering

            t = self.scenario.texture
            self._renderer = StripRenderer(
                self.camera, self.walls, self.textures, self.scenario.wall_height_m,
                t.floor_gray, t.ceiling_gray, t.background_gray,
            )
        return self._renderer.render(pose)

    def _observed_strip(self, pose: np.ndarray, turn_rate_radps: float) -> tuple[np.ndarray, float]:
        strip = self._clean_strip(pose).astype(np.float32)
        blur = blur_length_px(turn_rate_radps, self.scenario.noise.exposure_s, self.camera.focal_px)
        if self.motion_blur:
            strip = motion_blur(strip, blur)
        if self.sensor_noise:
            if self.scenario.noise.gain_std > 0.0:  # no draw otherwise: same streams as before
                gain = 1.0 + self.scenario.noise.gain_std * self.np_random.standard_normal()
                strip = strip * np.float32(max(gain, MIN_LIGHTING_GAIN))
            strip = add_sensor_noise(strip, self.scenario.noise.pixel_std, self.np_random)
        return to_uint8(strip), (blur if self.motion_blur else 0.0)

    def strip_without_effects(self) -> np.ndarray:
        """``(H, W)`` uint8 strip of the current true pose with neither blur nor noise."""
        if self._world is None:
            raise RuntimeError("call reset() before strip_without_effects()")
        return self._clean_strip(self._world.pose)

    def visible_from(self, pose: ArrayLike) -> dict[str, np.ndarray]:
        """The landmarks the camera would see from a world-frame ``pose`` ``(3,)``
        ``[x_m, y_m, heading_rad]`` (any finite heading, wrapped first), as the env finds
        them for ``info``: in view, not deeper than the far plane, not hidden by a wall.
        For an estimator of your own that predicts what a hypothesised pose sees; the
        robot does not move and no random stream is drawn from.

        Returns:
            ``info``'s ``visible_*`` arrays for that pose, ``(K,)`` each, never padded:
            ``visible_ids`` int64, ``visible_bearings_rad``, ``visible_columns_px``,
            ``visible_ranges_m`` (metres), ``visible_contrast`` (gray levels) float64,
            ``visible_polarity`` int8.

        Raises:
            RuntimeError: before ``reset()``.
            ValueError: ``pose`` not three finite numbers.
        """
        if self._world is None:
            raise RuntimeError("call reset() before visible_from()")
        p = finite_pose(pose)
        if p is None:
            raise ValueError(f"pose must be three finite numbers [x_m, y_m, heading_rad], got {pose!r}")
        # Wrapped exactly: a heading of 1e17 rad, bearings taken off it, loses every digit.
        p = np.array([p[0], p[1], wrap_heading(p[2])])
        return self._visible_arrays(self._oracle.visible(self._world.space, p), pad=False)

    # --- gymnasium API ---------------------------------------------------------------

    def _info(self, pose: np.ndarray, collision: bool, true_odometry: np.ndarray, blur_px: float) -> dict[str, Any]:
        assert self._world is not None and self._progress is not None
        vis = self._oracle.visible(self._world.space, pose)
        self._visible = vis
        # Copies, as for the pose: a caller changing them must not change what render() draws.
        info = {
            "pose": pose.copy(),
            **self._visible_arrays(vis, pad=self.pad_visible),
            "collision": bool(collision),
            "true_odometry": true_odometry.copy(),
            "blur_px": float(blur_px),
            "route_index": int(self._progress.index),
            "step": int(self._step),
        }
        if self.pad_visible:
            info["visible_count"] = int(vis.ids.size)
        return info

    def _visible_arrays(self, vis: Visible, pad: bool) -> dict[str, np.ndarray]:
        """``info``'s ``visible_*`` arrays of ``vis`` (``VISIBLE_FIELDS``): copies ``(K,)``,
        or with ``pad`` ``(L,)`` each, its fill after the first K."""
        arrays = {}
        for key, field, fill in VISIBLE_FIELDS:
            values = getattr(vis, field)
            if pad:
                arrays[key] = np.full(self.landmark_ids.shape, fill, dtype=values.dtype)
                arrays[key][: values.size] = values
            else:
                arrays[key] = values.copy()
        return arrays

    def _start_pose(self, options: dict[str, Any] | None) -> np.ndarray:
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"options must be a dict (e.g. {{'start_pose': [x_m, y_m, phi_rad]}}), got {options!r}")
        unknown = sorted(map(repr, set(options or ()) - set(RESET_OPTIONS)))
        if unknown:
            raise ValueError(f"options has unknown key(s) {', '.join(unknown)}; the keys reset() takes are {list(RESET_OPTIONS)}")
        if not options or options.get("start_pose") is None:
            return self.scenario.robot.start_pose
        raw = options["start_pose"]
        pose = finite_pose(raw)
        if pose is None:
            raise ValueError(f"options['start_pose'] must be a finite (3,) [x_m, y_m, phi_rad], got {raw!r}")
        xy = pose[:2].tolist()
        # Too near a wall first: a pose on an outer wall lies on the walls' extent's edge.
        with np.errstate(over="ignore"):
            gap = point_segment_distance(pose[:2], self.walls)
        need = self.scenario.robot.radius_m + WALL_RADIUS_M
        if gap.min() < need:
            raise ValueError(
                f"options['start_pose'] {xy} is {gap.min():.3f} m from walls[{int(gap.argmin())}]; "
                f"the robot needs {need:.3f} m"
            )
        if outside_walls_extent(pose[:2], self.walls):
            raise ValueError(f"options['start_pose'] {xy} lies outside the walls' extent")
        if free_space_unbounded(pose[:2], self.walls):
            raise ValueError(
                f"options['start_pose'] {xy} is not enclosed by the walls: a path from it crossing no wall "
                "leaves the world"
            )
        start = self.scenario.robot.start_xy_m
        if not same_free_region(start, pose[:2], self.walls):
            raise ValueError(
                f"options['start_pose'] {xy} lies in another enclosed region than the scenario's start "
                f"{list(start)} (inside a pillar or a closed room): walls separate it from the route"
            )
        if not robot_can_reach(start, pose[:2], self.walls, self.scenario.robot.radius_m):
            # The region is the start's, but the robot does not fit through its way out.
            raise ValueError(
                f"options['start_pose'] {xy} cannot reach the scenario's start {list(start)}: every path "
                f"passes a gap narrower than the {2.0 * need:.3f} m the robot needs"
            )
        # As visible_from wraps it: the same [x, y, heading] faces the same way in both.
        return np.array([pose[0], pose[1], wrap_heading(pose[2])])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start an episode: ``(obs, info)`` at the scenario's start pose or
        ``options["start_pose"]`` ``[x m, y m, phi rad]`` (world frame); odometry ``(0, 0)``.

        ``seed`` seeds ``self.np_random``, which drives every noise of the episode.

        Raises:
            ValueError: ``options`` not a dict, an unknown key, or a start pose that is not
                a finite ``(3,)`` or not a reachable free pose (see Starting State).
        """
        start = self._start_pose(options)  # before seeding: a rejected reset changes nothing
        super().reset(seed=seed)
        self._world = World(self.scenario, start)
        self._progress = RouteProgress(self.scenario.waypoints_array, self.scenario.route.arrival_radius_m)
        self._step = 0
        pose = self._world.pose
        self._progress.update(pose[:2])
        self._strip, blur = self._observed_strip(pose, 0.0)
        obs = {"strip": self._strip.copy(), "odometry": np.zeros(2, dtype=np.float32)}
        return obs, self._info(pose, False, np.zeros(2), blur)

    def _validated_action(self, action: Any) -> np.ndarray:
        try:
            a = np.asarray(action)
        except (TypeError, ValueError):  # ragged nesting
            raise ValueError(f"action must be numeric [v_mps, omega_radps] of shape (2,), got {action!r}") from None
        if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
            raise ValueError(f"action must be numeric [v_mps, omega_radps], got dtype {a.dtype}")
        if holds_boolean(action):  # [True, 0.0] is float64 [1.0, 0.0] to numpy: it would drive at 1 m/s
            raise ValueError(f"action must be numeric [v_mps, omega_radps], got a boolean in {action!r}")
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,) [v_mps, omega_radps], got shape {a.shape}")
        a = a.astype(np.float64)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action contains NaN or inf: {a.tolist()}")
        high = self.action_space.high.astype(np.float64)
        # The box is float32: a float64 action at a bound may round just past it.
        if np.any(np.abs(a) > high * (1.0 + _ACTION_ROUNDING)):
            raise ValueError(
                f"action {a.tolist()} is outside the action space: v_mps must be in "
                f"[{-high[0]:g}, {high[0]:g}] and omega_radps in [{-high[1]:g}, {high[1]:g}] "
                "(the scenario's [actions])"
            )
        return np.clip(a, -high, high)

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Drive one ``dt_s`` with ``action`` ``(2,)`` ``[v m/s, omega rad/s]``: returns
        ``(obs, reward, terminated, truncated, info)`` (see the class docstring).

        Raises:
            RuntimeError: before ``reset()``.
            ValueError: an action that is not numeric ``(2,)``, holds NaN or inf, or lies
                outside the action space beyond float32 rounding.
        """
        if self._world is None or self._progress is None:
            raise RuntimeError("call reset() before step()")
        v_cmd, omega_cmd = self._validated_action(action)
        before = self._world.pose
        collision = self._world.step(float(v_cmd), float(omega_cmd))
        after = self._world.pose
        self._step += 1

        # Eq. 2 inverted: the turn is the heading change, the speed the displacement along
        # the new heading (the lateral part, nonzero only when sliding on a wall, is lost).
        omega = float(wrap_angle(after[2] - before[2])) / self.dt_s
        v = ((after[0] - before[0]) * math.cos(after[2]) + (after[1] - before[1]) * math.sin(after[2])) / self.dt_s
        true_odometry = np.array([v, omega])
        n = self.scenario.noise
        std = np.array([n.speed_prop * abs(v) + n.speed_mps, n.turn_prop * abs(omega) + n.turn_radps])
        measured = (true_odometry + std * self.np_random.standard_normal(2)).astype(np.float32)

        self._strip, blur = self._observed_strip(after, omega)
        self._progress.update(after[:2])
        terminated = self._progress.done or (self.terminate_on_collision and collision)
        truncated = (not terminated) and self._step >= self.scenario.max_episode_steps
        obs = {"strip": self._strip.copy(), "odometry": measured}
        reward = -1.0 if collision else 0.0
        return obs, reward, bool(terminated), bool(truncated), self._info(after, collision, true_odometry, blur)

    # --- top-down view ---------------------------------------------------------------

    def _to_px(self, xy: np.ndarray) -> np.ndarray:
        lo, scale, height = self._topdown_frame
        p = (np.asarray(xy, dtype=np.float64) - lo) * scale
        return np.stack([p[..., 0] + _TOPDOWN_MARGIN_PX, height - _TOPDOWN_MARGIN_PX - p[..., 1]], axis=-1)

    def _build_topdown_base(self) -> np.ndarray:
        pts = self.walls.reshape(-1, 2)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        scale = (_TOPDOWN_WIDTH_PX - 2 * _TOPDOWN_MARGIN_PX) / max(hi[0] - lo[0], 1e-6)
        height = int(math.ceil((hi[1] - lo[1]) * scale)) + 2 * _TOPDOWN_MARGIN_PX
        self._topdown_frame = (lo, scale, height)
        img = np.full((height, _TOPDOWN_WIDTH_PX, 3), 255, dtype=np.uint8)
        route = np.vstack([self.scenario.robot.start_xy_m, self.scenario.waypoints_array])
        cv2.polylines(img, [np.rint(self._to_px(route)).astype(np.int32)], False, (170, 225, 170), 1, cv2.LINE_AA)
        for seg, wt in zip(self.walls, self.textures.walls):
            a, b = self._to_px(seg[:2]), self._to_px(seg[2:])
            cv2.line(img, tuple(np.rint(a).astype(int)), tuple(np.rint(b).astype(int)), (0, 0, 0), 5, cv2.LINE_AA)
            cuts = wt.boundaries_texel / wt.image.shape[1]
            for k, g in enumerate(wt.grays):
                p0, p1 = a + cuts[k] * (b - a), a + cuts[k + 1] * (b - a)
                cv2.line(img, tuple(np.rint(p0).astype(int)), tuple(np.rint(p1).astype(int)), (int(g),) * 3, 3)
        for p in np.rint(self._to_px(self.landmark_positions)).astype(int):
            cv2.circle(img, tuple(p), 2, (60, 60, 200), -1)
        return img

    def render(self) -> np.ndarray | None:
        """Top-down view above the current strip, ``(h, 480, 3)`` uint8 RGB (``rgb_array`` mode)."""
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'")
            return None
        if self._topdown_base is None:
            self._topdown_base = self._build_topdown_base()
        img = self._topdown_base.copy()
        if self._world is not None:
            pose = self._world.pose
            scale = self._topdown_frame[1]
            centre = self._to_px(pose[:2])
            half = 0.5 * self.camera.hfov_rad
            reach = self.camera.max_range_m
            wedge = [centre] + [self._to_px(pose[:2] + reach * np.array([math.cos(pose[2] + d), math.sin(pose[2] + d)])) for d in (half, -half)]
            cv2.polylines(img, [np.rint(np.array(wedge)).astype(np.int32)], True, (240, 160, 40), 1, cv2.LINE_AA)
            if self._visible is not None:
                for p in np.rint(self._to_px(self.landmark_positions[self._visible.ids])).astype(int):
                    cv2.circle(img, tuple(p), 4, (230, 30, 30), -1)
            c = tuple(np.rint(centre).astype(int))
            cv2.circle(img, c, max(2, int(round(self.scenario.robot.radius_m * scale))), (40, 90, 230), -1, cv2.LINE_AA)
            nose = self._to_px(pose[:2] + 2.0 * self.scenario.robot.radius_m * np.array([math.cos(pose[2]), math.sin(pose[2])]))
            cv2.line(img, c, tuple(np.rint(nose).astype(int)), (0, 0, 0), 2, cv2.LINE_AA)
        strip_h = int(round(self.camera.height_px * _TOPDOWN_WIDTH_PX / self.camera.width_px))
        strip = cv2.resize(self._strip, (_TOPDOWN_WIDTH_PX, strip_h), interpolation=cv2.INTER_NEAREST)
        gap = np.full((4, _TOPDOWN_WIDTH_PX, 3), 255, dtype=np.uint8)
        return np.concatenate([img, gap, np.repeat(strip[:, :, None], 3, axis=2)], axis=0)

    def close(self) -> None:
        """Free the GL context (safe to call more than once)."""
        if self._renderer is not None:
            renderer, self._renderer = self._renderer, None
            renderer.close()
        super().close()

    # --- pickling (gym.make_vec async, copies): each process makes its own GL context ---

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
