"""Batch, command-line, compare, video and episode-log rules other tests leave open
(mutation review, round 4): resume keys of records stored under another spelling, an
episode listed twice, the scenario-file digests of a folder that holds no episodes of a
file, the pool's hand-out and a worker's death, what counts as a whole episode log, the
smoother's ratios and resume, and which episode a video picks. Fake jobs and synthetic
records only: no episode runs."""

from __future__ import annotations

import json
from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np
import pytest

import scenarios.batch as batch_module
from scenarios.batch import BatchSpec, run_batch, spec_meta
from scenarios.episode_log import EpisodeLog
from scenarios.result_store import EPISODES_JSONL, SCENARIO_FILES_JSON, ResultStore, recorded_episodes
from scenarios.runner import EpisodeSpec
from tests.batch_jobs import fake_job, interrupted, job_that_must_not_run, ok_job, records_in


def _run(specs, out, job=fake_job, **kwargs):
    return run_batch(specs, out, jobs=1, progress=False, job=job, **kwargs)


MINE = 'extends = "Office"\nname = "Mine"\n'
MINE_EDITED = 'extends = "Office"\nname = "Mine"\n[noise]\npixel_std = 16.0\n'


# ------------------------------------------------------------------ resume keys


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


def test_a_folder_counts_an_episode_and_its_rerun_as_one(tmp_path: Path) -> None:
    # A failed record and its --retry-failed rerun are one episode: the run summary's
    # "DIR holds N in all" counts keys, not lines.
    (spec,) = BatchSpec(scenarios=("Office",), filters=("standard",), seeds=1, particles=20).episodes()
    store = ResultStore(tmp_path)
    store.append({**spec_meta(spec), "status": "failed", "error": "boom"})
    store.append({**spec_meta(spec), "status": "ok", "error": ""})
    assert recorded_episodes(tmp_path) == 1


def test_a_malformed_line_before_a_torn_tail_is_named_not_cut_off(tmp_path: Path) -> None:
    # Only the text after the last newline is a torn write; a bad *complete* line before it
    # is damage to name, not a tail to cut off silently (with the records after it).
    good = '{"scenario": "Office", "filter": "standard", "seed": 0, "status": "failed"}'
    text = f'{good}\nnot json\n{{"scenario": "Off'
    (tmp_path / EPISODES_JSONL).write_text(text)
    with pytest.raises(ValueError, match=r"episodes\.jsonl:2: not valid JSON"):
        ResultStore(tmp_path)
    assert (tmp_path / EPISODES_JSONL).read_text() == text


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


# ------------------------------------------------------------------ scenario-file digests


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


# ------------------------------------------------------------------ the local pool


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


# ------------------------------------------------------------------ command line


def test_a_list_option_ignores_empty_items_and_refuses_a_list_of_none() -> None:
    # "--scenarios Office," (a trailing comma, a doubled one) names Office alone, not an
    # extra scenario "" that would fail as an empty name; a list of nothing is refused as such.
    import argparse

    from scenarios.cli import _csv_list

    assert _csv_list("Office,") == ["Office"]
    assert _csv_list(" standard, ,modified ,") == ["standard", "modified"]
    with pytest.raises(argparse.ArgumentTypeError, match=r"^expected a comma-separated list, got ' , '$"):
        _csv_list(" , ")


# ------------------------------------------------------------------ episode logs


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


# ------------------------------------------------------------------ compare


def test_a_ratio_to_the_smoother_leaves_out_episodes_where_the_smoother_has_no_value() -> None:
    # Each ratio is the ratio of the means over the episodes where *both* have a value: a
    # converged smoother that matched no landmark (landmark_rmse_m null) pairs with nothing.
    # Here seed 1 alone: 2.0 / 1.0, not mean(3, 2) / 1.0.
    from scenarios.compare import accuracy_rows

    rows = [{"scenario": "A", "filter": "standard", "seed": s, "status": "ok", "position_rmse_m": 1.0,
             "landmark_rmse_m": v} for s, v in ((0, 3.0), (1, 2.0))]
    smoother = [{"scenario": "A", "seed": s, "converged": True, "position_rmse_m": 0.5, "landmark_rmse_m": v,
                 "dead_reckoning_position_rmse_m": 2.0} for s, v in ((0, None), (1, 1.0))]
    by = {r["method"]: r for r in accuracy_rows(rows, smoother)}
    assert by["standard"]["landmark_rmse_m_ratio_to_smoother"] == pytest.approx(2.0)
    assert by["standard"]["position_rmse_m_ratio_to_smoother"] == pytest.approx(2.0)


def test_a_resumed_compare_reuses_the_smoother_rows_it_wrote(tmp_path: Path) -> None:
    # smoother.jsonl is resumable: an episode it already holds is not smoothed again (its
    # log is not even read) nor appended a second time.
    from scenarios.compare import SMOOTHER_JSONL, _smoother_records
    from scenarios.result_store import append_jsonl

    episode = {"scenario": "Office", "seed": 0, "root_seed": 0, "source": "frontend", "max_steps": 5}
    stored = {**episode, "method": "smoother", "converged": True, "position_rmse_m": 0.25}
    append_jsonl(tmp_path / SMOOTHER_JSONL, stored)
    records = [{**episode, "filter": f, "status": "ok", "log": "logs/gone.npz"} for f in ("standard", "modified")]
    assert _smoother_records(records, tmp_path) == [stored]
    assert len((tmp_path / SMOOTHER_JSONL).read_text().splitlines()) == 1


# ------------------------------------------------------------------ video: which episode


def _video_row(overrides: str, max_steps: int | None, particles: int = 200, source: str = "frontend") -> dict:
    return {"scenario": "Office", "filter": "modified", "seed": 0, "status": "ok", "particles": particles,
            "source": source, "overrides": overrides, "max_steps": max_steps}


def test_a_step_cap_given_alone_still_picks_the_episode_without_overrides(tmp_path: Path) -> None:
    # "--max-steps 50" without --set: as `run` with that cap and no --set, the episode at
    # that cap without overrides, beside a variant at the same cap; only the settings not
    # given are taken as the plain run's.
    from scenarios import video

    capped, variant = _video_row("", 50), _video_row("crossover=false", 50)
    rows = [variant, capped, _video_row("", None)]
    assert video.find_record(tmp_path, "Office", "modified", 0, select={"max_steps": 50}, rows=rows) == capped


def test_two_plain_episodes_are_not_picked_between_silently(tmp_path: Path) -> None:
    # The plain episode is picked only when it is the only one: two without overrides and
    # step cap (here at two particle counts) are the user's to choose, and the message says how.
    from scenarios import video

    rows = [_video_row("", None, particles=200), _video_row("", None, particles=500), _video_row("crossover=false", None)]
    with pytest.raises(ValueError, match=r"3 ok episodes .*particles \['200', '500'\]: pick with --particles"):
        video.find_record(tmp_path, "Office", "modified", 0, rows=rows)
