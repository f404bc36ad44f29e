"""The map scores of a random map: what ``map_precision``, ``map_recall`` and
``landmark_rmse_m`` give a map that knows nothing.

Not a speed figure: a reading of saved episodes. The map scores match the final map one
to one against the true landmarks seen, within ``scoring.LANDMARK_GATE_M`` (1 m). The
built-in worlds' landmarks (texture edges and corners along the walls) lie closer than
that to each other, so a landmark placed anywhere on a wall falls within the gate of
some true one. For every ``ok`` episode this draws ``--maps`` random maps of as many
landmarks as the filter's final map, each point uniform over the length of the
scenario's walls (all of them, seen or not), scores each with ``scoring.map_scores`` and
takes their mean; then, per scenario and filter (and the other settings a results folder
groups by: particle count, ``--set`` overrides, source, step cap, root seed), the
filter's mean score, the random maps', their paired difference (filter minus random) ±
95 % Student-t half-width, and the episodes where the filter's map scores better (higher
precision and recall, lower RMSE). A last column gives the median over the episodes of
the median distance from a seen true landmark to its nearest seen neighbour, metres.

A map's size alone sets much of its precision and recall against random maps of that
size (a map of 400 landmarks is matched to every true one). ``--pair VARIANT,REFERENCE``
adds, for each score, the two filters compared on the same episodes (folder, scenario,
seed, root seed, particle count, ``--set`` overrides, source, step cap) as the ablation
compares them, ``VARIANT - REFERENCE``, both raw and as each filter's excess over its
own random maps (``score - random``): what is left of the difference once the two maps'
sizes are given.

The identity-based scores (``landmark_error_1s_m``, ``landmark_error_3s_m``, which measure
each landmark against the true landmark its creating detection came from) do not have
this weakness. ``--json PATH`` also writes ``{"maps", "seed", "groups": [...]}``, with
``--pair`` also ``"pair": {"variant", "reference", "rows": [...]}``.

    .venv/bin/python benchmarks/random_map.py runs/quickstart --pair modified,standard
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from scenarios.cli import column_widths, episode_readings, json_output, positive_int, write_json
from scenarios.episode_log import EpisodeLog
from scenarios.intervals import mean_ci
from scenarios.results import SETTINGS_GROUP_FIELDS
from scenarios.schema import scenario_for
from scenarios.scoring import map_scores

#: The scores compared, and whether a larger value is the better map.
SCORES = (("map_precision", True), ("map_recall", True), ("landmark_rmse_m", False))
#: Two records are the same episode when they agree on these (``folder``: the results
#: folder as given, which ``scenarios.results.ok_records`` sets).
EPISODE_FIELDS = ("folder", "scenario", "seed", "root_seed", "particles", "overrides", "source", "max_steps")


def points_on_walls(walls: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """``(count, 2)`` points uniform over the total length of ``walls`` ``(W, 4)``
    (``[x0, y0, x1, y1]``, metres): a wall drawn with probability proportional to its
    length, then a point uniform along it."""
    start, end = walls[:, :2], walls[:, 2:]
    length = np.linalg.norm(end - start, axis=1)
    wall = rng.choice(walls.shape[0], size=count, p=length / length.sum())
    t = rng.random(count)[:, None]
    return start[wall] + t * (end[wall] - start[wall])


def random_map_log(log: EpisodeLog, points: np.ndarray) -> EpisodeLog:
    """``log`` with its final map replaced by the landmarks ``points`` ``(L, 2)``."""
    count = points.shape[0]
    arrays = dict(log.arrays, map_ids=np.arange(count, dtype=np.int64), map_means=points,
                  map_covs=np.tile(np.eye(2), (count, 1, 1)))
    return EpisodeLog(arrays=arrays, meta=log.meta)


def nearest_neighbour_spacing_m(log: EpisodeLog) -> float | None:
    """Median distance [m] from a seen true landmark to its nearest seen neighbour."""
    seen = np.isin(log["true_landmark_ids"], log["seen_true_ids"])
    xy = log["true_landmark_positions"].reshape(-1, 2)[seen]
    if xy.shape[0] < 2:
        return None
    d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2)
    np.fill_diagonal(d, np.inf)
    return float(np.median(d.min(axis=1)))


def episode_reading(log: EpisodeLog, maps: int, rng: np.random.Generator) -> dict[str, Any]:
    """The filter's map scores, the mean of ``maps`` random maps' and the spacing."""
    own = map_scores(log)
    count = int(log["map_means"].reshape(-1, 2).shape[0])
    walls = scenario_for(log.meta["scenario"]).walls_array
    randoms = [map_scores(random_map_log(log, points_on_walls(walls, count, rng))) for _ in range(maps)] if count else []
    random = {}
    for name, _ in SCORES:
        values = [r[name] for r in randoms if r[name] is not None]
        random[name] = float(np.mean(values)) if values else None
    return {"own": own, "random": random, "landmarks": count, "spacing_m": nearest_neighbour_spacing_m(log)}


def summarise(episodes: list[tuple[dict[str, Any], dict[str, Any]]]) -> list[dict[str, Any]]:
    """One row per scenario and settings group: the scores, filter against random."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for record, reading in episodes:
        key = (record.get("scenario"), *(record.get(f) for f in SETTINGS_GROUP_FIELDS))
        groups.setdefault(key, []).append(reading)
    rows = []
    for key, readings in groups.items():
        row: dict[str, Any] = {"scenario": key[0], **dict(zip(SETTINGS_GROUP_FIELDS, key[1:])),
                               "episodes": len(readings),
                               "map_landmarks": float(np.mean([r["landmarks"] for r in readings]))}
        for name, larger_better in SCORES:
            pairs = [(r["own"][name], r["random"][name]) for r in readings
                     if r["own"][name] is not None and r["random"][name] is not None]
            own = np.array([p[0] for p in pairs])
            rand = np.array([p[1] for p in pairs])
            diff = mean_ci(own - rand)
            better = own > rand if larger_better else own < rand
            row[name] = {"filter": float(own.mean()) if pairs else None, "random": float(rand.mean()) if pairs else None,
                         "difference": diff.mean, "ci95": diff.ci_half_width, "pairs": len(pairs),
                         "filter_better": int(np.sum(better))}
        spacing = [r["spacing_m"] for r in readings if r["spacing_m"] is not None]
        row["spacing_m"] = float(np.median(spacing)) if spacing else None
        rows.append(row)
    return rows


def paired_rows(episodes: list[tuple[dict[str, Any], dict[str, Any]]], variant: str,
                reference: str) -> list[dict[str, Any]]:
    """Per score, ``variant - reference`` over the episodes both ran (``EPISODE_FIELDS``):
    the raw paired difference and the difference of each filter's excess over its random
    maps, each mean ± 95 % Student-t half-width, with the number of pairs."""
    by_filter: dict[str, dict[tuple, dict[str, Any]]] = {variant: {}, reference: {}}
    for record, reading in episodes:
        if record.get("filter") in by_filter:
            by_filter[record["filter"]][tuple(record.get(f) for f in EPISODE_FIELDS)] = reading
    keys = sorted(by_filter[variant].keys() & by_filter[reference].keys(), key=str)
    rows = []
    for name, _ in SCORES:
        raw, excess = [], []
        for key in keys:
            v, r = by_filter[variant][key], by_filter[reference][key]
            if None in (v["own"][name], r["own"][name], v["random"][name], r["random"][name]):
                continue
            raw.append(v["own"][name] - r["own"][name])
            excess.append((v["own"][name] - v["random"][name]) - (r["own"][name] - r["random"][name]))
        d_raw, d_excess = mean_ci(raw), mean_ci(excess)
        rows.append({"score": name, "pairs": len(raw), "difference": d_raw.mean, "ci95": d_raw.ci_half_width,
                     "excess_difference": d_excess.mean, "excess_ci95": d_excess.ci_half_width})
    return rows


def _pm(mean: float | None, half: float | None) -> str:
    if mean is None:
        return "n/a"
    return f"{mean:+.4f} ± {'n/a' if half is None else f'{half:.4f}'}"


def _cell(score: dict[str, Any]) -> str:
    if score["filter"] is None:
        return "n/a"
    half = "n/a" if score["ci95"] is None else f"{score['ci95']:.3f}"
    return (f"{score['filter']:.3f} / {score['random']:.3f} ({score['difference']:+.3f} ± {half}, "
            f"{score['filter_better']}/{score['pairs']})")


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    parser = argparse.ArgumentParser(description="The map scores of random maps on the walls, beside the filters'.")
    parser.add_argument("dirs", nargs="+", type=Path, help="results folders (bearing-slam run / ablate / compare)")
    parser.add_argument("--maps", type=positive_int, default=20, help="random maps per episode (default 20)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random maps (default 0)")
    parser.add_argument("--pair", default=None, metavar="VARIANT,REFERENCE",
                        help="also: the two filters' paired differences, raw and over their random maps")
    parser.add_argument("--json", type=json_output, default=None, help="also write the table to this JSON file")
    args = parser.parse_args(argv)
    pair = None
    if args.pair is not None:
        pair = [name.strip() for name in args.pair.split(",")]
        if len(pair) != 2 or not all(pair) or pair[0] == pair[1]:
            parser.error(f"--pair must name two different filters, VARIANT,REFERENCE, got {args.pair!r}")
    rng = np.random.default_rng(args.seed)
    episodes = episode_readings(parser, args.dirs, lambda log: episode_reading(log, args.maps, rng))
    rows = summarise(episodes)
    if not rows:
        parser.error("no ok episode in those folders")
    print(f"map scores, the filter's final map / {args.maps} random maps of as many landmarks on the walls "
          "(mean over episodes; difference paired, 95 % Student-t; episodes where the filter's map is better)")
    w_scenario, w_filter = column_widths(rows, ("scenario", "filter"), least=10)
    print(f"{'scenario':<{w_scenario}} {'filter':<{w_filter}} {'episodes':>8} {'landmarks':>9} "
          + " ".join(f"{name:<40}" for name, _ in SCORES) + " spacing m")
    for r in rows:
        spacing = "n/a" if r["spacing_m"] is None else f"{r['spacing_m']:.2f}"
        print(f"{r['scenario']:<{w_scenario}} {r['filter']:<{w_filter}} {r['episodes']:>8} {r['map_landmarks']:>9.1f} "
              + " ".join(f"{_cell(r[name]):<40}" for name, _ in SCORES) + f" {spacing:>9}")
    result: dict[str, Any] = {"maps": args.maps, "seed": args.seed, "groups": rows}
    if pair is not None:
        pair_rows = paired_rows(episodes, *pair)
        if not pair_rows[0]["pairs"]:
            parser.error(f"no episode that both {pair[0]} and {pair[1]} ran in those folders")
        print(f"\n{pair[0]} - {pair[1]}, paired over {pair_rows[0]['pairs']} episodes (95 % Student-t): the raw "
              "difference, and the difference of each map's excess over its random maps")
        print(f"{'score':<16} {'raw':>20} {'over random':>20}")
        for r in pair_rows:
            print(f"{r['score']:<16} {_pm(r['difference'], r['ci95']):>20} "
                  f"{_pm(r['excess_difference'], r['excess_ci95']):>20}")
        result["pair"] = {"variant": pair[0], "reference": pair[1], "rows": pair_rows}
    if args.json is not None:
        write_json(args.json, result)
    return rows


if __name__ == "__main__":
    main()
