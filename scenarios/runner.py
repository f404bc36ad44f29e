"""One scored episode: env + measurement source + filter + route controller.

``run_episode(EpisodeSpec) -> (record, log)`` builds the scenario's env, resets it with a
seed spawned from the episode's root ``SeedSequence``, drives the route with
``scenarios.route.RouteController`` on the *true* pose (the controller is the robot's
driver, not part of the estimator), feeds each frame's detections and the measured
odometry to the filter, and returns the flat score record (``scenarios.scoring``) and the
``EpisodeLog`` it was computed from.

Seeds: ``SeedSequence(spec.seed, spawn_key=(spec.seed_index,))`` is the episode's
sequence (equal to ``SeedSequence(spec.seed).spawn(n)[spec.seed_index]``, so the episodes
of a batch are independent streams of one root); it spawns, in this order, the env,
filter, controller and measurement-source children. Each child's first 32-bit word is
recorded (``env_seed`` is the integer passed to ``env.reset``). The route controller is
deterministic and draws nothing from its stream; the stream is still spawned and
recorded so that adding randomness to it later cannot shift the others.

Frames: the filter works in the frame of the robot's true start pose (paper eq. 1);
its estimates are mapped out to the world frame with that pose before logging.

Filter time per step is ``predict`` + ``update``; front-end time is the measurement
source; env time is ``env.step`` (physics and rendering). ``estimate()`` calls made only
for logging are not charged to the filter.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping

import numpy as np

from envs.camera import CameraModel, finite_pose, wrap_angle
from filter.genealogy import AncestryTracker
from filter.interface import (
    AMBIGUOUS,
    APPEARANCE_REJECTED,
    NEW_LANDMARK,
    REQUIRED_DIAGNOSTICS,
    SlamFilter,
    UpdateResult,
)
from filter.references import import_callable, is_reference
from scenarios.episode_log import EpisodeLog
from scenarios.schema import Scenario, scenario_for
from scenarios.scoring import LANDMARK_AGES_S, age_in_steps, score_from_log
from scenarios.sources import FrontEndSource, LabelledDetections, MeasurementSource, OracleSource

if TYPE_CHECKING:
    from filter.vision import FrontEndConfig

SOURCES = ("frontend", "oracle")
#: The ``FrontEndConfig`` fields only ``merge_ramps=True`` reads.
MERGE_RAMPS_FIELDS = ("ramp_floor", "max_ramp_px")


def parse_source(text: str) -> tuple[str, float, tuple[tuple[str, str], ...]]:
    """``(kind, correlation, frontend_fields)`` of a measurement-source name.

    ``frontend``; ``frontend:FIELD=VALUE[,FIELD=VALUE...]`` (the front-end with those
    ``filter.vision.FrontEndConfig`` fields changed, e.g. ``frontend:merge_ramps=true``);
    ``oracle`` (independent bearing noise); ``oracle:correlation=RHO`` (the oracle's noise
    an AR(1) process over the frames a landmark stays in view, RHO in [0, 1); see
    ``OracleSource``).

    ``frontend_fields`` are the changed fields as ``(field, value)`` pairs, each value
    spelled one way (``filter.config.canonical_spelling``), sorted, without those set to
    their default, so that equal front-ends make one name; empty for the oracle. A
    ``MERGE_RAMPS_FIELDS`` field changed without ``merge_ramps=true`` is refused (the
    front-end would not read it).

    Raises:
        ValueError: an unknown source or a malformed or out-of-range parameter.
    """
    if not isinstance(text, str):
        raise ValueError(f"measurement source must be a string, got {text!r}")
    kind, sep, param = text.partition(":")
    if kind not in SOURCES:
        raise ValueError(
            f"unknown measurement source {text!r}; choose one of {list(SOURCES)}, "
            "frontend:FIELD=VALUE,... or oracle:correlation=RHO"
        )
    if kind == "frontend":
        return kind, 0.0, _frontend_fields(text, param) if sep else ()
    if not sep:
        return kind, 0.0, ()
    name, eq, value = param.partition("=")
    try:
        rho = float(value) if name == "correlation" and eq else float("nan")
    except ValueError:
        rho = float("nan")
    if not 0.0 <= rho < 1.0:
        raise ValueError(f"measurement source {text!r}: expected oracle:correlation=RHO with RHO in [0, 1)")
    return kind, rho, ()


def _frontend_fields(text: str, param: str) -> tuple[tuple[str, str], ...]:
    """The canonical changed ``FrontEndConfig`` fields of ``frontend:FIELD=VALUE,...``."""
    from filter.config import canonically_spelled, replace_with_overrides
    from filter.vision import FrontEndConfig

    raw: dict[str, str] = {}
    for item in param.split(","):
        name, eq, value = item.partition("=")
        if not (eq and name.strip() and value.strip()) or name.strip() in raw:
            raise ValueError(
                f"measurement source {text!r}: expected frontend:FIELD=VALUE,... with each "
                f"FIELD a FrontEndConfig field given once, got {item!r}"
            )
        raw[name.strip()] = value
    default = FrontEndConfig()
    try:
        config = replace_with_overrides(default, raw)
    except ValueError as exc:
        raise ValueError(f"measurement source {text!r}: {exc}") from None
    changed = [name for name in raw if getattr(config, name) != getattr(default, name)]
    unread = [name for name in changed if name in MERGE_RAMPS_FIELDS and not config.merge_ramps]
    if unread:
        raise ValueError(f"measurement source {text!r}: {', '.join(unread)} is read only with merge_ramps=true")
    return tuple(sorted(canonically_spelled(FrontEndConfig, [(name, raw[name]) for name in changed])))


def source_name(kind: str, correlation: float, frontend_fields: tuple[tuple[str, str], ...] = ()) -> str:
    """The canonical name ``parse_source`` reads back (``oracle`` when uncorrelated,
    ``frontend`` when no front-end field differs from its default)."""
    if frontend_fields:
        return f"{kind}:" + ",".join(f"{name}={value}" for name, value in frontend_fields)
    return f"{kind}:correlation={correlation!r}" if correlation else kind


def frontend_config(source: str) -> FrontEndConfig:
    """The ``filter.vision.FrontEndConfig`` a measurement-source name describes (the
    defaults for ``frontend`` and the oracle, whose templates and noise follow it)."""
    from filter.config import replace_with_overrides
    from filter.vision import FrontEndConfig

    return replace_with_overrides(FrontEndConfig(), dict(parse_source(source)[2]))


#: Filters by name: ``(base preset, overrides applied on top)``. The ablation variants
#: switch off one modification of the paper each (README, The filters).
FILTER_VARIANTS: dict[str, tuple[str, dict[str, str]]] = {
    "standard": ("standard", {}),
    "modified": ("modified", {}),
    "modified-no-crossover": ("modified", {"crossover": "false"}),  # §4.1
    "modified-no-batch": ("modified", {"batch_update": "false"}),  # §4.2
    "modified-no-wq": ("modified", {"quality_exponent": "false"}),  # §4.3
    "modified-no-diversified": ("modified", {"association": "nearest"}),  # §5.2
    "modified-no-rescue": ("modified", {"diversified_rescue": "false"}),  # §5.2, a project option
    "modified-no-appearance": ("modified", {"appearance_gate": "false"}),  # §5 intro
    "modified-no-pair": ("modified", {"initialisation": "single"}),  # §6
    "modified-no-map-management": ("modified", {"map_management": "none"}),  # §7
    "fastslam2": ("fastslam2", {}),
}


def _canonical_overrides(overrides: Any) -> tuple[tuple[str, str], ...]:
    if isinstance(overrides, Mapping):
        items = overrides.items()
    elif isinstance(overrides, (str, bytes)) or not isinstance(overrides, Iterable):
        # A string would be read character by character ("got 'g'").
        raise TypeError(f"overrides must be a mapping or (field, value) pairs, got {type(overrides).__name__} {overrides!r}")
    else:
        items = tuple(overrides)
    out = []
    for item in items:
        if not (isinstance(item, tuple) and len(item) == 2):
            raise TypeError(f"overrides must be a mapping or (field, value) pairs, got {item!r}")
        name, value = item
        if not isinstance(name, str) or not name:
            raise TypeError(f"override field names must be non-empty strings, got {name!r}")
        out.append((name, str(value).strip()))
    names = [n for n, _ in out]
    if len(set(names)) != len(names):
        raise ValueError(f"an override field is given twice: {sorted(names)}")
    return tuple(sorted(out))


def overrides_from_text(text: str | None) -> tuple[tuple[str, str], ...]:
    """The ``(field, value)`` pairs of a recorded ``overrides`` text
    (``EpisodeSpec.overrides_text``; empty or None: none)."""
    return tuple(tuple(item.split("=", 1)) for item in str(text or "").split(";") if item)  # type: ignore[misc]


@dataclass(frozen=True)
class EpisodeSpec:
    """What to run. Frozen and hashable: the batch's resume key is built from it.

    Attributes:
        scenario: a built-in scenario name (``Office``, ...) or a path to a ``.toml`` file.
        filter: a name in ``FILTER_VARIANTS`` (``standard``, ``modified``, an ablation
            variant, ``fastslam2``), or ``module:function``, a ``FilterFactory`` of your
            own (``make_filter``).
        particles: number of particles ``N``.
        source: ``"frontend"`` (vision on the strips), ``"frontend:FIELD=VALUE,..."``
            (with those ``FrontEndConfig`` fields), ``"oracle"`` (true bearings + noise)
            or ``"oracle:correlation=RHO"`` (that noise AR(1) over the frames,
            ``parse_source``); stored in canonical form.
        overrides: filter-config fields set on top of the preset, as ``(field, value)``
            string pairs (a mapping is accepted and sorted).
        seed: root ``SeedSequence`` entropy (a non-negative integer).
        seed_index: which child of the root this episode uses (see the module docstring).
        max_steps: stop after this many env steps (``None``: the route or the scenario's
            ``max_episode_steps`` ends the episode).
        loaded_scenario: the scenario file's ``Scenario``, loaded where the batch was
            started (``run_batch`` sets it), so that a worker on another machine or in
            another folder runs that world rather than whatever its own path names; not
            part of the key. ``None``: the worker resolves ``scenario`` itself.

    The oracle's bearing noise std is the front-end's column sigma
    (``FrontEndConfig.column_sigma_px``, 0.5 px) at the image centre, one value for every
    detection, so both sources claim the same accuracy there (the front-end's sigma,
    propagated through the column, is smaller off centre: 0.75 of it at the borders of
    the default 60 degree camera).
    """

    scenario: str
    filter: str = "modified"
    particles: int = 500
    source: str = "frontend"
    overrides: tuple[tuple[str, str], ...] = field(default=())
    seed: int = 0
    seed_index: int = 0
    max_steps: int | None = None
    loaded_scenario: Scenario | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "overrides", _canonical_overrides(self.overrides))
        if not isinstance(self.scenario, str) or not self.scenario:
            raise ValueError(f"scenario must be a non-empty string, got {self.scenario!r}")
        if not isinstance(self.filter, str) or (self.filter not in FILTER_VARIANTS and not is_factory_reference(self.filter)):
            raise ValueError(
                f"unknown filter {self.filter!r}; choose one of {sorted(FILTER_VARIANTS)} or a module:function factory"
            )
        # Canonical, so that equal sources make equal resume keys.
        object.__setattr__(self, "source", source_name(*parse_source(self.source)))
        for name in ("particles", "seed", "seed_index"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise TypeError(f"{name} must be an integer, got {value!r}")
        if self.particles < 1:
            raise ValueError(f"particles must be >= 1, got {self.particles}")
        if self.seed < 0 or self.seed_index < 0:
            raise ValueError(f"seed and seed_index must be >= 0, got {self.seed}, {self.seed_index}")
        cap = self.max_steps
        if cap is not None and (isinstance(cap, bool) or not isinstance(cap, (int, np.integer)) or cap < 1):
            raise ValueError(f"max_steps must be an integer >= 1 or None, got {self.max_steps!r}")
        if any(name == "n_particles" for name, _ in self.overrides):
            raise ValueError("set the particle count with particles (--particles), not an n_particles override")

    @property
    def overrides_text(self) -> str:
        """``field=value`` pairs joined by ``;`` (sorted), as recorded (``overrides_from_text``
        reads it back)."""
        return ";".join(f"{k}={v}" for k, v in self.overrides)

    def seed_sequence(self) -> np.random.SeedSequence:
        """``SeedSequence(seed, spawn_key=(seed_index,))``: the episode's root, which the
        runner spawns into the env, filter, controller and source streams."""
        return np.random.SeedSequence(int(self.seed), spawn_key=(int(self.seed_index),))


# ----------------------------------------------------------------------- building


def _make_env(scenario: Any) -> Any:
    import gymnasium as gym

    import envs  # noqa: F401  (registers the BearingSlam ids)

    return gym.make("BearingSlam/Custom-v0", scenario=scenario, disable_env_checker=True)


#: ``(spec, scenario, camera, rng) -> SlamFilter``: how ``run_episode`` builds its filter.
FilterFactory = Callable[["EpisodeSpec", Any, CameraModel, np.random.Generator], SlamFilter]

def config_class(filter_name: str) -> type | None:
    """The config class the built-in filter ``filter_name`` builds (``FastSlam2Config`` or
    ``FilterConfig``); None for any other name (a ``module:function`` factory reads its
    overrides itself)."""
    if filter_name not in FILTER_VARIANTS:
        return None
    if FILTER_VARIANTS[filter_name][0] == "fastslam2":
        from filter.fastslam2 import FastSlam2Config

        return FastSlam2Config
    from filter.config import FilterConfig

    return FilterConfig


def is_factory_reference(name: str) -> bool:
    """Whether a filter name is ``module:function``, a ``FilterFactory`` of your own."""
    return is_reference(name)


def load_filter_factory(reference: str) -> FilterFactory:
    """The ``FilterFactory`` a ``module:function`` name refers to, imported
    (``filter.references.import_callable``: on ``sys.path``, then in the working
    directory).

    Raises:
        ValueError: not of that form, the module does not import, or it has no such
            callable (the message says which).
    """
    return import_callable(reference, "filter")


def filter_config(name: str, particles: int, overrides: Any = (), scenario: Any = None) -> Any:
    """The configuration the runner gives the filter ``name`` of ``FILTER_VARIANTS``.

    Its preset (``FilterConfig.standard`` / ``modified``, or ``FastSlam2Config``) with
    ``particles``; with a ``scenario``, the odometry noise of its ``[noise]`` section (the
    filter knows the robot's odometry noise, as a real robot's filter would be tuned to
    it); then the variant's overrides; then ``overrides`` (``(field, value)`` pairs or a
    mapping, the ``--set`` ones), which win over both.

    Raises:
        TypeError: ``scenario`` is neither None nor a ``Scenario``.
        ValueError: an unknown name, or an override the config refuses.
    """
    if name not in FILTER_VARIANTS:
        raise ValueError(f"unknown filter {name!r}; choose one of {sorted(FILTER_VARIANTS)}")
    if scenario is not None and not isinstance(scenario, Scenario):
        raise TypeError(
            f"scenario must be None or a Scenario (env.unwrapped.scenario, or scenarios.schema.scenario_for(name)), "
            f"got {type(scenario).__name__} {scenario!r}"
        )
    base, variant_overrides = FILTER_VARIANTS[name]
    odometry = {}
    if scenario is not None:
        noise = scenario.noise
        odometry = {
            "speed_noise_frac": noise.speed_prop,
            "speed_noise_mps": noise.speed_mps,
            "turn_noise_frac": noise.turn_prop,
            "turn_noise_radps": noise.turn_radps,
        }
    if base == "fastslam2":
        from filter.fastslam2 import FastSlam2Config

        preset = FastSlam2Config()
    else:
        from filter.config import FilterConfig

        preset = (FilterConfig.standard if base == "standard" else FilterConfig.modified)()
    config = dataclasses.replace(preset, n_particles=particles, **odometry)
    return config.with_overrides({**variant_overrides, **dict(_canonical_overrides(overrides))})


#: The methods the runner calls on a filter (``filter.interface.SlamFilter``).
SLAM_FILTER_METHODS = ("predict", "update", "estimate", "snapshot", "diagnostics")


def checked_slam_filter(built: Any) -> SlamFilter:
    """``built`` (what a filter factory returned) if it has every ``SlamFilter`` method,
    else a ``TypeError`` naming its type and what it lacks."""
    missing = [m for m in SLAM_FILTER_METHODS if not callable(getattr(built, m, None))]
    if missing:
        raise TypeError(f"the filter factory returned {type(built).__name__}, which lacks the "
                        f"filter.interface.SlamFilter method{'s' if len(missing) > 1 else ''} {', '.join(missing)}")
    return built


def checked_episode_filter(built: Any, particles: int) -> SlamFilter:
    """``built`` if the runner can drive and score it: every ``SlamFilter`` method
    (``checked_slam_filter``'s ``TypeError``), ``particles`` particles (the runner tracks
    ancestry and records N by it; another count fails inside the episode) and every key
    of ``filter.interface.REQUIRED_DIAGNOSTICS`` in its ``diagnostics()`` before the
    first update, as ``SlamFilter.diagnostics`` asks (the episode would otherwise run to
    its end, then fail when it is logged), else a ``ValueError``. Whatever ``snapshot()``
    or ``diagnostics()`` raises propagates."""
    filt = checked_slam_filter(built)
    n = len(filt.snapshot().weights)
    if n != particles:
        raise ValueError(f"the filter has {n} particles, but the episode's particle count (--particles, "
                         f"spec.particles) is {particles}: build it with spec.particles (the runner tracks "
                         "ancestry and records N by it)")
    missing = [key for key in REQUIRED_DIAGNOSTICS if key not in filt.diagnostics()]
    if missing:
        raise ValueError(f"the filter's diagnostics() lacks {', '.join(map(repr, missing))} before its first "
                         f"update (every filter must record {', '.join(REQUIRED_DIAGNOSTICS)} from construction "
                         "on: the scores are read off them)")
    return filt


def make_filter(spec: EpisodeSpec, scenario: Any, camera: CameraModel, rng: np.random.Generator) -> SlamFilter:
    """The filter ``spec`` names: a name of ``FILTER_VARIANTS`` with ``filter_config``'s
    configuration, or a ``module:function`` factory of your own, called with these
    arguments."""
    if is_factory_reference(spec.filter):
        return checked_slam_filter(load_filter_factory(spec.filter)(spec, scenario, camera, rng))
    from filter.fastslam2 import FastSlam2, FastSlam2Config
    from filter.particle_filter import ParticleFilter

    config = filter_config(spec.filter, spec.particles, spec.overrides, scenario)
    return (FastSlam2 if isinstance(config, FastSlam2Config) else ParticleFilter)(config, camera, rng)


def _make_source(spec: EpisodeSpec, camera: CameraModel, rng: np.random.Generator) -> MeasurementSource:
    kind, correlation, _ = parse_source(spec.source)
    config = frontend_config(spec.source)
    if kind == "frontend":
        return FrontEndSource(camera, config)
    sigma = float(camera.bearing_sigma(camera.cx_px, config.column_sigma_px))
    return OracleSource(camera, sigma, rng, config.template_width_px, correlation)


# -------------------------------------------------------------------------- frames


def _rotation(phi: float) -> np.ndarray:
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s], [s, c]])


def _start_pose(start: Any) -> np.ndarray:
    """The start pose ``[x, y, phi]`` as a finite ``(3,)`` float64, or a ``ValueError``
    (``envs.camera.finite_pose``, as the env's ``start_pose``)."""
    pose = finite_pose(start)
    if pose is None:
        raise ValueError(f"start must be a finite (3,) pose [x_m, y_m, phi_rad], got {start!r}")
    return pose


def _last_axes(name: str, array: np.ndarray, shapes: tuple[tuple[int, ...], ...]) -> None:
    if not any(array.shape[array.ndim - len(tail):] == tail for tail in shapes if array.ndim >= len(tail)):
        wanted = " or ".join("(..., " + ", ".join(map(str, tail)) + ")" for tail in shapes)
        raise ValueError(f"{name} must have shape {wanted}, got {array.shape}")


def to_world_points(xy: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Filter-frame points ``(..., 2)`` to world, for the start pose ``[x, y, phi]``.

    Raises:
        ValueError: ``xy`` not ``(..., 2)``, or ``start`` not a finite ``(3,)``.
    """
    start = _start_pose(start)
    xy = np.asarray(xy, dtype=np.float64)
    _last_axes("xy", xy, ((2,),))
    return _points_to_world(xy, start)


def _points_to_world(xy: np.ndarray, start: np.ndarray) -> np.ndarray:
    """``to_world_points`` of checked arrays."""
    return xy @ _rotation(start[2]).T + start[:2]


def to_world_poses(pose: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Filter-frame poses ``(..., 3)`` to world (``ValueError`` as ``to_world_points``)."""
    start = _start_pose(start)
    pose = np.asarray(pose, dtype=np.float64)
    _last_axes("pose", pose, ((3,),))
    out = np.empty_like(pose)
    out[..., :2] = _points_to_world(pose[..., :2], start)
    out[..., 2] = wrap_angle(pose[..., 2] + start[2])
    return out


def to_world_covs(cov: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Filter-frame covariances ``(..., d, d)`` (d = 2 or 3) to world: ``J C J^T``
    (``ValueError`` for another shape, or ``start`` not a finite ``(3,)``)."""
    start = _start_pose(start)
    cov = np.asarray(cov, dtype=np.float64)
    _last_axes("cov", cov, ((2, 2), (3, 3)))
    d = cov.shape[-1]
    jac = np.eye(d)
    jac[:2, :2] = _rotation(start[2])
    return jac @ cov @ jac.T


# ------------------------------------------------------------------------- episode

StepObserver = Callable[[int, Mapping[str, Any], Mapping[str, Any], SlamFilter, LabelledDetections], None]


def _seed_word(ss: np.random.SeedSequence) -> int:
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def run_episode(
    spec: EpisodeSpec, observer: StepObserver | None = None, filter_factory: FilterFactory | None = None
) -> tuple[dict[str, Any], EpisodeLog]:
    """Run and score one episode.

    Args:
        spec: what to run.
        observer: called after every filter update as ``observer(step, obs, info,
            filter, labelled_detections)`` (step 0 is the reset frame); for videos.
        filter_factory: builds the filter instead of ``make_filter`` (same arguments):
            a filter of your own, or an instrumented one, on the same episode. The
            record keeps ``spec.filter``'s name.

    Returns:
        ``(record, log)``: the flat score record (``scenarios.scoring.FIELDS``) and the
        episode log it was computed from (``record == score_from_log(log)``).

    Raises:
        TypeError: ``spec`` is not an ``EpisodeSpec``, or ``observer`` or
            ``filter_factory`` is neither None nor callable.
        TypeError, ValueError: the filter built is not one the runner can drive and score
            (``checked_episode_filter``), before the episode starts; so does what its
            ``snapshot()`` or ``diagnostics()`` raises there.
    """
    from scenarios.route import RouteController

    if not isinstance(spec, EpisodeSpec):
        raise TypeError(f"spec must be an EpisodeSpec (EpisodeSpec(scenario=...)), got {type(spec).__name__} {spec!r}")
    for name, given in (("observer", observer), ("filter_factory", filter_factory)):
        if given is not None and not callable(given):
            raise TypeError(f"{name} must be None or callable, got {type(given).__name__} {given!r}")

    scenario = spec.loaded_scenario if spec.loaded_scenario is not None else scenario_for(spec.scenario)
    env_ss, filter_ss, controller_ss, source_ss = spec.seed_sequence().spawn(4)
    env_seed = _seed_word(env_ss)
    meta: dict[str, Any] = {
        "scenario": spec.scenario,
        "filter": spec.filter,
        "seed": int(spec.seed_index),
        "seed_index": int(spec.seed_index),
        "root_seed": int(spec.seed),
        "particles": int(spec.particles),
        "source": spec.source,
        "overrides": spec.overrides_text,
        "max_steps": spec.max_steps,
        "env_seed": env_seed,
        "filter_seed": _seed_word(filter_ss),
        "controller_seed": _seed_word(controller_ss),
        "source_seed": _seed_word(source_ss),
    }
    env = _make_env(scenario)
    try:
        base = env.unwrapped
        camera: CameraModel = base.camera
        filt = checked_episode_filter((filter_factory or make_filter)(spec, scenario, camera,
                                                                      np.random.default_rng(filter_ss)), spec.particles)
        source = _make_source(spec, camera, np.random.default_rng(source_ss))
        controller = RouteController(scenario)
        arrays = _drive(spec, env, filt, source, controller, env_seed, observer)
        arrays.update(
            dt_s=np.asarray(float(base.dt_s)),
            walls=np.asarray(base.walls, dtype=np.float64).reshape(-1, 4),
            true_landmark_ids=np.asarray(base.landmark_ids, dtype=np.int64),
            true_landmark_positions=np.asarray(base.landmark_positions, dtype=np.float64).reshape(-1, 2),
        )
        pair_ranges = getattr(filt, "pair_ranges_m", None)
        if pair_ranges is not None:
            arrays["pair_ranges_m"] = np.asarray(pair_ranges, dtype=np.float64)
    finally:
        env.close()
    log = EpisodeLog(arrays=arrays, meta=meta)
    return score_from_log(log), log


def run_wrapped_episode(
    spec: EpisodeSpec, wrap: Callable[[SlamFilter, np.random.Generator], SlamFilter]
) -> tuple[dict[str, Any], EpisodeLog, SlamFilter]:
    """Run and score ``spec`` with its filter passed through ``wrap(filter, rng)`` first,
    e.g. a subclass that counts what happens inside the filter (the benchmark scripts'
    instrumented runs), on one BLAS thread as ``scenarios.batch`` runs an episode.
    Returns ``(record, log, the wrapped filter)``; a ``wrap`` that draws nothing from
    ``rng`` leaves the episode as ``run_episode(spec)`` runs it."""
    from threadpoolctl import threadpool_limits

    built: list[SlamFilter] = []

    def factory(episode: EpisodeSpec, scenario: Any, camera: CameraModel, rng: np.random.Generator) -> SlamFilter:
        built.append(wrap(make_filter(episode, scenario, camera, rng), rng))
        return built[0]

    with threadpool_limits(limits=1):
        record, log = run_episode(spec, filter_factory=factory)
    return record, log, built[0]


def _drive(
    spec: EpisodeSpec,
    env: Any,
    filt: SlamFilter,
    source: MeasurementSource,
    controller: Any,
    env_seed: int,
    observer: StepObserver | None,
) -> dict[str, np.ndarray]:
    """The episode loop; returns the time-indexed and final arrays of the log."""
    dt_s = float(env.unwrapped.dt_s)
    obs, info = env.reset(seed=env_seed)
    source.reset()
    start = np.asarray(info["pose"], dtype=np.float64).copy()
    seen: set[int] = set()
    true_pose, est_pose, est_cov = [], [], []
    t_env, t_front, t_filter, n_det = [], [], [], []
    det_step, det_true, det_assoc, det_q = [], [], [], []
    created_step, created_id, deleted_step, deleted_id = [], [], [], []
    ancestry = AncestryTracker(spec.particles)
    ancestry_depth = []
    # Each landmark's estimate when it is LANDMARK_AGES_S old: how fast new landmarks converge.
    age_steps = sorted({age_in_steps(a, dt_s) for a in LANDMARK_AGES_S})
    born: dict[int, np.ndarray] = {}  # step -> ids created in that step's update
    aged_id, aged_steps, aged_xy = [], [], []

    def observe(step: int, env_ms: float) -> None:
        t0 = time.perf_counter()
        labelled = source.measure(obs["strip"], info)
        t1 = time.perf_counter()
        if step > 0:
            filt.predict(np.asarray(obs["odometry"], dtype=np.float64), dt_s)
        result: UpdateResult = filt.update(labelled.detections, true_ids=labelled.true_ids)
        t2 = time.perf_counter()
        if not isinstance(result, UpdateResult):
            raise TypeError(f"the filter's update returned {type(result).__name__}, not a filter.interface.UpdateResult")
        k = len(labelled.detections)
        if np.shape(result.associations) != (k,):
            raise ValueError(f"filter returned {np.shape(result.associations)} associations for {k} detections")
        codes = np.asarray(result.associations)
        if k and (not np.issubdtype(codes.dtype, np.integer) or codes.min() < APPEARANCE_REJECTED):
            raise ValueError(
                f"filter returned associations {codes.tolist()}: each must be an integer, a landmark id >= 0 or "
                f"filter.interface's NEW_LANDMARK ({NEW_LANDMARK}), AMBIGUOUS ({AMBIGUOUS}) or "
                f"APPEARANCE_REJECTED ({APPEARANCE_REJECTED})"
            )
        ancestry_depth.append(ancestry.update(result.ancestors))
        est = filt.estimate()
        due = [(age, born[step - age]) for age in age_steps if step - age in born]
        if due:
            row = {int(i): j for j, i in enumerate(np.asarray(est.landmark_ids).reshape(-1))}
            means = np.asarray(est.landmark_means, dtype=np.float64).reshape(-1, 2)
            for age, ids in due:
                alive = [int(i) for i in ids if int(i) in row]
                aged_id.append(np.asarray(alive, dtype=np.int64))
                aged_steps.append(np.full(len(alive), age, dtype=np.int64))
                aged_xy.append(means[[row[i] for i in alive]].reshape(-1, 2))
        true_pose.append(np.asarray(info["pose"], dtype=np.float64))
        est_pose.append(np.asarray(est.pose_mean, dtype=np.float64))
        est_cov.append(np.asarray(est.pose_cov, dtype=np.float64))
        t_env.append(env_ms)
        t_front.append(1e3 * (t1 - t0))
        t_filter.append(1e3 * (t2 - t1))
        n_det.append(k)
        seen.update(int(i) for i in np.asarray(info["visible_ids"]).reshape(-1))
        det_step.append(np.full(k, step, dtype=np.int64))
        det_true.append(labelled.true_ids)
        det_assoc.append(np.asarray(result.associations, dtype=np.int64))
        det_q.append(np.asarray(result.quality, dtype=np.float64))
        created = np.asarray(result.created_ids, dtype=np.int64).reshape(-1)
        deleted = np.asarray(result.deleted_ids, dtype=np.int64).reshape(-1)
        if created.size:
            born[step] = created
        created_step.append(np.full(created.size, step, dtype=np.int64))
        created_id.append(created)
        deleted_step.append(np.full(deleted.size, step, dtype=np.int64))
        deleted_id.append(deleted)
        if observer is not None:
            observer(step, obs, info, filt, labelled)

    observe(0, 0.0)
    step = 0
    cap = spec.max_steps
    while not controller.done and (cap is None or step < cap):
        action = controller.action(np.asarray(info["pose"], dtype=np.float64))
        t0 = time.perf_counter()
        obs, _, terminated, truncated, info = env.step(action)
        env_ms = 1e3 * (time.perf_counter() - t0)
        step += 1
        observe(step, env_ms)
        if terminated or truncated:
            break
    if step == 0:
        raise ValueError(f"scenario {spec.scenario!r}: the route ended before the first step")

    est = filt.estimate()
    snap = filt.snapshot()
    map_ids = np.asarray(est.landmark_ids, dtype=np.int64)
    # The snapshot's landmarks in map_ids order, so the plots can pair them with the map.
    snap_ids = np.asarray(snap.landmark_ids, dtype=np.int64)
    order = {int(i): k for k, i in enumerate(snap_ids)}
    missing = [int(i) for i in map_ids if int(i) not in order]
    if missing:
        raise ValueError(f"filter snapshot lacks landmarks {missing} of its estimate")
    particle_landmarks = np.asarray(snap.landmarks, dtype=np.float64).reshape(len(snap.pose), -1, 2)
    particle_landmarks = particle_landmarks[:, [order[int(i)] for i in map_ids], :]

    def cat(parts: list[np.ndarray], dtype: Any) -> np.ndarray:
        return np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype=dtype)

    arrays: dict[str, np.ndarray] = {
        "true_pose": np.stack(true_pose),
        "est_pose": to_world_poses(np.stack(est_pose), start),
        "est_pose_cov": to_world_covs(np.stack(est_cov), start),
        "t_env_ms": np.asarray(t_env),
        "t_frontend_ms": np.asarray(t_front),
        "t_filter_ms": np.asarray(t_filter),
        "n_detections": np.asarray(n_det, dtype=np.int64),
        "ancestry_depth": np.asarray(ancestry_depth, dtype=np.int64),
        "start_pose": start,
        "seen_true_ids": np.asarray(sorted(seen), dtype=np.int64),
        "map_ids": map_ids,
        "map_means": to_world_points(np.asarray(est.landmark_means, dtype=np.float64).reshape(-1, 2), start),
        "map_covs": to_world_covs(np.asarray(est.landmark_covs, dtype=np.float64).reshape(-1, 2, 2), start),
        "particle_pose": to_world_poses(np.asarray(snap.pose), start).astype(np.float32),
        "particle_landmarks": to_world_points(particle_landmarks, start).astype(np.float32),
        "particle_weights": np.asarray(snap.weights, dtype=np.float64),
        "det_step": cat(det_step, np.int64),
        "det_true_id": cat(det_true, np.int64),
        "det_association": cat(det_assoc, np.int64),
        "det_quality": cat(det_q, np.float64),
        "created_step": cat(created_step, np.int64),
        "created_id": cat(created_id, np.int64),
        "deleted_step": cat(deleted_step, np.int64),
        "deleted_id": cat(deleted_id, np.int64),
        "aged_id": cat(aged_id, np.int64),
        "aged_steps": cat(aged_steps, np.int64),
        "aged_xy": to_world_points(np.concatenate(aged_xy) if aged_xy else np.zeros((0, 2)), start),
    }
    rows = len(true_pose)
    for name, values in filt.diagnostics().items():
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (rows,):
            raise ValueError(f"filter diagnostic {name!r} has shape {values.shape}, expected ({rows},)")
        arrays[f"diag_{name}"] = values
    for name in REQUIRED_DIAGNOSTICS:
        if f"diag_{name}" not in arrays:
            raise ValueError(f"filter diagnostics lack {name!r}")
    return arrays
