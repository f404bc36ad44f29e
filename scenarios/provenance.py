"""Which code wrote a results folder: one line per batch in ``DIR/batches.jsonl``.

Episode records say what ran (scenario, filter, seeds, settings) but not with which
code, and a folder is resumed by episode keys alone, so a batch resumed after the code
changed adds episodes of the new code beside those of the old. Each batch that records
an episode therefore appends, just before its first record, a line
(``result_store.append_jsonl``, fsync-ed) with:

* ``first_record``: the number of lines ``episodes.jsonl`` held before this batch's, so
  that each batch's records are the lines from its ``first_record`` to the next batch's;
* ``started_utc`` (ISO 8601, seconds: when the batch started, before its first
  episode ran), ``command`` (the CLI's command line; null from Python, but for
  ``scenarios.ablation.run_ablation``, which rebuilds its own), ``executor`` and ``jobs``;
* ``code``: ``code_identity()`` when the batch started, the code's digest
  (``code_digest``), the package version and, in a git checkout, its commit and whether
  ``envs/``, ``filter/`` or ``scenarios/`` had uncommitted changes;
* ``python``, ``platform`` and ``packages``: the versions of the libraries the results
  depend on (null for one not installed).

A batch that resumes a folder whose last batch ran other code says so on stderr
(``resume_warning``), and ``bearing-slam report`` lists the batches
(``scenarios.report``). Folders written before this file existed have none.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import os
import platform
import subprocess
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

BATCHES_JSONL = "batches.jsonl"

#: The distributions whose versions a batch records, by distribution name.
PACKAGES = ("numpy", "scipy", "gymnasium", "pymunk", "pyrender", "trimesh", "PyOpenGL", "opencv-python-headless",
            "pydantic", "gtsam", "distributed")

_ROOT = Path(__file__).resolve().parent.parent
#: The packages whose files make up the code digest (relative to the checkout or site-packages).
_CODE_PACKAGES = ("envs", "filter", "scenarios")
_CODE_SUFFIXES = (".py", ".toml")


def code_digest() -> str:
    """SHA-256 (first 16 hex digits) of every ``.py`` and ``.toml`` file of ``envs/``,
    ``filter/`` and ``scenarios/`` beside this module, as they are on disk now (path
    relative to their parent, then the bytes, in path order): equal digests mean the same code and built-in scenarios, with
    or without git.

    Read at each call (about 4 ms), not kept: a long-lived process (a notebook) that
    edits the code between two batches runs the second with the edited files (its pool
    workers are spawned afresh), and its ``batches.jsonl`` line must say so. A module
    this process imported before the edit still runs as imported, which no digest of the
    files can tell (``jobs=1`` runs episodes here; ``imported_code_digest`` for Dask
    workers)."""
    h = hashlib.sha256()
    for package in _CODE_PACKAGES:
        for path in sorted((_ROOT / package).rglob("*")):
            if path.suffix in _CODE_SUFFIXES and path.is_file() and "__pycache__" not in path.parts:
                data = path.read_bytes()
                h.update(f"{path.relative_to(_ROOT).as_posix()}\0{len(data)}\0".encode())
                h.update(data)
    return h.hexdigest()[:16]


@functools.lru_cache(maxsize=1)
def imported_code_digest() -> str:
    """``code_digest`` at this process's first call, kept for its life: what a Dask
    worker reports to ``scenarios.batch.check_dask_workers``. The check imports the
    project on the worker just before its first call, and a worker runs the code it
    imported until it is restarted, even after its files change: kept, the digest is that
    code's, so a worker started before the code changed is refused rather than taken for
    the new code."""
    return code_digest()


def _git(*args: str) -> str | None:
    try:
        # GIT_OPTIONAL_LOCKS=0: status does not take .git/index.lock to refresh the index,
        # so a batch never makes a git command of the user's fail on that lock.
        done = subprocess.run(["git", "-C", str(_ROOT), *args], capture_output=True, text=True, timeout=10,
                              env={**os.environ, "GIT_OPTIONAL_LOCKS": "0"})
    except (OSError, subprocess.SubprocessError):  # no git, or it hangs
        return None
    return done.stdout if done.returncode == 0 else None


def _version(distribution: str) -> str | None:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return None


def code_identity() -> dict[str, Any]:
    """``{"digest", "version", "git_commit", "git_dirty"}`` of the code as it is now
    (read at each call, as ``code_digest``: a commit or an edit between two batches of one
    process shows in the second's line; git takes some 20 ms).

    ``git_commit`` and ``git_dirty`` are null unless the packages are imported from a git
    checkout (an editable install); ``git_dirty`` is whether a tracked file of ``envs/``,
    ``filter/`` or ``scenarios/`` differs from that commit.
    """
    commit = dirty = None
    if (_ROOT / ".git").exists():  # not a site-packages folder inside someone else's repository
        head = _git("rev-parse", "HEAD")
        status = _git("status", "--porcelain", "--untracked-files=no", "--", *_CODE_PACKAGES)
        if head is not None and status is not None:
            commit, dirty = head.strip(), bool(status.strip())
    return {"digest": code_digest(), "version": _version("bearing-slam"), "git_commit": commit, "git_dirty": dirty}


def batch_entry(command: str | None, executor: str, jobs: int) -> dict[str, Any]:
    """The ``batches.jsonl`` line of a batch starting now, but for ``first_record``
    (see the module doc), which the batch puts first when it writes the line, just before
    its first record. Made when the batch starts, so that ``started_utc`` and ``code``
    are the start's, not its first episode's end."""
    return {
        "started_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "command": command,
        "executor": executor,
        "jobs": int(jobs),
        "code": code_identity(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "packages": {name: _version(name) for name in PACKAGES},
    }


def describe_code(code: Any) -> str:
    """One line naming a ``code`` entry: ``bearing-slam 0.1.0, commit 9ee982e (uncommitted
    changes), code digest 1a2b...``; tolerant of missing or malformed parts."""
    if not isinstance(code, dict):
        return "unknown code"
    parts = [f"bearing-slam {code.get('version') or '(version unknown)'}"]
    if isinstance(code.get("git_commit"), str):
        parts.append(f"commit {code['git_commit'][:7]}" + (" (uncommitted changes)" if code.get("git_dirty") else ""))
    parts.append(f"code digest {code.get('digest')}")
    return ", ".join(parts)


def resume_warning(batches: list[dict[str, Any]], out_dir: Path,
                   now: dict[str, Any] | None = None) -> str | None:
    """The warning for a batch about to add episodes to ``out_dir`` when its last batch ran
    other code (another code digest) than ``now`` (a ``code_identity()``, by default the
    current one), or None (same code, or no batch recorded)."""
    if not batches:
        return None
    last = batches[-1].get("code")
    now = code_identity() if now is None else now
    if isinstance(last, dict) and last.get("digest") == now["digest"]:
        return None
    return (f"resuming {out_dir}: its last batch ran other code ({describe_code(last)}); this one runs "
            f"{describe_code(now)}, so the folder will hold episodes of both (bearing-slam report lists "
            f"its batches; use a new --out to keep them apart)")


def recorded_batches(out_dir: str | Path) -> list[dict[str, Any]]:
    """The ``batches.jsonl`` entries of ``out_dir`` ([] if it has none), each with
    ``records``: the 1-based records ``(first, last)`` of ``episodes.jsonl`` it wrote (the
    last batch's up to the file's end; ``(first, first - 1)`` for a batch that wrote none,
    one stopped between its line and its first record; ``None`` where ``first_record`` is
    not a count), and ``kept``: how many of those are still the latest record of their
    episode (``record_key``; a ``--retry-failed`` rerun supersedes a failed one), the
    ones the report's scores use (``None`` with ``records``).

    Raises:
        ValueError: a malformed line of either file, naming the file and line
            (``load_jsonl``, ``check_record``).
    """
    from scenarios.episode_keys import record_key
    from scenarios.result_store import EPISODES_JSONL, check_record, load_jsonl

    out_dir = Path(out_dir)
    # Read only (cut_torn=False): the report reads this, and must leave a torn last line
    # for its note (results.torn_tail) and for the batch that resumes to cut off.
    entries = load_jsonl(out_dir / BATCHES_JSONL, cut_torn=False)
    if not entries:
        return []
    episodes = load_jsonl(out_dir / EPISODES_JSONL, check_record, cut_torn=False)
    latest = set({record_key(r): i for i, r in enumerate(episodes)}.values())  # 0-based, the last of each key
    firsts = [e.get("first_record") if type(e.get("first_record")) is int else None for e in entries]
    ends = [*firsts[1:], len(episodes)]
    out = []
    for e, first, end in zip(entries, firsts, ends):
        if first is None or end is None:
            records = kept = None
        else:
            records = (first + 1, max(end, first))
            kept = sum(1 for i in range(first, end) if i in latest)
        out.append({**e, "records": records, "kept": kept})
    return out
