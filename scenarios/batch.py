"""Batches of episodes: scenarios x filters x seeds, resumable, on a process pool or Dask.

A batch's seeds come from one root ``SeedSequence`` (``root_seed``): episode ``i`` uses
child ``i`` (``EpisodeSpec.seed_index``), the same child for every scenario and filter,
so filters are compared on identical episodes (same env noise, same route).

Results folder ``DIR``:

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

Resuming: a restarted batch skips every episode whose key (scenario, filter, seed index,
particles, source, overrides, step cap, root seed) is already recorded, ``ok`` or
``failed`` (``retry_failed=True`` reruns failed ones; the new record supersedes the old
in the CSV), but for an ``ok`` one whose log is missing or unreadable (deleted, cut
short): that one runs again, and its new log replaces the damaged one. Overrides are
keyed by what they mean (``canonical_overrides``: each value read as its config field's
type and spelled one way), so ``crossover_prob=0.10`` finds
the episodes of ``crossover_prob=0.1``, and records stored under any spelling are found;
a batch's episodes run, and are recorded, with the canonical spelling. An episode that
raises is recorded with ``status = "failed"`` and its error, and the batch goes on.

Executors: ``"local"`` runs ``jobs`` worker processes (``spawn`` start method: each
worker builds its own GL context; ``jobs = 1`` runs in this process); ``"dask"`` submits
the episodes to a ``dask.distributed`` scheduler (the optional ``dask`` extra), e.g.
``Client("tcp://host:8786")``. Scenario files are loaded where the batch starts and
sent with each episode (``EpisodeSpec.loaded_scenario``), and workers return the log as
``.npz`` bytes, so a Dask cluster needs no shared file system. Before the first
episode, ``check_dask_workers`` waits for a worker and checks that every worker imports
the project (a worker that cannot would leave the batch waiting for ever).

Scaling out with Dask: install the project with the ``dask`` extra on every machine,
start ``dask scheduler`` on one, ``dask worker tcp://HOST:8786 --nthreads 1 --nworkers
K`` on each (one thread per worker process: each episode owns an OpenGL context), then
``bearing-slam run ... --executor dask --scheduler tcp://HOST:8786``. Without
``--scheduler``, ``--executor dask`` starts a local cluster of ``--jobs`` workers.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import hashlib
import io
import itertools
import json
import multiprocessing
import os
import re
import sys
import threading
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, as_completed, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

from filter.config import canonically_spelled
from scenarios.episode_log import EpisodeLog, atomic_write_bytes, log_is_whole
from scenarios.runner import (EpisodeSpec, _canonical_overrides, config_class, is_factory_reference,
                              overrides_from_text, parse_source, source_name)
from scenarios.scoring import FIELDS, failed_record

EPISODES_JSONL = "episodes.jsonl"
EPISODES_CSV = "episodes.csv"
LOGS_DIR = "logs"
#: ``{scenario file as given: scenario_file_digest}`` of the batch's scenario files.
SCENARIO_FILES_JSON = "scenario_files.json"


@dataclass(frozen=True)
class BatchSpec:
    """A batch: every scenario x filter x seed index, at one particle count and source.

    Attributes:
        scenarios: built-in names or ``.toml`` paths.
        filters: filter names (``scenarios.runner.FILTER_VARIANTS``).
        seeds: number of seeds (episode ``i`` uses child ``i`` of the root).
        particles: ``N``.
        source: a measurement-source name (``scenarios.runner.parse_source``).
        overrides: filter-config overrides for every episode.
        root_seed: entropy of the root ``SeedSequence``.
        max_steps: per-episode step cap (``None``: none).
    """

    scenarios: tuple[str, ...]
    filters: tuple[str, ...]
    seeds: int
    particles: int
    source: str = "frontend"
    overrides: tuple[tuple[str, str], ...] = field(default=())
    root_seed: int = 0
    max_steps: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "scenarios", tuple(self.scenarios))
        object.__setattr__(self, "filters", tuple(self.filters))
        object.__setattr__(self, "overrides", _canonical_overrides(self.overrides))
        if not self.scenarios or not self.filters:
            raise ValueError("a batch needs at least one scenario and one filter")
        if isinstance(self.seeds, bool) or not isinstance(self.seeds, int) or self.seeds < 1:
            raise ValueError(f"seeds must be an integer >= 1, got {self.seeds!r}")

    def episodes(self) -> list[EpisodeSpec]:
        """Every episode, seed index outermost (so early rows cover all groups)."""
        return [
            EpisodeSpec(
                scenario=scenario,
                filter=name,
                particles=self.particles,
                source=self.source,
                overrides=self.overrides,
                seed=self.root_seed,
                seed_index=i,
                max_steps=self.max_steps,
            )
            for i in range(self.seeds)
            for scenario in self.scenarios
            for name in self.filters
        ]


# ---------------------------------------------------------------------------- keys


def canonical_overrides(filter_name: str, overrides: Any) -> tuple[tuple[str, str], ...]:
    """``overrides`` (``(field, value)`` pairs or a mapping) sorted, with each value spelled
    one way per meaning by the type of its field in ``filter_name``'s config
    (``filter.config.canonical_spelling``: ``0.10`` -> ``0.1``, ``yes`` -> ``true``). The
    values parse to exactly what the given ones did. A field the config lacks, a value it
    cannot read and a ``module:function`` filter's overrides are left as given."""
    pairs = _canonical_overrides(overrides)
    config = config_class(filter_name)
    return pairs if config is None else canonically_spelled(config, pairs)


def _canonical_overrides_text(filter_name: Any, text: Any) -> Any:
    """A recorded ``overrides`` text (``EpisodeSpec.overrides_text``) spelled canonically;
    anything that is not such a text, unchanged."""
    if not isinstance(filter_name, str) or not isinstance(text, str):
        return text
    return _canonical_text(filter_name, text)


@functools.lru_cache(maxsize=1024)  # a store keys every record again after each append
def _canonical_text(filter_name: str, text: str) -> str:
    try:
        pairs = canonical_overrides(filter_name, overrides_from_text(text))
    except (TypeError, ValueError):  # not field=value pairs
        return text
    return ";".join(f"{k}={v}" for k, v in pairs)


def _key(scenario: Any, filt: Any, seed_index: Any, particles: Any, source: Any,
         overrides: Any, max_steps: Any, root_seed: Any) -> str:
    return json.dumps([scenario, filt, seed_index, particles, source, overrides, max_steps, root_seed])


def canonical_scenario(name: Any) -> Any:
    """A scenario as a results folder keys it: a ``.toml`` path spelled one way
    (``os.path.normpath``: ``./toml/a.toml`` and ``toml//a.toml`` are ``toml/a.toml``);
    a scenario name, or anything else, unchanged. The episodes still run the path as
    given; a spelling that names another file (``..`` after a link) is another world,
    which ``check_scenario_files`` refuses by its digest."""
    return os.path.normpath(name) if isinstance(name, str) and name.endswith(".toml") else name


def spec_key(spec: EpisodeSpec) -> str:
    """Resume key of an episode (its overrides spelled canonically: ``canonical_overrides``;
    a scenario file's path as ``canonical_scenario``)."""
    return _key(canonical_scenario(spec.scenario), spec.filter, spec.seed_index, spec.particles, spec.source,
                _canonical_overrides_text(spec.filter, spec.overrides_text), spec.max_steps, spec.seed)


def canonical_source_text(text: Any) -> Any:
    """A recorded measurement-source name spelled canonically (``EpisodeSpec.source``:
    ``frontend:merge_ramps=True`` -> ``frontend:merge_ramps=true``); anything that is not
    such a name, unchanged."""
    return _canonical_source(text) if isinstance(text, str) else text


@functools.lru_cache(maxsize=1024)  # a store keys every record again after each append
def _canonical_source(text: str) -> str:
    try:
        return source_name(*parse_source(text))
    except ValueError:
        return text


def canonical_settings(record: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of ``record`` with its ``overrides``, ``source`` and scenario file path
    spelled as the batch keys them, so that one setting recorded under two spellings is
    one setting (for the resume key and the report's groups)."""
    return dict(record, overrides=_canonical_overrides_text(record.get("filter"), record.get("overrides")),
                source=canonical_source_text(record.get("source")),
                scenario=canonical_scenario(record.get("scenario")))


def record_key(record: dict[str, Any]) -> str:
    """Resume key of a recorded episode (equal to ``spec_key`` of its spec, whichever
    spelling of its overrides and source it was recorded with)."""
    r = canonical_settings(record)
    return _key(r.get("scenario"), r.get("filter"), r.get("seed_index"), r.get("particles"), r.get("source"),
                r.get("overrides"), r.get("max_steps"), r.get("root_seed"))


def _safe(text: str) -> str:
    stem = Path(text).stem if text.endswith(".toml") else text
    return re.sub(r"[^A-Za-z0-9._-]+", "_", stem) or "x"


def log_name(spec: EpisodeSpec) -> str:
    """The episode log's path relative to the results folder."""
    digest = hashlib.sha1(spec_key(spec).encode()).hexdigest()[:8]
    return f"{LOGS_DIR}/{_safe(spec.scenario)}__{_safe(spec.filter)}__seed{spec.seed_index}__{digest}.npz"


def spec_meta(spec: EpisodeSpec) -> dict[str, Any]:
    """Identity fields of a spec (for the record of an episode that failed early)."""
    return {
        "scenario": spec.scenario, "filter": spec.filter, "seed": spec.seed_index,
        "seed_index": spec.seed_index, "root_seed": spec.seed, "particles": spec.particles,
        "source": spec.source, "overrides": spec.overrides_text, "max_steps": spec.max_steps,
        "steps": 0, "log": None,
    }  # fmt: skip


# ------------------------------------------------------------------------- storage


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


def load_jsonl(path: Path, check: Callable[[dict[str, Any], str], None] | None = None) -> list[dict[str, Any]]:
    """The JSON objects of a JSON-lines file written by ``append_jsonl`` ([] if absent).

    A torn last line (a write cut short by a kill) is cut off the file; any other line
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
    if good_bytes != len(data):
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


def recorded_episodes(out_dir: str | Path) -> int:
    """How many episodes (distinct resume keys, ``ok`` or ``failed``) ``out_dir`` holds,
    from every batch run into it."""
    return len({record_key(r) for r in load_jsonl(Path(out_dir) / EPISODES_JSONL, check_record)})


def stored_scenario_files(out_dir: str | Path) -> dict[str, str]:
    """``DIR/scenario_files.json``: ``{scenario file (canonical_scenario): digest}``
    (``{}`` when absent).

    Raises:
        ValueError: the file is not a readable JSON object, naming it.
    """
    path = Path(out_dir) / SCENARIO_FILES_JSON
    try:
        known = json.loads(path.read_text(encoding="utf-8")) if path.exists() else {}
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a readable JSON file ({exc})") from None
    if not isinstance(known, dict):
        raise ValueError(f"{path}: expected a JSON object")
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


# ------------------------------------------------------------------------- running


def run_job(
    spec: EpisodeSpec, blas_threads: int | None = 1, recorder: Callable[[], Any] | None = None
) -> tuple[dict[str, Any], bytes | None]:
    """Run one episode in a worker; never raises for an episode's own failure.

    ``blas_threads`` caps the BLAS libraries' threads while it runs (``None``: their
    default, one per core). The default 1 is one core per episode: a batch's parallelism
    is its episodes, and BLAS threads inside one only compete with the other workers
    (``benchmarks/batch_threads.py``: a 2-worker batch on 2 cores ran 2.4x slower with
    them); the scores do not depend on the thread count.

    ``recorder``: called once to make an observer of the episode (``run_episode``'s
    ``observer``) whose ``arrays(log)`` then adds arrays to the saved log (what
    ``bearing-slam compare`` keeps for the smoother).

    Returns the record (``log`` set to its relative path) and the log's ``.npz`` bytes,
    or a ``failed`` record and ``None``.
    """
    from threadpoolctl import threadpool_limits

    from scenarios.runner import run_episode

    name = log_name(spec)
    observer = None if recorder is None else recorder()
    try:
        with threadpool_limits(limits=blas_threads):
            record, log = run_episode(spec, observer=observer)
        arrays = log.arrays if observer is None else dict(log.arrays, **observer.arrays(log))
    except Exception as exc:  # the episode's failure is data, not a batch crash
        frames = traceback.extract_tb(exc.__traceback__)
        where = f" (at {Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""
        return failed_record(spec_meta(spec), f"{type(exc).__name__}: {exc}{where}"), None
    meta = dict(log.meta, log=name)
    record = dict(record, log=name)
    return record, EpisodeLog(arrays=arrays, meta=meta).to_bytes()


Job = Callable[[EpisodeSpec], tuple[dict[str, Any], "bytes | None"]]


#: How often a pool worker checks that the batch process that started it is still there.
PARENT_POLL_S = 0.5


def _exit_with_parent(parent_pid: int) -> None:
    """Pool-worker initializer: end this worker as soon as its batch process is gone.

    A batch process killed alone (``kill PID``, ``kill -9 PID``; Ctrl-C signals the whole
    process group) runs no clean-up; without this its workers would finish their episode
    for nobody and then wait forever on the pool's queue.
    """

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _local_results(specs: Sequence[EpisodeSpec], jobs: int, job: Job) -> Iterator[tuple[dict, bytes | None]]:
    if jobs == 1:
        for spec in specs:
            yield job(spec)
        return
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_exit_with_parent, initargs=(os.getpid(),))
    waiting = iter(specs)
    # At most one episode per worker is handed to the pool: the pool feeds its workers
    # from a queue whose items can no longer be cancelled, so a deeper backlog would go
    # on starting episodes after a SIGINT.
    running: set[Future] = set()

    def hand_out() -> None:
        for spec in itertools.islice(waiting, jobs - len(running)):
            running.add(pool.submit(job, spec))

    try:
        hand_out()
        while running:
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in finished:
                result = fut.result()
                running.discard(fut)
                yield result
            hand_out()
    except BrokenProcessPool as exc:
        # A worker died (killed, out of memory): what the others finished is still kept.
        for fut in running:
            if fut.done() and not fut.cancelled() and fut.exception() is None:
                yield fut.result()
        raise RuntimeError(
            f"a worker process died ({exc}); the finished episodes are written: run the same command again to resume"
        ) from None
    except KeyboardInterrupt:
        # Ctrl-C in a terminal interrupts the workers too, and their episodes are lost; a
        # SIGINT to this process alone leaves them running: keep what they finish (a second
        # one stops the wait). No further episode starts.
        for fut in as_completed(running):
            if not fut.cancelled() and fut.exception() is None:
                yield fut.result()
        raise
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


#: How long a Dask batch waits for its scheduler's first worker, seconds.
DASK_WORKER_WAIT_S = 60.0


def check_dask_workers(client: Any, specs: Sequence[EpisodeSpec], wait_s: float | None = None) -> None:
    """``RuntimeError`` unless the cluster has a worker within ``wait_s`` (default
    ``DASK_WORKER_WAIT_S``) and every worker imports the project and the batch's
    ``module:function`` filter modules: a worker that cannot unpickles no episode and
    leaves the cluster, and the batch would wait for ever."""
    wait_s = DASK_WORKER_WAIT_S if wait_s is None else wait_s
    try:
        client.wait_for_workers(1, timeout=wait_s)
    except TimeoutError:
        raise RuntimeError(
            f"the dask scheduler has no worker after {wait_s:g} s: start one with "
            "`dask worker ADDRESS` on a machine with this project installed"
        ) from None
    # exec is a builtin: it reaches a worker that lacks the project, and raises there. The
    # factories are looked up as the episode will (load_filter_factory: the path, then the
    # worker's working directory).
    checks = [("scenarios.batch", "import scenarios.batch")]
    checks += [(ref, f"from scenarios.runner import load_filter_factory; load_filter_factory({ref!r})")
               for ref in sorted({s.filter for s in specs if is_factory_reference(s.filter)})]
    for what, code in checks:
        try:
            client.run(exec, code)
        except Exception as exc:  # the worker's exception, re-raised here
            raise RuntimeError(
                f"a dask worker cannot import {what} ({type(exc).__name__}: {exc}): install this project on "
                "every worker (and put the modules of module:function filters on their path or in their "
                "working directory)"
            ) from None


def _dask_results(specs: Sequence[EpisodeSpec], client: Any, job: Job) -> Iterator[tuple[dict, bytes | None]]:
    from dask.distributed import KilledWorker
    from dask.distributed import as_completed as dask_as_completed
    from distributed.comm.core import CommClosedError

    check_dask_workers(client, specs)
    futures = client.map(job, list(specs), pure=False)
    spec_of = {fut.key: spec for fut, spec in zip(futures, specs)}
    given: set[Any] = set()
    try:
        for fut in dask_as_completed(futures):
            try:
                result = fut.result()
            except KilledWorker as exc:
                # Dask retried it on other workers and every one died: this episode kills
                # its worker. Recorded as failed (as an episode that raises), so that a
                # resume goes on with the others; --retry-failed runs it again.
                result = (failed_record(spec_meta(spec_of[fut.key]), exc), None)
            given.add(fut.key)
            yield result
    except CommClosedError as exc:
        # The scheduler was lost: what finished is still kept.
        for fut in futures:
            if fut.key not in given and fut.status == "finished":
                yield fut.result()
        raise RuntimeError(
            f"the dask scheduler was lost ({type(exc).__name__}: {exc}); the finished episodes are "
            "written: run the same command again to resume"
        ) from None
    finally:
        client.cancel(futures)


def dask_client(scheduler: str | None, jobs: int | None = None) -> Any:
    """A ``dask.distributed.Client`` for ``scheduler`` (an address), or a local cluster."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise RuntimeError(
            "--executor dask needs the optional dask extra: pip install 'bearing-slam[dask]'"
        ) from None
    if scheduler:
        return Client(scheduler)
    return Client(LocalCluster(n_workers=jobs or os.cpu_count() or 1, threads_per_worker=1))


def _with_loaded_scenarios(specs: Sequence[EpisodeSpec]) -> list[EpisodeSpec]:
    """``specs`` with each scenario file loaded here into ``loaded_scenario``, so that
    workers elsewhere (a Dask cluster without this folder, or with other files at the same
    relative path) run the world this batch checked and keys. A file that does not load
    is left to the worker, whose episode then fails with the file's error."""
    from scenarios.schema import SCENARIO_NAMES, ScenarioError, scenario_for

    loaded: dict[str, Any] = {}
    out = []
    for spec in specs:
        if spec.scenario in SCENARIO_NAMES or spec.loaded_scenario is not None:
            out.append(spec)
            continue
        if spec.scenario not in loaded:
            try:
                loaded[spec.scenario] = scenario_for(spec.scenario)
            except ScenarioError:
                loaded[spec.scenario] = None
        out.append(dataclasses.replace(spec, loaded_scenario=loaded[spec.scenario]))
    return out


def run_batch(
    batch: BatchSpec | Iterable[EpisodeSpec],
    out_dir: str | Path,
    *,
    jobs: int | None = None,
    executor: str = "local",
    client: Any = None,
    scheduler: str | None = None,
    progress: bool = True,
    retry_failed: bool = False,
    job: Job = run_job,
) -> list[dict[str, Any]]:
    """Run the batch's missing episodes into ``out_dir``; return the batch's records.

    Args:
        batch: a ``BatchSpec`` or an explicit list of episodes.
        out_dir: results folder (created; resumed if it holds records).
        jobs: local worker processes (default: all cores); ``1`` runs in this process.
        executor: ``"local"`` or ``"dask"``.
        client: an existing ``dask.distributed.Client`` (``executor="dask"``); else one is
            made for ``scheduler`` (address) or, without one, a local cluster.
        scheduler: a Dask scheduler address (``executor="dask"`` without ``client``).
        progress: show a tqdm progress bar with ETA (on stderr).
        retry_failed: rerun episodes recorded as failed.
        job: the per-episode function (picklable; ``run_job`` in production).

    Returns:
        The latest record of every episode of this batch, sorted.

    A batch that fails before it records an episode (an unreachable ``scheduler``, a
    cluster without workers, ...) removes the ``out_dir`` it created (and the folders
    above it that it created), so that it leaves no empty results folder behind.
    """
    specs = batch.episodes() if isinstance(batch, BatchSpec) else list(batch)
    # Run and record each episode with the spelling its key has.
    specs = [dataclasses.replace(s, overrides=canonical_overrides(s.filter, s.overrides)) for s in specs]
    specs = _with_loaded_scenarios(specs)
    if executor not in ("local", "dask"):
        raise ValueError(f"unknown executor {executor!r}; choose 'local' or 'dask'")
    jobs = (os.cpu_count() or 1) if jobs is None else int(jobs)
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    results = Path(out_dir).resolve()
    created = _missing_folders(Path(out_dir))
    try:
        return _run_specs(specs, Path(out_dir), jobs=jobs, executor=executor, client=client, scheduler=scheduler,
                          progress=progress, retry_failed=retry_failed, job=job)
    except BaseException:
        if created and not (results / EPISODES_JSONL).exists():
            _remove_unused(created, results)
        raise


def _missing_folders(path: Path) -> list[Path]:
    """The folders ``mkdir(parents=True)`` of ``path`` would create, resolved (``..`` and
    links): ``path`` and each of its ancestors, as given or resolved, that does not
    exist; the results folder first if it is one of them (the caller looks there for
    what the batch wrote), the others deepest first. Through ``new/../existing`` that is
    ``new``, not ``existing``."""
    missing: list[Path] = []
    for given in (path, path.resolve()):
        for folder in (given, *given.parents):
            resolved = folder.resolve()
            if not resolved.exists() and resolved not in missing:
                missing.append(resolved)
    out = path.resolve()
    rest = sorted((p for p in missing if p != out), key=lambda p: len(p.parts), reverse=True)
    return ([out] if out in missing else []) + rest


def _remove_unused(created: list[Path], results: Path) -> None:
    """Remove the folders ``created`` (``_missing_folders``' order) by a batch that
    recorded nothing: the scenario digests it writes first, if it made the results
    folder ``results``, then each folder while it is empty (anything else in one, put
    there by someone else, keeps it). Never raises: the batch's own error is the one to
    report (the folder may never have been made: ``--out`` under a file)."""
    try:
        if results in created:
            (results / SCENARIO_FILES_JSON).unlink(missing_ok=True)
        for folder in created:
            folder.rmdir()
    except OSError:  # not empty, not made, or not a folder
        return


def _run_specs(specs: list[EpisodeSpec], out_dir: Path, *, jobs: int, executor: str, client: Any,
               scheduler: str | None, progress: bool, retry_failed: bool, job: Job) -> list[dict[str, Any]]:
    """``run_batch``'s work, its arguments checked."""
    store = ResultStore(out_dir)
    if store.records:
        store.write_csv()  # a kill between a row's append and its CSV rewrite leaves it stale
    check_scenario_files(store, specs)
    keys = [spec_key(s) for s in specs]
    wanted = set(keys)
    lost = {k: r for k, r in store.lost_logs().items() if k in wanted}
    skip = (store.keys() if not retry_failed else store.keys("ok")) - set(lost)
    seen: set[str] = set()
    todo = []
    for spec, key in zip(specs, keys):
        if key not in skip and key not in seen:
            todo.append(spec)
        seen.add(key)

    from tqdm import tqdm

    # Counted by episode: a spec given twice (``x.toml`` and ``./x.toml``) is one.
    recorded = len(wanted) - len(todo)
    for r in lost.values():
        print(f"episode log {out_dir / r['log']} is missing or unreadable: running {r['scenario']} / "
              f"{r['filter']} / seed {r['seed']} again", file=sys.stderr)
    if recorded or lost:
        # Said on stderr, as the bar: a resume that reran nothing looks like a very fast run.
        print(f"resuming {out_dir}: {recorded} of {len(wanted)} episodes already recorded, {len(todo)} to run",
              file=sys.stderr)
    bar = tqdm(total=len(wanted), initial=recorded, unit="episode", disable=not progress,
               desc="episodes", dynamic_ncols=True)
    own_client = None
    try:
        if not todo:
            results: Iterator = iter(())
        elif executor == "dask":
            if client is None:
                client = own_client = dask_client(scheduler, jobs)
            results = _dask_results(todo, client, job)
        else:
            results = _local_results(todo, min(jobs, len(todo)), job)
        for record, data in results:
            if data is not None and record.get("log"):
                store.write_log(record["log"], data)
            store.append(record)
            bar.update(1)
            if record.get("status") != "ok":
                bar.write(f"episode failed: {record['scenario']} / {record['filter']} / seed "
                          f"{record['seed']}: {record['error']}")
    finally:
        bar.close()
        if own_client is not None:
            cluster = own_client.cluster  # a LocalCluster we started, or None for an address
            own_client.close()
            if cluster is not None:
                cluster.close()
    return [r for r in store.latest() if record_key(r) in wanted]


# -------------------------------------------------------------------------- tables

#: Columns of the score table printed after a run: (field, header, decimals).
TABLE_COLUMNS = (
    ("position_rmse_m", "pos RMSE m", 3),
    ("landmark_rmse_m", "lm RMSE m", 3),
    ("map_precision", "map P", 2),
    ("map_recall", "map R", 2),
    ("association_accuracy", "assoc acc", 2),
    ("revisit_recognition", "revisit rec", 2),
    ("nees_in_bounds", "NEES in", 2),
    ("ess_ratio_mean", "ESS/N", 2),
    ("landmark_diversity_final", "lm div final", 3),
    ("ancestry_depth_mean_s", "anc depth s", 2),
    ("filter_ms_per_step", "filter ms", 1),
)


def score_table(records: Sequence[dict[str, Any]]) -> str:
    """A plain-text table: per scenario x filter, ``mean ± 95 % CI half-width`` over seeds;
    ``mean (n=1)`` when one seed gave a value (no CI), ``(n=K)`` after a cell whose
    values came from fewer than the group's ok episodes."""
    from scenarios.intervals import mean_ci

    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in records:
        groups.setdefault((str(r["scenario"]), str(r["filter"])), []).append(r)
    header = ["scenario", "filter", "ok/n", *(h for _, h, _ in TABLE_COLUMNS)]
    body = []
    for (scenario, name), rows in sorted(groups.items()):
        ok = [r for r in rows if r.get("status") == "ok"]
        cells = [scenario, name, f"{len(ok)}/{len(rows)}"]
        for fld, _, dec in TABLE_COLUMNS:
            iv = mean_ci(r.get(fld) for r in ok)
            if iv.mean is None:
                cells.append("n/a")
            elif iv.ci_half_width is None:
                cells.append(f"{iv.mean:.{dec}f} (n={iv.n})")
            else:
                text = f"{iv.mean:.{dec}f}±{iv.ci_half_width:.{dec}f}"
                cells.append(text if iv.n == len(ok) else f"{text} (n={iv.n})")
        body.append(cells)
    widths = [max(len(str(x)) for x in col) for col in zip(header, *body)]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(row, widths)) for row in [header, *body]]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
