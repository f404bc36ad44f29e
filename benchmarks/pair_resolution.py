"""Which member of each near/far pair the map management removes (claim 6, second half).

Not a speed figure: a reading of saved episodes (``scenarios.scoring.pair_outcomes``).
For every near/far pair an episode created from a detection of a true landmark, the
*right* member is the one whose pseudo-range guess (2 and 6 m on the built-in worlds:
``near_range_frac`` and ``far_range_frac`` of the camera's ``max_range_m``) is nearer that
landmark's true range from the robot at creation. The pair's outcome is read from the
episode's deletions:

* ``right kept``: the wrong member was deleted first, the right one still alive then;
* ``wrong kept``: the right member was deleted first;
* ``both``: both deleted in the same update;
* ``unresolved``: both still alive at the end of the episode.

Per results folder and filter (particle count, ``--set`` overrides, source, step cap,
root seed), pooled over the episodes: the pairs, the share of each outcome, the share of resolved pairs
(right or wrong kept) that kept the right member as the mean over episodes ± 95 %
Student-t half-width (chance would be 0.5; the episodes' ``pair_right_kept``), that share
split by where the true landmark was (nearer the near guess or the far one), and the
median time from creation to the first deletion. ``--json PATH`` also writes ``{"filters": [...]}``.

    .venv/bin/python benchmarks/pair_resolution.py runs/ablation-v3 runs/ablation-v3/low_n
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from scenarios.cli import column_widths, episode_readings, json_output, write_json
from scenarios.intervals import mean_ci
from scenarios.results import SETTINGS_GROUP_FIELDS, grouped_by_settings
from scenarios.scoring import PAIR_OUTCOMES as OUTCOMES
from scenarios.scoring import pair_outcomes, pair_right_kept


def _share(pairs: list[dict[str, Any]], outcome: str) -> float:
    return sum(p["outcome"] == outcome for p in pairs) / len(pairs)


def summarise(episodes: list[tuple[dict[str, Any], list[dict[str, Any]]]]) -> list[dict[str, Any]]:
    """Per filter (and the other ``SETTINGS_GROUP_FIELDS``): the outcome shares and the
    right-kept share of resolved pairs, per episode then mean ± CI (see the module doc)."""
    rows = []
    for key, per_episode in grouped_by_settings(episodes).items():
        pooled = [p for pairs in per_episode for p in pairs]
        kept_right = {
            "all": mean_ci([pair_right_kept(pairs) for pairs in per_episode]),
            **{t: mean_ci([pair_right_kept([p for p in pairs if p["truth"] == t]) for pairs in per_episode])
               for t in ("near", "far")},
        }  # fmt: skip
        times = [p["resolved_after_s"] for p in pooled if p["resolved_after_s"] is not None]
        rows.append({
            **dict(zip(SETTINGS_GROUP_FIELDS, key)), "episodes": len(per_episode), "pairs": len(pooled),
            "truth_near": sum(p["truth"] == "near" for p in pooled) / max(len(pooled), 1),
            "shares": {o: _share(pooled, o) for o in OUTCOMES},
            "right_kept_of_resolved": {k: {"mean": v.mean, "ci95": v.ci_half_width, "n": v.n} for k, v in kept_right.items()},
            "median_resolution_s": float(np.median(times)) if times else None,
        })  # fmt: skip
    return rows


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    parser = argparse.ArgumentParser(description="Which member of each near/far pair the map management removes.")
    parser.add_argument("dirs", nargs="+", type=Path, help="results folders (bearing-slam run / ablate)")
    parser.add_argument("--json", type=json_output, default=None, help="also write the table to this JSON file")
    args = parser.parse_args(argv)
    outcomes = episode_readings(parser, args.dirs, pair_outcomes)
    episodes = [(record, pairs) for record, pairs in outcomes if pairs]
    if not episodes:
        parser.error("no episode of a filter with near/far pairs in those folders")
    rows = summarise(episodes)

    def ci(v: dict[str, Any]) -> str:
        half = "n/a" if v["ci95"] is None else f"{v['ci95']:.3f}"
        return "n/a" if v["mean"] is None else f"{v['mean']:.3f} ± {half}"

    wd, wf, ws = column_widths(rows, ("folder", "filter", "overrides"))
    print(f"{'folder':>{wd}} {'filter':>{wf}} {'--set':>{ws}} {'N':>5} {'ep':>3} {'pairs':>6} {'truth near':>10} "
          + " ".join(f"{o:>10}" for o in OUTCOMES)
          + f" {'right kept of resolved':>22} {'truth near':>15} {'truth far':>15} {'median s':>8}")
    for r in rows:
        k = r["right_kept_of_resolved"]
        print(f"{r['folder']:>{wd}} {r['filter']:>{wf}} {str(r['overrides']):>{ws}} {r['particles']:>5} {r['episodes']:>3} {r['pairs']:>6} {r['truth_near']:>10.2f} "
              + " ".join(f"{r['shares'][o]:>10.3f}" for o in OUTCOMES)
              + f" {ci(k['all']):>22} {ci(k['near']):>15} {ci(k['far']):>15} "
              + (f"{'n/a':>8}" if r["median_resolution_s"] is None else f"{r['median_resolution_s']:>8.1f}"))
    if args.json is not None:
        write_json(args.json, {"filters": rows})
    return rows


if __name__ == "__main__":
    main()
