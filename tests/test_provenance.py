"""``batches.jsonl``: which code, libraries and command line wrote each batch of a
results folder (``scenarios.provenance``), the warning on resuming a folder with other
code, the refusal of Dask workers that run other code, and the report's Batches section.
With stand-in jobs (``tests/batch_jobs.py``), so no episode runs."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from scenarios import provenance
from scenarios.batch import check_dask_workers, run_batch
from scenarios.provenance import BATCHES_JSONL, code_digest, code_identity, imported_code_digest, recorded_batches
from scenarios.report import _batches_section
from scenarios.runner import EpisodeSpec
from scenarios.result_store import ResultStore
from tests.batch_jobs import ONE_EPISODE, fake_job, interrupted, ok_job

ROOT = Path(__file__).resolve().parent.parent


def batch_lines(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / BATCHES_JSONL).read_text().splitlines()]


def test_each_batch_that_records_episodes_appends_its_code_libraries_and_command(tmp_path: Path) -> None:
    two = dataclasses.replace(ONE_EPISODE, seeds=2)
    run_batch(two, tmp_path, jobs=1, progress=False, job=fake_job, command="bearing-slam run A")
    [first] = batch_lines(tmp_path)
    assert first["first_record"] == 0 and first["command"] == "bearing-slam run A"
    assert first["executor"] == "local" and first["jobs"] == 1
    assert first["code"] == code_identity() and first["code"]["digest"] == code_digest()
    assert first["packages"]["numpy"] == np.__version__ and set(first["packages"]) == set(provenance.PACKAGES)
    run_batch(dataclasses.replace(ONE_EPISODE, seeds=3), tmp_path, jobs=1, progress=False, job=fake_job)
    run_batch(two, tmp_path, jobs=1, progress=False, job=fake_job)  # nothing to run: no line
    lines = batch_lines(tmp_path)
    assert [b["first_record"] for b in lines] == [0, 2] and lines[1]["command"] is None
    assert [b["records"] for b in recorded_batches(tmp_path)] == [(1, 2), (3, 3)]


def test_a_batch_that_records_nothing_leaves_no_batch_line(tmp_path: Path) -> None:
    out = tmp_path / "new"
    with pytest.raises(KeyboardInterrupt):
        run_batch(ONE_EPISODE, out, jobs=1, progress=False, job=interrupted)
    assert not out.exists()
    run_batch(ONE_EPISODE, tmp_path, jobs=1, progress=False, job=fake_job)
    with pytest.raises(KeyboardInterrupt):
        run_batch(dataclasses.replace(ONE_EPISODE, seeds=2), tmp_path, jobs=1, progress=False, job=interrupted)
    assert len(batch_lines(tmp_path)) == 1


def test_resuming_a_folder_whose_last_batch_ran_other_code_says_so(tmp_path: Path, capsys) -> None:
    run_batch(ONE_EPISODE, tmp_path, jobs=1, progress=False, job=fake_job)
    run_batch(dataclasses.replace(ONE_EPISODE, seeds=2), tmp_path, jobs=1, progress=False, job=fake_job)
    assert "other code" not in capsys.readouterr().err  # the same code
    entry = batch_lines(tmp_path)[-1]
    entry["code"]["digest"] = "0123456789abcdef"
    with open(tmp_path / BATCHES_JSONL, "a") as fh:
        fh.write(json.dumps(entry) + "\n")
    run_batch(dataclasses.replace(ONE_EPISODE, seeds=2), tmp_path, jobs=1, progress=False, job=fake_job)
    assert "other code" not in capsys.readouterr().err  # nothing to run, nothing mixed
    run_batch(dataclasses.replace(ONE_EPISODE, seeds=3), tmp_path, jobs=1, progress=False, job=fake_job)
    err = capsys.readouterr().err
    assert f"resuming {tmp_path}: its last batch ran other code" in err
    assert "code digest 0123456789abcdef" in err and f"code digest {code_digest()}" in err


def test_the_code_digest_follows_every_code_file_and_nothing_else(tmp_path: Path, monkeypatch) -> None:
    for rel in ("envs/a.py", "filter/vision/b.py", "scenarios/builtin/c.toml", "scenarios/RESULTS.md"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(rel)
    monkeypatch.setattr(provenance, "_ROOT", tmp_path)

    def digest() -> str:
        return provenance.code_digest()

    before = digest()
    (tmp_path / "scenarios/RESULTS.md").write_text("other prose")
    (tmp_path / "envs/__pycache__").mkdir()
    (tmp_path / "envs/__pycache__/a.py").write_text("cache")
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests/t.py").write_text("a test")
    assert digest() == before
    (tmp_path / "filter/vision/b.py").write_text("filter/vision/B.py")
    changed = digest()
    assert changed != before
    (tmp_path / "filter/vision/b.py").rename(tmp_path / "filter/vision/b2.py")
    assert digest() != changed  # same bytes under another name
    assert provenance.code_identity()["git_commit"] is None  # no .git there


@pytest.mark.skipif(not (ROOT / ".git").exists(), reason="not a git checkout")
def test_in_a_git_checkout_the_code_names_its_commit() -> None:
    commit = code_identity()["git_commit"]
    assert isinstance(commit, str) and len(commit) == 40 and int(commit, 16) >= 0
    assert isinstance(code_identity()["git_dirty"], bool)


class FakeClient:
    """Dask's ``Client`` as ``check_dask_workers`` uses it: one worker per digest given."""

    def __init__(self, digests: dict[str, str]) -> None:
        self.digests = digests

    def wait_for_workers(self, n: int, timeout: float) -> None:
        pass

    def run(self, fn, *args):
        return {w: (d if fn is imported_code_digest else fn(*args)) for w, d in self.digests.items()}


def test_a_dask_batch_refuses_workers_that_run_other_code() -> None:
    here = code_digest()
    check_dask_workers(FakeClient({"tcp://a:1": here, "tcp://b:1": here}), [EpisodeSpec("Office")])
    with pytest.raises(RuntimeError, match=r"dask worker tcp://b:1 runs other code than this machine "
                                           rf"\(code digest 0000000000000000, here {here}; 1 such worker\)"
                                           r".*restart the workers started before the code changed"):
        check_dask_workers(FakeClient({"tcp://a:1": here, "tcp://b:1": "0" * 16}), [EpisodeSpec("Office")])


class OlderWorkerClient(FakeClient):
    """A worker of a version without ``scenarios.provenance``: Dask re-raises its
    unpickling error as a bare ``Exception`` (seen with a real ``dask worker``)."""

    def run(self, fn, *args):
        if fn is imported_code_digest:
            raise Exception(ModuleNotFoundError("No module named 'scenarios.provenance'"))
        return super().run(fn, *args)


def test_a_dask_worker_of_an_older_version_is_refused_with_the_reason() -> None:
    with pytest.raises(RuntimeError, match=r"a dask worker cannot give its code digest \(Exception: No module named "
                                           r"'scenarios.provenance'\): it runs another version of the project than "
                                           rf"this machine \(code digest {code_digest()}\)"):
        check_dask_workers(OlderWorkerClient({"tcp://a:1": code_digest()}), [EpisodeSpec("Office")])


def test_a_worker_keeps_the_digest_of_the_code_it_imported(tmp_path: Path, monkeypatch) -> None:
    (tmp_path / "envs").mkdir()
    (tmp_path / "envs/a.py").write_text("old")
    monkeypatch.setattr(provenance, "_ROOT", tmp_path)
    provenance.imported_code_digest.cache_clear()
    try:
        imported = provenance.imported_code_digest()
        (tmp_path / "envs/a.py").write_text("new")  # edited under a running worker
        assert provenance.imported_code_digest() == imported != provenance.code_digest()
    finally:
        provenance.imported_code_digest.cache_clear()


def test_the_report_lists_the_batches_and_notes_mixed_code_and_unrecorded_folders(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    run_batch(ONE_EPISODE, a, jobs=1, progress=False, job=fake_job, command="bearing-slam run --out a")
    run_batch(ONE_EPISODE, b, jobs=1, progress=False, job=fake_job)
    (b / BATCHES_JSONL).unlink()
    lines, notes = _batches_section([a, b])
    [row] = [line for line in lines if line.startswith("| a |")]
    assert "| 1–1 |" in row and f"code digest {code_digest()}" in row and "`bearing-slam run --out a`" in row
    assert notes == [f"b has no {BATCHES_JSONL}: which code wrote its episodes is not recorded "
                     "(a folder written before bearing-slam recorded it)"]
    run_batch(dataclasses.replace(ONE_EPISODE, seeds=2), a, jobs=1, progress=False, job=fake_job)
    entries = batch_lines(a)
    entries[1]["code"] = {"digest": "0123456789abcdef", "version": "0.0.9"}  # a resume by other code
    (a / BATCHES_JSONL).write_text("".join(json.dumps(e) + "\n" for e in entries))
    _, notes = _batches_section([a])
    assert notes == ["the episodes were written by 2 versions of the code ("
                     f"{provenance.describe_code(code_identity())}; bearing-slam 0.0.9, code digest 0123456789abcdef)"
                     ": scores pooled over them mix them"]


def test_a_second_batch_of_one_process_records_the_code_as_it_is_then(tmp_path: Path, monkeypatch, capsys) -> None:
    # A notebook: a batch, an edit of the code (or a commit), another batch into the folder.
    code = tmp_path / "code"
    (code / "filter").mkdir(parents=True)
    (code / "filter/f.py").write_text("before")
    monkeypatch.setattr(provenance, "_ROOT", code)
    out = tmp_path / "out"
    run_batch(ONE_EPISODE, out, jobs=1, progress=False, job=fake_job)
    (code / "filter/f.py").write_text("after")
    run_batch(dataclasses.replace(ONE_EPISODE, seeds=2), out, jobs=1, progress=False, job=fake_job)
    first, second = (b["code"]["digest"] for b in batch_lines(out))
    assert first != second == provenance.code_digest()
    assert f"resuming {out}: its last batch ran other code" in capsys.readouterr().err


def test_the_batch_line_is_made_when_the_batch_starts(tmp_path: Path, monkeypatch) -> None:
    events = []
    real = provenance.code_identity
    monkeypatch.setattr(provenance, "code_identity", lambda: events.append("code read") or real())

    def job(spec):
        events.append("episode ran")
        return fake_job(spec)

    before = provenance.datetime.now(provenance.timezone.utc).replace(microsecond=0)
    run_batch(ONE_EPISODE, tmp_path, jobs=1, progress=False, job=job)
    assert events == ["code read", "episode ran"]  # code and time of the start, not of the first record
    [line] = batch_lines(tmp_path)
    assert provenance.datetime.fromisoformat(line["started_utc"]) >= before
    assert list(line)[0] == "first_record"


def set_digest(out: Path, line: int, digest: str) -> None:
    """Give line ``line`` (0-based) of ``out/batches.jsonl`` another code digest."""
    lines = batch_lines(out)
    lines[line]["code"]["digest"] = digest
    (out / BATCHES_JSONL).write_text("".join(json.dumps(b) + "\n" for b in lines))


def test_a_batch_stopped_between_its_line_and_its_first_record_wrote_no_records(tmp_path: Path, monkeypatch) -> None:
    run_batch(ONE_EPISODE, tmp_path, jobs=1, progress=False, job=fake_job)

    def disk_full(self, name, data):
        raise OSError(28, "No space left on device")

    with monkeypatch.context() as m:
        m.setattr(ResultStore, "write_log", disk_full)
        with pytest.raises(OSError):
            run_batch(dataclasses.replace(ONE_EPISODE, seeds=2), tmp_path, jobs=1, progress=False, job=ok_job)
    set_digest(tmp_path, 1, "0123456789abcdef")  # its code differed: it still mixed nothing in
    run_batch(dataclasses.replace(ONE_EPISODE, seeds=2), tmp_path, jobs=1, progress=False, job=ok_job)
    assert [(b["records"], b["kept"]) for b in recorded_batches(tmp_path)] == [((1, 1), 1), ((2, 1), 0), ((2, 2), 1)]
    lines, notes = _batches_section([tmp_path])
    assert [line.split(" | ")[1] for line in lines[2:]] == ["1–1", "none", "2–2"]
    assert notes == []


def test_records_superseded_by_a_retry_are_not_a_version_of_the_reports_episodes(tmp_path: Path) -> None:
    run_batch(ONE_EPISODE, tmp_path, jobs=1, progress=False, job=fake_job)  # failed, by other code
    set_digest(tmp_path, 0, "0123456789abcdef")
    run_batch(ONE_EPISODE, tmp_path, jobs=1, progress=False, job=ok_job, retry_failed=True)
    assert [(b["records"], b["kept"]) for b in recorded_batches(tmp_path)] == [((1, 1), 0), ((2, 2), 1)]
    lines, notes = _batches_section([tmp_path])
    assert [line.split(" | ")[1] for line in lines[2:]] == ["1–1 (1 superseded)", "2–2"]
    assert notes == []
    run_batch(dataclasses.replace(ONE_EPISODE, seeds=2), tmp_path, jobs=1, progress=False, job=fake_job)
    set_digest(tmp_path, 2, "fedcba9876543210")  # a third batch, of other code, whose record stays
    _, notes = _batches_section([tmp_path])
    assert len(notes) == 1 and notes[0].startswith("the episodes were written by 2 versions of the code (")


def test_records_older_than_a_folders_batches_file_are_noted(tmp_path: Path) -> None:
    run_batch(dataclasses.replace(ONE_EPISODE, seeds=2), tmp_path, jobs=1, progress=False, job=fake_job)
    (tmp_path / BATCHES_JSONL).unlink()  # a folder written before batches.jsonl existed, then resumed
    run_batch(dataclasses.replace(ONE_EPISODE, seeds=3), tmp_path, jobs=1, progress=False, job=fake_job)
    assert [b["records"] for b in recorded_batches(tmp_path)] == [(3, 3)]
    _, notes = _batches_section([tmp_path])
    assert notes == [f"lines 1–2 of {tmp_path.name}/episodes.jsonl are older than its {BATCHES_JSONL}: which code "
                     "wrote them is not recorded"]


def test_the_code_digest_covers_envs_and_the_built_in_scenarios(tmp_path: Path, monkeypatch) -> None:
    for rel in ("envs/a.py", "filter/b.py", "scenarios/builtin/c.toml"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(rel)
    monkeypatch.setattr(provenance, "_ROOT", tmp_path)
    seen = {provenance.code_digest()}
    for rel in ("envs/a.py", "scenarios/builtin/c.toml"):
        (tmp_path / rel).write_text("edited")
        seen.add(provenance.code_digest())
    assert len(seen) == 3


def git(root: Path, *args: str) -> str:
    import subprocess

    return subprocess.run(["git", "-C", str(root), *args], check=True, capture_output=True, text=True).stdout


@pytest.mark.skipif(__import__("shutil").which("git") is None, reason="no git")
def test_git_dirty_is_a_tracked_code_file_changed_also_in_a_worktree(tmp_path: Path, monkeypatch) -> None:
    repo = tmp_path / "repo"
    for rel in ("envs/a.py", "filter/b.py", "scenarios/c.py", "README.md"):
        (repo / rel).parent.mkdir(parents=True, exist_ok=True)
        (repo / rel).write_text(rel)
    git(repo, "init", "-q")
    git(repo, "add", ".")
    git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "c")
    head = git(repo, "rev-parse", "HEAD").strip()
    git(repo, "worktree", "add", "-q", "--detach", str(tmp_path / "wt"))
    assert (tmp_path / "wt/.git").is_file()
    for root in (repo, tmp_path / "wt"):
        monkeypatch.setattr(provenance, "_ROOT", root)
        assert provenance.code_identity()["git_commit"] == head and provenance.code_identity()["git_dirty"] is False
        (root / "README.md").write_text("prose")  # not code
        (root / "filter/new.py").write_text("untracked")  # in the digest, not in git's status
        assert provenance.code_identity()["git_dirty"] is False
        (root / "envs/a.py").write_text("edited")
        assert provenance.code_identity()["git_dirty"] is True
    assert "(uncommitted changes)" in provenance.describe_code(provenance.code_identity())
    assert not (repo / ".git/index.lock").exists()
    monkeypatch.setenv("PATH", str(tmp_path / "no-git-here"))  # git absent
    assert provenance.code_identity()["git_commit"] is None and provenance.code_identity()["git_dirty"] is None


def test_git_runs_without_optional_locks(monkeypatch) -> None:
    seen = []
    real = provenance.subprocess.run
    monkeypatch.setattr(provenance.subprocess, "run", lambda *a, **kw: seen.append(kw.get("env")) or real(*a, **kw))
    provenance._git("--version")
    assert seen[0]["GIT_OPTIONAL_LOCKS"] == "0"


def test_the_batch_line_records_the_executor_and_jobs_given() -> None:
    entry = provenance.batch_entry("bearing-slam run x", "dask", 3)
    assert (entry["command"], entry["executor"], entry["jobs"]) == ("bearing-slam run x", "dask", 3)


def test_the_dask_refusal_names_the_first_other_worker_and_counts_them() -> None:
    here = code_digest()
    client = FakeClient({"tcp://c:1": "2" * 16, "tcp://a:1": here, "tcp://b:1": "1" * 16})
    with pytest.raises(RuntimeError, match=r"dask worker tcp://b:1 runs other code than this machine "
                                           r"\(code digest 1111111111111111, here \w+; 2 such workers\)"):
        check_dask_workers(client, [EpisodeSpec("Office")])


def test_a_new_folder_whose_batch_failed_at_its_first_record_is_removed(tmp_path: Path, monkeypatch) -> None:
    def disk_full(self, name, data):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(ResultStore, "write_log", disk_full)
    with pytest.raises(OSError):
        run_batch(ONE_EPISODE, tmp_path / "new", jobs=1, progress=False, job=ok_job)
    assert not (tmp_path / "new").exists()  # its batches.jsonl line went with it


def test_the_command_line_of_run_is_recorded_as_typed(tmp_path: Path, monkeypatch, capsys) -> None:
    # main() gives run_batch the command line; without it every CLI batch's line said null.
    import scenarios.batch as batch_module
    from scenarios.cli import main

    real = batch_module.run_batch
    monkeypatch.setattr(batch_module, "run_batch", lambda *a, **kw: real(*a, **{**kw, "job": fake_job}))
    out = tmp_path / "out dir"
    argv = ["run", "--scenarios", "Office", "--filters", "standard", "--seeds", "1", "--particles", "20",
            "--max-steps", "2", "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    [line] = batch_lines(out)
    assert line["command"] == f"bearing-slam run --scenarios Office --filters standard --seeds 1 --particles 20 " \
                              f"--max-steps 2 --no-progress --out '{out}'"
