"""The command line: bad arguments give one clear line and a non-zero exit, no traceback."""

from __future__ import annotations

import subprocess
import sys

import pytest

from scenarios.cli import EXIT_USAGE, main

BAD = [
    (["run", "--scenarios", "Nowhere", "--out", "{out}"], "unknown scenario 'Nowhere'"),
    (["run", "--scenarios", "Office", "--filters", "standard,bogus", "--out", "{out}"], "unknown filter 'bogus'"),
    (["run", "--scenarios", "Office", "--filters", "bs_nowhere:f", "--out", "{out}"], "filter 'bs_nowhere:f': cannot import 'bs_nowhere'"),
    (["run", "--scenarios", "Office", "--set", "nonsense=1", "--out", "{out}"], "unknown FilterConfig field 'nonsense'"),
    (["run", "--scenarios", "Office", "--set", "crossover=maybe", "--out", "{out}"], "crossover"),
    (["run", "--scenarios", "Office", "--set", "crossover_prob=2", "--out", "{out}"], "crossover_prob"),
    (["run", "--scenarios", "Office", "--set", "n_particles=5", "--out", "{out}"], "--particles"),
    (["run", "--scenarios", "Office", "--seeds", "0", "--out", "{out}"], "--seeds"),
    (["run", "--scenarios", "Office", "--particles", "5", "--out", "{out}"], "n_particles"),
    (["run", "--scenarios", "Office"], "--out"),
    (["run", "--scenarios", "Office", "--seeds", "1000000000", "--out", "{out}"],
     "argument --seeds: expected an integer <= 10000 (every episode is listed before the first runs), got 1000000000"),
    (["run", "--scenarios", "Office", "--particles", "10000000", "--out", "{out}"],
     "argument --particles: expected an integer <= 20000 (each filter holds every particle's map), got 10000000"),
    (["run", "--scenarios", "Office", "--jobs", "100000", "--out", "{out}"],
     "argument --jobs: expected an integer <= 256 (one process and OpenGL context each), got 100000"),
    (["ablate", "--out", "{out}", "--seeds", "99999"], "argument --seeds: expected an integer <= 10000"),
    (["compare", "--out", "{out}", "--particles", "99999"], "argument --particles: expected an integer <= 20000"),
    (["compare", "--out", "{out}", "--cost-particles", "100,10000000"],
     "argument --cost-particles: expected comma-separated integers in [1, 20000]"),
    (["compare", "--out", "{out}", "--cost-particles", "100,500,100"],
     "argument --cost-particles: 100 listed more than once in '100,500,100'"),
    (["video", "--scenario", "Office", "--width-px", "100000", "--out", "{out}/v.mp4"],
     "video width_px must be an even integer in [320, 3840], got 100000"),
    (["video", "--scenario", "Office", "--fps", "1e6", "--out", "{out}/v.mp4"], "video fps must be in [0.01, 1000]"),
    (["run", "--scenarios", "Office", "--measurements", "oracle:correlation=1", "--out", "{out}"], "RHO in [0, 1)"),
    (["run", "--scenarios", "Office", "--measurements", "camera", "--out", "{out}"], "unknown measurement source"),
    (["run", "--scenarios", "Office", "--measurements", "frontend:merge_ramps=maybe", "--out", "{out}"],
     "FrontEndConfig.merge_ramps: cannot read 'maybe' as a boolean"),
    (["run", "--scenarios", "Office", "--measurements", "frontend:column_sigma_px=1e-12", "--out", "{out}"],
     "--measurements frontend:column_sigma_px=1e-12, for the camera of Office: FrontEndConfig.column_sigma_px"),
    (["compare", "--out", "{out}", "--measurements", "frontend:column_sigma_px=1e-12"], "for the camera of Corridor"),
    (["run", "--scenarios", "Office", "--out", "{out}", "--scheduler", "tcp://x:1"], "--executor dask"),
    (["run", "--scenarios", "Office", "--out", "{out}", "--executor", "dask", "--scheduler", "tcp://x:1", "--jobs", "2"],
     "a --scheduler's workers are its own"),
    (["run", "--scenarios", "Office", "--out", "{out}", "--executor", "dask", "--scheduler", "tcp://127.0.0.1:18786x"],
     "--scheduler must be an address such as tcp://HOST:8786, got 'tcp://127.0.0.1:18786x'"),
    (["run", "--scenarios", "{missing_toml}", "--out", "{out}"], "does not exist"),
    (["report", "{missing_dir}"], "does not exist"),
    (["report", "{missing_dir}", "--paired", "position_rmse_m,bogus"], "argument --paired: unknown score 'bogus'; choose from position_rmse_m"),
    (["report", "{file}"], "a_file is not a folder"),
    (["report", "{dir}", "--with", "{missing_dir}"], "results folder {missing_dir} does not exist"),
    (["run", "--scenarios", "Office", "--filters", "standard,modified", "--set", "template_width_px=5", "--out", "{out}"],
     "filter 'modified' expects templates 5 px wide (template_width_px), but --measurements frontend cuts them 9 px wide"),
    (["run", "--scenarios", "Office", "--filters", "fastslam2", "--measurements", "frontend:template_width_px=5",
      "--out", "{out}"], "filter 'fastslam2' expects templates 9 px wide"),
    (["compare", "--out", "{out}", "--measurements", "frontend:template_width_px=7"], "filter 'modified' expects templates 9"),
    (["ablate", "--out", "{out}", "--measurements", "frontend:template_width_px=7"], "expects templates 9 px wide"),
    (["run", "--scenarios", "Office", "--out", "{file}"], "argument --out: {file} is a file, not a results folder"),
    (["ablate", "--out", "{file}"], "argument --out: {file} is a file, not a results folder"),
    # An empty --out was the current folder: the batch ran and wrote its results there.
    (["run", "--scenarios", "Office", "--out", ""], "argument --out: expected a results folder, got ''"),
    (["compare", "--out", " "], "argument --out: expected a results folder, got ' '"),
    # An --out that cannot be made reads as the other --out errors.
    (["run", "--scenarios", "Office", "--out", "{file}/sub"], "error: argument --out: [Errno 20] Not a directory: '{file}/sub'"),
    (["video", "--scenario", "Office", "--out", "{file}/x.mp4"], "error: argument --out: [Errno 17] File exists: '{file}'"),
    (["run", "--scenarios", "{dir}", "--out", "{out}"], "error: {dir} is a folder, not a scenario file"),
    (["ablate", "--out", "{out}", "--scenarios", "Nowhere"], "unknown scenario"),
    (["run", "--scenarios", "Office,Loop,Office", "--out", "{out}"], "argument --scenarios: 'Office' listed more than once"),
    (["run", "--scenarios", "Office", "--filters", "standard,fastslam2", "--set", "delay_depth_ratio=2", "--out", "{out}"],
     "filter 'standard': unknown FilterConfig field 'delay_depth_ratio'; known fields: "),
    (["run", "--scenarios", "Office", "--filters", "standard,fastslam2", "--set", "delay_depth_ratio=2", "--out", "{out}"],
     "; --set applies to every filter of the batch: run the filters that have the field in a batch of their own"),
    (["run", "--scenarios", "Office", "--filters", "modified,standard,modified", "--out", "{out}"],
     "argument --filters: 'modified' listed more than once in 'modified,standard,modified'"),
    (["ablate", "--out", "{out}", "--scenarios", "Office,Office-images-x4"], "no shipped images-x8 variant of 'Office-images-x4'"),
    (["ablate", "--out", "{out}", "--poor-images-scenarios", "Nowhere"], "unknown scenario 'Nowhere'"),
    (["frobnicate"], "invalid choice"),
    (["compare", "--out", "{out}", "--scenarios", "Nowhere"], "unknown scenario 'Nowhere'"),
    (["video", "--bogus"], "video"),
    (["video", "--scenario", "Offfice", "--out", "{out}/v.mp4"], "unknown scenario 'Offfice'"),
    (["video", "--scenario", "Office", "--filter", "modifed", "--out", "{out}/v.mp4"], "unknown filter 'modifed'"),
    (["video", "--scenario", "Office", "--set", "nonsense=1", "--out", "{out}/v.mp4"], "unknown FilterConfig field 'nonsense'"),
    (["video", "--scenario", "Office"], "give a results folder DIR or --out"),
    (["video", "--scenario", "Office", "--max-steps", "0", "--out", "{out}/v.mp4"],
     "video: argument --max-steps: expected an integer >= 1, got 0"),
    (["video", "--scenario", "Office", "--seed", "-1", "--out", "{out}/v.mp4"],
     "video: argument --seed: expected an integer >= 0, got -1"),
    (["video", "--scenario", "Office", "--root-seed", "-1", "--out", "{out}/v.mp4"],
     "video: argument --root-seed: expected an integer >= 0, got -1"),
]


@pytest.mark.parametrize("argv, needle", BAD, ids=[" ".join(a[:3]) + f" [{n}]" for a, n in BAD])
def test_bad_arguments_give_one_line_and_exit_2(argv, needle, tmp_path, capsys) -> None:
    fill = {"out": str(tmp_path / "out"), "missing_toml": str(tmp_path / "none.toml"),
            "missing_dir": str(tmp_path / "none"), "file": str(tmp_path / "a_file"), "dir": str(tmp_path)}
    (tmp_path / "a_file").write_text("not a folder\n")
    code = main([a.format(**fill) for a in argv])
    err = capsys.readouterr().err
    assert code == EXIT_USAGE
    assert err.startswith("bearing-slam: error:") and err.count("\n") == 1, err
    assert needle.format(**fill) in err
    assert "Traceback" not in err
    assert not (tmp_path / "out").exists()  # nothing ran


def test_only_the_error_of_making_out_itself_is_named_as_the_out_argument() -> None:
    import argparse
    from pathlib import Path

    from scenarios.cli import _out_option

    args = argparse.Namespace(out=Path("runs/x"))
    assert _out_option(FileNotFoundError(2, "No such file or directory", "runs"), args) == "argument --out: "
    assert _out_option(OSError(28, "No space left on device", "runs/x/episodes.jsonl"), args) == ""
    assert _out_option(ValueError("runs/x"), args) == "" and _out_option(OSError(5, "I/O"), None) == ""


@pytest.mark.parametrize("argv, needle", [
    (["ablate", "--out", "x", "--low-particles", "5"], "--low-particles 5: filter 'modified': FilterConfig.n_particles must be >= 10"),
    (["ablate", "--out", "x", "--particles", "5"], "--particles 5: filter 'standard': FilterConfig.n_particles must be >= 10"),
    (["compare", "--out", "x", "--particles", "5"], "--particles 5: filter 'standard'"),
    (["compare", "--out", "x", "--cost-particles", "100,5"], "--cost-particles 5: filter 'standard'"),
])
def test_ablate_and_compare_refuse_a_particle_count_their_filters_refuse(argv, needle) -> None:
    # Checked before any episode: else each episode of that count is recorded as failed
    # (the claim-7 batch of an ablation only after its main batch has run).
    from scenarios.cli import UsageError, check_arguments

    with pytest.raises(UsageError) as info:
        check_arguments(argv)
    assert needle in str(info.value)
    assert check_arguments(["ablate", "--out", "x", "--low-particles", "10"]).low_particles == 10
    for low, n in (("200", "200"), ("300", "200"), ("50", "50")):
        with pytest.raises(UsageError, match=rf"^--low-particles {low} must be below --particles {n} "
                                             r"\(claim 7's batch is the low-N one\)$"):
            check_arguments(["ablate", "--out", "x", "--low-particles", low, "--particles", n])
    assert check_arguments(["ablate", "--out", "x", "--low-particles", "199"]).particles == 200


@pytest.mark.parametrize("filters, field, hinted", [
    ("standard,modified", "sigma_inflaton", False),  # a misspelling: no filter of the batch has it
    ("standard,fastslam2", "sigma_inflaton", False),
    ("standard,fastslam2", "delay_depth_ratio", True),  # FastSLAM 2.0's: run it in a batch of its own
    ("fastslam2,modified", "sigma_inflation", True),
    ("modified,my_filters:f", "my_field", True),  # a factory of your own may read it
])
def test_the_set_applies_to_every_filter_hint_only_when_another_filter_may_have_the_field(
        filters: str, field: str, hinted: bool) -> None:
    """``--set FIELD=...`` unknown to a filter of a mixed batch says that ``--set`` applies
    to every filter only when another filter of the batch has the field (or may: a
    factory); a field none has is a misspelling, and the hint had sent its user to split
    a batch whose filters all lack it."""
    from scenarios.cli import UsageError, validate_filters

    with pytest.raises(UsageError) as info:
        validate_filters(filters.split(","), 200, [(field, "2")])
    assert "unknown " in str(info.value) and field in str(info.value)
    assert ("--set applies to every filter of the batch" in str(info.value)) == hinted, str(info.value)


@pytest.mark.parametrize("name, suggestion", [("modifed", "modified"), ("Standard", "standard"),
                                              ("modified-no-wQ", "modified-no-wq"), ("bogus", None)])
def test_an_unknown_filter_suggests_the_closest_one(name, suggestion) -> None:
    from scenarios.cli import UsageError, check_arguments

    with pytest.raises(UsageError) as info:
        check_arguments(["run", "--scenarios", "Office", "--filters", name, "--out", "x"])
    hint = f"unknown filter {name!r} (did you mean {suggestion!r}?); choose one of"
    assert (hint in str(info.value)) if suggestion else ("did you mean" not in str(info.value))


def test_the_largest_seeds_particles_and_jobs_are_accepted() -> None:
    from scenarios.cli import MAX_JOBS, MAX_PARTICLES, MAX_SEEDS, check_arguments

    args = check_arguments(["run", "--scenarios", "Office", "--filters", "standard", "--out", "unused",
                            "--seeds", str(MAX_SEEDS), "--particles", str(MAX_PARTICLES), "--jobs", str(MAX_JOBS)])
    assert (args.seeds, args.particles, args.jobs) == (10_000, 20_000, 256)


def test_malformed_scenario_file_names_the_file(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\ndt_s = 'fast'\n")
    assert main(["run", "--scenarios", str(bad), "--out", str(tmp_path / "o")]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.toml" in err


#: A valid scenario whose textures cannot be built: five walls meet at (2, 2), and five
#: panels pairwise 25 gray levels apart do not fit in [30, 105].
STAR_CONTRAST_TOML = """
name = "Star"
dt_s = 0.1
max_episode_steps = 50
walls = [[0.0, 0.0, 6.0, 0.0], [6.0, 0.0, 6.0, 4.0], [6.0, 4.0, 0.0, 4.0], [0.0, 4.0, 0.0, 0.0],
         [2.0, 2.0, 2.5, 2.0], [2.0, 2.0, 2.2, 2.5], [2.0, 2.0, 1.6, 2.3], [2.0, 2.0, 1.6, 1.7], [2.0, 2.0, 2.2, 1.5]]
[robot]
start_xy_m = [4.5, 1.0]
[texture]
gray_levels = [30.0, 105.0]
min_contrast = 25.0
[route]
waypoints = [[4.5, 3.0]]
"""


@pytest.mark.parametrize("command", [["run"], ["ablate"], ["compare"]])
def test_a_scenario_whose_textures_fail_is_a_usage_error_naming_the_file(command, tmp_path, capsys) -> None:
    bad = tmp_path / "star.toml"
    bad.write_text(STAR_CONTRAST_TOML)
    out = tmp_path / "o"
    assert main([*command, "--scenarios", str(bad), "--out", str(out)]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert f"{bad}: texture.min_contrast: cannot give walls[" in err
    assert not out.exists()  # refused before any episode


def test_python_dash_m_scenarios_is_the_same_command(tmp_path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "scenarios", "run", "--scenarios", "Nowhere", "--out", str(tmp_path / "o")],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == EXIT_USAGE
    assert proc.stderr.strip().splitlines() == [proc.stderr.strip()]
    assert "unknown scenario 'Nowhere'" in proc.stderr


def test_python_dash_m_scenarios_cli_is_the_same_command(tmp_path) -> None:
    # Without a __main__ guard the module imported, ran nothing and exited 0.
    proc = subprocess.run(
        [sys.executable, "-m", "scenarios.cli", "run", "--scenarios", "Nowhere", "--out", str(tmp_path / "o")],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == EXIT_USAGE
    assert "unknown scenario 'Nowhere'" in proc.stderr


def test_the_run_summary_counts_this_batch_and_the_folder_in_right_plurals(tmp_path, monkeypatch, capsys) -> None:
    """One episode is "1 episode"; a folder holding other batches' episodes too says both
    counts, so that the batch's is not read as the folder's."""
    import functools

    import scenarios.batch
    from tests.batch_jobs import fake_job

    monkeypatch.setattr(scenarios.batch, "run_batch", functools.partial(scenarios.batch.run_batch, job=fake_job))
    out = tmp_path / "out"
    argv = ["run", "--filters", "standard", "--seeds", "1", "--particles", "20", "--jobs", "1", "--no-progress",
            "--out", str(out), "--scenarios"]
    assert main([*argv, "Office"]) == 0
    assert f"\n1 episode in {out} (1 failed); rows in " in capsys.readouterr().out
    assert main([*argv, "Corridor"]) == 0
    assert f"\nthis batch: 1 episode (1 failed); {out} holds 2 in all; rows in " in capsys.readouterr().out
    assert main([*argv, "Office,Corridor"]) == 0
    assert f"\n2 episodes in {out} (2 failed); rows in " in capsys.readouterr().out


def test_a_relative_scenario_file_not_found_from_another_folder_says_where_its_batch_ran(
        tmp_path, monkeypatch, capsys) -> None:
    """A folder keys a relative scenario file by its path from the working folder its batch
    ran in: named from another folder, run and video say so (and a spelling such as
    ``./toml/edit.toml`` finds the episodes of ``toml/edit.toml``)."""
    import os

    from scenarios.results import load_episodes
    from scenarios.video import find_record

    ran, elsewhere, runs = tmp_path / "ran", tmp_path / "elsewhere", tmp_path / "runs"
    (ran / "toml").mkdir(parents=True)
    elsewhere.mkdir()
    (ran / "toml" / "edit.toml").write_text('extends = "Corridor"\nname = "Edit"\n')
    run = ["run", "--filters", "standard", "--seeds", "1", "--particles", "20", "--max-steps", "3", "--jobs", "1",
           "--no-progress", "--out", str(runs), "--scenarios"]
    monkeypatch.chdir(ran)
    assert main([*run, "toml/edit.toml"]) == 0
    assert find_record(runs, "./toml/edit.toml", "standard", 0, rows=load_episodes(runs))["scenario"] == "toml/edit.toml"
    monkeypatch.chdir(elsewhere)
    capsys.readouterr()
    for argv, given in (([*run, "./toml/edit.toml"], "./toml/edit.toml"),
                        (["video", str(runs), "--scenario", "toml/edit.toml", "--filter", "standard"], "toml/edit.toml")):
        assert main(argv) == EXIT_USAGE
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err
        assert err.startswith(f"bearing-slam: error: scenario file {given} does not exist (from the working folder "
                              f"{os.getcwd()}); {runs} holds episodes of it by that path, relative to the working "
                              "folder its batch ran in: run from that folder (or restore the file)"), err
    assert main([*run, "toml/other.toml"]) == EXIT_USAGE  # a file the folder does not know: just missing
    err = capsys.readouterr().err
    assert "toml/other.toml does not exist" in err and "holds episodes" not in err


def test_list_names_every_scenario_variant_filter_and_source(capsys) -> None:
    from scenarios.runner import FILTER_VARIANTS
    from scenarios.schema import BUILTIN_NAMES

    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in (*BUILTIN_NAMES, *FILTER_VARIANTS, "images-x4", "images-x8", "long-x4", "odometry-x2", "odometry-x4"):
        assert f"\n  {name} " in out, name
    assert "noise.pixel_std 2 -> 16, noise.exposure_s 0.01 -> 0.08, noise.gain_std 0 -> 0.2" in out
    assert "long-x4         Corridor, Loop, Office; in Corridor: max_episode_steps 1400 -> 5600" in out
    assert "quality_exponent=false" in out and "oracle:correlation=RHO" in out


def test_a_filter_factory_is_built_once_to_check_its_set_overrides(tmp_path, monkeypatch, capsys) -> None:
    (tmp_path / "bs_cli_factories.py").write_text(
        "from filter.particle_filter import ParticleFilter\n"
        "from scenarios.runner import filter_config\n"
        "def mine(spec, scenario, camera, rng):\n"
        "    return ParticleFilter(filter_config('modified', spec.particles, spec.overrides, scenario), camera, rng)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    argv = ["run", "--scenarios", "Corridor", "--filters", "bs_cli_factories:mine", "--out", str(tmp_path / "out")]
    assert main([*argv, "--set", "crossover_prb=0.2"]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.startswith("bearing-slam: error: filter 'bs_cli_factories:mine', built once for Corridor: "
                          "ValueError: unknown FilterConfig field 'crossover_prb'")
    assert not (tmp_path / "out").exists()
    from scenarios.cli import UsageError, check_arguments

    assert check_arguments([*argv, "--set", "crossover_prob=0.2"]).filters == ["bs_cli_factories:mine"]
    with pytest.raises(UsageError, match="built once for Corridor"):
        check_arguments(["video", "--scenario", "Corridor", "--filter", "bs_cli_factories:mine",
                         "--set", "crossover_prb=0.2", "--out", str(tmp_path / "v.mp4")])


def test_a_filter_factory_that_returns_no_filter_is_a_usage_error(tmp_path, monkeypatch, capsys) -> None:
    (tmp_path / "bs_cli_not_filters.py").write_text(
        "def nothing(spec, scenario, camera, rng):\n    return None\n"
        "class Half:\n    def predict(self, odometry, dt_s):\n        pass\n"
        "def half(spec, scenario, camera, rng):\n    return Half()\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    for name, what in (("nothing", "NoneType, which lacks the filter.interface.SlamFilter methods predict, update,"),
                       ("half", "Half, which lacks the filter.interface.SlamFilter methods update, estimate,")):
        argv = ["run", "--scenarios", "Corridor", "--filters", f"bs_cli_not_filters:{name}", "--out", str(tmp_path / "out")]
        assert main(argv) == EXIT_USAGE
        err = capsys.readouterr().err
        assert err.startswith(f"bearing-slam: error: filter 'bs_cli_not_filters:{name}', built once for Corridor: "
                              f"TypeError: the filter factory returned {what}"), err
    assert not (tmp_path / "out").exists()


def test_a_filter_factory_of_another_particle_count_or_without_the_scored_diagnostics_is_a_usage_error(
        tmp_path, monkeypatch, capsys) -> None:
    """Both would otherwise start the batch and fail every episode: the first at the
    runner's ancestry tracker (sized by --particles), the second only when the finished
    episode is logged."""
    (tmp_path / "bs_cli_odd_filters.py").write_text(
        "from filter.particle_filter import ParticleFilter\n"
        "from scenarios.runner import filter_config\n"
        "def _pf(spec, scenario, camera, rng, n):\n"
        "    return ParticleFilter(filter_config('modified', n, spec.overrides, scenario), camera, rng)\n"
        "def half(spec, scenario, camera, rng):\n"
        "    return _pf(spec, scenario, camera, rng, spec.particles // 2)\n"
        "def double(spec, scenario, camera, rng):\n"
        "    return _pf(spec, scenario, camera, rng, spec.particles * 2)\n"
        "class Quiet:\n"
        "    def __init__(self, inner):\n        self.inner = inner\n"
        "    def __getattr__(self, name):\n        return getattr(self.inner, name)\n"
        "    def predict(self, odometry, dt_s):\n        self.inner.predict(odometry, dt_s)\n"
        "    def update(self, detections, true_ids=None):\n        return self.inner.update(detections, true_ids)\n"
        "    def estimate(self):\n        return self.inner.estimate()\n"
        "    def snapshot(self):\n        return self.inner.snapshot()\n"
        "    def diagnostics(self):\n"
        "        return {k: v for k, v in self.inner.diagnostics().items() if k != 'landmark_diversity'}\n"
        "def quiet(spec, scenario, camera, rng):\n"
        "    return Quiet(_pf(spec, scenario, camera, rng, spec.particles))\n"
        "def extra(spec, scenario, camera, rng):\n"
        "    return _pf(spec, scenario, camera, rng, spec.particles)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    run = ["run", "--scenarios", "Corridor", "--particles", "40", "--out", str(tmp_path / "out"), "--filters"]
    assert main([*run, "bs_cli_odd_filters:half"]) == EXIT_USAGE
    assert capsys.readouterr().err.startswith(
        "bearing-slam: error: filter 'bs_cli_odd_filters:half', built once for Corridor: ValueError: the filter "
        "has 20 particles, but the episode's particle count (--particles, spec.particles) is 40: build it with "
        "spec.particles")
    assert main([*run, "bs_cli_odd_filters:double"]) == EXIT_USAGE  # more particles than asked too
    assert "has 80 particles, but the episode's particle count (--particles, spec.particles) is 40" in \
        capsys.readouterr().err
    assert main([*run, "bs_cli_odd_filters:quiet"]) == EXIT_USAGE
    assert capsys.readouterr().err.startswith(
        "bearing-slam: error: filter 'bs_cli_odd_filters:quiet', built once for Corridor: ValueError: the "
        "filter's diagnostics() lacks 'landmark_diversity' before its first update (every filter must record "
        "ess_ratio, unique_ancestor_ratio, landmark_diversity from construction on")
    assert not (tmp_path / "out").exists()
    from scenarios.cli import check_arguments

    assert check_arguments([*run, "bs_cli_odd_filters:extra"]).filters == ["bs_cli_odd_filters:extra"]


def test_an_update_that_returns_no_update_result_fails_its_episode_by_name(tmp_path) -> None:
    from scenarios.runner import EpisodeSpec, make_filter, run_episode

    def lazy_update(spec, scenario, camera, rng):
        filt = make_filter(EpisodeSpec(scenario="Corridor", filter="standard", particles=20), scenario, camera, rng)
        filt.update = lambda detections, true_ids=None: None
        return filt

    with pytest.raises(TypeError, match="the filter's update returned NoneType, not a filter.interface.UpdateResult"):
        run_episode(EpisodeSpec(scenario="Corridor", filter="standard", particles=20, max_steps=3),
                    filter_factory=lazy_update)


def test_list_fields_shows_every_set_field_as_set_spells_it(capsys) -> None:
    import dataclasses

    from filter.config import FilterConfig
    from filter.fastslam2 import FastSlam2Config
    from filter.vision import FrontEndConfig
    from scenarios.runner import frontend_config

    assert main(["list", "--fields"]) == 0
    out = capsys.readouterr().out.splitlines()
    pf_end = next(i for i, line in enumerate(out) if line.startswith("FastSLAM 2.0 fields"))
    fs_end = next(i for i, line in enumerate(out) if line.startswith("(the particle count"))
    pf = {line.split()[0]: line.split()[1:] for line in out[2:pf_end]}
    fs = {line.split()[0]: line.split()[1:] for line in out[pf_end + 1 : fs_end]}
    assert out[fs_end + 1].startswith("front-end fields")
    fe = {line.split()[0]: line.split()[1:] for line in out[fs_end + 2 :]}
    assert set(fe) == {f.name for f in dataclasses.fields(FrontEndConfig)}
    assert fe["merge_ramps"] == ["false"]
    # A front-end named with every value shown is the default front-end.
    assert frontend_config("frontend:" + ",".join(f"{k}={v[0]}" for k, v in fe.items())) == FrontEndConfig()
    assert set(pf) == {f.name for f in dataclasses.fields(FilterConfig)} - {"n_particles"}
    assert set(fs) == {f.name for f in dataclasses.fields(FastSlam2Config)} - {"n_particles"}
    assert pf["crossover"] == ["false", "true"] and pf["association"] == ["nearest", "diversified"]
    # Every value shown is one --set accepts back, giving the preset's own value.
    for column, preset in enumerate((FilterConfig.standard(), FilterConfig.modified())):
        assert preset.with_overrides({name: values[column] for name, values in pf.items()}) == preset
    assert FastSlam2Config().with_overrides({name: values[0] for name, values in fs.items()}) == FastSlam2Config()
    # One column for the values, the longest name's (sequential_reassociation) included.
    rows = [line for line in out if line.startswith("  ")]
    starts = {len(line) - len(line[2:].split(maxsplit=1)[1]) for line in rows}
    assert len(starts) == 1, starts


def test_compare_checks_the_front_end_against_the_cost_scenarios_camera_too(tmp_path, capsys) -> None:
    # A column sigma Office's camera takes and a 2000-px, 150-degree camera's border does not:
    # the cost batch's episodes all failed, and the compare exited 0.
    wide = tmp_path / "Wide.toml"
    wide.write_text('extends = "Office"\nname = "Wide"\n[camera]\nwidth_px = 2000\nhfov_deg = 150.0\n')
    code = main(["compare", "--scenarios", "Office", "--out", str(tmp_path / "out"), "--cost-scenario", str(wide),
                 "--measurements", "frontend:column_sigma_px=1e-9"])
    err = capsys.readouterr().err
    assert code == EXIT_USAGE and f"for the camera of {wide}" in err and not (tmp_path / "out").exists()


def test_an_unreachable_scheduler_is_one_line_and_leaves_no_out_folder(tmp_path, capsys) -> None:
    import dask
    import dask.distributed  # noqa: F401  (its config's defaults first: leaving the set below drops a new section)

    out = tmp_path / "out"
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        code = main(["run", "--scenarios", "Office", "--filters", "standard", "--seeds", "1", "--particles", "20",
                     "--executor", "dask", "--scheduler", "tcp://127.0.0.1:1", "--no-progress", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == EXIT_USAGE
    assert err == "bearing-slam: error: Timed out trying to connect to tcp://127.0.0.1:1 after 1 s\n"
    assert not out.exists()


def test_a_reader_that_stops_reading_gets_no_error_message() -> None:
    # `bearing-slam list | head -1`: the pipe is closed before the command writes.
    proc = subprocess.Popen([sys.executable, "-m", "scenarios.cli", "list"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 1 and err == "", err


@pytest.mark.parametrize("module", ["scenarios.cli", "scenarios"])
def test_python_dash_m_gives_the_commands_one_line_errors_too(module: str, tmp_path) -> None:
    # compare and video raise scenarios.cli's UsageError: under `python -m scenarios.cli`
    # that module is also __main__, a second copy whose main must not be the one run.
    for argv in (["compare", "--seeds", "0", "--out", str(tmp_path / "c")],
                 ["video", "--scenario", "Office", "--particles", "5", "--out", str(tmp_path / "v.mp4")]):
        done = subprocess.run([sys.executable, "-m", module, *argv], capture_output=True, text=True, timeout=120)
        assert done.returncode == EXIT_USAGE and done.stderr.startswith("bearing-slam: error:"), done.stderr
        assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr


def test_a_list_option_ignores_empty_items_and_refuses_a_list_of_none() -> None:
    # "--scenarios Office," (a trailing comma, a doubled one) names Office alone, not an
    # extra scenario "" that would fail as an empty name; a list of nothing is refused as such.
    import argparse

    from scenarios.cli import _csv_list

    assert _csv_list("Office,") == ["Office"]
    assert _csv_list(" standard, ,modified ,") == ["standard", "modified"]
    with pytest.raises(argparse.ArgumentTypeError, match=r"^expected a comma-separated list, got ' , '$"):
        _csv_list(" , ")


@pytest.mark.parametrize("argv, said", [
    (["run", "--scenarios", "Office", "--out", "{out}"], "bearing-slam: interrupted; run the same command again to resume"),
    (["ablate", "--out", "{out}"], "bearing-slam: interrupted; run the same command again to resume"),
    (["compare", "--out", "{out}"], "bearing-slam: interrupted; run the same command again to resume"),
    (["video", "--scenario", "Office", "--out", "{out}/v.mp4"], "bearing-slam: interrupted"),
    (["report", "{out}"], "bearing-slam: interrupted"),
    (["list"], "bearing-slam: interrupted"),
])
def test_ctrl_c_promises_a_resume_only_for_the_commands_that_resume(argv, said, tmp_path, monkeypatch, capsys) -> None:
    import scenarios.cli as cli

    def stopped(args):
        raise KeyboardInterrupt

    monkeypatch.setitem(cli.COMMANDS, argv[0], stopped)
    assert main([a.replace("{out}", str(tmp_path / "out")) for a in argv]) == cli.EXIT_INTERRUPTED
    assert capsys.readouterr().err.strip() == said


def test_ctrl_c_before_the_command_is_known_is_an_interruption_too(monkeypatch, capsys) -> None:
    # Stopped while the arguments are checked (a scenario file being read, say): no
    # command to resume, and no AttributeError on the missing arguments.
    import scenarios.cli as cli

    def stopped(argv):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "check_arguments", stopped)
    assert main(["run", "--scenarios", "Office"]) == cli.EXIT_INTERRUPTED
    assert capsys.readouterr().err.strip() == "bearing-slam: interrupted"


def test_version_names_the_code_as_a_results_folder_records_it(capsys) -> None:
    from scenarios.provenance import code_identity, describe_code

    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    printed = capsys.readouterr().out.strip()
    assert printed == describe_code(code_identity()) and printed.startswith("bearing-slam ")
    assert f"code digest {code_identity()['digest']}" in printed
