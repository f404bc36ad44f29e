"""Batches end to end on short real episodes: scores, logs, resume, failures, determinism.

With stand-in jobs (``tests/batch_jobs.py``): resume keys of records stored under another
spelling, an episode listed twice, the scenario-file digests of a folder that holds no
episodes of a file, the local pool's hand-out and a dead worker, a failed atomic write,
and what counts as a whole episode log.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

import scenarios.batch as batch_module
from scenarios.batch import BatchSpec, run_batch, run_job, score_table, spec_meta
from scenarios.episode_keys import record_key
from scenarios.episode_log import EpisodeLog, atomic_write_bytes
from scenarios.result_store import (EPISODES_CSV, EPISODES_JSONL, SCENARIO_FILES_JSON, FolderInUseError, ResultStore,
                                    append_jsonl, writing)
from scenarios.results import load_episodes
from scenarios.runner import EpisodeSpec
from scenarios.scoring import COST_FIELDS, FIELDS, score_from_log
from tests.batch_jobs import ONE_EPISODE, fake_job, interrupted, job_that_must_not_run, ok_job, records_in
from tests.results_folders import csv_rows

# Short episodes and few particles keep each episode to a few seconds.
STEPS = 25
PARTICLES = 20
TWO = BatchSpec(scenarios=("Office",), filters=("standard", "modified"), seeds=1, particles=PARTICLES,
                max_steps=STEPS, root_seed=7)


@pytest.fixture(scope="module")
def two_episode_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("two")
    run_batch(TWO, out, jobs=2, progress=False)  # the process-pool path
    return out


def test_two_episode_batch_scores_match_a_recomputation_from_the_logs(two_episode_dir: Path) -> None:
    rows = records_in(two_episode_dir)
    assert sorted(r["filter"] for r in rows) == ["modified", "standard"]
    for row in rows:
        assert row["status"] == "ok", row["error"]
        assert list(row) == list(FIELDS)
        assert row["steps"] == STEPS and row["particles"] == PARTICLES and row["source"] == "frontend"
        log = EpisodeLog.load(two_episode_dir / row["log"])
        assert log["true_pose"].shape == (STEPS + 1, 3)
        assert score_from_log(log) == row
        # The README's spelling: the log's path, as given or as a str.
        assert score_from_log(two_episode_dir / row["log"]) == score_from_log(str(two_episode_dir / row["log"])) == row
    with pytest.raises(TypeError, match="score_from_log takes an EpisodeLog or the path of its .npz, got dict"):
        score_from_log(rows[0])
    csv_lines = (two_episode_dir / EPISODES_CSV).read_text().splitlines()
    assert csv_lines[0].split(",") == list(FIELDS) and len(csv_lines) == 3


def test_a_report_fills_scores_missing_from_older_records_from_their_logs(two_episode_dir: Path, tmp_path: Path,
                                                                         capsys) -> None:
    # Records written before a score existed lack it; the report recomputes it.
    shutil.copytree(two_episode_dir, tmp_path / "old")
    rows = records_in(two_episode_dir)
    newer = ("association_accuracy", "revisit_recognition", "revisit_misassociation")
    old = [{k: v for k, v in r.items() if k not in newer} for r in rows]
    (tmp_path / "old" / EPISODES_JSONL).write_text("".join(json.dumps(r) + "\n" for r in old))
    loaded = {r["filter"]: r for r in load_episodes(tmp_path / "old")}
    for row in rows:
        assert row["association_accuracy"] is not None
        assert {k: loaded[row["filter"]][k] for k in newer} == {k: row[k] for k in newer}
    # A log that cannot be scored again (here: an array missing), or none: those scores
    # are n/a for that episode, with a warning naming the line and the log.
    log_path = tmp_path / "old" / rows[0]["log"]
    log = EpisodeLog.load(log_path)
    del log.arrays["det_association"]
    log.save(log_path)
    for why in (r"\(MissingArrayError: episode log has no array 'det_association'",
                r"\(ValueError: episode log \S+ does not exist\)"):
        assert all(load_episodes(tmp_path / "old")[0][k] is None for k in newer)
        assert re.search(r"^warning: \S*episodes.jsonl:1: .*lacks score field 'association_accuracy', and its log "
                         rf"\S+ cannot be scored again {why}.*: n/a for that episode", capsys.readouterr().err, re.M)
        log_path.unlink(missing_ok=True)


def test_the_same_root_seed_gives_identical_scores_apart_from_cost(two_episode_dir: Path, tmp_path: Path) -> None:
    run_batch(TWO, tmp_path, jobs=1, progress=False)  # in-process path: same numbers

    def strip(rows: list[dict]) -> list[dict]:
        return sorted(({k: v for k, v in r.items() if k not in COST_FIELDS} for r in rows), key=record_key)

    assert strip(records_in(tmp_path)) == strip(records_in(two_episode_dir))
    other = BatchSpec(**{**TWO.__dict__, "root_seed": 8})
    run_batch(other, tmp_path / "other", jobs=1, progress=False)
    assert strip(records_in(tmp_path / "other")) != strip(records_in(two_episode_dir))


def test_a_failing_episode_is_recorded_and_the_others_finish(tmp_path: Path) -> None:
    broken = tmp_path / "broken.toml"
    broken.write_text("name = 'Broken'\n")
    batch = BatchSpec(scenarios=(str(broken), "Office"), filters=("modified",), seeds=1,
                      particles=PARTICLES, max_steps=10)
    records = run_batch(batch, tmp_path / "out", jobs=1, progress=False)
    by_scenario = {r["scenario"]: r for r in records}
    assert by_scenario["Office"]["status"] == "ok"
    failed = by_scenario[str(broken)]
    assert failed["status"] == "failed" and "broken.toml" in failed["error"]
    assert failed["position_rmse_m"] is None
    # A rerun skips both: the failure is recorded, not retried by default.
    n = len(records_in(tmp_path / "out"))
    run_batch(batch, tmp_path / "out", jobs=1, progress=False)
    assert len(records_in(tmp_path / "out")) == n


def test_resume_after_kill_9_neither_repeats_nor_loses_an_episode(tmp_path: Path) -> None:
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "scenarios", "run", "--scenarios", "Office", "--filters", "modified",
           "--seeds", "3", "--particles", str(PARTICLES), "--max-steps", "15", "--measurements", "oracle",
           "--jobs", "1", "--no-progress", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 180
    try:
        while time.monotonic() < deadline:
            if (out / EPISODES_JSONL).exists() and records_in(out):
                break
            assert proc.poll() is None, "the batch ended before it could be interrupted"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    first = records_in(out)
    assert 1 <= len(first) < 3
    # A torn write, as kill -9 during an append would leave it.
    with open(out / EPISODES_JSONL, "a") as fh:
        fh.write('{"scenario": "Office", "filt')
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    rows = records_in(out)
    assert len(rows) == 3 and rows[: len(first)] == first
    assert len({record_key(r) for r in rows}) == 3
    assert sorted(r["seed"] for r in rows) == [0, 1, 2]
    assert all((out / r["log"]).is_file() for r in rows)
    assert len((out / EPISODES_CSV).read_text().splitlines()) == 1 + 3
    assert "modified" in done.stdout  # the score table


def test_a_dask_local_cluster_runs_the_same_episode(tmp_path: Path, two_episode_dir: Path) -> None:
    from dask.distributed import Client, LocalCluster

    one = BatchSpec(**{**TWO.__dict__, "filters": ("modified",)})
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            records = run_batch(one, tmp_path, executor="dask", client=client, progress=False)
    assert len(records) == 1 and records[0]["status"] == "ok"
    local = next(r for r in records_in(two_episode_dir) if r["filter"] == "modified")
    assert {k: v for k, v in records[0].items() if k not in COST_FIELDS} == {
        k: v for k, v in local.items() if k not in COST_FIELDS}


def test_a_dask_batch_refuses_a_cluster_without_workers_or_that_cannot_import_a_filter(tmp_path: Path) -> None:
    from dask.distributed import Client, LocalCluster

    from scenarios.batch import check_dask_workers
    from scenarios.runner import EpisodeSpec

    with LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cluster, Client(cluster) as client:
        with pytest.raises(RuntimeError, match="the dask scheduler has no worker after 0.5 s"):
            check_dask_workers(client, [EpisodeSpec("Office")], wait_s=0.5)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            check_dask_workers(client, [EpisodeSpec("Office")])
            with pytest.raises(RuntimeError, match="a dask worker cannot import no_such_filters_module"):
                check_dask_workers(client, [EpisodeSpec("Office", filter="no_such_filters_module:make")])


def test_a_scenario_file_travels_with_its_episodes_instead_of_being_read_by_the_worker(tmp_path: Path) -> None:
    from scenarios.batch import _with_loaded_scenarios
    from scenarios.runner import EpisodeSpec

    mine = tmp_path / "mine.toml"
    mine.write_text('extends = "Office"\nname = "Mine"\n')
    spec = EpisodeSpec(str(mine), filter="standard", particles=20, max_steps=3)
    (loaded,) = _with_loaded_scenarios([spec])
    assert loaded == spec and loaded.loaded_scenario is not None and loaded.loaded_scenario.name == "Mine"
    # Where a worker's path names nothing (another machine, another folder): the world went along.
    mine.unlink()
    record, _ = run_job(loaded)
    assert record["status"] == "ok" and record["scenario"] == str(mine), record["error"]
    assert run_job(spec)[0]["status"] == "failed"
    # A file that does not load is left to the worker, whose episode records the file's error.
    assert _with_loaded_scenarios([spec])[0].loaded_scenario is None


def test_a_malformed_results_line_is_named(tmp_path: Path) -> None:
    good = '{"scenario": "Office", "filter": "standard", "seed": 0, "status": "failed"}'
    (tmp_path / EPISODES_JSONL).write_text(f'{good}\nnot json\n{good}\n')
    with pytest.raises(ValueError, match=r"episodes.jsonl:2: not valid JSON"):
        ResultStore(tmp_path)
    (tmp_path / EPISODES_JSONL).write_text(f'{good}\n{{"a": 1}}\n')
    with pytest.raises(ValueError, match=r"episodes.jsonl:2: missing field 'scenario'"):
        ResultStore(tmp_path)


_SLOW_BATCH = '''
import os, sys, time
from pathlib import Path
from scenarios.batch import run_batch
from scenarios.runner import EpisodeSpec

def slow_job(spec):
    (Path(sys.argv[2]) / str(os.getpid())).touch()
    time.sleep(120)

if __name__ == "__main__":
    run_batch([EpisodeSpec("Office", seed_index=i) for i in range(2)], sys.argv[1], jobs=2,
              progress=False, job=slow_job)
'''


def _start_batch_script(tmp_path: Path, source: str, stderr: int) -> subprocess.Popen:
    """Run ``source`` as ``script OUT PIDS`` in its own session; its jobs touch a file named
    by their worker's pid in ``tmp_path / "pids"``."""
    script = tmp_path / "batch_script.py"
    script.write_text(source)
    (tmp_path / "pids").mkdir()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).resolve().parents[1]),
                                                       os.environ.get("PYTHONPATH", "")]))
    return subprocess.Popen([sys.executable, str(script), str(tmp_path / "out"), str(tmp_path / "pids")], env=env,
                            stdout=subprocess.DEVNULL, stderr=stderr, start_new_session=True)


def _wait_for_two_workers(proc: subprocess.Popen, pids: Path) -> list[int]:
    """The pids of the batch's two pool workers once both have started a job."""
    workers: list[int] = []
    deadline = time.monotonic() + 60
    while len(workers) < 2 and time.monotonic() < deadline:
        assert proc.poll() is None, "the batch ended before its workers started"
        time.sleep(0.05)
        workers = [int(p.name) for p in pids.iterdir()]
    assert len(workers) == 2, "the workers did not start"
    return workers


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"  # a zombie has exited; only its parent (now init) has to reap it


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_workers_end_when_the_batch_process_alone_is_killed(tmp_path: Path, sig: int) -> None:
    # `kill PID` / `kill -9 PID` reach the batch process only, not its pool workers.
    proc = _start_batch_script(tmp_path, _SLOW_BATCH, stderr=subprocess.DEVNULL)
    try:
        workers = _wait_for_two_workers(proc, tmp_path / "pids")
        proc.send_signal(sig)
        proc.wait(timeout=30)
        deadline = time.monotonic() + 10
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(_alive(w) for w in workers), "pool workers outlived their killed batch process"
    finally:
        # Every worker that started, even if the wait for both failed.
        for pid in [proc.pid, *(int(p.name) for p in (tmp_path / "pids").iterdir())]:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        proc.wait()


def test_a_resume_refuses_a_scenario_file_changed_since_its_episodes_ran(tmp_path: Path, monkeypatch) -> None:
    from scenarios.result_store import SCENARIO_FILES_JSON
    from scenarios.runner import EpisodeSpec

    mine = tmp_path / "mine.toml"
    mine.write_text('extends = "Office"\nname = "Mine"\n')
    specs = [EpisodeSpec(str(mine), seed_index=i) for i in range(2)]
    out = tmp_path / "out"
    run_batch(specs[:1], out, jobs=1, progress=False, job=fake_job)
    assert (out / SCENARIO_FILES_JSON).is_file()
    # Unchanged but for its name and description: the resume goes on.
    mine.write_text('extends = "Office"\nname = "Mine, renamed"\ndescription = "same world"\n')
    assert len(run_batch(specs, out, jobs=1, progress=False, job=fake_job)) == 2
    # A changed world: the resume would mix its two versions under one name.
    mine.write_text('extends = "Office"\nname = "Mine"\n[noise]\npixel_std = 16.0\n')
    specs.append(EpisodeSpec(str(mine), seed_index=2))
    with pytest.raises(ValueError, match=r"scenario file .*mine.toml is not the one the episodes of it"):
        run_batch(specs, out, jobs=1, progress=False, job=fake_job)
    assert len(records_in(out)) == 2  # nothing ran
    # A new folder takes the file as it is now.
    assert len(run_batch(specs, tmp_path / "new", jobs=1, progress=False, job=fake_job)) == 3
    # The same file by another path (relative, from its folder) is refused, naming the first.
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match=r"^scenario file mine\.toml is the world of /\S*/mine\.toml, whose episodes"):
        run_batch([EpisodeSpec("mine.toml", seed_index=0)], tmp_path / "new", jobs=1, progress=False, job=fake_job)
    assert len(records_in(tmp_path / "new")) == 3


def test_trivially_different_spellings_of_a_scenario_path_are_one_key(tmp_path: Path, monkeypatch) -> None:
    """``./toml/edit.toml`` and ``toml//edit.toml`` are the ``toml/edit.toml`` a folder holds
    (``os.path.normpath``): resumed, not refused as the same world under another name."""
    from scenarios.episode_keys import canonical_scenario, spec_key
    from scenarios.runner import EpisodeSpec

    monkeypatch.chdir(tmp_path)
    (tmp_path / "toml").mkdir()
    (tmp_path / "sub").mkdir()
    (tmp_path / "toml" / "edit.toml").write_text('extends = "Office"\nname = "Edit"\n')
    run_batch([EpisodeSpec("toml/edit.toml")], "out", jobs=1, progress=False, job=fake_job)
    for spelling in ("./toml/edit.toml", "toml//edit.toml", "toml/./edit.toml", "sub/../toml/edit.toml"):
        assert spec_key(EpisodeSpec(spelling)) == spec_key(EpisodeSpec("toml/edit.toml"))
        assert len(run_batch([EpisodeSpec(spelling)], "out", jobs=1, progress=False, job=job_that_must_not_run)) == 1
    # An absolute path is another name (another working folder would read another file): refused as such.
    absolute = str(tmp_path / "sub/../toml/edit.toml")
    assert canonical_scenario(absolute) == str(tmp_path / "toml/edit.toml")
    with pytest.raises(ValueError, match=f"^scenario file {re.escape(absolute)} is the world of toml/edit.toml, whose"):
        run_batch([EpisodeSpec(absolute)], "out", jobs=1, progress=False, job=job_that_must_not_run)
    assert len(records_in(tmp_path / "out")) == 1
    assert canonical_scenario("Office") == "Office"


def test_a_built_in_given_by_its_file_is_the_same_world_under_another_name_as_a_copy_is(tmp_path: Path) -> None:
    """``Office`` and ``scenarios/builtin/Office.toml`` are one world: the second name is
    refused as a copy of the file is, either way round, not run again as a second scenario."""
    from scenarios.runner import EpisodeSpec
    from scenarios.schema import BUILTIN_DIR

    copy = tmp_path / "OfficeCopy.toml"
    copy.write_bytes((BUILTIN_DIR / "Office.toml").read_bytes())
    by_name = tmp_path / "by_name"
    run_batch([EpisodeSpec("Office")], by_name, jobs=1, progress=False, job=fake_job)
    for other in (BUILTIN_DIR / "Office.toml", copy):
        with pytest.raises(ValueError, match=rf"^scenario file {re.escape(str(other))} is the world of Office, whose "
                                             r"episodes \S+ holds under that name; .*: give it as Office, or run"):
            run_batch([EpisodeSpec(str(other))], by_name, jobs=1, progress=False, job=job_that_must_not_run)
    by_file = tmp_path / "by_file"
    run_batch([EpisodeSpec(str(BUILTIN_DIR / "Office.toml"))], by_file, jobs=1, progress=False, job=fake_job)
    with pytest.raises(ValueError, match=r"^scenario Office is the world of \S+/builtin/Office\.toml, whose episodes"):
        run_batch([EpisodeSpec("Office")], by_file, jobs=1, progress=False, job=job_that_must_not_run)
    assert len(records_in(by_name)) == len(records_in(by_file)) == 1
    # Each name resumes itself, and another world is run.
    assert len(run_batch([EpisodeSpec("Office"), EpisodeSpec("Corridor")], by_name, jobs=1, progress=False,
                         job=fake_job)) == 2


def test_one_world_under_two_names_in_one_batch_is_refused_before_any_episode(tmp_path: Path) -> None:
    """``--scenarios Office,scenarios/builtin/Office.toml`` (or a file and its copy) would
    run every episode twice, as two scenarios the report then pairs as two worlds."""
    from scenarios.runner import EpisodeSpec
    from scenarios.schema import BUILTIN_DIR

    copy = tmp_path / "mine.toml"
    copy.write_bytes((BUILTIN_DIR / "Corridor.toml").read_bytes())
    for pair in ([EpisodeSpec("Office"), EpisodeSpec(str(BUILTIN_DIR / "Office.toml"))],
                 [EpisodeSpec(str(BUILTIN_DIR / "Corridor.toml")), EpisodeSpec(str(copy))]):
        out = tmp_path / f"out{len(list(tmp_path.iterdir()))}"
        with pytest.raises(ValueError, match=r"^scenarios \S+ and \S+ are one world \(a file and a copy of it, or a "
                                             r"built-in and its file\): give it once$"):
            run_batch(pair, out, jobs=1, progress=False, job=job_that_must_not_run)
        assert not (out / "episodes.jsonl").exists()
    # The same name twice is one scenario, and two worlds are two.
    assert len(run_batch([EpisodeSpec("Office"), EpisodeSpec("Office"), EpisodeSpec(str(copy))], tmp_path / "ok",
                         jobs=1, progress=False, job=fake_job)) == 2


def _job_dying_on_seed_1(spec):
    if spec.seed_index == 1:
        time.sleep(1.0)  # let seed 0 finish first
        os._exit(1)  # as the OS's out-of-memory killer would end a worker
    return fake_job(spec)


def test_a_dask_episode_that_kills_its_workers_is_recorded_failed_and_the_others_run(tmp_path: Path) -> None:
    # Were it to stop the batch, a resume would submit it first again, for ever.
    import dask
    from dask.distributed import Client, LocalCluster

    from scenarios.runner import EpisodeSpec

    specs = [EpisodeSpec("Office", seed_index=i) for i in range(3)]
    # No retries, the first death decides; one task on the worker at a time, so that the
    # death charges only the task that caused it.
    with dask.config.set({"distributed.scheduler.allowed-failures": 0, "distributed.scheduler.worker-saturation": 1.0}):
        with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
            with Client(cluster) as client:
                records = run_batch(specs, tmp_path, executor="dask", client=client, progress=False,
                                    job=_job_dying_on_seed_1)
    errors = {r["seed"]: r["error"] for r in records}
    assert errors[0] == errors[2] == "not run"  # fake_job's record: they ran
    assert errors[1].startswith("KilledWorker: ")
    assert sorted(r["seed"] for r in records_in(tmp_path)) == [0, 1, 2]


def test_a_dead_worker_stops_the_batch_with_a_resume_hint_and_keeps_what_finished(tmp_path: Path) -> None:
    from scenarios.runner import EpisodeSpec

    specs = [EpisodeSpec("Office", seed_index=i) for i in range(2)]
    with pytest.raises(RuntimeError, match=r"a worker process died .*run the same command again to resume"):
        run_batch(specs, tmp_path, jobs=2, progress=False, job=_job_dying_on_seed_1)
    assert [r["seed"] for r in records_in(tmp_path)] == [0]


def test_an_episode_runs_with_one_blas_thread_and_the_limit_is_lifted_after(monkeypatch: pytest.MonkeyPatch) -> None:
    import numpy as np
    from threadpoolctl import threadpool_info, threadpool_limits

    import scenarios.runner
    from scenarios.batch import run_job
    from scenarios.compare import compare_job
    from scenarios.runner import EpisodeSpec

    def blas_threads() -> dict[str, int]:
        return {lib["filepath"]: lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}

    np.ones((4, 4)) @ np.ones(4)  # BLAS loaded
    seen = []

    def probe(spec: EpisodeSpec, **kwargs: object) -> None:
        seen.append(blas_threads())
        raise RuntimeError("probe")

    monkeypatch.setattr(scenarios.runner, "run_episode", probe)
    spec = EpisodeSpec(scenario="Office", filter="standard", particles=20)
    with threadpool_limits(limits=2):  # two threads outside, whatever this machine's default
        before = blas_threads()
        assert before and set(before.values()) == {2}, before
        for job in (run_job, compare_job):  # the compare batch's episodes too
            record, log = job(spec)
            assert record["status"] == "failed" and "probe" in record["error"] and log is None
            assert blas_threads() == before
    assert seen == [{path: 1 for path in before}] * 2


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600)])
def test_atomically_written_files_get_the_permissions_the_umask_gives(tmp_path: Path, umask: int, mode: int) -> None:
    # episodes.csv and the .npz logs are written this way: readable by whoever may read
    # episodes.jsonl, which is appended with open().
    from scenarios.episode_log import atomic_write_bytes

    old = os.umask(umask)
    try:
        atomic_write_bytes(tmp_path / "a.csv", b"x")
        atomic_write_bytes(tmp_path / "a.csv", b"yz")  # replacing keeps the mode
    finally:
        os.umask(old)
    assert (tmp_path / "a.csv").stat().st_mode & 0o777 == mode
    assert (tmp_path / "a.csv").read_bytes() == b"yz"
    assert [p.name for p in tmp_path.iterdir()] == ["a.csv"]


def test_a_failed_atomic_write_leaves_the_old_file_and_no_temporary_file(tmp_path: Path,
                                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "episodes.csv"
    atomic_write_bytes(target, b"old")

    def full_disk(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", full_disk)
    with pytest.raises(OSError, match="No space left"):
        atomic_write_bytes(target, b"new")
    assert [p.name for p in tmp_path.iterdir()] == ["episodes.csv"]
    assert target.read_bytes() == b"old"


def test_a_resume_refuses_a_filter_whose_module_changed_since_its_episodes_ran(tmp_path: Path, monkeypatch) -> None:
    """The resume key names a factory, not its code: an edited module would have its new
    episodes recorded beside the old ones under one filter name."""
    from scenarios.result_store import FACTORY_FILES_JSON
    from scenarios.runner import EpisodeSpec

    module = tmp_path / "bs_batch_edited.py"
    module.write_text("def mine(spec, scenario, camera, rng):\n    raise RuntimeError('version 1')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    specs = [EpisodeSpec("Office", "bs_batch_edited:mine", seed_index=i) for i in range(2)]
    out = tmp_path / "out"
    run_batch(specs[:1], out, jobs=1, progress=False, job=fake_job)
    stored = json.loads((out / FACTORY_FILES_JSON).read_text())
    assert list(stored) == ["bs_batch_edited:mine"] and len(stored["bs_batch_edited:mine"]) == 16
    assert len(run_batch(specs, out, jobs=1, progress=False, job=fake_job)) == 2  # unchanged: resumed
    module.write_text("def mine(spec, scenario, camera, rng):\n    raise RuntimeError('version 2')\n")
    specs.append(EpisodeSpec("Office", "bs_batch_edited:mine", seed_index=2))
    with pytest.raises(ValueError, match=r"^filter bs_batch_edited:mine: its module \S*bs_batch_edited\.py changed "
                                         r"since its episodes in \S+ ran"):
        run_batch(specs, out, jobs=1, progress=False, job=fake_job)
    assert len(records_in(out)) == 2  # nothing ran
    assert len(run_batch(specs, tmp_path / "new", jobs=1, progress=False, job=fake_job)) == 3  # a new folder
    # A digest kept but no episode of the filter (its batch stopped before one): the module as it
    # is now runs, and its digest replaces the kept one.
    other = tmp_path / "other"
    run_batch([EpisodeSpec("Office", "modified")], other, jobs=1, progress=False, job=fake_job)
    (other / FACTORY_FILES_JSON).write_text(json.dumps({"bs_batch_edited:mine": "0" * 16}))
    run_batch(specs[:1], other, jobs=1, progress=False, job=fake_job)
    assert len(records_in(other)) == 2
    assert json.loads((other / FACTORY_FILES_JSON).read_text()) == \
        json.loads((tmp_path / "new" / FACTORY_FILES_JSON).read_text())
    # A batch that records nothing leaves no folder behind, digests included.
    with pytest.raises(KeyboardInterrupt):
        run_batch(specs[:1], tmp_path / "gone" / "out", jobs=1, progress=False, job=interrupted)
    assert not (tmp_path / "gone").exists()


def test_pool_workers_run_a_filter_factory_and_a_resampler_from_the_working_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Spawned workers import the module themselves; the records carry its name.
    (tmp_path / "bs_batch_factories.py").write_text(
        "from filter.particle_filter import ParticleFilter\n"
        "from filter.resampling import systematic\n"
        "from scenarios.runner import filter_config\n"
        "def plain(spec, scenario, camera, rng):\n"
        "    return ParticleFilter(filter_config('standard', spec.particles, spec.overrides, scenario), camera, rng)\n"
        "def same(weights, rng):\n"
        "    return systematic(weights, rng)\n"
    )
    from scenarios.runner import EpisodeSpec

    monkeypatch.chdir(tmp_path)
    plain, own_resampler = "bs_batch_factories:plain", {"resampling": "bs_batch_factories:same"}
    specs = [EpisodeSpec("Corridor", "standard", particles=20, max_steps=6),
             EpisodeSpec("Corridor", plain, particles=20, max_steps=6),
             EpisodeSpec("Corridor", "standard", particles=20, max_steps=6, overrides=own_resampler)]
    records = run_batch(specs, tmp_path / "out", jobs=2, progress=False)
    assert all(r["status"] == "ok" for r in records)
    by = {(r["filter"], r["overrides"]): r for r in records}
    # The same filter as the built-in standard one, on the same episode: the same scores.
    drop = ("filter", "overrides", "log", "filter_ms_per_step", "frontend_ms_per_step", "env_ms_per_step")
    mine, standard, resampled = ({k: v for k, v in r.items() if k not in drop} for r in (
        by[(plain, "")], by[("standard", "")], by[("standard", "resampling=bs_batch_factories:same")]))
    assert mine == standard and resampled == standard


_INTERRUPTED_BATCH = '''
import os, signal, sys, time
from pathlib import Path
from scenarios.batch import run_batch, spec_meta
from scenarios.runner import EpisodeSpec
from scenarios.scoring import failed_record

def short_job(spec):
    (Path(sys.argv[2]) / str(os.getpid())).touch()
    time.sleep(3)
    return failed_record(spec_meta(spec), "slept"), None

if __name__ == "__main__":
    # A shell without job control starts a background command (`pytest ... &`) with SIGINT
    # ignored, and Python then installs no KeyboardInterrupt handler: restore it.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    run_batch([EpisodeSpec("Office", seed_index=i) for i in range(4)], sys.argv[1], jobs=2,
              progress=False, job=short_job)
'''


def _interrupted(proc: subprocess.Popen, started: Callable[[], object], signals: int = 1) -> bytes:
    """Once ``started()`` returns, SIGINT ``proc`` alone ``signals`` times (0.2 s apart)
    and wait for it to end; its stderr. It is killed if it outlives the test."""
    try:
        started()
        for i in range(signals):
            if i:
                time.sleep(0.2)
            proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return err


@pytest.mark.skipif(not hasattr(signal, "SIGINT"), reason="needs SIGINT")
def test_a_sigint_to_the_batch_process_alone_keeps_the_episodes_its_workers_finish(tmp_path: Path) -> None:
    # `kill -INT PID` reaches the batch process only: the episodes already running still
    # end and are written; those not started are not run.
    proc = _start_batch_script(tmp_path, _INTERRUPTED_BATCH, stderr=subprocess.PIPE)
    err = _interrupted(proc, lambda: _wait_for_two_workers(proc, tmp_path / "pids"))
    assert proc.returncode != 0 and b"KeyboardInterrupt" in err
    records = ResultStore(tmp_path / "out").records
    # The two running, and none after them: the pool holds no queued episode to start.
    assert len(records) == 2 and all(r["error"] == "slept" for r in records)
    assert {r["seed"] for r in records} == {0, 1}


_INTERRUPTED_IN_PROCESS = _INTERRUPTED_BATCH.replace("jobs=2", "jobs=1")


def _wait_for_first_episode(proc: subprocess.Popen, pids: Path) -> None:
    deadline = time.monotonic() + 60
    while not any(pids.iterdir()) and time.monotonic() < deadline:
        assert proc.poll() is None, "the batch ended before its first episode started"
        time.sleep(0.05)
    assert any(pids.iterdir()), "the first episode did not start"


@pytest.mark.skipif(not hasattr(signal, "SIGINT"), reason="needs SIGINT")
@pytest.mark.parametrize("signals", [1, 2])
def test_a_sigint_with_one_job_lets_the_running_episode_finish_and_a_second_stops_it(
    tmp_path: Path, signals: int
) -> None:
    # --jobs 1 runs the episodes in the batch process itself: the first SIGINT is held
    # until the running episode is written, as a pool worker's would be; a second one
    # interrupts it (and it is lost, as a worker's under Ctrl-C).
    proc = _start_batch_script(tmp_path, _INTERRUPTED_IN_PROCESS, stderr=subprocess.PIPE)
    err = _interrupted(proc, lambda: _wait_for_first_episode(proc, tmp_path / "pids"), signals)
    assert proc.returncode != 0 and b"KeyboardInterrupt" in err
    assert b"finishing the running episode (interrupt again to stop now)" in err
    kept = ResultStore(tmp_path / "out").records if (tmp_path / "out").exists() else []
    assert [r["seed"] for r in kept] == ([0] if signals == 1 else [])
    assert len(list((tmp_path / "pids").iterdir())) == 1  # no other episode started


@pytest.fixture
def python_sigint_handler():
    """Python's own SIGINT handler in place (a shell without job control starts a
    background pytest with SIGINT ignored), and the previous one back afterwards."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


def _self_interrupting_jobs(when: set[int], ran: list[int]) -> Callable:
    def job(spec):
        ran.append(spec.seed_index)
        if spec.seed_index in when:
            os.kill(os.getpid(), signal.SIGINT)
        return fake_job(spec)
    return job


@pytest.mark.skipif(not hasattr(signal, "SIGINT"), reason="needs SIGINT")
def test_with_one_job_a_sigint_while_the_episode_is_written_is_held_too(python_sigint_handler) -> None:
    from scenarios.batch import _local_results
    from scenarios.runner import EpisodeSpec

    ran: list[int] = []
    results = _local_results([EpisodeSpec("Office", seed_index=i) for i in range(3)], 1,
                             _self_interrupting_jobs(set(), ran))
    next(results)
    os.kill(os.getpid(), signal.SIGINT)  # as the batch writes episode 0: held, not raised here
    with pytest.raises(KeyboardInterrupt):
        next(results)  # and no other episode starts
    assert ran == [0]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


@pytest.mark.skipif(not hasattr(signal, "SIGINT"), reason="needs SIGINT")
def test_with_one_job_a_sigint_in_the_last_episode_ends_the_batch_as_run(python_sigint_handler, capfd) -> None:
    from scenarios.batch import _local_results
    from scenarios.runner import EpisodeSpec

    ran: list[int] = []
    specs = [EpisodeSpec("Office", seed_index=i) for i in range(2)]
    assert len(list(_local_results(specs, 1, _self_interrupting_jobs({1}, ran)))) == 2
    assert "\nbearing-slam: interrupted; finishing the running episode" in capfd.readouterr().err
    with pytest.raises(KeyboardInterrupt):  # one in an earlier episode stops the batch after it
        list(_local_results(specs, 1, _self_interrupting_jobs({0}, ran)))
    assert ran == [0, 1, 0]


@pytest.mark.skipif(not hasattr(signal, "SIGINT"), reason="needs SIGINT")
def test_with_one_job_a_callers_sigint_handler_and_a_thread_are_left_alone(python_sigint_handler) -> None:
    import threading

    from scenarios.batch import _sigint_held_to_episode_end

    def own(signum, frame):
        pass

    signal.signal(signal.SIGINT, own)
    with _sigint_held_to_episode_end() as interrupted:
        assert signal.getsignal(signal.SIGINT) is own
    assert signal.getsignal(signal.SIGINT) is own and not interrupted()
    signal.signal(signal.SIGINT, signal.default_int_handler)
    seen = []

    def in_thread():
        with _sigint_held_to_episode_end() as interrupted:
            seen.append((signal.getsignal(signal.SIGINT), interrupted()))

    worker = threading.Thread(target=in_thread)
    worker.start()
    worker.join()
    assert seen == [(signal.default_int_handler, False)]


@pytest.mark.parametrize(
    ("filter_name", "spellings", "canonical"),
    [("modified", ["crossover_prob=0.1", "crossover_prob=0.10", "crossover_prob=1e-1", "crossover_prob= .1"],
      "crossover_prob=0.1"),
     ("modified", ["sigma_inflation=2", "sigma_inflation=2.0", "sigma_inflation=+2.000"], "sigma_inflation=2"),
     ("standard", ["crossover=true", "crossover=True", "crossover=yes", "crossover=1", "crossover=on"], "crossover=true"),
     ("modified", ["subsample_min=5", "subsample_min=05", "subsample_min=+5"], "subsample_min=5"),
     ("fastslam2", ["resample_threshold=0.25", "resample_threshold=0.250"], "resample_threshold=0.25")],
)
def test_overrides_spelled_differently_but_meaning_the_same_share_a_key(filter_name: str, spellings: list,
                                                                        canonical: str) -> None:
    from scenarios.episode_keys import canonical_overrides, spec_key
    from scenarios.runner import EpisodeSpec, overrides_from_text

    keys = {spec_key(EpisodeSpec("Office", filter=filter_name, overrides=overrides_from_text(s))) for s in spellings}
    assert len(keys) == 1
    # The canonical spelling keeps the key records were stored under before keys read values.
    assert json.loads(keys.pop())[5] == canonical
    for text in spellings:
        record = {"scenario": "Office", "filter": filter_name, "seed_index": 0, "particles": 500, "source": "frontend",
                  "overrides": text, "max_steps": None, "root_seed": 0}
        assert record_key(record) == spec_key(EpisodeSpec("Office", filter=filter_name,
                                                          overrides=overrides_from_text(canonical)))
    # And it reads back to exactly the value the other spellings give.
    from filter.config import FilterConfig

    if filter_name == "modified":
        parse = FilterConfig.modified().with_overrides
        assert {parse(dict(overrides_from_text(s))) for s in spellings} == {parse(dict(overrides_from_text(canonical)))}
    assert canonical_overrides(filter_name, overrides_from_text(spellings[-1])) == overrides_from_text(canonical)


def test_overrides_the_config_cannot_read_or_a_factory_reads_are_keyed_as_given() -> None:
    from scenarios.episode_keys import canonical_overrides

    assert canonical_overrides("modified", {"crossover_prob": "lots"}) == (("crossover_prob", "lots"),)
    assert canonical_overrides("modified", {"no_such_field": "0.10"}) == (("no_such_field", "0.10"),)
    assert canonical_overrides("my_filters:wide", {"crossover_prob": "0.10"}) == (("crossover_prob", "0.10"),)
    assert record_key({"filter": "modified", "overrides": "not pairs"}) == record_key({"filter": "modified",
                                                                                       "overrides": "not pairs"})


def test_a_source_recorded_under_another_spelling_has_the_key_of_its_canonical_name() -> None:
    from scenarios.episode_keys import spec_key
    from scenarios.runner import EpisodeSpec

    record = {"scenario": "Office", "filter": "modified", "seed_index": 0, "particles": 500, "overrides": "",
              "max_steps": None, "root_seed": 0}
    want = spec_key(EpisodeSpec("Office", source="frontend:merge_ramps=true,ramp_floor=0.5"))
    for source in ("frontend:merge_ramps=True,ramp_floor=0.5", "frontend:ramp_floor=0.50, merge_ramps=yes"):
        assert record_key(record | {"source": source}) == want
    assert record_key(record | {"source": "frontend:merge_ramps=false"}) == spec_key(EpisodeSpec("Office"))
    assert record_key(record | {"source": "no such source"}) != want  # kept as recorded


def test_a_resume_finds_records_of_another_spelling_and_records_the_canonical_one(tmp_path: Path) -> None:
    from scenarios.batch import spec_meta
    from scenarios.runner import EpisodeSpec
    from scenarios.scoring import failed_record

    out = tmp_path / "out"
    batch = BatchSpec(scenarios=("Office",), filters=("modified",), seeds=1, particles=PARTICLES,
                      overrides=(("crossover_prob", "0.10"),))
    records = run_batch(batch, out, jobs=1, progress=False, job=fake_job)
    assert [r["overrides"] for r in records] == ["crossover_prob=0.1"]  # run and recorded canonically
    for spelling in ("0.1", "1e-1", "0.100"):
        again = BatchSpec(**{**batch.__dict__, "overrides": (("crossover_prob", spelling),)})
        assert run_batch(again, out, jobs=1, progress=False, job=job_that_must_not_run) == records
    # A record written before keys read values, under a spelling no batch now records.
    old = EpisodeSpec("Office", filter="modified", particles=PARTICLES, overrides={"sigma_inflation": "2.0"})
    legacy = tmp_path / "legacy"
    legacy.mkdir()
    (legacy / EPISODES_JSONL).write_text(json.dumps(failed_record(spec_meta(old), "not run")) + "\n")
    assert json.loads((legacy / EPISODES_JSONL).read_text())["overrides"] == "sigma_inflation=2.0"
    given = BatchSpec(scenarios=("Office",), filters=("modified",), seeds=1, particles=PARTICLES,
                      overrides=(("sigma_inflation", "2"),))
    assert len(run_batch(given, legacy, jobs=1, progress=False, job=job_that_must_not_run)) == 1


def test_a_resume_says_how_many_episodes_it_found_recorded(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    one = BatchSpec(scenarios=("Office",), filters=("modified",), seeds=1, particles=PARTICLES)
    run_batch(one, out, jobs=1, progress=False, job=fake_job)
    assert "resuming" not in capsys.readouterr().err  # a fresh folder
    run_batch(one, out, jobs=1, progress=False, job=job_that_must_not_run)
    assert capsys.readouterr().err == f"resuming {out}: 1 of 1 episodes already recorded, 0 to run\n"
    two = BatchSpec(**{**one.__dict__, "seeds": 2})
    run_batch(two, out, jobs=1, progress=False, job=fake_job)
    assert capsys.readouterr().err == f"resuming {out}: 1 of 2 episodes already recorded, 1 to run\n"


def test_a_resume_reruns_an_ok_episode_whose_log_is_missing_or_unreadable(tmp_path: Path, capsys) -> None:
    """A record stands for its log: one whose log was deleted or cut short runs again (its
    new log replaces the damaged one), the others are skipped, and no record is lost."""
    from scenarios.episode_log import log_is_whole

    out = tmp_path / "out"
    batch = BatchSpec(scenarios=("Office",), filters=("standard",), seeds=3, particles=PARTICLES)
    logs = [out / r["log"] for r in run_batch(batch, out, jobs=1, progress=False, job=ok_job)]
    logs[0].unlink()
    logs[1].write_bytes(logs[1].read_bytes()[:100])
    capsys.readouterr()
    assert len(run_batch(batch, out, jobs=1, progress=False, job=ok_job)) == 3
    err = capsys.readouterr().err
    for seed in (0, 1):
        assert (f"episode log {logs[seed]} is missing or unreadable: running Office / standard / seed {seed} "
                "again\n") in err
    assert err.endswith(f"resuming {out}: 1 of 3 episodes already recorded, 2 to run\n")
    assert all(log_is_whole(p) for p in logs) and len(records_in(out)) == 5
    run_batch(batch, out, jobs=1, progress=False, job=job_that_must_not_run)


def test_a_failed_batch_never_removes_a_folder_that_was_there_before(tmp_path: Path, monkeypatch) -> None:
    """Reached through ``..`` (``new/../existing``), an empty folder that existed, or one
    holding a file of the batch's name, stays, and so does the file."""
    monkeypatch.chdir(tmp_path)
    batch = BatchSpec(scenarios=("Office",), filters=("modified",), seeds=1, particles=PARTICLES)
    (tmp_path / "existing").mkdir()
    (tmp_path / "userdir").mkdir()
    (tmp_path / "userdir" / "scenario_files.json").write_text("{}")
    for out in ("new1/../existing", "new2/../userdir"):
        with pytest.raises(KeyboardInterrupt):
            run_batch(batch, out, jobs=1, progress=False, job=interrupted)
    assert (tmp_path / "existing").is_dir()
    assert (tmp_path / "userdir" / "scenario_files.json").read_text() == "{}"
    with pytest.raises(KeyboardInterrupt):  # and a folder it made is removed
        run_batch(batch, "new3/out", jobs=1, progress=False, job=interrupted)
    assert not (tmp_path / "new3").exists()
    with pytest.raises(KeyboardInterrupt):  # also one made on the way through ..
        run_batch(batch, "new4/../fresh", jobs=1, progress=False, job=interrupted)
    assert not (tmp_path / "new4").exists() and not (tmp_path / "fresh").exists()
    mine = tmp_path / "mine.toml"  # a scenario file: its digest is written before any episode
    mine.write_text('extends = "Office"\nname = "Mine"\n')
    by_file = BatchSpec(scenarios=(str(mine),), filters=("modified",), seeds=1, particles=PARTICLES)
    with pytest.raises(KeyboardInterrupt):  # the detour is deeper than the results folder
        run_batch(by_file, "new5/x/../../fresh5", jobs=1, progress=False, job=interrupted)
    assert not (tmp_path / "new5").exists() and not (tmp_path / "fresh5").exists()


def test_an_unreachable_scheduler_leaves_no_results_folder_behind(tmp_path: Path) -> None:
    import dask
    import dask.distributed  # noqa: F401  (its config's defaults first: leaving the set below drops a new section)

    mine = tmp_path / "mine.toml"  # a scenario file: its digest is written before any episode
    mine.write_text('extends = "Office"\nname = "Mine"\n')
    batch = BatchSpec(scenarios=(str(mine),), filters=("modified",), seeds=1, particles=PARTICLES)
    out = tmp_path / "new" / "out"
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        with pytest.raises(OSError, match="Timed out trying to connect to tcp://127.0.0.1:1"):
            run_batch(batch, out, executor="dask", scheduler="tcp://127.0.0.1:1", progress=False)
        assert not (tmp_path / "new").exists()  # nor the folder above it, made for it
        # A folder that was there before is left as it was, with what it holds.
        (tmp_path / "kept").mkdir()
        (tmp_path / "kept" / "notes.txt").write_text("mine\n")
        with pytest.raises(OSError):
            run_batch(batch, tmp_path / "kept", executor="dask", scheduler="tcp://127.0.0.1:1", progress=False)
        assert sorted(p.name for p in (tmp_path / "kept").iterdir()) == ["notes.txt", "scenario_files.json"]


def test_the_score_table_is_mean_and_student_t_half_width_and_says_when_there_is_no_ci() -> None:
    from scipy import stats

    def row(scenario: str, seed: int, rmse: float | None, status: str = "ok") -> dict:
        return {"scenario": scenario, "filter": "standard", "seed": seed, "status": status, "position_rmse_m": rmse}

    values = [0.2, 0.5, 0.35]
    records = [row("Office", i, v) for i, v in enumerate(values)]
    records += [row("Loop", 0, 0.4), row("Loop", 1, None, status="failed")]  # one ok seed
    records += [row("Hall", 0, 0.3), row("Hall", 1, 0.6), row("Hall", 2, None)]  # a score left empty
    lines = {line.split()[0]: line for line in score_table(records).splitlines()[2:]}
    lo, hi = stats.t.interval(0.95, 2, loc=np.mean(values), scale=stats.sem(values))
    assert lines["Office"].split()[3] == f"{np.mean(values):.3f}±{(hi - lo) / 2:.3f}"
    assert "0.400 (n=1)" in lines["Loop"] and "nan" not in lines["Loop"]  # no CI from one seed
    hall = stats.t.ppf(0.975, 1) * np.std([0.3, 0.6], ddof=1) / np.sqrt(2)
    assert f"0.450±{hall:.3f} (n=2)" in lines["Hall"]


@pytest.mark.parametrize(("line", "message"), [
    ('{"scenario": "Corridor", "seed": 0, "status": "ok"}', "episodes.jsonl:2: missing field 'filter'"),
    ('{"scenario": "Corridor", "filter": "standard", "seed": 0, "status": "ok", "max_steps": [1]}',
     "episodes.jsonl:2: field 'max_steps' must be an integer or null >= 1, got [1]"),
])
def test_a_resume_refuses_a_damaged_record_before_running_anything(tmp_path: Path, line: str, message: str) -> None:
    out = tmp_path / "out"
    spec = BatchSpec(scenarios=("Corridor",), filters=("standard",), seeds=1, particles=20, max_steps=5)
    run_batch(spec, out, jobs=1, progress=False)
    good = (out / "episodes.jsonl").read_text()
    (out / "episodes.jsonl").write_text(good + line + "\n")
    with pytest.raises(ValueError, match=re.escape(message)):
        run_batch(dataclasses.replace(spec, seeds=2), out, jobs=1, progress=False)
    assert (out / "episodes.jsonl").read_text() == good + line + "\n"  # nothing ran, nothing written


def test_one_episode_given_under_two_spellings_is_counted_once(tmp_path: Path, monkeypatch, capsys) -> None:
    """``x.toml`` and ``./x.toml`` are one episode: a fresh folder is not "resuming" with
    one of two recorded, and a resume counts one of one."""
    from scenarios.runner import EpisodeSpec

    monkeypatch.chdir(tmp_path)
    (tmp_path / "x.toml").write_text('extends = "Office"\nname = "X"\n')
    specs = [EpisodeSpec("x.toml"), EpisodeSpec("./x.toml")]
    assert len(run_batch(specs, tmp_path / "fresh", jobs=1, progress=False, job=fake_job)) == 1
    assert "resuming" not in capsys.readouterr().err
    run_batch(specs, tmp_path / "fresh", jobs=1, progress=False, job=job_that_must_not_run)
    assert "fresh: 1 of 1 episodes already recorded, 0 to run" in capsys.readouterr().err


def test_a_batch_into_a_folder_another_batch_is_writing_is_refused_before_it_runs_anything(tmp_path: Path) -> None:
    out = tmp_path / "out"
    run_batch(ONE_EPISODE, out, jobs=1, progress=False, job=fake_job)  # recorded failed: a retry would run it
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    # Held as a batch holds it (another open of the folder: flock conflicts as between
    # two processes): refused, nothing run or written; released, the folder is free again.
    with writing(out):
        with pytest.raises(FolderInUseError, match=f"results folder {re.escape(str(out))} is being written by "
                                                   "another batch; wait for it to end, or give another --out"):
            run_batch(ONE_EPISODE, out, jobs=1, progress=False, retry_failed=True, job=job_that_must_not_run)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # no lock file either
    run_batch(ONE_EPISODE, out, jobs=1, progress=False, retry_failed=True, job=ok_job)
    assert [r["status"] for r in records_in(out)] == ["failed", "ok"]


def test_a_refused_batch_removes_nothing_of_a_folder_another_batch_made_after_it_began(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # The folder was missing when the refused batch looked, then the other batch made it
    # and holds it: it is the other batch's, scenario digests and all.
    out = tmp_path / "new" / "out"
    out.mkdir(parents=True)
    (out / SCENARIO_FILES_JSON).write_text("{}")
    monkeypatch.setattr(batch_module, "_missing_folders", lambda path: [out, tmp_path / "new"])
    with writing(out):
        with pytest.raises(FolderInUseError):
            run_batch(ONE_EPISODE, out, jobs=1, progress=False, job=job_that_must_not_run)
    assert [p.name for p in out.iterdir()] == [SCENARIO_FILES_JSON]


def test_a_folder_the_kernel_cannot_lock_is_named_and_the_batch_removes_the_folders_it_made(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # ENOLCK (an NFS mount without a lock daemon): the error names the folder, and the
    # folders the batch made for it go, as for any batch that records nothing.
    import errno
    import fcntl

    def no_locks(fd, operation):
        raise OSError(errno.ENOLCK, os.strerror(errno.ENOLCK))

    monkeypatch.setattr(fcntl, "flock", no_locks)
    out = tmp_path / "new" / "out"
    with pytest.raises(OSError, match=f"cannot lock results folder {re.escape(str(out))}: ") as caught:
        run_batch(ONE_EPISODE, out, jobs=1, progress=False, job=job_that_must_not_run)
    assert caught.value.errno == errno.ENOLCK
    assert list(tmp_path.iterdir()) == []


def test_the_command_line_refuses_a_second_batch_into_a_folder_in_use(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\nfrom pathlib import Path\nfrom scenarios.result_store import writing\n"
         "with writing(Path(sys.argv[1])):\n    print('held', flush=True)\n    time.sleep(600)", str(out)],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "held\n"
        done = subprocess.run([sys.executable, "-m", "scenarios", "run", "--scenarios", "Office", "--seeds", "1",
                               "--particles", "20", "--max-steps", "5", "--jobs", "1", "--no-progress", "--out", str(out)],
                              capture_output=True, text=True, timeout=120)
    finally:
        holder.kill()
        holder.wait()
    assert done.returncode == 2
    assert f"bearing-slam: error: results folder {out} is being written by another batch" in done.stderr
    assert list(out.iterdir()) == []


def test_a_resume_with_nothing_to_run_rewrites_a_stale_csv(tmp_path: Path) -> None:
    # A kill between a record's append and the CSV rewrite leaves the CSV without it;
    # the next run of the batch, with nothing left to run, brings the CSV up to date.
    (spec,) = ONE_EPISODE.episodes()
    append_jsonl(tmp_path / EPISODES_JSONL, {**spec_meta(spec), "status": "ok", "error": ""})
    (tmp_path / EPISODES_CSV).write_text("stale\n")
    records = run_batch(ONE_EPISODE, tmp_path, jobs=1, progress=False, job=job_that_must_not_run)
    assert [r["status"] for r in records] == ["ok"]
    assert [(r["scenario"], r["status"]) for r in csv_rows(tmp_path)] == [("Office", "ok")]


def _run(specs, out, job=fake_job, **kwargs):
    return run_batch(specs, out, jobs=1, progress=False, job=job, **kwargs)


MINE = 'extends = "Office"\nname = "Mine"\n'
MINE_EDITED = 'extends = "Office"\nname = "Mine"\n[noise]\npixel_std = 16.0\n'


def test_a_record_stored_under_another_spelling_of_its_file_path_is_resumed(tmp_path: Path, monkeypatch) -> None:
    # A record keeps the path as its batch was given it ("./toml/edit.toml"); its key is the
    # path spelled one way (canonical_settings -> canonical_scenario), so the same file
    # given as "toml/edit.toml" resumes it instead of running it again.
    monkeypatch.chdir(tmp_path)
    (tmp_path / "toml").mkdir()
    (tmp_path / "toml" / "edit.toml").write_text(MINE)
    _run([EpisodeSpec("./toml/edit.toml")], "out")
    assert [r["scenario"] for r in records_in(tmp_path / "out")] == ["./toml/edit.toml"]
    assert len(_run([EpisodeSpec("toml/edit.toml")], "out", job=job_that_must_not_run)) == 1


def test_one_episode_listed_twice_in_a_batch_runs_once(tmp_path: Path, monkeypatch) -> None:
    # Two specs with one key (here two spellings of one file) are one episode: recorded
    # once, not twice under one key.
    monkeypatch.chdir(tmp_path)
    (tmp_path / "edit.toml").write_text(MINE)
    records = _run([EpisodeSpec("edit.toml"), EpisodeSpec("./edit.toml"), EpisodeSpec("Corridor"),
                    EpisodeSpec("Corridor")], "out")
    assert len(records) == 2 and len(records_in(tmp_path / "out")) == 2


def test_a_lost_log_of_an_episode_outside_the_batch_is_not_said_to_run_again(tmp_path: Path, capsys) -> None:
    # Only this batch's episodes run again: the message about a missing log must not claim
    # that another batch's episode does.
    out = tmp_path / "out"
    two = BatchSpec(scenarios=("Office",), filters=("standard",), seeds=2, particles=20)
    records = _run(two, out, job=ok_job)
    (out / records[1]["log"]).unlink()
    capsys.readouterr()
    one = BatchSpec(**{**two.__dict__, "seeds": 1})
    assert len(_run(one, out, job=job_that_must_not_run)) == 1
    assert capsys.readouterr().err == f"resuming {out}: 1 of 1 episodes already recorded, 0 to run\n"


def _digest_without_episodes(tmp_path: Path) -> tuple[Path, Path]:
    """A results folder (there before) that keeps the digest of ``mine.toml`` but holds no
    episode of it: its batch was interrupted before the first episode."""
    out = tmp_path / "out"
    out.mkdir()
    mine = tmp_path / "mine.toml"
    mine.write_text(MINE)
    with pytest.raises(KeyboardInterrupt):
        _run([EpisodeSpec(str(mine))], out, job=interrupted)
    assert str(mine) in json.loads((out / SCENARIO_FILES_JSON).read_text())
    assert not (out / EPISODES_JSONL).exists() or not records_in(out)
    return out, mine


def test_a_file_edited_before_any_episode_of_it_was_recorded_runs(tmp_path: Path) -> None:
    # The edited-file refusal protects recorded episodes from being mixed with a new world;
    # with none recorded there is nothing to mix: the batch runs, and keeps the new digest.
    from scenarios.schema import scenario_file_digest

    out, mine = _digest_without_episodes(tmp_path)
    mine.write_text(MINE_EDITED)
    assert len(_run([EpisodeSpec(str(mine))], out)) == 1
    assert json.loads((out / SCENARIO_FILES_JSON).read_text())[str(mine)] == scenario_file_digest(mine)


def test_a_copy_of_a_file_the_folder_holds_no_episodes_of_is_no_twin(tmp_path: Path) -> None:
    # "The same world under another name" is refused because the folder holds episodes of
    # the first name; a digest with no episodes behind it names no world of the folder.
    out, mine = _digest_without_episodes(tmp_path)
    copy = tmp_path / "copy.toml"
    copy.write_text(MINE)
    assert len(_run([EpisodeSpec(str(copy))], out)) == 1


def test_a_folder_written_before_digests_were_kept_takes_its_files_as_they_are(tmp_path: Path) -> None:
    # check_scenario_files: "A folder written before the digests were kept takes the files
    # as they are now" -- resumed, not refused as edited, and the digest is kept from then on.
    out = tmp_path / "out"
    mine = tmp_path / "mine.toml"
    mine.write_text(MINE)
    _run([EpisodeSpec(str(mine))], out)
    (out / SCENARIO_FILES_JSON).unlink()
    mine.write_text(MINE_EDITED)
    assert len(_run([EpisodeSpec(str(mine))], out, job=job_that_must_not_run)) == 1
    assert str(mine) in json.loads((out / SCENARIO_FILES_JSON).read_text())


def test_a_batch_stopped_after_it_recorded_an_episode_keeps_the_digests(tmp_path: Path) -> None:
    # run_batch cleans up only a folder that recorded nothing: once an episode is recorded,
    # the digest of its file must stay, or an edited file would later resume silently.
    def one_then_interrupted(spec):
        if spec.seed_index == 0:
            return fake_job(spec)
        raise KeyboardInterrupt

    mine = tmp_path / "mine.toml"
    mine.write_text(MINE)
    out = tmp_path / "new" / "out"
    specs = [EpisodeSpec(str(mine), seed_index=i) for i in range(2)]
    with pytest.raises(KeyboardInterrupt):
        run_batch(specs, out, jobs=1, progress=False, job=one_then_interrupted)
    assert len(records_in(out)) == 1 and (out / SCENARIO_FILES_JSON).is_file()
    mine.write_text(MINE_EDITED)
    with pytest.raises(ValueError, match="is not the one the episodes of it"):
        _run(specs, out, job=job_that_must_not_run)


class _InlinePool:
    """A ``ProcessPoolExecutor`` stand-in: each job runs when it is submitted (its
    ``BrokenProcessPool`` too, for the seeds in ``dies``)."""

    dies: set[int] = set()

    def __init__(self, *args, **kwargs) -> None:
        pass

    def submit(self, fn, spec):
        fut: Future = Future()
        if spec.seed_index in self.dies:
            fut.set_exception(BrokenProcessPool("a worker died"))
        else:
            fut.set_result(fn(spec))
        return fut

    def shutdown(self, **kwargs) -> None:
        pass


def test_at_most_one_episode_per_worker_is_handed_to_the_pool(tmp_path: Path, monkeypatch) -> None:
    # The pool's queue cannot be cancelled: a deeper backlog would go on starting episodes
    # after a SIGINT. So the batch never has more episodes in the pool than workers.
    in_pool = []

    def one_done(futures, return_when):
        in_pool.append(len(futures))
        first = next(iter(futures))
        return {first}, set(futures) - {first}

    monkeypatch.setattr(batch_module, "ProcessPoolExecutor", _InlinePool)
    monkeypatch.setattr(batch_module, "wait", one_done)
    specs = [EpisodeSpec("Office", seed_index=i) for i in range(5)]
    assert len(run_batch(specs, tmp_path, jobs=2, progress=False, job=fake_job)) == 5
    assert in_pool == [2, 2, 2, 2, 1]


@pytest.mark.parametrize(("episodes", "interrupted_at", "kept"), [(5, 2, 3), (3, 2, 3)])
def test_a_sigint_in_the_pools_last_episodes_ends_the_batch_as_run(
    tmp_path: Path, monkeypatch, episodes: int, interrupted_at: int, kept: int
) -> None:
    # The SIGINT stops the wait; the two episodes in the pool are kept. With episodes
    # left to start the batch stops (KeyboardInterrupt); after the last ones it ends as
    # run, with nothing left to resume, as --jobs 1 does.
    waits = []

    def interrupted_wait(futures, return_when):
        waits.append(len(futures))
        if len(waits) == interrupted_at:
            raise KeyboardInterrupt
        first = next(iter(futures))
        return {first}, set(futures) - {first}

    monkeypatch.setattr(batch_module, "ProcessPoolExecutor", _InlinePool)
    monkeypatch.setattr(batch_module, "wait", interrupted_wait)
    specs = [EpisodeSpec("Office", seed_index=i) for i in range(episodes)]
    if kept < episodes:
        with pytest.raises(KeyboardInterrupt):
            run_batch(specs, tmp_path, jobs=2, progress=False, job=fake_job)
    else:
        assert len(run_batch(specs, tmp_path, jobs=2, progress=False, job=fake_job)) == episodes
    assert len(records_in(tmp_path)) == kept


def test_a_ctrl_c_that_interrupts_the_pools_last_episodes_stops_the_batch(tmp_path: Path, monkeypatch) -> None:
    # Ctrl-C in a terminal signals the workers too: their episodes end in KeyboardInterrupt
    # and are not recorded. In the pool's last episodes the batch ended as run (exit 0,
    # "2 episodes in DIR (0 failed)" of 4, no word of an interruption); it must stop, as
    # with episodes left to start, so that the command says to resume.
    class Pool(_InlinePool):
        def submit(self, fn, spec):
            fut: Future = Future()
            if spec.seed_index == 2:  # its worker got the SIGINT too
                fut.set_exception(KeyboardInterrupt())
            else:
                fut.set_result(fn(spec))
            return fut

    waits = []

    def interrupted_wait(futures, return_when):
        waits.append(len(futures))
        if len(waits) == 2:
            raise KeyboardInterrupt
        first = min(futures, key=lambda f: f.result()[0]["seed"])
        return {first}, set(futures) - {first}

    monkeypatch.setattr(batch_module, "ProcessPoolExecutor", Pool)
    monkeypatch.setattr(batch_module, "wait", interrupted_wait)
    specs = [EpisodeSpec("Office", seed_index=i) for i in range(3)]
    with pytest.raises(KeyboardInterrupt):
        run_batch(specs, tmp_path, jobs=2, progress=False, job=fake_job)
    assert sorted(r["seed"] for r in records_in(tmp_path)) == [0, 1]  # the finished ones are kept
    assert len(run_batch(specs, tmp_path, jobs=2, progress=False, job=fake_job)) == 3  # the resume runs seed 2


@pytest.mark.skipif(not hasattr(signal, "SIGINT"), reason="needs SIGINT")
def test_a_sigint_while_the_pools_batch_writes_an_episode_keeps_the_running_ones(
    tmp_path: Path, monkeypatch, python_sigint_handler, capfd
) -> None:
    # `kill -INT PID` as the batch process writes a finished episode (an fsync, the CSV of a
    # large folder) stopped the batch there: the episodes still running in the pool were
    # lost, where one in the wait keeps them. It is held to the end of the write, as with
    # --jobs 1.
    real_append = ResultStore.append

    def interrupted_append(self, record):
        if record["seed"] == 0:
            os.kill(os.getpid(), signal.SIGINT)
        real_append(self, record)

    def in_order(futures, return_when):
        first = min(futures, key=lambda f: f.result()[0]["seed"])
        return {first}, set(futures) - {first}

    monkeypatch.setattr(batch_module, "ProcessPoolExecutor", _InlinePool)
    monkeypatch.setattr(batch_module, "wait", in_order)
    monkeypatch.setattr(ResultStore, "append", interrupted_append)
    specs = [EpisodeSpec("Office", seed_index=i) for i in range(3)]
    with pytest.raises(KeyboardInterrupt):  # seed 2 was left to start
        run_batch(specs, tmp_path, jobs=2, progress=False, job=fake_job)
    assert sorted(r["seed"] for r in records_in(tmp_path)) == [0, 1]  # seed 1, running meanwhile, kept
    assert "bearing-slam: interrupted; finishing the running episodes" in capfd.readouterr().err
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_dead_worker_keeps_an_episode_that_finished_in_the_same_wait(tmp_path: Path, monkeypatch) -> None:
    # One wait can return a finished episode beside the broken one; whichever is looked at
    # first, the finished episode is written before the batch stops.
    class Pool(_InlinePool):
        dies = {1}

    def broken_first(futures, return_when):
        return sorted(futures, key=lambda f: f.exception() is None), set()

    monkeypatch.setattr(batch_module, "ProcessPoolExecutor", Pool)
    monkeypatch.setattr(batch_module, "wait", broken_first)
    specs = [EpisodeSpec("Office", seed_index=i) for i in range(2)]
    with pytest.raises(RuntimeError, match="a worker process died"):
        run_batch(specs, tmp_path, jobs=2, progress=False, job=fake_job)
    assert [r["seed"] for r in records_in(tmp_path)] == [0]


def test_a_zip_without_meta_json_is_no_whole_episode_log(tmp_path: Path) -> None:
    # log_is_whole: "the file is there, its directory is whole and lists meta_json ... another
    # file fails": an .npz that is not an EpisodeLog's would be taken for the episode's log,
    # and a resume would skip the episode whose log it is not.
    from scenarios.episode_log import log_is_whole

    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    log = EpisodeLog({"x": np.zeros(3)}).save(tmp_path / "log.npz")
    assert not log_is_whole(other)
    assert log_is_whole(log)


def test_the_score_table_never_prints_a_nonzero_half_width_as_zero() -> None:
    # Association accuracy 0.921 ± 0.004 over 108 episodes read "0.92±0.00" at the
    # column's 2 decimals: the half-width now gets its first significant digit.
    from scipy import stats

    values = [0.918, 0.921, 0.924, 0.920, 0.922]
    records = [{"scenario": "Office", "filter": "modified", "seed": i, "status": "ok", "association_accuracy": v}
               for i, v in enumerate(values)]
    half = stats.t.ppf(0.975, 4) * np.std(values, ddof=1) / np.sqrt(5)
    assert half < 0.005
    line = score_table(records).splitlines()[2]
    assert f"{np.mean(values):.3f}±{half:.3f}" in line and "±0.00 " not in line + " "


def _unwritable_folder(tmp_path: Path) -> Path:
    """A folder no file can be made in: a read-only one, or for root (whom permissions do
    not stop) sysfs's ``/sys/kernel``."""
    if os.geteuid() != 0:
        folder = tmp_path / "read-only"
        folder.mkdir()
        folder.chmod(0o555)
        return folder
    if not Path("/sys/kernel").is_dir():
        pytest.skip("running as root, with no folder that refuses root's files")
    return Path("/sys/kernel")


@pytest.mark.skipif(not hasattr(os, "geteuid"), reason="needs a POSIX file system")
def test_a_results_folder_that_cannot_be_written_is_refused_before_any_episode(tmp_path: Path) -> None:
    # The first episodes ran (minutes, on every worker), and the batch failed only at their
    # first write: "[Errno 13] Permission denied: 'DIR/batches.jsonl'".
    folder = _unwritable_folder(tmp_path)
    with pytest.raises(OSError, match=rf"^\[Errno \d+\] results folder {re.escape(str(folder))} is not writable"):
        run_batch([EpisodeSpec("Office")], folder, jobs=1, progress=False, job=job_that_must_not_run)
    # The check leaves a writable folder as it was.
    out = tmp_path / "out"
    run_batch([EpisodeSpec("Office")], out, jobs=1, progress=False, job=fake_job)
    before = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in out.iterdir() if p.is_file()}
    run_batch([EpisodeSpec("Office")], out, jobs=1, progress=False, job=job_that_must_not_run)
    assert {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in out.iterdir() if p.is_file()
            and p.name != EPISODES_CSV} == {k: v for k, v in before.items() if k != EPISODES_CSV}


@pytest.mark.skipif(not hasattr(os, "geteuid"), reason="needs a POSIX file system")
def test_a_results_file_that_cannot_be_appended_to_is_refused_before_any_episode(tmp_path: Path) -> None:
    # The folder takes new files, but its batches.jsonl cannot be appended to (read-only;
    # for root, whom permissions do not stop, a folder in its place): the batch would run
    # its episodes only to fail at their first write.
    run_batch([EpisodeSpec("Office")], tmp_path, jobs=1, progress=False, job=fake_job)
    batches = tmp_path / "batches.jsonl"
    if os.geteuid() != 0:
        batches.chmod(0o444)
    else:
        batches.unlink()
        batches.mkdir()
    with pytest.raises(OSError, match=rf"^\[Errno \d+\] results folder {re.escape(str(tmp_path))} is not writable"):
        run_batch([EpisodeSpec("Office", seed_index=1)], tmp_path, jobs=1, progress=False, job=job_that_must_not_run)
    assert [r["seed"] for r in records_in(tmp_path)] == [0]
