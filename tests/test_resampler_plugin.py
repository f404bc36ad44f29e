"""A resampler of your own, ``resampling="module:function"``: used by both particle
filters in place of the built-in schemes, each of its results checked, refused up front
by the CLI when it returns no ``(N,)`` ancestors, and watched on a resume as a filter
factory's module is."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from filter.config import FilterConfig
from filter.fastslam2 import FastSlam2, FastSlam2Config
from filter.particle_filter import ParticleFilter
from filter.resampling import get_resampler, systematic
from tests.batch_jobs import fake_job, records_in
from tests.filter_sim import CAMERA, circle_run, ring_landmarks

RESAMPLERS_PY = '''
import numpy as np
from filter.resampling import systematic

def same(weights, rng):
    return systematic(weights, rng)

def best_only(weights, rng):
    return np.full(weights.size, int(np.argmax(weights)))

def three(weights, rng):
    return np.zeros(3, dtype=np.int64)

def floats(weights, rng):
    return np.zeros(weights.size)

def shifted(weights, rng):
    return np.arange(weights.size) + 1

def flags(weights, rng):
    return np.ones(weights.size, dtype=bool)

def scalar(weights, rng):
    return np.int64(0)

def ragged(weights, rng):
    return [[0], [0, 1]]

def fails(weights, rng):
    return 1 / 0

_buffer = np.zeros(8, dtype=np.int64)

def reused(weights, rng):
    return _buffer

def zeroes_weights(weights, rng):
    weights[:] = 0.0
    return np.arange(weights.size)

not_callable = 3
'''


@pytest.fixture
def plugin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """The name of an importable module of resamplers (unique per test: the module cache
    would otherwise hand one test another's file)."""
    name = f"bs_resamplers_{abs(hash(tmp_path)) % 10**8}"
    (tmp_path / f"{name}.py").write_text(RESAMPLERS_PY)
    monkeypatch.syspath_prepend(str(tmp_path))
    return name


def _run(make, steps: int = 40):
    """``(pose means (steps, 3), ESS/N per step)`` of a filter on the ring world."""
    f = make()
    poses = []
    for frame in circle_run(ring_landmarks(), steps):
        f.predict(frame.odometry, frame.dt_s)
        f.update(frame.detections)
        poses.append(f.estimate().pose_mean)
    return np.array(poses), np.asarray(f.diagnostics()["ess_ratio"])


@pytest.mark.parametrize("kind", ["pf", "fastslam2"])
def test_a_resampler_of_your_own_that_is_systematic_gives_the_same_run_bit_for_bit(plugin: str, kind: str) -> None:
    def make(resampling: str):
        if kind == "pf":
            return lambda: ParticleFilter(FilterConfig.modified(n_particles=60, resampling=resampling), CAMERA,
                                          np.random.default_rng(5))
        return lambda: FastSlam2(FastSlam2Config(n_particles=30, resampling=resampling), CAMERA,
                                 np.random.default_rng(5))

    built_in, own = _run(make("systematic")), _run(make(f"{plugin}:same"))
    np.testing.assert_array_equal(built_in[0], own[0])
    np.testing.assert_array_equal(built_in[1], own[1])


def test_the_filter_resamples_by_the_resampler_it_is_given(plugin: str) -> None:
    # Every particle a copy of the heaviest: one distinct ancestor at each resampling.
    pf = ParticleFilter(FilterConfig.standard(n_particles=40, resampling=f"{plugin}:best_only"), CAMERA,
                        np.random.default_rng(1))
    for frame in circle_run(ring_landmarks(), 12):
        pf.predict(frame.odometry, frame.dt_s)
        result = pf.update(frame.detections)
    assert result.ancestors is not None and np.unique(result.ancestors).size == 1
    unique = np.asarray(pf.diagnostics()["unique_ancestor_ratio"])
    resampled = np.asarray(pf.diagnostics()["resampled"], dtype=bool)
    assert resampled.any() and np.all(unique[resampled] == 1 / 40)


@pytest.mark.parametrize(
    "function, message",
    [
        ("three", r"returned int64 values of shape \(3,\); it must return \(8,\) integer ancestor indices"),
        ("floats", r"returned float64 values of shape \(8,\); it must return \(8,\) integer"),
        ("flags", r"returned bool values of shape \(8,\); it must return \(8,\) integer"),
        ("scalar", r"returned int64 values of shape \(\); it must return \(8,\) integer"),
        ("shifted", r"returned ancestor indices in \[1, 8\]; they must lie in \[0, 8\)"),
        ("ragged", r"raised ValueError: setting an array element with a sequence"),
        ("fails", r"raised ZeroDivisionError: division by zero"),
    ],
)
def test_each_result_of_a_resampler_of_your_own_is_checked(plugin: str, function: str, message: str) -> None:
    resampler = get_resampler(f"{plugin}:{function}")
    with pytest.raises(ValueError, match=rf"^resampler '{plugin}:{function}' {message}"):
        resampler(np.full(8, 1 / 8), np.random.default_rng(0))


def test_a_resampler_of_your_own_may_not_change_the_filters_weights_nor_keep_its_ancestors(plugin: str) -> None:
    weights = np.full(8, 1 / 8)
    with pytest.raises(ValueError, match=r"raised ValueError: assignment destination is read-only"):
        get_resampler(f"{plugin}:zeroes_weights")(weights, np.random.default_rng(0))
    assert np.all(weights == 1 / 8)
    # A function that hands back one array each call: each call's ancestors are the filter's own.
    reused = get_resampler(f"{plugin}:reused")
    first = reused(weights, np.random.default_rng(0))
    assert first is not reused(weights, np.random.default_rng(0))


@pytest.mark.parametrize("kind", ["pf", "fastslam2"])
def test_a_filter_with_a_resampler_of_your_own_pickles_and_runs_on(plugin: str, kind: str) -> None:
    import pickle

    if kind == "pf":
        f = ParticleFilter(FilterConfig.modified(n_particles=40, resampling=f"{plugin}:same"), CAMERA,
                           np.random.default_rng(5))
    else:
        f = FastSlam2(FastSlam2Config(n_particles=20, resampling=f"{plugin}:same"), CAMERA, np.random.default_rng(5))
    frames = list(circle_run(ring_landmarks(), 10))
    for frame in frames[:5]:
        f.predict(frame.odometry, frame.dt_s)
        f.update(frame.detections)
    copy = pickle.loads(pickle.dumps(f))
    for frame in frames[5:]:
        for each in (f, copy):
            each.predict(frame.odometry, frame.dt_s)
            each.update(frame.detections)
    np.testing.assert_array_equal(f.estimate().pose_mean, copy.estimate().pose_mean)


def test_a_checked_resampler_returns_what_the_function_drew_with_the_rng_it_was_given(plugin: str) -> None:
    w = np.random.default_rng(2).dirichlet(np.ones(50))
    got = get_resampler(f"{plugin}:same")(w, np.random.default_rng(9))
    assert got.dtype == np.int64
    np.testing.assert_array_equal(got, systematic(w, np.random.default_rng(9)))


@pytest.mark.parametrize("config", [FilterConfig, FastSlam2Config])
@pytest.mark.parametrize(
    "name, message",
    [
        ("{m}:nothing", r"resampling: resampler '{m}:nothing': module '{m}' has no callable 'nothing'"),
        ("{m}:not_callable", r"resampling: resampler '{m}:not_callable': module '{m}' has no callable"),
        ("bs_no_such_module:f", r"resampling: resampler 'bs_no_such_module:f': cannot import 'bs_no_such_module': "
                                r"ModuleNotFoundError"),
        ("systematc", r"resampling must be one of \('multinomial', 'residual', 'stratified', 'systematic'\), or "
                      r"module:function \(a resampler of your own\), got 'systematc'"),
    ],
)
def test_a_config_refuses_a_resampler_that_does_not_import(plugin: str, config: type, name: str, message: str) -> None:
    with pytest.raises(ValueError, match=rf"^{config.__name__}\.{message.format(m=plugin)}"):
        config(resampling=name.format(m=plugin))


def test_the_cli_refuses_a_resampler_that_returns_no_ancestors_before_any_episode(
    plugin: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    from scenarios.cli import EXIT_USAGE, main

    out = tmp_path / "out"
    argv = ["run", "--scenarios", "Office", "--filters", "modified", "--seeds", "1", "--particles", "20",
            "--max-steps", "2", "--out", str(out), "--set", f"resampling={plugin}:three"]
    assert main(argv) == EXIT_USAGE
    assert (f"--set resampling={plugin}:three, called once on 20 uniform weights: ValueError: resampler "
            f"'{plugin}:three' returned int64 values of shape (3,)") in capsys.readouterr().err
    assert not out.exists()


def test_a_resume_refuses_a_resampler_whose_module_changed_since_its_episodes_ran(
    plugin: str, tmp_path: Path
) -> None:
    from scenarios.batch import run_batch
    from scenarios.result_store import FACTORY_FILES_JSON
    from scenarios.runner import EpisodeSpec

    reference = f"{plugin}:same"
    specs = [EpisodeSpec("Office", "modified", overrides={"resampling": reference}, seed_index=i) for i in range(2)]
    out = tmp_path / "out"
    run_batch(specs[:1], out, jobs=1, progress=False, job=fake_job)
    assert list(json.loads((out / FACTORY_FILES_JSON).read_text())) == [reference]
    assert len(run_batch(specs, out, jobs=1, progress=False, job=fake_job)) == 2  # unchanged: resumed
    (tmp_path / f"{plugin}.py").write_text(RESAMPLERS_PY + "\n# edited\n")
    specs.append(EpisodeSpec("Office", "modified", overrides={"resampling": reference}, seed_index=2))
    with pytest.raises(ValueError, match=rf"^resampler {reference}: its module \S*{plugin}\.py changed since its "
                                         r"episodes in \S+ ran .* give the changed resampler a new name"):
        run_batch(specs, out, jobs=1, progress=False, job=fake_job)
    assert len(records_in(out)) == 2  # nothing ran
    # A batch without the edited resampler resumes in the folder.
    other = [EpisodeSpec("Office", "modified", overrides={"resampling": "systematic"})]
    run_batch(other, out, jobs=1, progress=False, job=fake_job)
    assert len(records_in(out)) == 3
