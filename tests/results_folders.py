"""Results folders for the report and result-store tests, written and read by hand: a
scored record, a folder of given episode records (and, if given, its scenario file
digests), and a folder's ``episodes.csv`` rows. No episode runs."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from scenarios.result_store import EPISODES_CSV, SCENARIO_FILES_JSON
from scenarios.results import SCORE_FIELDS


def scored_record(scenario: str, filt: str, seed: int, value: float, log: str | None = None, **fields) -> dict:
    """An ok episode record of 30 steps at 16 particles: every score 0.5 but
    ``position_rmse_m = value`` (and no collapse), then ``fields``."""
    row = {"scenario": scenario, "filter": filt, "seed": seed, "status": "ok", "error": "",
           "steps": 30, "particles": 16, "log": log}
    row.update({f: 0.5 for f in SCORE_FIELDS})
    row.update(position_rmse_m=value, collapse_step=None)
    row.update(fields)
    return row


def results_folder(path: Path, rows: list[dict], digests: dict[str, str] | None = None) -> Path:
    """A new folder ``path`` holding ``rows`` as its ``episodes.jsonl`` and, unless
    ``digests`` is None, those scenario file digests as its ``scenario_files.json``."""
    path.mkdir(parents=True)
    (path / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    if digests is not None:
        (path / SCENARIO_FILES_JSON).write_text(json.dumps(digests))
    return path


def csv_rows(folder: Path) -> list[dict]:
    """The rows of ``folder/episodes.csv``."""
    with open(folder / EPISODES_CSV, newline="") as fh:
        return list(csv.DictReader(fh))
