"""A results folder read back: its episode records, their logs, grouped by their settings.

A results folder (written by ``bearing-slam run``, ``scenarios.batch``) holds
``episodes.jsonl``, one flat score record per episode (fields ``scenarios.scoring.FIELDS``),
and per-episode ``.npz`` logs under ``logs/``. ``load_episodes`` reads and validates the
records (the report, the video and the benchmark readings start there; the ablation
fills old records' scores with ``with_missing_scores``); ``ok_records`` and
``ok_episodes_with_logs`` walk the ok episodes' logs for the readings that need no score
validation.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Iterable, Iterator, Mapping, Sequence, TypeVar

from scenarios.episode_keys import canonical_settings
from scenarios.episode_log import EpisodeLog
from scenarios.result_store import EPISODES_JSONL, LOGS_DIR, check_record, load_jsonl, stored_scenario_files
from scenarios.scoring import ACCURACY_FIELDS, COST_FIELDS, IMPOVERISHMENT_FIELDS, score_from_log

T = TypeVar("T")

#: Record fields besides scenario, filter and seed that tell two episodes' settings apart
#: (the batch's resume key).
VARIANT_FIELDS = ("particles", "source", "overrides", "max_steps", "root_seed")
#: What the readings of saved logs (``benchmarks``) pool episodes by: the results folder
#: (``ok_records`` sets it), the filter and its settings.
SETTINGS_GROUP_FIELDS = ("folder", "filter", "particles", "overrides", "source", "max_steps", "root_seed")
#: Score fields every ok record carries (the runner's ``scenarios.scoring`` defines them).
SCORE_FIELDS = ACCURACY_FIELDS + IMPOVERISHMENT_FIELDS + COST_FIELDS


def load_episodes(results_dir: Path) -> list[dict]:
    """Read and validate ``results_dir/episodes.jsonl``; one record per episode.

    Each line must be a JSON object with the identity fields (``scenario`` and ``filter``
    non-empty strings, ``seed`` an integer, ``status`` ``"ok"`` or ``"failed"``); an ``ok``
    record must also carry every score field, each a number or null. Blank lines are
    skipped, and so is text after the last newline: the batch writes whole lines, so that
    is a line torn by an interrupted run (``torn_tail`` tells; the batch cuts it off when
    it resumes). A record of an episode already recorded (same scenario, filter, seed and
    ``VARIANT_FIELDS``: a rerun, e.g. of a failed episode) supersedes the earlier one, as
    in the batch's ``episodes.csv``; the survivors keep their file order. ``overrides``
    and ``source`` are read as the batch keys them (``episode_keys.canonical_settings``), so one
    setting recorded under two spellings is one group. An ok record
    written before a score field existed gets that field recomputed from its episode log
    (``scoring.score_from_log``), or null with a warning when the log is missing or
    unreadable (``with_missing_scores``).

    Raises:
        FileNotFoundError: the folder or the file does not exist.
        ValueError: a malformed line, naming the file, line and field; a file that is not
            UTF-8 or holds no record.
    """
    results_dir = Path(results_dir)
    if not results_dir.is_dir():
        raise FileNotFoundError(f"results folder {results_dir} does not exist")
    path = results_dir / EPISODES_JSONL
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: is {results_dir} a results folder?")
    latest: dict[str, dict] = {}
    try:
        complete = path.read_text(encoding="utf-8").rpartition("\n")[0]
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    for number, line in enumerate(complete.split("\n"), start=1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}:{number}: not valid JSON ({exc.msg})") from None
        row = with_missing_scores(row, results_dir, f"{path}:{number}")
        _validate_row(row, path, number)
        row = canonical_settings(row)
        key = _episode_key(row)
        latest.pop(key, None)  # re-inserted last: the file order of the survivors
        latest[key] = row
    if not latest:
        raise ValueError(f"{path} holds no episode records")
    return list(latest.values())


def _episode_key(row: Mapping) -> str:
    """One episode at one setting: scenario, filter, seed and ``VARIANT_FIELDS``."""
    return json.dumps([row["scenario"], row["filter"], row["seed"], *(row.get(f) for f in VARIANT_FIELDS)])


def pooled_episodes(results_dirs: Sequence[Path]) -> list[dict]:
    """``load_episodes`` of each folder, in order, as one list. The records of the folders
    after the first name their logs by absolute path, so ``find_episode_log`` finds them
    from the first folder.

    A scenario file recorded in several folders must be the same world in each (its
    digest in each folder's ``scenario_files.json``): an edited file, or a relative path
    run from another working folder, would otherwise pair two worlds as one scenario.
    One world under two names (a file given by two paths, a copy of it, a built-in and
    its file: one digest) in two folders is one scenario, named as the first folder that
    holds episodes of it names it, so that its episodes pair up and one episode in two
    folders is found. Within one folder names are kept as they are. A scenario file of a
    folder written before ``scenario_files.json`` existed has no digest, and is matched
    by its name only.

    Raises:
        ValueError: an episode (scenario, filter, seed and ``VARIANT_FIELDS``) recorded
            in two of the folders, naming both; a scenario file whose digests differ
            between two folders, naming both; and what ``load_episodes`` raises.
    """
    from scenarios.schema import SCENARIO_NAMES, scenario_file, scenario_file_digest

    rows: list[dict] = []
    seen: dict[str, Path] = {}
    world_of: dict[str, tuple[str, Path]] = {}
    name_of_world: dict[str, str] = {}  # digest -> the scenario name it is reported under
    for folder in map(Path, results_dirs):
        stored = stored_scenario_files(folder)
        for scenario, digest in stored.items():
            first = world_of.setdefault(scenario, (digest, folder))
            if first[0] != digest:
                raise ValueError(f"scenario file {scenario} is another world in {folder} than in {first[1]} "
                                 "(edited between the two batches, or a relative path run from another "
                                 "folder): pairing them would compare two worlds; report them apart")
        episodes = load_episodes(folder)
        held = {r["scenario"] for r in episodes}
        # Only the worlds this folder holds episodes of: a digest kept of a file whose batch
        # recorded nothing (killed before its first episode) names no scenario here.
        digests = {name: digest for name, digest in stored.items() if name in held}
        for name in held & set(SCENARIO_NAMES):
            digests[name] = scenario_file_digest(scenario_file(name))  # a built-in's world is its file
        # Renamed to the name of an earlier folder only: two names of one world within a
        # folder (written before a resume refused that) stay two scenarios, as its own
        # report has them, not one whose episodes collide with themselves.
        renamed = {name: name_of_world.get(digest, name) for name, digest in digests.items()}
        for name, digest in sorted(digests.items()):  # after the renaming: earlier folders' names only
            name_of_world.setdefault(digest, name)
        for row in episodes:
            if renamed.get(row["scenario"], row["scenario"]) != row["scenario"]:
                row = {**row, "scenario": renamed[row["scenario"]]}
            key = _episode_key(row)
            if key in seen:
                raise ValueError(f"{row['scenario']} / {row['filter']} / seed {row['seed']} is in both {seen[key]} "
                                 f"and {folder} with the same settings; report one of them")
            seen[key] = folder
            if folder != Path(results_dirs[0]):
                log = find_episode_log(folder, row)
                row = {**row, "log": str(log.resolve()) if log is not None else row.get("log")}
            rows.append(row)
    return rows


def ok_records(results_dirs: Sequence[Path]) -> Iterator[tuple[dict, Path]]:
    """Each ``ok`` record of each folder's ``episodes.jsonl``, in file order, with the path
    of its episode log; the record's ``folder`` is the folder as given. For analyses of
    the logs (the ``benchmarks`` readings), which need no score validation.

    Raises:
        ValueError: a folder without ``episodes.jsonl``.
    """
    for folder in map(Path, results_dirs):
        if not (folder / EPISODES_JSONL).is_file():
            raise ValueError(f"{folder} holds no {EPISODES_JSONL}")
        for record in load_jsonl(folder / EPISODES_JSONL, cut_torn=False):
            if record.get("status") == "ok":
                yield {**record, "folder": str(folder)}, folder / record["log"]


def ok_episodes_with_logs(results_dirs: Sequence[Path]) -> Iterator[tuple[dict, EpisodeLog]]:
    """``ok_records`` with each episode log loaded (``ValueError`` naming one that cannot
    be read)."""
    for record, log_path in ok_records(results_dirs):
        yield record, EpisodeLog.load(log_path)


def grouped_by_settings(episodes: Iterable[tuple[Mapping, T]]) -> dict[tuple, list[T]]:
    """The second members of ``(record, value)`` pairs, grouped by the records'
    ``SETTINGS_GROUP_FIELDS`` (the key tuple in that order), groups in first-seen order."""
    groups: dict[tuple, list[T]] = {}
    for record, value in episodes:
        groups.setdefault(tuple(record.get(f) for f in SETTINGS_GROUP_FIELDS), []).append(value)
    return groups


def torn_tail(results_dir: Path) -> bool:
    """Whether ``episodes.jsonl`` ends in an unfinished line (ignored by ``load_episodes``)."""
    data = (Path(results_dir) / EPISODES_JSONL).read_bytes()
    return bool(data.rpartition(b"\n")[2].strip())


def varying_fields(rows: Iterable[Mapping]) -> list[str]:
    """The ``VARIANT_FIELDS`` whose value differs among ``rows``, in that order."""
    rows = list(rows)
    return [f for f in VARIANT_FIELDS if len({json.dumps(r.get(f)) for r in rows}) > 1]


def settings_label(row: Mapping, fields: Iterable[str], empty: str = "") -> str:
    """``row``'s ``fields`` as ``field=value, ...``: what a group's label and a video's
    name say of its settings. An unset one (null: no step cap, say) reads ``none``, not
    Python's ``None``; an empty one (no overrides) reads ``empty``."""
    def text(value: object) -> object:
        return "none" if value is None else empty if value == "" else value

    return ", ".join(f"{f}={text(row.get(f))}" for f in fields)


def label_variants(rows: Sequence[Mapping]) -> list[dict]:
    """Copies of ``rows`` whose ``filter`` also names the ``VARIANT_FIELDS`` that differ
    across the folder (e.g. ``modified [particles=100]`` next to ``modified
    [particles=500]``; ``settings_label``), so different settings never share a group."""
    varying = varying_fields(rows)
    if not varying:
        return [dict(r) for r in rows]
    return [dict(r, filter=f"{r['filter']} [{settings_label(r, varying)}]") for r in rows]


def with_missing_scores(row: object, results_dir: Path, where: str) -> object:
    """``row`` with the score fields it lacks recomputed from its log, if it is an ok
    record that names a log (otherwise ``row`` unchanged, for ``_validate_row`` to
    judge). A log that is missing or cannot be scored leaves those fields null (n/a for
    that episode), with a warning on stderr naming the line and the log: the other
    episodes are still reported, and resuming the run reruns that episode.
    """
    if not isinstance(row, dict) or row.get("status") != "ok" or not isinstance(row.get("log"), str):
        return row
    missing = [f for f in SCORE_FIELDS if f not in row]
    if not missing:
        return row
    log = results_dir / row["log"]
    try:
        scores = score_from_log(EpisodeLog.load(log))
    except (OSError, KeyError, ValueError, TypeError, IndexError, AttributeError) as exc:  # a damaged log
        warn_of_log(f"{where}: ok episode lacks score field {missing[0]!r}, and its log {log} cannot be "
                    f"scored again ({type(exc).__name__}: {exc}): n/a for that episode")
        scores = dict.fromkeys(missing)
    return {**row, **{f: scores[f] for f in missing}}


def warn_of_log(text: str) -> None:
    """Say on stderr that an episode log was missing or unreadable (``text`` names it and
    what was left out), with the way to get it back."""
    print(f"warning: {text}; running the batch again (the same command) reruns that episode", file=sys.stderr)


def _validate_row(row: object, path: Path, number: int) -> None:
    where = f"{path}:{number}"
    check_record(row, where)
    if row["status"] != "ok":
        return
    for field in ("steps", "particles", *SCORE_FIELDS):
        if field not in row:
            raise ValueError(f"{where}: ok episode lacks score field {field!r}")
        value = row[field]
        if value is None or (field == "collapse_step" and value == ""):
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{where}: field {field!r} must be a number or null, got {value!r}")


def find_episode_log(results_dir: Path, row: Mapping) -> Path | None:
    """The log a record names (its ``log`` field: a path relative to the results folder,
    or a bare file name inside ``DIR/logs``), or None when it names none or it is absent."""
    if not row.get("log"):
        return None
    for path in (Path(results_dir) / str(row["log"]), Path(results_dir) / LOGS_DIR / str(row["log"])):
        if path.is_file():
            return path
    return None
