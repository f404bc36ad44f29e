"""Batches of episodes: scenarios x filters x seeds, resumable, on a process pool or Dask.

A batch's seeds come from one root ``SeedSequence`` (``root_seed``): episode ``i`` uses
child ``i`` (``EpisodeSpec.seed_index``), the same child for every scenario and filter,
so filters are compared on identical episodes (same env noise, same route).

Results folder ``DIR``: see ``scenarios.result_store`` (records, CSV, logs, scenario
file digests) and ``scenarios.provenance`` (``batches.jsonl``: the code each batch ran);
resume keys: ``scenarios.episode_keys``.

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
the project (a worker that cannot would leave the batch waiting for ever) and runs the
same code as the machine that starts the batch.

Scaling out with Dask: install the project with the ``dask`` extra on every machine,
start ``dask scheduler`` on one, ``dask worker tcp://HOST:8786 --nthreads 1 --nworkers
K`` on each (one thread per worker process: each episode owns an OpenGL context), then
``bearing-slam run ... --executor dask --scheduler tcp://HOST:8786``. Without
``--scheduler``, ``--executor dask`` starts a local cluster of ``--jobs`` workers.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, as_completed, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

from scenarios.episode_keys import canonical_overrides, record_key, spec_key
from scenarios.episode_log import EpisodeLog
from scenarios.result_store import (
    EPISODES_JSONL,
    FACTORY_FILES_JSON,
    SCENARIO_FILES_JSON,
    FolderInUseError,
    ResultStore,
    append_jsonl,
    check_factory_files,
    check_scenario_files,
    check_writable,
    load_jsonl,
    log_name,
    writing,
)
from scenarios.provenance import BATCHES_JSONL, batch_entry, code_digest, imported_code_digest, resume_warning
from scenarios.runner import EpisodeSpec, _canonical_overrides, is_factory_reference
from scenarios.scoring import failed_record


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


def spec_meta(spec: EpisodeSpec) -> dict[str, Any]:
    """Identity fields of a spec (for the record of an episode that failed early)."""
    return {
        "scenario": spec.scenario, "filter": spec.filter, "seed": spec.seed_index,
        "seed_index": spec.seed_index, "root_seed": spec.seed, "particles": spec.particles,
        "source": spec.source, "overrides": spec.overrides_text, "max_steps": spec.max_steps,
        "steps": 0, "log": None,
    }  # fmt: skip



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


@contextlib.contextmanager
def _sigint_held_to_episode_end(running: str = "the running episode") -> Iterator[Callable[[], bool]]:
    """For an episode run in this process (``jobs = 1``): a first SIGINT lets it finish
    and be written, as a pool worker's episode does, and a second one interrupts at once.
    The pool's batch holds one while it writes an episode (``running``: what the message
    says is being finished).

    Yields a function that tells whether a SIGINT came. Only where Python's own SIGINT
    handler is in place, in the main thread: an ignored SIGINT or a handler of the
    caller's is left alone.
    """
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield lambda: False
        return
    held: list[int] = []

    note = f"\nbearing-slam: interrupted; finishing {running} (interrupt again to stop now)\n".encode()

    def hold(signum: int, frame: Any) -> None:
        held.append(signum)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        # os.write, not print: a handler that interrupts a print to stderr cannot print.
        # On a line of its own, past the progress bar; nowhere if there is no stderr.
        try:
            os.write(sys.stderr.fileno(), note)
        except (AttributeError, OSError, ValueError):
            pass

    signal.signal(signal.SIGINT, hold)
    try:
        yield lambda: bool(held)
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def _local_results(specs: Sequence[EpisodeSpec], jobs: int, job: Job) -> Iterator[tuple[dict, bytes | None]]:
    if jobs == 1:
        stop = False
        for spec in specs:
            if stop:  # after the last episode there is nothing left to stop: the batch ends as run
                raise KeyboardInterrupt
            # Held through the yield too: the batch writes the episode before asking for the next.
            with _sigint_held_to_episode_end() as interrupted:
                yield job(spec)
            stop = interrupted()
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
                # Held while the batch writes it: raised there, the SIGINT would stop the
                # batch and lose the episodes still running, which one in the wait keeps.
                with _sigint_held_to_episode_end("the running episodes") as interrupted:
                    yield result
                if interrupted():
                    raise KeyboardInterrupt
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
        lost = False
        for fut in as_completed(running):
            if not fut.cancelled() and fut.exception() is None:
                yield fut.result()
            else:  # interrupted in its worker (Ctrl-C signals the process group): not recorded
                lost = True
        if not lost and next(waiting, None) is None:  # it came during the last episodes: the batch ends as run
            return
        raise
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


#: How long a Dask batch waits for its scheduler's first worker, seconds.
DASK_WORKER_WAIT_S = 60.0


def check_dask_workers(client: Any, specs: Sequence[EpisodeSpec], wait_s: float | None = None) -> None:
    """``RuntimeError`` unless the cluster has a worker within ``wait_s`` (default
    ``DASK_WORKER_WAIT_S``) and every worker imports the project and the batch's
    ``module:function`` filter modules (a worker that cannot unpickles no episode and
    leaves the cluster, and the batch would wait for ever) and runs the same code as this
    process: each worker's ``scenarios.provenance.imported_code_digest`` (the code it
    imported, kept for its life) must be this process's ``code_digest``. A worker of a
    version of the project without ``scenarios.provenance`` is refused too."""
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
    here = code_digest()
    try:
        digests = client.run(imported_code_digest)
    except Exception as exc:  # the worker's exception: No module named 'scenarios.provenance' on older code
        raise RuntimeError(
            f"a dask worker cannot give its code digest ({type(exc).__name__}: {exc}): it runs another version "
            f"of the project than this machine (code digest {here}); install this checkout on every worker"
        ) from None
    other = {worker: digest for worker, digest in digests.items() if digest != here}
    if other:
        worker, digest = sorted(other.items())[0]
        raise RuntimeError(
            f"dask worker {worker} runs other code than this machine (code digest {digest}, here {here}; "
            f"{len(other)} such worker{'s' if len(other) > 1 else ''}): its episodes would not be this code's; "
            "install this checkout on every worker, and restart the workers started before the code changed "
            "(scenarios.provenance.code_digest)"
        )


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
    command: str | None = None,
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
        command: the command line that started the batch, for ``batches.jsonl``
            (``scenarios.provenance``); the CLI gives it.

    Returns:
        The latest record of every episode of this batch, sorted.

    A batch that fails before it records an episode (an unreachable ``scheduler``, a
    cluster without workers, ...) removes the ``out_dir`` it created (and the folders
    above it that it created), so that it leaves no empty results folder behind.

    Raises:
        scenarios.result_store.FolderInUseError: another batch is writing ``out_dir``
            (``result_store.writing``); nothing is run or written.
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

    def leave_nothing_behind() -> None:
        if created and not (results / EPISODES_JSONL).exists():
            _remove_unused(created, results)

    held = False
    try:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        with writing(Path(out_dir)):  # one batch at a time in a folder
            held = True
            try:
                return _run_specs(specs, Path(out_dir), jobs=jobs, executor=executor, client=client,
                                  scheduler=scheduler, progress=progress, retry_failed=retry_failed, job=job,
                                  command=command)
            except BaseException:
                leave_nothing_behind()  # while the folder is still held: no batch starts in it meanwhile
                raise
    except FolderInUseError:
        raise  # the folder is the other batch's, even if it was missing when this one began
    except BaseException:
        if not held:  # the folder could not be made or held
            leave_nothing_behind()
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
    recorded nothing: the scenario and factory digests and the ``batches.jsonl`` it writes
    first, if it made the results folder ``results``, then each folder while it is empty
    (anything else in one, put there by someone else, keeps it). Never raises: the batch's own error is the one to
    report (the folder may never have been made: ``--out`` under a file)."""
    try:
        if results in created:
            (results / SCENARIO_FILES_JSON).unlink(missing_ok=True)
            (results / FACTORY_FILES_JSON).unlink(missing_ok=True)
            (results / BATCHES_JSONL).unlink(missing_ok=True)
        for folder in created:
            folder.rmdir()
    except OSError:  # not empty, not made, or not a folder
        return


def _run_specs(specs: list[EpisodeSpec], out_dir: Path, *, jobs: int, executor: str, client: Any,
               scheduler: str | None, progress: bool, retry_failed: bool, job: Job,
               command: str | None) -> list[dict[str, Any]]:
    """``run_batch``'s work, its arguments checked."""
    store = ResultStore(out_dir)
    check_writable(out_dir)  # now, not after the first episodes ran
    batches_file = out_dir / BATCHES_JSONL
    batches = load_jsonl(batches_file)
    if store.records:
        store.write_csv()  # a kill between a row's append and its CSV rewrite leaves it stale
    check_scenario_files(store, specs)
    check_factory_files(store, specs)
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
    # Taken now, before any episode runs: the line's time and code are the batch's start.
    entry = batch_entry(command, executor, jobs) if todo else None
    other_code = resume_warning(batches, out_dir, entry["code"]) if entry is not None else None
    if other_code:
        print(other_code, file=sys.stderr)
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
        first = True
        for record, data in results:
            if first:  # only a batch that records an episode is listed
                append_jsonl(batches_file, {"first_record": len(store.records), **entry})
                first = False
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
    values came from fewer than the group's ok episodes; a nonzero half-width never
    prints as zero (``interval_decimals``)."""
    from scenarios.intervals import interval_decimals, mean_ci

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
                d = interval_decimals(iv.ci_half_width, dec)
                text = f"{iv.mean:.{d}f}±{iv.ci_half_width:.{d}f}"
                cells.append(text if iv.n == len(ok) else f"{text} (n={iv.n})")
        body.append(cells)
    widths = [max(len(str(x)) for x in col) for col in zip(header, *body)]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(row, widths)) for row in [header, *body]]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
