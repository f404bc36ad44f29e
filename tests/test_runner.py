"""The episode runner: specs, seeds, sources (the oracle's noise), frames, filter factories
(``module:function`` references), and one real short episode."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from envs.camera import CameraModel
from filter.vision import FrontEndConfig
from scenarios.runner import (
    EpisodeSpec, _make_source, frontend_config, parse_source, run_episode, to_world_covs, to_world_points,
    to_world_poses,
)
from scenarios.episode_log import EpisodeLog
from scenarios.scoring import score_from_log
from scenarios.sources import OracleSource


def test_spec_canonicalises_overrides_and_rejects_bad_values() -> None:
    spec = EpisodeSpec("Office", overrides={"crossover": "false", "batch_update": " true "})
    assert spec.overrides == (("batch_update", "true"), ("crossover", "false"))
    assert spec.overrides_text == "batch_update=true;crossover=false"
    assert hash(spec) == hash(EpisodeSpec("Office", overrides=[("crossover", "false"), ("batch_update", "true")]))
    with pytest.raises(ValueError, match="unknown filter 'nope'"):
        EpisodeSpec("Office", filter="nope")
    with pytest.raises(ValueError, match="measurement source"):
        EpisodeSpec("Office", source="camera")
    with pytest.raises(ValueError, match="--particles"):
        EpisodeSpec("Office", overrides={"n_particles": "5"})
    with pytest.raises(ValueError, match="max_steps"):
        EpisodeSpec("Office", max_steps=0)
    with pytest.raises(TypeError, match="seed"):
        EpisodeSpec("Office", seed=1.5)  # type: ignore[arg-type]


def test_source_names_are_parsed_and_canonical() -> None:
    assert parse_source("frontend") == ("frontend", 0.0, ())
    assert parse_source("oracle:correlation=0.9") == ("oracle", 0.9, ())
    assert parse_source("frontend:ramp_floor=0.50, merge_ramps=true") == (
        "frontend", 0.0, (("merge_ramps", "true"), ("ramp_floor", "0.5")))
    assert EpisodeSpec("Office", source="frontend:ramp_floor=0.5,merge_ramps=yes").source == (
        "frontend:merge_ramps=true,ramp_floor=0.5")
    # Front-end fields at their defaults name the plain front-end (same resume key).
    assert EpisodeSpec("Office", source="frontend:merge_ramps=false,min_contrast_gray=12").source == "frontend"
    # Fields only merging reads are refused without it (at their defaults they name nothing);
    # zero has one spelling.
    assert EpisodeSpec("Office", source="frontend:ramp_floor=0.25,max_ramp_px=40").source == "frontend"
    for unread in ("frontend:ramp_floor=0.5", "frontend:merge_ramps=false,max_ramp_px=20"):
        with pytest.raises(ValueError, match="is read only with merge_ramps=true"):
            parse_source(unread)
    assert EpisodeSpec("Office", source="frontend:smoothing_sigma_px=-0.0").source == (
        EpisodeSpec("Office", source="frontend:smoothing_sigma_px=0").source) == "frontend:smoothing_sigma_px=0"
    assert frontend_config("frontend:merge_ramps=true,ramp_floor=0.6") == FrontEndConfig(merge_ramps=True, ramp_floor=0.6)
    assert frontend_config("oracle:correlation=0.5") == FrontEndConfig()
    assert EpisodeSpec("Office", source="oracle:correlation=0.90").source == "oracle:correlation=0.9"
    # An uncorrelated oracle is the plain oracle (same resume key, same episodes).
    assert EpisodeSpec("Office", source="oracle:correlation=0").source == "oracle"
    for bad in ("oracle:correlation=1", "oracle:correlation=-0.1", "oracle:correlation=nan",
                "oracle:rho=0.5", "oracle:correlation", "frontend:correlation=0.5", "oracle:",
                "frontend:", "frontend:merge_ramps", "frontend:ramp_floor=2", "frontend:merge_ramps=maybe",
                "frontend:merge_ramps=true,merge_ramps=false", "frontend:ramp_floor=0.5,,"):
        with pytest.raises(ValueError, match="measurement source"):
            EpisodeSpec("Office", source=bad)


def test_episode_seed_is_the_batch_roots_child() -> None:
    child = np.random.SeedSequence(42).spawn(4)[3]
    mine = EpisodeSpec("Office", seed=42, seed_index=3).seed_sequence()
    assert np.array_equal(mine.generate_state(4), child.generate_state(4))


def test_filter_frame_to_world_is_the_start_pose_rigid_transform() -> None:
    start = np.array([2.0, -1.0, np.pi / 2])
    # The filter's origin is the start pose; one metre ahead in the filter frame is +y.
    assert to_world_poses(np.zeros(3), start) == pytest.approx(start)
    assert to_world_points(np.array([[1.0, 0.0]]), start) == pytest.approx(np.array([[2.0, 0.0]]))
    assert to_world_poses(np.array([0.0, 0.0, np.pi]), start)[2] == pytest.approx(-np.pi / 2)
    cov = np.diag([4.0, 1.0])
    assert to_world_covs(cov, start) == pytest.approx(np.diag([1.0, 4.0]))
    cov3 = np.diag([4.0, 1.0, 0.1])
    assert to_world_covs(cov3, start) == pytest.approx(np.diag([1.0, 4.0, 0.1]))
    # At 30 degrees (unlike 90) R C R^T and R^T C R differ, and the x/y-heading cross
    # covariances rotate with the position block: J C J^T, J = diag(R, 1).
    start = np.array([0.5, 0.25, np.pi / 6])
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    rot = np.array([[c, -s], [s, c]])
    cov2 = np.array([[4.0, 0.5], [0.5, 1.0]])
    assert to_world_covs(cov2, start) == pytest.approx(rot @ cov2 @ rot.T)
    cov3 = np.array([[4.0, 0.5, 0.2], [0.5, 1.0, -0.1], [0.2, -0.1, 0.3]])
    jac = np.eye(3)
    jac[:2, :2] = rot
    assert to_world_covs(cov3, start) == pytest.approx(jac @ cov3 @ jac.T)
    assert to_world_points(np.array([[1.0, 2.0]]), start) == pytest.approx(np.array([[0.5 + c - 2 * s, 0.25 + s + 2 * c]]))


def test_a_short_real_episode_is_scored_from_its_log() -> None:
    spec = EpisodeSpec("Corridor", "modified", particles=20, source="oracle", seed=5, max_steps=20)
    record, log = run_episode(spec)
    assert record == score_from_log(log)
    assert record["status"] == "ok" and record["steps"] == 20
    assert record["seed"] == 0 and record["root_seed"] == 5 and record["source"] == "oracle"
    t = 21
    assert log["true_pose"].shape == (t, 3) and log["est_pose_cov"].shape == (t, 3, 3)
    assert all(v.shape == (t,) for v in log.diagnostics().values())
    # Row 0: before any motion the estimate sits at the true start, in the world frame.
    assert log["est_pose"][0] == pytest.approx(log["start_pose"], abs=1e-6)
    assert log["true_pose"][0] == pytest.approx(log["start_pose"])
    assert log["particle_landmarks"].shape[1] == log["map_ids"].shape[0]
    assert set(log["det_true_id"].tolist()) <= set(log["true_landmark_ids"].tolist())  # oracle: no spurious
    depth = log["ancestry_depth"]
    assert depth.shape == (t,) and np.all((depth >= 1) & (depth <= np.arange(1, t + 1)))
    # Seconds back, a depth reaching the start state (t + 1 at row t) counted as t steps.
    assert record["ancestry_depth_mean_s"] == pytest.approx(np.minimum(depth, np.arange(t))[1:].mean() * float(log["dt_s"]))
    # Every landmark created by step 10 and not deleted within 10 steps has its 1 s estimate.
    born = dict(zip(log["created_id"].tolist(), log["created_step"].tolist()))
    died = dict(zip(log["deleted_id"].tolist(), log["deleted_step"].tolist()))
    expected = sorted(i for i, b in born.items() if b + 10 <= 20 and died.get(i, 99) > b + 10)
    assert expected and sorted(log["aged_id"].tolist()) == expected
    assert np.all(log["aged_steps"] == 10) and log["aged_xy"].shape == (len(expected), 2)
    assert record["landmark_error_1s_m"] is not None and record["landmark_error_3s_m"] is None
    older = EpisodeLog(arrays={k: v for k, v in log.arrays.items() if k != "ancestry_depth"}, meta=log.meta)
    assert score_from_log(older)["ancestry_depth_mean_s"] is None  # a log from before it was recorded
    again, _ = run_episode(spec)
    costs = ("filter_ms_per_step", "frontend_ms_per_step", "env_ms_per_step")
    assert {k: v for k, v in again.items() if k not in costs} == {k: v for k, v in record.items() if k not in costs}


def test_known_association_gets_the_source_true_ids() -> None:
    # Front-end measurements (spurious edges included): every association is right.
    spec = EpisodeSpec("Office", "modified", particles=30, seed=1, max_steps=60, overrides={"association": "known"})
    record, log = run_episode(spec)
    assert record["status"] == "ok" and record["association_accuracy"] == 1.0
    used = log["det_association"] >= 0
    assert used.mean() > 0.5 and np.all(log["det_true_id"][used] >= 0)


class _ScriptedFilter:
    """A stand-in estimator whose filter-frame answers are known: after step ``t`` its pose
    is ``(0.1 t, 0.05 t, 0.3 + 0.2 t)``, its one landmark (created at step 1) sits at (2, 1)."""

    COV = np.array([[0.04, 0.01, 0.002], [0.01, 0.02, -0.003], [0.002, -0.003, 0.01]])
    LM_COV = np.array([[0.3, 0.1], [0.1, 0.2]])

    def __init__(self, n: int) -> None:
        self.n, self.step, self.updates = n, 0, 0
        self.odometry: list[np.ndarray] = []

    def pose(self, t: int) -> np.ndarray:
        return np.array([0.1 * t, 0.05 * t, 0.3 + 0.2 * t])

    def predict(self, odometry, dt_s) -> None:
        self.step += 1
        self.odometry.append(np.asarray(odometry, dtype=np.float64))

    def update(self, detections, true_ids=None):
        from filter.interface import AMBIGUOUS, UpdateResult

        k = len(detections)
        self.updates += 1
        created = np.array([0] if self.step == 1 else [], dtype=np.int64)
        return UpdateResult(associations=np.full(k, AMBIGUOUS, dtype=np.int64), quality=np.ones(k),
                            created_ids=created, deleted_ids=np.zeros(0, dtype=np.int64), ancestors=None)

    def _ids(self) -> np.ndarray:
        return np.array([0] if self.step >= 1 else [], dtype=np.int64)

    def estimate(self):
        from filter.interface import MapEstimate

        m = self._ids().size
        return MapEstimate(pose_mean=self.pose(self.step), pose_cov=self.COV.copy(), landmark_ids=self._ids(),
                           landmark_means=np.tile([2.0, 1.0], (m, 1)), landmark_covs=np.tile(self.LM_COV, (m, 1, 1)))

    def snapshot(self):
        from filter.interface import ParticleSnapshot

        m = self._ids().size
        return ParticleSnapshot(pose=np.tile(self.pose(self.step), (self.n, 1)),
                                landmarks=np.tile([2.0, 1.0], (self.n, m, 1)), landmark_ids=self._ids(),
                                weights=np.full(self.n, 1.0 / self.n))

    def diagnostics(self):
        return {"ess_ratio": np.ones(self.updates), "unique_ancestor_ratio": np.ones(self.updates),
                "landmark_diversity": np.full(self.updates, 0.5)}


def test_the_log_holds_the_filters_answers_mapped_to_the_world_and_the_spawned_seeds(monkeypatch) -> None:
    import scenarios.runner as runner

    made: dict = {}
    real_make_env, real_make_source = runner._make_env, runner._make_source

    class RecordingEnv:
        def __init__(self, env) -> None:
            self._env, self.reset_seeds = env, []

        def reset(self, *, seed=None, **kwargs):
            self.reset_seeds.append(seed)
            return self._env.reset(seed=seed, **kwargs)

        def __getattr__(self, name):
            return getattr(self._env, name)

    def make_env(scenario):
        made["env"] = RecordingEnv(real_make_env(scenario))
        return made["env"]

    def make_source(spec, camera, rng):
        made["source_state"] = rng.bit_generator.state
        return real_make_source(spec, camera, rng)

    def factory(spec, scenario, camera, rng):
        made["filter_state"] = rng.bit_generator.state
        made["filter"] = _ScriptedFilter(spec.particles)
        return made["filter"]

    monkeypatch.setattr(runner, "_make_env", make_env)
    monkeypatch.setattr(runner, "_make_source", make_source)
    # Loop starts at (1, 3.5) heading -90 degrees: the filter frame is turned against the world.
    spec = EpisodeSpec("Loop", "modified", particles=50, source="oracle", seed=7, seed_index=2, max_steps=12)
    record, log = run_episode(spec, filter_factory=factory)
    # Seeds: child 2 of root 7 spawns env, filter, controller, source in that order.
    env_ss, filter_ss, controller_ss, source_ss = np.random.SeedSequence(7, spawn_key=(2,)).spawn(4)
    words = [int(ss.generate_state(1, dtype=np.uint32)[0]) for ss in (env_ss, filter_ss, controller_ss, source_ss)]
    assert [log.meta[k] for k in ("env_seed", "filter_seed", "controller_seed", "source_seed")] == words
    assert made["env"].reset_seeds == [words[0]]
    assert made["filter_state"] == np.random.default_rng(filter_ss).bit_generator.state
    assert made["source_state"] == np.random.default_rng(source_ss).bit_generator.state
    # One predict per env step, none for the reset frame; one update per row.
    assert len(made["filter"].odometry) == 12 and log["true_pose"].shape == (13, 3)
    start = log["start_pose"]
    assert start == pytest.approx([1.0, 3.5, -np.pi / 2])
    c, s = np.cos(start[2]), np.sin(start[2])
    rot = np.array([[c, -s], [s, c]])
    filt = made["filter"]
    poses = np.array([filt.pose(t) for t in range(13)])
    np.testing.assert_allclose(log["est_pose"][:, :2], poses[:, :2] @ rot.T + start[:2], atol=1e-12)
    np.testing.assert_allclose(log["est_pose"][:, 2], np.angle(np.exp(1j * (poses[:, 2] + start[2]))), atol=1e-12)
    assert np.all(np.abs(log["est_pose"][:, 2]) <= np.pi)
    jac = np.eye(3)
    jac[:2, :2] = rot
    np.testing.assert_allclose(log["est_pose_cov"], np.tile(jac @ filt.COV @ jac.T, (13, 1, 1)), atol=1e-12)
    world_lm = np.array([2.0, 1.0]) @ rot.T + start[:2]  # (2.0, 1.5)
    np.testing.assert_allclose(log["map_means"], [world_lm], atol=1e-12)
    np.testing.assert_allclose(log["map_covs"], [rot @ filt.LM_COV @ rot.T], atol=1e-12)
    np.testing.assert_allclose(log["particle_landmarks"], np.tile(world_lm, (50, 1, 1)), atol=1e-5)
    np.testing.assert_allclose(log["particle_pose"][:, :2], np.tile(log["est_pose"][-1, :2], (50, 1)), atol=1e-5)
    # The landmark created at step 1 is logged at 1 s (10 steps) old, in the world frame.
    assert log["aged_id"].tolist() == [0] and log["aged_steps"].tolist() == [10]
    np.testing.assert_allclose(log["aged_xy"], [world_lm], atol=1e-12)
    assert log["created_step"].tolist() == [1] and record["steps"] == 12


FACTORY_MODULE = '''
from filter.config import FilterConfig
from filter.particle_filter import ParticleFilter
from scenarios.runner import filter_config

def wide(spec, scenario, camera, rng):
    return ParticleFilter(filter_config("standard", spec.particles, spec.overrides, scenario), camera, rng)

not_callable = 3
'''


def test_a_filter_factory_is_named_module_function_and_checked(tmp_path, monkeypatch) -> None:
    from scenarios.runner import is_factory_reference, load_filter_factory

    (tmp_path / "bs_factories_a.py").write_text(FACTORY_MODULE)
    (tmp_path / "bs_factories_broken.py").write_text("raise RuntimeError('half written')\n")
    monkeypatch.chdir(tmp_path)  # found in the working directory, as a pool worker would
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    assert is_factory_reference("bs_factories_a:wide") and is_factory_reference("pkg.sub:f_2")
    for bad in ("standard", "a:b:c", "a:", ":f", "a-b:f", "a.:f", "1a:f"):
        assert not is_factory_reference(bad), bad
    assert load_filter_factory("bs_factories_a:wide").__name__ == "wide"
    with pytest.raises(ValueError, match=r"cannot import 'bs_nowhere': ModuleNotFoundError"):
        load_filter_factory("bs_nowhere:f")
    with pytest.raises(ValueError, match=r"cannot import 'bs_factories_broken': RuntimeError: half written"):
        load_filter_factory("bs_factories_broken:f")
    for attr in ("missing", "not_callable"):
        with pytest.raises(ValueError, match=rf"module 'bs_factories_a' has no callable '{attr}'"):
            load_filter_factory(f"bs_factories_a:{attr}")
    with pytest.raises(ValueError, match="not a module:function reference"):
        load_filter_factory("standard")
    with pytest.raises(ValueError, match=r"unknown filter 'bs-x'; .* or a module:function factory"):
        EpisodeSpec(scenario="Office", filter="bs-x")


def test_filter_config_is_what_the_runner_builds() -> None:
    from filter.config import FilterConfig
    from filter.fastslam2 import FastSlam2Config
    from scenarios.runner import filter_config
    from scenarios.schema import builtin_scenario

    noise = builtin_scenario("Loop").noise
    cfg = filter_config("modified-no-wq", 150, {"crossover_prob": "0.2"}, builtin_scenario("Loop"))
    assert isinstance(cfg, FilterConfig) and cfg.n_particles == 150 and cfg.crossover_prob == 0.2
    assert cfg.quality_exponent is False and cfg.turn_noise_radps == noise.turn_radps
    assert cfg.speed_noise_frac == noise.speed_prop
    assert filter_config("standard", 50) == FilterConfig.standard(n_particles=50)
    assert isinstance(filter_config("fastslam2", 50, [("resample_threshold", "0.3")]), FastSlam2Config)
    with pytest.raises(ValueError, match="unknown filter 'nope'"):
        filter_config("nope", 50)
    with pytest.raises(ValueError, match="crossover_prob"):
        filter_config("modified", 50, {"crossover_prob": "2"})


def test_recorded_overrides_text_reads_back_to_the_spec_overrides() -> None:
    from scenarios.runner import overrides_from_text

    spec = EpisodeSpec(scenario="Office", overrides={"sigma_inflation": "2", "crossover": "false"})
    assert overrides_from_text(spec.overrides_text) == spec.overrides
    assert overrides_from_text("") == overrides_from_text(None) == ()


def test_run_episode_refuses_a_factory_filter_it_cannot_drive_before_the_episode(monkeypatch) -> None:
    # filter_factory skips the CLI's checks: the runner makes them itself, before the first
    # step, rather than failing inside the ancestry tracker or when the log is written.
    import scenarios.runner as runner
    from filter.particle_filter import ParticleFilter
    from scenarios.runner import filter_config

    steps = []
    real_drive = runner._drive
    monkeypatch.setattr(runner, "_drive", lambda *args: steps.append(1) or real_drive(*args))
    spec = EpisodeSpec("Corridor", "modified", particles=40, max_steps=3)

    def other_count(spec, scenario, camera, rng):
        return ParticleFilter(filter_config("modified", 20, spec.overrides, scenario), camera, rng)

    with pytest.raises(ValueError, match=r"the filter has 20 particles, but the episode's particle count .* is 40"):
        run_episode(spec, filter_factory=other_count)
    with pytest.raises(TypeError, match="returned NoneType, which lacks"):
        run_episode(spec, filter_factory=lambda *args: None)
    assert steps == []


@pytest.mark.parametrize("codes, match", [
    (lambda k: np.full(k, -4, dtype=np.int64), r"associations \[-4"),
    (lambda k: np.full(k, 0.5), r"each must be an integer"),
])
def test_an_association_code_that_is_none_of_the_interfaces_is_refused_at_its_step(codes, match) -> None:
    # The log would hold it and the scoring stumble on it after the whole episode.
    from filter.interface import UpdateResult

    class BadCodes(_ScriptedFilter):
        def update(self, detections, true_ids=None):
            result = super().update(detections, true_ids)
            return UpdateResult(codes(len(detections)), result.quality, result.created_ids, result.deleted_ids)

    spec = EpisodeSpec("Corridor", "modified", particles=40, source="oracle", max_steps=3)
    with pytest.raises(ValueError, match=match):
        run_episode(spec, filter_factory=lambda spec, *args: BadCodes(spec.particles))


@pytest.mark.parametrize("source", ["oracle", "oracle:correlation=0.5"])
def test_the_oracle_noise_is_the_front_end_column_sigma_at_the_image_centre(source: str) -> None:
    # EpisodeSpec: "the oracle's bearing noise std is the front-end's column sigma
    # (FrontEndConfig.column_sigma_px, 0.5 px) at the image centre", column_sigma /
    # focal_px = 1.80e-3 rad with the default camera (at the border it would be 0.75 of
    # that, 1.35e-3).
    camera = CameraModel()
    oracle = _make_source(EpisodeSpec("Office", source=source), camera, np.random.default_rng(0))
    assert isinstance(oracle, OracleSource)
    assert oracle.bearing_sigma_rad == pytest.approx(FrontEndConfig().column_sigma_px / camera.focal_px, rel=1e-12)


@pytest.mark.parametrize("name, ok", [
    ("my_filters:wide", True), ("lab.resamplers:keep_best", True),
    ("my_filters:wide extra", False), ("my_filters:wide()", False), ("mod:fn:more", False),
    ("mod:fn.attr", False), (" mod:fn", False), ("mod:", False), (":fn", False), ("1mod:fn", False),
])
def test_a_reference_is_exactly_module_colon_function(name: str, ok: bool) -> None:
    """``is_reference``: the whole string is ``module:function``, not a string that starts
    with one: ``import_callable`` refuses ``my_filters:wide extra`` as no reference
    rather than importing ``my_filters``."""
    from filter.references import import_callable, is_reference

    assert is_reference(name) is ok
    if not ok:
        with pytest.raises(ValueError, match="is not a module:function reference"):
            import_callable(name, "filter")


def test_run_episode_refuses_a_spec_observer_or_factory_of_the_wrong_kind_before_the_episode():
    # Before: run_episode("Office") failed with "'str' object has no attribute
    # 'loaded_scenario'", and an observer of 5 only after the reset frame was run.
    from scenarios.runner import EpisodeSpec, run_episode

    with pytest.raises(TypeError, match=r"spec must be an EpisodeSpec .*got str 'Office'"):
        run_episode("Office")
    spec = EpisodeSpec(scenario="Office", particles=20, max_steps=1)
    with pytest.raises(TypeError, match=r"observer must be None or callable, got int 5"):
        run_episode(spec, observer=5)
    with pytest.raises(TypeError, match=r"filter_factory must be None or callable, got str"):
        run_episode(spec, filter_factory="modified")


def test_filter_config_refuses_a_scenario_that_is_no_scenario():
    from scenarios.runner import filter_config

    # Before: "'str' object has no attribute 'noise'".
    with pytest.raises(TypeError, match=r"scenario must be None or a Scenario .*got str 'Office'"):
        filter_config("modified", 100, (), "Office")


@pytest.mark.parametrize("overrides", [None, "gate_accept=1", 3])
def test_overrides_that_are_neither_a_mapping_nor_pairs_are_refused_whole(overrides):
    from scenarios.runner import EpisodeSpec

    # Before: None gave "'NoneType' object is not iterable", a string "got 'g'" (its first letter).
    with pytest.raises(TypeError, match=rf"overrides must be a mapping or \(field, value\) pairs, got {type(overrides).__name__}"):
        EpisodeSpec(scenario="Office", overrides=overrides)


def test_to_world_refuses_wrong_shapes_and_a_start_that_is_no_pose():
    from scenarios.runner import to_world_covs, to_world_points

    start = np.array([1.0, 2.0, 0.5])
    with pytest.raises(ValueError, match=r"start must be a finite \(3,\) pose"):
        to_world_points(np.zeros((3, 2)), [0.0, 0.0])  # was an IndexError
    with pytest.raises(ValueError, match=r"start must be a finite \(3,\) pose"):
        to_world_points(np.zeros((3, 2)), [np.nan, 0.0, 0.0])  # was NaN points
    for bad in (["1", "2", "3"], [True, False, True], np.array([1.0, 2.0, 0.5], dtype=object), [[1.0], [2.0, 3.0]]):
        with pytest.raises(ValueError, match=r"start must be a finite \(3,\) pose"):
            to_world_points(np.zeros((3, 2)), bad)  # strings and booleans were read as numbers
    with pytest.raises(ValueError, match=r"xy must have shape \(\.\.\., 2\), got \(3, 3\)"):
        to_world_points(np.zeros((3, 3)), start)
    with pytest.raises(ValueError, match=r"pose must have shape \(\.\.\., 3\), got \(3, 2\)"):
        to_world_poses(np.zeros((3, 2)), start)
    with pytest.raises(ValueError, match=r"cov must have shape \(\.\.\., 2, 2\) or \(\.\.\., 3, 3\), got \(3, 4, 4\)"):
        to_world_covs(np.zeros((3, 4, 4)), start)  # was rotated in its first two axes only
    assert to_world_points(np.zeros((0, 2)), start).shape == (0, 2)
    assert to_world_covs(np.zeros((0, 2, 2)), list(start)).shape == (0, 2, 2)
