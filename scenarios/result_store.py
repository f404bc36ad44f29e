"""A results folder written: episode records appended so that a kill loses none, logs, scenario digests.

The folder ``DIR`` holds:

* ``DIR/episodes.jsonl``: one JSON record per finished episode (``scenarios.scoring``
  fields), appended by the main process only, each line flushed and ``fsync``-ed before
  the next episode is counted as done. A line torn by ``kill -9`` (no final newline or
  not valid JSON) is cut off on restart; any other malformed line is an error naming it.
* ``DIR/episodes.csv``: the same rows (sorted by scenario, filter, seed), rewritten
  after each episode through a temporary file and ``os.replace``, so it is always whole.
* ``DIR/logs/<scenario>__<filter>__seed<i>__<key hash>.npz``: each episode's
  ``EpisodeLog``, written (atomically) *before* its record, so a recorded episode always
  has its log.
* ``DIR/scenario_files.json``: a digest of each scenario *file* of the batch, so that a
  resume refuses a file that changed since its episodes ran, and a world the folder
  holds under another name (``check_scenario_files``).
* ``DIR/factory_files.json``: a digest of the module file of each ``module:function``
  filter and resampler of the batch, so that a resume refuses one whose module changed
  since its episodes ran (``check_factory_files``).
* ``DIR/batches.jsonl``: the code, libraries and command line of each batch that
  recorded an episode (``scenarios.provenance``).

One batch at a time writes a folder (``writing``): a second would rewrite
``episodes.csv`` from its own records, dropping the first's rows, and run the episodes
both lack twice.

Written by ``scenarios.batch``; read back for reports by ``scenarios.results``.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import os
import re
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from filter.references import import_callable, is_reference, module_file
from scenarios.episode_keys import canonical_scenario, record_key, spec_key
from scenarios.episode_log import atomic_write_bytes, create_beside, log_is_whole
from scenarios.provenance import BATCHES_JSONL
from scenarios.runner import EpisodeSpec, overrides_from_text
from scenarios.scoring import FIELDS

EPISODES_JSONL = "episodes.jsonl"
EPISODES_CSV = "episodes.csv"
LOGS_DIR = "logs"
#: ``{scenario file as given: scenario_file_digest}`` of the batch's scenario files.
SCENARIO_FILES_JSON = "scenario_files.json"
#: ``{module:function filter: factory_file_digest}`` of the batch's filters of your own.
FACTORY_FILES_JSON = "factory_files.json"


def _safe(text: str) -> str:
    stem = Path(text).stem if text.endswith(".toml") else text
    return re.sub(r"[^A-Za-z0-9._-]+", "_", stem) or "x"


def log_name(spec: EpisodeSpec) -> str:
    """The episode log's path relative to the results folder."""
    digest = hashlib.sha1(spec_key(spec).encode()).hexdigest()[:8]
    return f"{LOGS_DIR}/{_safe(spec.scenario)}__{_safe(spec.filter)}__seed{spec.seed_index}__{digest}.npz"


def check_record(row: object, where: str) -> None:
    """``ValueError`` naming ``where`` (file and line) unless ``row`` is an episode record
    with its identity (``scenario``, ``filter``, ``seed``, ``status``) and, where present,
    well-typed settings (``particles``, ``max_steps``, ``root_seed``, ``source``,
    ``overrides``): the fields that key an episode and name its group. Scores are the
    report's to check."""
    if not isinstance(row, dict):
        raise ValueError(f"{where}: expected a JSON object, got {type(row).__name__}")
    for name in ("scenario", "filter", "seed", "status"):
        if name not in row:
            raise ValueError(f"{where}: missing field {name!r}")
    for name in ("scenario", "filter"):
        if not isinstance(row[name], str) or not row[name]:
            raise ValueError(f"{where}: field {name!r} must be a non-empty string, got {row[name]!r}")
    if isinstance(row["seed"], bool) or not isinstance(row["seed"], int):
        raise ValueError(f"{where}: field 'seed' must be an integer, got {row['seed']!r}")
    if row["status"] not in ("ok", "failed"):
        raise ValueError(f"{where}: field 'status' must be 'ok' or 'failed', got {row['status']!r}")
    for name, kind, least in (("particles", "integer", 1), ("max_steps", "integer or null", 1),
                              ("root_seed", "integer or null", 0)):
        value = row.get(name)
        if value is None and (name not in row or kind.endswith("null")):
            continue
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise ValueError(f"{where}: field {name!r} must be an {kind} >= {least}, got {value!r}")
    for name in ("source", "overrides"):
        if name in row and not isinstance(row[name], str):
            raise ValueError(f"{where}: field {name!r} must be a string, got {row[name]!r}")


def load_jsonl(path: Path, check: Callable[[dict[str, Any], str], None] | None = None, *,
               cut_torn: bool = True) -> list[dict[str, Any]]:
    """The JSON objects of a JSON-lines file written by ``append_jsonl`` ([] if absent).

    A torn last line (a write cut short by a kill) is left out, and cut off the file
    when ``cut_torn`` (what the folder's writer does; readers pass False: a report must
    not change the folder, nor cut a line a running batch is writing); any other line
    that is not a JSON object is a ``ValueError`` naming the file and line, as is one
    that ``check(row, "FILE:LINE")`` refuses.
    """
    if not path.exists():
        return []
    data = path.read_bytes()
    lines = data.split(b"\n")
    # Everything after the last newline was never completed (a torn write).
    complete, tail = lines[:-1], lines[-1]
    records: list[dict[str, Any]] = []
    good_bytes = 0
    for number, line in enumerate(complete, start=1):
        if line.strip():
            try:
                row = json.loads(line)
            except json.JSONDecodeError as exc:
                if number == len(complete) and not tail:
                    break  # a torn last line that happens to end in a newline byte
                raise ValueError(f"{path}:{number}: not valid JSON ({exc.msg})") from None
            if not isinstance(row, dict):
                raise ValueError(f"{path}:{number}: expected a JSON object")
            if check is not None:
                check(row, f"{path}:{number}")
            records.append(row)
        good_bytes += len(line) + 1
    if cut_torn and good_bytes != len(data):
        with open(path, "r+b") as fh:
            fh.truncate(good_bytes)
            fh.flush()
            os.fsync(fh.fileno())
    return records


def append_jsonl(path: Path, record: dict[str, Any]) -> None:
    """Append ``record`` as one JSON line and fsync: once this returns it survives a kill."""
    line = json.dumps(record, sort_keys=False, allow_nan=False) + "\n"
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(line)
        fh.flush()
        os.fsync(fh.fileno())


class FolderInUseError(RuntimeError):
    """Another process is writing the results folder (``writing``)."""


@contextlib.contextmanager
def writing(out_dir: Path) -> Iterator[None]:
    """Hold the existing folder ``out_dir`` for one writer while the block runs.

    The lock is the kernel's (``flock`` on the folder itself): no lock file is left
    behind, and a writer that is killed (``kill -9`` too) releases it. It holds between
    the processes of one machine: on a network filesystem (NFS) two machines writing one
    folder are not kept apart, and where ``fcntl`` is missing (Windows) there is no lock.

    Raises:
        FolderInUseError: another process holds the folder, naming it.
        OSError: the folder cannot be opened or locked (``ENOLCK``), naming it.
    """
    try:
        import fcntl
    except ImportError:  # no flock on this platform
        fcntl = None
    if fcntl is None:
        yield
        return
    fd = os.open(out_dir, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise FolderInUseError(
                f"results folder {out_dir} is being written by another batch; wait for it to end, or give "
                "another --out"
            ) from None
        except OSError as exc:
            raise OSError(exc.errno, f"cannot lock results folder {out_dir}: {exc.strerror}") from None
        yield
    finally:
        os.close(fd)  # releases the lock


class ResultStore:
    """``episodes.jsonl`` (append, fsync), ``episodes.csv`` (atomic) and ``logs/``."""

    def __init__(self, out_dir: str | Path) -> None:
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.jsonl = self.out_dir / EPISODES_JSONL
        self.csv = self.out_dir / EPISODES_CSV
        self.records: list[dict[str, Any]] = self._load()

    def _load(self) -> list[dict[str, Any]]:
        # A damaged record is refused here, before a resumed batch runs, not by the report after.
        return load_jsonl(self.jsonl, check_record)

    def keys(self, status: str | None = None) -> set[str]:
        """``record_key`` of every recorded episode, or of those with ``status``."""
        return {record_key(r) for r in self.records if status is None or r.get("status") == status}

    def lost_logs(self) -> dict[str, dict[str, Any]]:
        """The latest record, by ``record_key``, of each episode recorded ``ok`` whose log
        (its ``log`` field) is missing or unreadable (``episode_log.log_is_whole``): an
        episode a resume runs again, since its record stands for a log that is not there."""
        return {record_key(r): r for r in self.latest()
                if r.get("status") == "ok" and isinstance(r.get("log"), str) and r["log"]
                and not log_is_whole(self.out_dir / r["log"])}

    def write_log(self, name: str, data: bytes) -> None:
        """Write an episode log's bytes atomically to ``out_dir / name``."""
        atomic_write_bytes(self.out_dir / name, data)

    def append(self, record: dict[str, Any]) -> None:
        """Append ``record`` to ``episodes.jsonl`` (fsync) and rewrite ``episodes.csv``."""
        append_jsonl(self.jsonl, record)
        self.records.append(record)
        self.write_csv()

    def latest(self) -> list[dict[str, Any]]:
        """One record per key (the last written), sorted by scenario, filter, seed."""
        by_key = {record_key(r): r for r in self.records}
        return sorted(by_key.values(), key=lambda r: (str(r.get("scenario")), str(r.get("filter")),
                                                      int(r.get("seed") or 0), json.dumps(r.get("particles"))))

    def write_csv(self) -> None:
        """Rewrite ``episodes.csv`` atomically from ``latest()`` (columns ``FIELDS``)."""
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=list(FIELDS), extrasaction="ignore", lineterminator="\n")
        writer.writeheader()
        for row in self.latest():
            writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in FIELDS})
        atomic_write_bytes(self.csv, buf.getvalue().encode("utf-8"))


def check_writable(out_dir: Path) -> None:
    """``OSError`` naming ``out_dir`` unless a file can be made in it and its
    ``episodes.jsonl`` and ``batches.jsonl``, where they exist, appended to. A batch
    checks it before its first episode, which would otherwise run (minutes, on every
    worker) only to fail at its first write. Nothing is left behind or changed.
    """
    try:
        fd, probe = create_beside(out_dir / EPISODES_JSONL, ".probe")
        os.close(fd)
        os.unlink(probe)
        for name in (EPISODES_JSONL, BATCHES_JSONL):  # opened to append, nothing written
            if (out_dir / name).exists():
                open(out_dir / name, "ab").close()
    except OSError as exc:
        raise OSError(exc.errno, f"results folder {out_dir} is not writable ({exc.strerror or exc})") from None


def recorded_episodes(out_dir: str | Path) -> int:
    """How many episodes (distinct resume keys, ``ok`` or ``failed``) ``out_dir`` holds,
    from every batch run into it."""
    return len({record_key(r) for r in load_jsonl(Path(out_dir) / EPISODES_JSONL, check_record, cut_torn=False)})


def _json_object(path: Path) -> dict[str, Any]:
    """The JSON object a digests file holds (``{}`` when absent).

    Raises:
        ValueError: the file is not a readable JSON object, naming it.
    """
    try:
        known = json.loads(path.read_text(encoding="utf-8")) if path.exists() else {}
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a readable JSON file ({exc})") from None
    if not isinstance(known, dict):
        raise ValueError(f"{path}: expected a JSON object")
    return known


def stored_scenario_files(out_dir: str | Path) -> dict[str, str]:
    """``DIR/scenario_files.json``: ``{scenario file (canonical_scenario): digest}``
    (``{}`` when absent).

    Raises:
        ValueError: the file is not a readable JSON object, naming it.
    """
    path = Path(out_dir) / SCENARIO_FILES_JSON
    known = _json_object(path)
    return {canonical_scenario(name): digest for name, digest in known.items()}


def check_scenario_file_here(name: str, out_dir: str | Path) -> None:
    """``ValueError`` when ``name`` is a relative ``.toml`` path that does not exist from
    this working folder while ``out_dir`` keeps a digest of it: a batch keys a file by its
    path as given, relative to the working folder it ran in, so that is where to name it
    from. Anything else (found here, absolute, unknown to the folder) passes, for the
    usual checks to judge."""
    if not name.endswith(".toml") or os.path.isabs(name) or os.path.exists(name):
        return
    try:
        known = stored_scenario_files(out_dir)
    except ValueError:  # the folder's own problem, said where the batch reads it
        return
    if canonical_scenario(name) in known:
        raise ValueError(f"scenario file {name} does not exist (from the working folder {os.getcwd()}); {out_dir} "
                         "holds episodes of it by that path, relative to the working folder its batch ran in: "
                         "run from that folder (or restore the file)")


def check_scenario_file_unchanged(name: str, out_dir: str | Path) -> None:
    """``ValueError`` when ``out_dir`` keeps a digest of the scenario file ``name`` that
    the file no longer has (edited since its episodes ran): a replay of them would run
    another world. A built-in name, a file the folder keeps no digest of, or one that
    cannot be read (its replay names the problem) passes."""
    from scenarios.schema import SCENARIO_NAMES, ScenarioError, scenario_file_digest

    if name in SCENARIO_NAMES:
        return
    stored = stored_scenario_files(out_dir).get(canonical_scenario(name))
    try:
        changed = stored is not None and scenario_file_digest(name) != stored
    except ScenarioError:
        return
    if changed:
        raise ValueError(f"scenario file {name} changed since its episodes in {out_dir} ran (its digest is not the "
                         f"one {Path(out_dir) / SCENARIO_FILES_JSON} keeps): a replay would run another world; "
                         "restore the file")


def check_scenario_files(store: ResultStore, specs: Sequence[EpisodeSpec]) -> None:
    """Refuse to resume episodes of a scenario file that has changed since they ran, and
    to run a world the folder holds under another name.

    A scenario given as a file is keyed by its path as given (spelled one way:
    ``canonical_scenario``), so an edited file (or a relative path run from another
    folder) would otherwise resume silently: the old
    episodes kept, the new ones run on the new world, all under one name. Each file's
    ``scenario_file_digest`` is kept in ``DIR/scenario_files.json``; a file whose digest
    differs from the stored one while the folder holds its episodes is a ``ValueError``.
    A folder written before the digests were kept takes the files as they are now.
    Scenarios given by name are versioned with the code, like the filters: their digests
    are not stored, but read off their files as the code has them now.

    Two scenarios of the batch with one world are a ``ValueError``; so is a scenario
    whose world (digest) is that of another scenario the folder holds episodes of, under
    a name this one is not: a file given by another
    path, a copy of it, or a built-in given by name and by its file (``Office`` and
    ``scenarios/builtin/Office.toml``) would run the same episodes again as a second
    scenario, which the report would then pair as two.
    """
    from scenarios.schema import SCENARIO_NAMES, ScenarioError, scenario_file, scenario_file_digest

    path = store.out_dir / SCENARIO_FILES_JSON
    known = stored_scenario_files(store.out_dir)
    recorded = {canonical_scenario(r.get("scenario")) for r in store.records}
    # The folder's worlds by digest: the same world given by another name would run again.
    recorded_by_digest = {d: n for n, d in sorted(known.items()) if n in recorded}
    for name in sorted(recorded & set(SCENARIO_NAMES)):
        recorded_by_digest.setdefault(scenario_file_digest(scenario_file(name)), name)
    changed = False
    batch_by_digest: dict[str, str] = {}
    for given in sorted({s.scenario for s in specs}):
        name, named = canonical_scenario(given), given in SCENARIO_NAMES
        try:
            digest = scenario_file_digest(scenario_file(given) if named else given)
        except ScenarioError:  # its episodes fail, and are recorded as failed
            continue
        first = batch_by_digest.setdefault(digest, given)
        if canonical_scenario(first) != name:
            # The batch would run each episode twice, and the report pair them as two worlds.
            raise ValueError(f"scenarios {first} and {given} are one world (a file and a copy of it, or a built-in "
                             "and its file): give it once")
        if not named and known.get(name) not in (None, digest) and name in recorded:
            raise ValueError(
                f"scenario file {given} is not the one the episodes of it in {store.out_dir} ran (edited "
                "since, or a relative path that now names another file); resuming would mix the two: "
                "restore it, or run into a new --out"
            )
        twin = recorded_by_digest.get(digest)
        if twin not in (None, name) and name not in known and name not in recorded:
            where = "" if twin in SCENARIO_NAMES or os.path.isabs(twin) else " (from the folder that batch ran in)"
            raise ValueError(
                f"{'scenario' if named else 'scenario file'} {given} is the world of {twin}, whose episodes "
                f"{store.out_dir} holds under that name; resuming would run them again as another scenario: "
                f"give it as {twin}{where}, or run into a new --out"
            )
        if not named and known.get(name) != digest:
            known[name], changed = digest, True
    if changed:
        atomic_write_bytes(path, (json.dumps(known, indent=1, sort_keys=True) + "\n").encode("utf-8"))


def factory_file_digest(reference: str, what: str = "filter") -> tuple[str, str] | None:
    """``(path, digest)`` of the source file of a ``module:function`` reference's module
    (``sha256``, 16 hex digits), imported as the episodes import it
    (``filter.references.import_callable``; ``what`` names it in errors); None when the
    module has no source file. A change in a module it imports is not seen."""
    import_callable(reference, what)
    path = module_file(reference)
    return None if path is None else (path, hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16])


def _references(filter_name: Any, overrides: Any) -> list[tuple[str, str]]:
    """``(what, reference)`` of each ``module:function`` code an episode runs: its filter
    (a factory of your own) and its ``resampling`` override (a resampler of your own)."""
    found = [("filter", filter_name)] if is_reference(filter_name) else []
    resampling = dict(overrides_from_text(overrides)).get("resampling")
    return found + ([("resampler", resampling)] if is_reference(resampling) else [])


def check_factory_files(store: ResultStore, specs: Sequence[EpisodeSpec]) -> None:
    """Refuse to resume the episodes of code of your own (a ``module:function`` filter,
    or a ``--set resampling=module:function`` resampler) whose module file changed since
    they ran: the resume key names the code, not the code itself, so the old episodes
    would be kept beside new ones of other code under one name. Each module's
    ``factory_file_digest`` is kept in ``DIR/factory_files.json``, keyed by the
    reference; a folder written before the digests were kept takes the modules as they
    are now.

    Raises:
        ValueError: a changed module of code the folder holds episodes of, naming it;
            ``DIR/factory_files.json`` not a readable JSON object.
    """
    references = sorted({found for s in specs for found in _references(s.filter, s.overrides_text)})
    if not references:
        return
    path = store.out_dir / FACTORY_FILES_JSON
    known = _json_object(path)
    recorded = {found[1] for r in store.records for found in _references(r.get("filter"), r.get("overrides"))}
    changed = False
    for what, reference in references:
        found = factory_file_digest(reference, what)
        if found is None:
            continue
        module_file_path, digest = found
        if known.get(reference) not in (None, digest) and reference in recorded:
            raise ValueError(
                f"{what} {reference}: its module {module_file_path} changed since its episodes in {store.out_dir} "
                f"ran (its digest is not the one {path} keeps); resuming would keep them beside episodes of the "
                f"changed {what} under one name: give the changed {what} a new name, restore the module, or run "
                "into a new --out"
            )
        if known.get(reference) != digest:
            known[reference], changed = digest, True
    if changed:
        atomic_write_bytes(path, (json.dumps(known, indent=1, sort_keys=True) + "\n").encode("utf-8"))
