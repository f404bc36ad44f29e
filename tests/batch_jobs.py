"""Stand-in episode jobs for the batch tests (``run_batch(..., job=...)``): they record
an episode without running it, so that resume, skip and interrupt rules are checked in
milliseconds; ``ONE_EPISODE`` is a batch of one short episode to hand them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from scenarios.batch import BatchSpec, spec_meta
from scenarios.episode_log import EpisodeLog
from scenarios.result_store import EPISODES_JSONL, log_name
from scenarios.scoring import failed_record

#: One short episode (standard filter, Office, 5 steps) for the resume and store tests.
ONE_EPISODE = BatchSpec(scenarios=("Office",), filters=("standard",), seeds=1, particles=20, max_steps=5)


def records_in(out: Path) -> list[dict]:
    """Every record of ``out/episodes.jsonl``, in file order."""
    return [json.loads(line) for line in (out / EPISODES_JSONL).read_text().splitlines() if line.strip()]


def fake_job(spec):
    """A failed record ("not run") and no log."""
    return failed_record(spec_meta(spec), "not run"), None


def ok_job(spec):
    """An ok record with a one-array log."""
    return dict(spec_meta(spec), status="ok", log=log_name(spec)), EpisodeLog({"x": np.zeros(1)}).to_bytes()


def job_that_must_not_run(spec):
    """Fails the test: the batch was to skip every episode."""
    raise AssertionError(f"ran {spec} again")


def interrupted(spec):
    """A Ctrl-C before any episode is recorded."""
    raise KeyboardInterrupt("stopped before any episode")
