"""Batch wall time with each episode's BLAS threads capped at one, against BLAS's default.

``scenarios.batch.run_job`` runs every episode under ``threadpool_limits(1)``: a batch's
parallelism is its episodes, one per worker. This measures what that is worth. The same
batch (``--scenarios`` x standard, modified x ``--seeds``, N = ``--particles``, the first
``--max-steps`` steps, ``--jobs`` local workers) runs into fresh folders, alternately
with the cap (``run_job``) and without it (``run_job`` with ``blas_threads=None``: the
BLAS libraries' default, a thread per core in every worker), ``--repeats`` times each.
The scores of the two must be the same to the last digit (checked: only the timing fields
may differ); the figure is the ratio of the median wall times, default over capped.

Prints the wall times, the ratio and the mean filter, front-end and env ms per step of
each; ``--json PATH`` also writes ``{"capped_s": [...], "default_s": [...], "ratio": ...,
"ms_per_step": {"capped": {...}, "default": {...}}, "episodes": ..., "jobs": ...}``.

    .venv/bin/python benchmarks/batch_threads.py --json /tmp/batch_threads.json
"""

from __future__ import annotations

import argparse
import functools
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from scenarios.batch import BatchSpec, run_batch, run_job
from scenarios.cli import int_at_least, json_output, positive_int, write_json
from scenarios.scoring import COST_FIELDS

KINDS = {"capped": run_job, "default": functools.partial(run_job, blas_threads=None)}


def _scores(records: list[dict[str, Any]]) -> dict[tuple, dict[str, Any]]:
    return {(r["scenario"], r["filter"], r["seed"]): {k: v for k, v in r.items() if k not in COST_FIELDS}
            for r in records}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", default="Office,Corridor", help="comma-separated (default Office,Corridor)")
    parser.add_argument("--seeds", type=positive_int, default=1, help="seeds per scenario x filter (default 1)")
    parser.add_argument("--particles", type=int_at_least(10), default=200, help="N (default 200)")
    parser.add_argument("--max-steps", type=positive_int, default=400, help="steps per episode (default 400)")
    parser.add_argument("--jobs", type=positive_int, default=2, help="local worker processes (default 2)")
    parser.add_argument("--repeats", type=positive_int, default=2, help="runs of each kind (default 2)")
    parser.add_argument("--json", type=json_output, default=None, help="also write the figures to this JSON file")
    args = parser.parse_args(argv)

    batch = BatchSpec(scenarios=tuple(args.scenarios.split(",")), filters=("standard", "modified"),
                      seeds=args.seeds, particles=args.particles, max_steps=args.max_steps)
    wall: dict[str, list[float]] = {kind: [] for kind in KINDS}
    records: dict[str, list[dict[str, Any]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(args.repeats):
            for kind, job in KINDS.items():
                t0 = time.perf_counter()
                records[kind] = run_batch(batch, Path(tmp) / f"{kind}{repeat}", jobs=args.jobs, progress=False, job=job)
                wall[kind].append(time.perf_counter() - t0)
    failed = [r for rows in records.values() for r in rows if r["status"] != "ok"]
    if failed:
        raise SystemExit(f"{len(failed)} episodes failed, e.g. {failed[0]['error']}")
    if _scores(records["capped"]) != _scores(records["default"]):
        raise SystemExit("the scores differ between capped and default BLAS threads")
    ms = {kind: {f: float(np.mean([r[f] for r in rows])) for f in COST_FIELDS} for kind, rows in records.items()}
    result = {
        "capped_s": wall["capped"], "default_s": wall["default"],
        "ratio": float(np.median(wall["default"]) / np.median(wall["capped"])),
        "ms_per_step": ms, "episodes": len(records["capped"]), "jobs": args.jobs,
    }  # fmt: skip
    print(f"{result['episodes']} episodes ({args.scenarios} x standard, modified x {args.seeds} seeds, "
          f"N = {args.particles}, {args.max_steps} steps) on {args.jobs} worker{'s' if args.jobs != 1 else ''}; scores identical")
    for kind in KINDS:
        t = ms[kind]
        print(f"  BLAS threads {kind:>7}: wall " + " ".join(f"{s:6.1f}" for s in wall[kind]) + " s; ms per step: "
              f"filter {t['filter_ms_per_step']:.2f}, front-end {t['frontend_ms_per_step']:.2f}, "
              f"env {t['env_ms_per_step']:.2f}")
    print(f"  default / capped (median wall): {result['ratio']:.2f}x")
    if args.json is not None:
        write_json(args.json, result)
    return result


if __name__ == "__main__":
    main()
