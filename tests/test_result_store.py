"""The result store (``scenarios.result_store``) on folders written by hand: a malformed
line before a torn tail is named, ``episodes.csv`` keeps each episode's latest record and a
rerun counts once, an appended record is ``fsync``-ed, the scenario-file digests that a
resume and the video's replay check read, and the digest of a factory module imported
from a zip. No episode runs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from scenarios.batch import BatchSpec, spec_meta
from scenarios.result_store import EPISODES_JSONL, SCENARIO_FILES_JSON, ResultStore, recorded_episodes
from tests.batch_jobs import ONE_EPISODE
from tests.results_folders import csv_rows, results_folder, scored_record


def test_a_malformed_line_before_a_torn_tail_is_named_not_cut_off(tmp_path: Path) -> None:
    # Only the text after the last newline is a torn write; a bad *complete* line before it
    # is damage to name, not a tail to cut off silently (with the records after it).
    good = '{"scenario": "Office", "filter": "standard", "seed": 0, "status": "failed"}'
    text = f'{good}\nnot json\n{{"scenario": "Off'
    (tmp_path / EPISODES_JSONL).write_text(text)
    with pytest.raises(ValueError, match=r"episodes\.jsonl:2: not valid JSON"):
        ResultStore(tmp_path)
    assert (tmp_path / EPISODES_JSONL).read_text() == text


def test_episodes_csv_holds_one_row_per_episode_its_latest_record(tmp_path: Path) -> None:
    # A failed episode, then its rerun (--retry-failed): the JSONL keeps both, the CSV
    # only the rerun's record.
    (spec,) = ONE_EPISODE.episodes()
    store = ResultStore(tmp_path)
    store.append({**spec_meta(spec), "status": "failed", "error": "boom"})
    store.append({**spec_meta(spec), "status": "ok", "error": ""})
    assert len((tmp_path / EPISODES_JSONL).read_text().splitlines()) == 2
    rows = csv_rows(tmp_path)
    assert [(r["scenario"], r["filter"], r["status"]) for r in rows] == [("Office", "standard", "ok")]


def test_a_folder_counts_an_episode_and_its_rerun_as_one(tmp_path: Path) -> None:
    # A failed record and its --retry-failed rerun are one episode: the run summary's
    # "DIR holds N in all" counts keys, not lines.
    (spec,) = BatchSpec(scenarios=("Office",), filters=("standard",), seeds=1, particles=20).episodes()
    store = ResultStore(tmp_path)
    store.append({**spec_meta(spec), "status": "failed", "error": "boom"})
    store.append({**spec_meta(spec), "status": "ok", "error": ""})
    assert recorded_episodes(tmp_path) == 1


def test_an_appended_record_is_fsynced_with_its_line_in_the_file(tmp_path: Path, monkeypatch) -> None:
    """``append_jsonl``: "once this returns it survives a kill": the file is fsync-ed
    after its line is written, and the line is whole."""
    import os

    from scenarios import result_store

    path = tmp_path / "episodes.jsonl"
    path.write_text('{"a": 1}\n')
    synced: list[tuple[int, int]] = []
    real_fsync = os.fsync

    def fsync(fd: int) -> None:
        st = os.fstat(fd)
        synced.append((st.st_ino, st.st_size))
        real_fsync(fd)

    monkeypatch.setattr(result_store.os, "fsync", fsync)
    result_store.append_jsonl(path, {"b": 2})
    assert path.read_text() == '{"a": 1}\n{"b": 2}\n'
    assert (path.stat().st_ino, path.stat().st_size) in synced


def test_a_folder_holding_one_world_under_two_names_resumes_either_name(tmp_path: Path) -> None:
    """A folder written before the resume refused two names of one world (here ``Office``
    and its file) holds episodes of both: resuming either name continues its own
    episodes, and is not refused as "the world of" the other."""
    from scenarios.result_store import check_scenario_files
    from scenarios.runner import EpisodeSpec
    from scenarios.schema import BUILTIN_DIR, scenario_file_digest

    office_file = str(BUILTIN_DIR / "Office.toml")
    out = results_folder(tmp_path / "old", [scored_record("Office", "standard", 0, 1.0, None),
                                            scored_record(office_file, "standard", 0, 1.0, None)],
                         {office_file: scenario_file_digest(office_file)})
    store = ResultStore(out)
    check_scenario_files(store, [EpisodeSpec("Office", seed_index=1)])
    check_scenario_files(store, [EpisodeSpec(office_file, seed_index=1)])
    # A third name of that world, of which the folder holds no episodes, is still refused.
    copy = tmp_path / "copy.toml"
    copy.write_text(Path(office_file).read_text())
    with pytest.raises(ValueError, match="is the world of"):
        check_scenario_files(store, [EpisodeSpec(str(copy))])


def test_a_scenario_file_the_folder_keeps_no_digest_of_passes_the_unchanged_check(tmp_path: Path) -> None:
    """``check_scenario_file_unchanged`` (the video's replay check): a file the folder
    keeps no digest of (a folder written before the digests were kept) passes; one whose
    kept digest differs from the file's is refused."""
    from scenarios.result_store import check_scenario_file_unchanged
    from scenarios.schema import BUILTIN_DIR, scenario_file_digest

    mine = tmp_path / "mine.toml"
    mine.write_text((BUILTIN_DIR / "Office.toml").read_text())
    out = results_folder(tmp_path / "out", [scored_record(str(mine), "standard", 0, 1.0, None)])
    check_scenario_file_unchanged(str(mine), out)  # no scenario_files.json at all
    (out / SCENARIO_FILES_JSON).write_text(json.dumps({"other.toml": "e" * 16}))
    check_scenario_file_unchanged(str(mine), out)  # digests of other files only
    (out / SCENARIO_FILES_JSON).write_text(json.dumps({str(mine): scenario_file_digest(mine)}))
    check_scenario_file_unchanged(str(mine), out)
    (out / SCENARIO_FILES_JSON).write_text(json.dumps({str(mine): "e" * 16}))
    with pytest.raises(ValueError, match="changed since its episodes"):
        check_scenario_file_unchanged(str(mine), out)


def test_a_module_imported_from_a_zip_has_no_source_file_to_digest(tmp_path: Path, monkeypatch) -> None:
    """``module_file`` is None for a module whose ``__file__`` is no file (imported from a
    zip archive): ``factory_file_digest`` then keeps no digest rather than failing to
    read a path inside the archive."""
    import sys
    import zipfile

    from filter.references import import_callable, module_file
    from scenarios.result_store import factory_file_digest

    archive = tmp_path / "lab.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        zf.writestr("zipped_factory_filters.py", "def wide(**kwargs):\n    return None\n")
    monkeypatch.syspath_prepend(str(archive))
    monkeypatch.delitem(sys.modules, "zipped_factory_filters", raising=False)
    try:
        assert callable(import_callable("zipped_factory_filters:wide", "filter"))
        assert module_file("zipped_factory_filters:wide") is None
        assert factory_file_digest("zipped_factory_filters:wide") is None
        # A module of a plain file has it.
        (tmp_path / "plain_factory_filters.py").write_text("def wide(**kwargs):\n    return None\n")
        monkeypatch.syspath_prepend(str(tmp_path))
        import_callable("plain_factory_filters:wide", "filter")
        assert module_file("plain_factory_filters:wide") == str(tmp_path / "plain_factory_filters.py")
    finally:
        sys.modules.pop("zipped_factory_filters", None)
        sys.modules.pop("plain_factory_filters", None)


def test_readers_leave_a_torn_last_line_in_place(tmp_path: Path) -> None:
    # recorded_episodes (the CLI's run summary) and ok_records (the benchmarks' walk over
    # the ok logs) read a folder a batch may still be writing: they leave the unfinished
    # line out but must not cut it off the file, which only the folder's writer does.
    from scenarios.results import ok_records

    (spec,) = ONE_EPISODE.episodes()
    good = json.dumps({**spec_meta(spec), "status": "ok", "error": "", "log": "logs/x.npz"})
    text = f'{good}\n{{"scenario": "Office", "filter": "standard", "se'
    (tmp_path / EPISODES_JSONL).write_text(text)
    assert recorded_episodes(tmp_path) == 1
    assert (tmp_path / EPISODES_JSONL).read_text() == text
    assert [record["status"] for record, _ in ok_records([tmp_path])] == ["ok"]
    assert (tmp_path / EPISODES_JSONL).read_text() == text
