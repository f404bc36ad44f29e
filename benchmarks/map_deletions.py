"""How many of the map management's deletions remove a landmark that was just associated.

Not a speed figure: a reading of saved episodes. Under Gambler's Ruin a landmark's win
probability is ``p = detection_probability * Q`` with ``Q`` the image quality of its last
pairing (``filter.particle_filter``, ``_manage_map``). A hit whose ``Q`` is middling
(below about 0.46 from the initial capital 3 + 1, with the defaults) takes ``p`` far
enough below 1/2 that the ruin probability passes ``ruin_threshold``: the landmark wins
its unit and is deleted in the same update. Per results folder and filter (particle
count, ``--set`` overrides, source, step cap, root seed), over the ``ok`` episodes: the
deletions (``deleted_id``), those of a landmark associated in the update that deleted it
(``det_association`` at the same row), their pooled share and the mean share over
episodes ± 95 % Student-t half-width, and the median ``Q`` of those associations. Not
every one is the ruin test's: a pair member is also deleted when its partner is
confirmed. Those with ``Q`` at or above ``ruin_ceiling_quality()`` (0.556 with the
defaults; the records' ``--set`` overrides are not read) cannot be, since no capital
is ruined at that ``p``; the ``below ceiling`` column counts the others, an upper bound
on the ruin test's deletions on a hit. ``--json PATH`` also writes ``{"groups": [...]}``.

    .venv/bin/python benchmarks/map_deletions.py runs/ablation
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from filter.config import FilterConfig
from filter.map_management import ruin_probability
from scenarios.cli import episode_readings, json_output, write_json
from scenarios.episode_log import EpisodeLog
from scenarios.intervals import mean_ci
from scenarios.results import SETTINGS_GROUP_FIELDS, grouped_by_settings


def ruin_ceiling_quality(config: FilterConfig | None = None) -> float:
    """The ``Q`` at and above which a hit cannot ruin a landmark at any capital >= 1
    (the ruin probability falls with the capital: capital 1 decides), by bisection."""
    cfg = FilterConfig.modified() if config is None else config

    def ruined(q: float) -> bool:
        return bool(ruin_probability(1, cfg.goal_capital, cfg.detection_probability * q) > cfg.ruin_threshold)

    low, high = 0.0, 1.0
    if not ruined(1e-12):
        return 0.0
    for _ in range(60):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if ruined(mid) else (low, mid)
    return high


def episode_deletions(log: EpisodeLog) -> dict[str, Any]:
    """``deletions``, and the ``Q`` of each association whose landmark the same update deleted."""
    det_step, det_assoc = np.asarray(log["det_step"]), np.asarray(log["det_association"])
    quality = np.asarray(log["det_quality"]) if "det_quality" in log else np.full(det_step.size, np.nan)
    associated = det_assoc >= 0
    q_of = {(s, a): q for s, a, q in zip(det_step[associated].tolist(), det_assoc[associated].tolist(),
                                         quality[associated].tolist())}
    deleted = list(zip(np.asarray(log["deleted_step"]).tolist(), np.asarray(log["deleted_id"]).tolist()))
    return {"deletions": len(deleted), "hit_quality": [q_of[d] for d in deleted if d in q_of]}


def summarise(episodes: list[tuple[dict[str, Any], dict[str, Any]]], ceiling: float) -> list[dict[str, Any]]:
    """Per group of ``SETTINGS_GROUP_FIELDS``: the deletions, those of a just-associated landmark,
    and of those the ones with ``Q`` below ``ceiling``."""
    rows = []
    for key, per_episode in grouped_by_settings(episodes).items():
        deletions = sum(c["deletions"] for c in per_episode)
        hit_q = [q for c in per_episode for q in c["hit_quality"]]
        share = mean_ci([len(c["hit_quality"]) / c["deletions"] for c in per_episode if c["deletions"]])
        finite_q = [q for q in hit_q if np.isfinite(q)]
        rows.append({
            **dict(zip(SETTINGS_GROUP_FIELDS, key)), "episodes": len(per_episode), "deletions": deletions,
            "deleted_when_associated": len(hit_q),
            "below_ceiling": sum(1 for q in hit_q if q < ceiling),
            "pooled_share": len(hit_q) / deletions if deletions else None,
            "mean_share": share.mean, "mean_share_ci95": share.ci_half_width,
            "median_quality": float(np.median(finite_q)) if finite_q else None,
        })  # fmt: skip
    return rows


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    parser = argparse.ArgumentParser(description="Deletions of landmarks associated in the update that deleted them.")
    parser.add_argument("dirs", nargs="+", type=Path, help="results folders (bearing-slam run / ablate / compare)")
    parser.add_argument("--json", type=json_output, default=None, help="also write the table to this JSON file")
    args = parser.parse_args(argv)
    episodes = episode_readings(parser, args.dirs, episode_deletions)
    ceiling = ruin_ceiling_quality()
    rows = [r for r in summarise(episodes, ceiling) if r["deletions"]]
    if not rows:
        parser.error("no episode in those folders deleted a landmark")
    print(f"ruin ceiling: no capital >= 1 is ruined by a hit of Q >= {ceiling:.3f} (default map management)")

    def pct(value: float | None) -> str:
        return "n/a" if value is None else f"{100 * value:.2f}"

    print(f"{'folder':>24} {'filter':>26} {'--set':>24} {'N':>5} {'ep':>3} {'deletions':>9} {'just associated':>15} "
          f"{'pooled %':>8} {'mean % over episodes':>20} {'median Q':>8} {'below ceiling':>13}")
    for r in rows:
        mean = f"{pct(r['mean_share'])} ± {pct(r['mean_share_ci95'])}"
        q = "n/a" if r["median_quality"] is None else f"{r['median_quality']:.3f}"
        print(f"{r['folder']:>24} {r['filter']:>26} {str(r['overrides']):>24} {r['particles']:>5} {r['episodes']:>3} "
              f"{r['deletions']:>9} {r['deleted_when_associated']:>15} {pct(r['pooled_share']):>8} {mean:>20} {q:>8} "
              f"{r['below_ceiling']:>13}")
    if args.json is not None:
        write_json(args.json, {"groups": rows})
    return rows


if __name__ == "__main__":
    main()
