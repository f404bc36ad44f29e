"""How many of the detections the filters were given are spurious (no true landmark).

Not a speed figure: a reading of saved episodes. Every detection in an episode log
carries the true landmark behind it (``det_true_id``, -1 for a spurious one: a false
edge, or a true landmark's edge with the wrong polarity; ``scenarios.sources``). Per
results folder and filter (particle count, ``--set`` overrides, source, step cap, root
seed), over the ``ok`` episodes: the detections, the spurious ones, their pooled share,
the share as a mean over episodes ± 95 % Student-t half-width, and the median quality
``Q`` the filter used for the detections it associated with a landmark (``n/a`` when the
log holds no ``det_quality``). ``--json PATH`` also writes ``{"groups": [...]}``.

    .venv/bin/python benchmarks/spurious_detections.py runs/images-x8-frontends
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from scenarios.cli import column_widths, episode_readings, json_output, write_json
from scenarios.episode_log import EpisodeLog
from scenarios.intervals import mean_ci
from scenarios.results import SETTINGS_GROUP_FIELDS, grouped_by_settings


def episode_counts(log: EpisodeLog) -> dict[str, Any]:
    """``detections``, ``spurious`` and the ``Q`` of the associated detections of one episode."""
    true_id = np.asarray(log["det_true_id"])
    quality = None
    if "det_quality" in log:
        quality = np.asarray(log["det_quality"])[np.asarray(log["det_association"]) >= 0]
    return {"detections": int(true_id.size), "spurious": int(np.count_nonzero(true_id < 0)), "quality": quality}


def summarise(episodes: list[tuple[dict[str, Any], dict[str, Any]]]) -> list[dict[str, Any]]:
    """Per group of ``SETTINGS_GROUP_FIELDS``: the counts, pooled and mean shares, median ``Q``."""
    rows = []
    for key, per_episode in grouped_by_settings(episodes).items():
        detections = sum(c["detections"] for c in per_episode)
        spurious = sum(c["spurious"] for c in per_episode)
        share = mean_ci([c["spurious"] / c["detections"] for c in per_episode if c["detections"]])
        quality = [c["quality"] for c in per_episode if c["quality"] is not None]
        quality = np.concatenate(quality) if quality else np.zeros(0)
        rows.append({
            **dict(zip(SETTINGS_GROUP_FIELDS, key)), "episodes": len(per_episode), "detections": detections,
            "spurious": spurious, "pooled_share": spurious / detections if detections else None,
            "mean_share": share.mean, "mean_share_ci95": share.ci_half_width,
            "median_quality_associated": float(np.median(quality)) if quality.size else None,
        })  # fmt: skip
    return rows


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    parser = argparse.ArgumentParser(description="The spurious share of the detections in saved episodes.")
    parser.add_argument("dirs", nargs="+", type=Path, help="results folders (bearing-slam run / ablate / compare)")
    parser.add_argument("--json", type=json_output, default=None, help="also write the table to this JSON file")
    args = parser.parse_args(argv)
    episodes = episode_readings(parser, args.dirs, episode_counts)
    if not episodes:
        parser.error("no ok episode in those folders")
    rows = summarise(episodes)

    def pct(value: float | None) -> str:
        return "n/a" if value is None else f"{100 * value:.2f}"

    wd, wf, ws, wsrc = column_widths(rows, ("folder", "filter", "overrides", "source"))
    print(f"{'folder':>{wd}} {'filter':>{wf}} {'--set':>{ws}} {'source':>{wsrc}} {'N':>5} {'ep':>3} {'detections':>10} "
          f"{'spurious':>8} {'pooled %':>8} {'mean % over episodes':>20} {'median Q assoc':>14}")
    for r in rows:
        mean = f"{pct(r['mean_share'])} ± {pct(r['mean_share_ci95'])}"
        q = "n/a" if r["median_quality_associated"] is None else f"{r['median_quality_associated']:.3f}"
        print(f"{r['folder']:>{wd}} {r['filter']:>{wf}} {str(r['overrides']):>{ws}} {str(r['source']):>{wsrc}} {r['particles']:>5} "
              f"{r['episodes']:>3} {r['detections']:>10} {r['spurious']:>8} {pct(r['pooled_share']):>8} {mean:>20} {q:>14}")
    if args.json is not None:
        write_json(args.json, {"groups": rows})
    return rows


if __name__ == "__main__":
    main()
