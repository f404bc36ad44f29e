"""The map scores of a random map: what ``map_precision``, ``map_recall`` and
``landmark_rmse_m`` give a map that knows nothing of the landmarks.

Not a speed figure: a reading of saved episodes. The map scores match the final map one
to one against the true landmarks seen, within ``scoring.LANDMARK_GATE_M`` (1 m). The
built-in worlds' landmarks (texture edges and corners along the walls) lie closer than
that to each other, so a landmark placed anywhere on a wall falls within the gate of
some true one. For every ``ok`` episode this draws ``--maps`` random maps of as many
landmarks as the filter's final map, each point uniform over the length of the
episode's walls (the log's ``walls``, all of them, seen or not), scores each with
``scoring.map_scores`` and takes their mean; then, per scenario, filter and settings
(results folder, particle count, ``--set`` overrides, source, step cap, root seed), the
filter's mean score, the random maps', their paired difference (filter minus random) ±
95 % Student-t half-width, and the episodes where the filter's map scores better (higher
precision and recall, lower RMSE). A last column gives the median over the episodes of
the median distance from a seen true landmark to its nearest seen neighbour, and one
the median distance from the filter's landmarks to the nearest wall, metres.
An episode's random maps are drawn from ``--seed``, its scenario and its seed index
alone, so they are the same whatever else the folders hold.

A map's size sets much of its precision and recall (a map of 400 landmarks is matched to
every true one). ``--pair VARIANT,REFERENCE`` adds, for each score, the two filters
compared on the same episodes (scenario, seed, within each settings group but the
filter: two filters pair only within one results folder) as the ablation compares them, ``VARIANT - REFERENCE``: raw, and at equal size,
the larger of the two maps cut at random to the smaller's size (the mean over
``--maps`` cuts), which needs no knowledge of the walls.

The identity-based scores (``landmark_error_1s_m``, ``landmark_error_3s_m``, which measure
each landmark against the true landmark its creating detection came from) do not have
this weakness. ``--json PATH`` also writes ``{"maps", "seed", "groups": [...]}``, with
``--pair`` also ``"pairs": [{"variant", "reference", <settings>, "rows": [...]}]``.

    .venv/bin/python benchmarks/random_map.py runs/quickstart --pair modified,standard
"""

from __future__ import annotations

import argparse
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from scenarios.cli import column_widths, episode_readings, json_output, positive_int, write_json
from scenarios.episode_log import EpisodeLog
from scenarios.intervals import mean_ci
from scenarios.results import SETTINGS_GROUP_FIELDS, settings_label
from scenarios.scoring import map_scores
from scenarios.wall_geometry import point_segment_distance

#: The scores compared, and whether a larger value is the better map.
SCORES = (("map_precision", True), ("map_recall", True), ("landmark_rmse_m", False))
#: What the map scores read of a log (the reading keeps only these).
MAP_ARRAYS = ("true_landmark_ids", "true_landmark_positions", "seen_true_ids", "map_means")
#: The settings that group episodes, the filter left out (two filters pair within one).
PAIR_GROUP_FIELDS = tuple(f for f in SETTINGS_GROUP_FIELDS if f != "filter")


def points_on_walls(walls: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """``(count, 2)`` points uniform over the total length of ``walls`` ``(W, 4)``
    (``[x0, y0, x1, y1]``, metres): a wall drawn with probability proportional to its
    length, then a point uniform along it."""
    start, end = walls[:, :2], walls[:, 2:]
    length = np.linalg.norm(end - start, axis=1)
    wall = rng.choice(walls.shape[0], size=count, p=length / length.sum())
    t = rng.random(count)[:, None]
    return start[wall] + t * (end[wall] - start[wall])


def with_map(log: EpisodeLog, points: np.ndarray) -> EpisodeLog:
    """``log``'s map-scoring arrays with its final map replaced by ``points`` ``(L, 2)``."""
    arrays = {name: log[name] for name in MAP_ARRAYS}
    arrays["map_means"] = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return EpisodeLog(arrays=arrays, meta=log.meta)


def episode_rng(seed: int, meta: dict[str, Any], stream: int) -> np.random.Generator:
    """The random maps' generator of one episode: ``seed``, its scenario and seed index
    (and ``stream``: 0 for the maps on the walls, 1 for the cuts of ``--pair``)."""
    scenario = zlib.crc32(str(meta.get("scenario")).encode())
    return np.random.default_rng([seed, scenario, int(meta.get("seed_index") or 0), stream])


def mean_scores(logs: list[EpisodeLog]) -> dict[str, float | None]:
    """Each score's mean over the maps of ``logs`` that define it (None if none does)."""
    scored = [map_scores(log) for log in logs]
    out = {}
    for name, _ in SCORES:
        values = [s[name] for s in scored if s[name] is not None]
        out[name] = float(np.mean(values)) if values else None
    return out


def nearest_neighbour_spacing_m(log: EpisodeLog) -> float | None:
    """Median distance [m] from a seen true landmark to its nearest seen neighbour."""
    seen = np.isin(log["true_landmark_ids"], log["seen_true_ids"])
    xy = log["true_landmark_positions"].reshape(-1, 2)[seen]
    if xy.shape[0] < 2:
        return None
    d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2)
    np.fill_diagonal(d, np.inf)
    return float(np.median(d.min(axis=1)))


def episode_reading(log: EpisodeLog, maps: int, seed: int) -> dict[str, Any]:
    """The filter's map scores, the mean of ``maps`` random maps' (an empty map's when
    the filter's is empty), the spacing, and the map-scoring arrays (for ``--pair``)."""
    means = log["map_means"].reshape(-1, 2)
    count = int(means.shape[0])
    rng = episode_rng(seed, log.meta, 0)
    walls = np.asarray(log["walls"], dtype=np.float64).reshape(-1, 4)
    random = mean_scores([with_map(log, points_on_walls(walls, count, rng)) for _ in range(maps if count else 1)])
    off_walls = point_segment_distance(means, walls).min(axis=1)  # each landmark to its nearest wall
    return {"own": map_scores(log), "random": random, "landmarks": count,
            "spacing_m": nearest_neighbour_spacing_m(log), "map_log": with_map(log, means),
            "off_walls_m": float(np.median(off_walls)) if count else None}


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
        for name in ("spacing_m", "off_walls_m"):
            values = [r[name] for r in readings if r[name] is not None]
            row[name] = float(np.median(values)) if values else None
        rows.append(row)
    return rows


def cut_to(log: EpisodeLog, size: int, maps: int, rng: np.random.Generator) -> dict[str, float | None]:
    """Mean scores of ``maps`` random subsets of ``size`` of ``log``'s map (the map
    itself when it is no larger)."""
    means = log["map_means"].reshape(-1, 2)
    if means.shape[0] <= size:
        return map_scores(log)
    return mean_scores([with_map(log, means[rng.choice(means.shape[0], size=size, replace=False)])
                        for _ in range(maps)])


def paired_rows(episodes: list[tuple[dict[str, Any], dict[str, Any]]], variant: str, reference: str,
                maps: int, seed: int) -> list[dict[str, Any]]:
    """Per settings group (``PAIR_GROUP_FIELDS``) that both filters ran: per score,
    ``variant - reference`` over the episodes both ran (scenario, seed), raw and at equal
    map size, each mean ± 95 % Student-t half-width with its number of pairs."""
    by_group: dict[tuple, dict[str, dict[tuple, tuple[dict, dict]]]] = {}
    for record, reading in episodes:
        if record.get("filter") in (variant, reference):
            group = by_group.setdefault(tuple(record.get(f) for f in PAIR_GROUP_FIELDS), {variant: {}, reference: {}})
            group[record["filter"]][(record.get("scenario"), record.get("seed"))] = (record, reading)
    out = []
    for group, by_filter in by_group.items():
        keys = sorted(by_filter[variant].keys() & by_filter[reference].keys(), key=str)
        if not keys:
            continue
        raw: dict[str, list[float]] = {name: [] for name, _ in SCORES}
        sized: dict[str, list[float]] = {name: [] for name, _ in SCORES}
        for key in keys:
            (record, v), (_, r) = by_filter[variant][key], by_filter[reference][key]
            size = min(v["landmarks"], r["landmarks"])
            rng = episode_rng(seed, record, 1)
            v_cut, r_cut = cut_to(v["map_log"], size, maps, rng), cut_to(r["map_log"], size, maps, rng)
            for name, _ in SCORES:
                if v["own"][name] is not None and r["own"][name] is not None:
                    raw[name].append(v["own"][name] - r["own"][name])
                if v_cut[name] is not None and r_cut[name] is not None:
                    sized[name].append(v_cut[name] - r_cut[name])
        rows = []
        for name, _ in SCORES:
            d_raw, d_sized = mean_ci(raw[name]), mean_ci(sized[name])
            rows.append({"score": name, "pairs": len(raw[name]), "difference": d_raw.mean, "ci95": d_raw.ci_half_width,
                         "equal_size_pairs": len(sized[name]), "equal_size_difference": d_sized.mean,
                         "equal_size_ci95": d_sized.ci_half_width})
        out.append({"variant": variant, "reference": reference, **dict(zip(PAIR_GROUP_FIELDS, group)),
                    "episodes": len(keys), "rows": rows})
    return out


def _pm(mean: float | None, half: float | None, pairs: int) -> str:
    if mean is None:
        return "n/a"
    return f"{mean:+.4f} ± {'n/a' if half is None else f'{half:.4f}'} ({pairs})"


def _cell(score: dict[str, Any]) -> str:
    if score["filter"] is None:
        return "n/a"
    half = "n/a" if score["ci95"] is None else f"{score['ci95']:.3f}"
    return (f"{score['filter']:.3f} / {score['random']:.3f} ({score['difference']:+.3f} ± {half}, "
            f"{score['filter_better']}/{score['pairs']})")


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    parser = argparse.ArgumentParser(description="The map scores of random maps on the walls, beside the filters'.")
    parser.add_argument("dirs", nargs="+", type=Path, help="results folders (bearing-slam run / ablate / compare)")
    parser.add_argument("--maps", type=positive_int, default=20, help="random maps (and cuts) per episode (default 20)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random maps and cuts (default 0)")
    parser.add_argument("--pair", default=None, metavar="VARIANT,REFERENCE",
                        help="also: the two filters' paired differences, raw and at equal map size")
    parser.add_argument("--json", type=json_output, default=None, help="also write the table to this JSON file")
    args = parser.parse_args(argv)
    pair = None
    if args.pair is not None:
        pair = [name.strip() for name in args.pair.split(",")]
        if len(pair) != 2 or not all(pair) or pair[0] == pair[1]:
            parser.error(f"--pair must name two different filters, VARIANT,REFERENCE, got {args.pair!r}")
    episodes = episode_readings(parser, args.dirs, lambda log: episode_reading(log, args.maps, args.seed))
    rows = summarise(episodes)
    if not rows:
        parser.error("no ok episode in those folders")
    print(f"map scores, the filter's final map / {args.maps} random maps of as many landmarks on the walls "
          "(mean over episodes; difference paired, 95 % Student-t; episodes where the filter's map is better)")
    widths = column_widths(rows, ("folder", "scenario", "filter", "overrides"), least=8)
    labels = ("folder", "scenario", "filter", "--set")
    print(" ".join(f"{label:<{w}}" for label, w in zip(labels, widths)) + f" {'N':>5} {'episodes':>8} {'landmarks':>9} "
          + " ".join(f"{name:<40}" for name, _ in SCORES) + " spacing m  off walls m")
    for r in rows:
        spacing, off = ("n/a" if r[k] is None else f"{r[k]:.2f}" for k in ("spacing_m", "off_walls_m"))
        print(" ".join(f"{str(r[k]):<{w}}" for k, w in zip(("folder", "scenario", "filter", "overrides"), widths))
              + f" {str(r['particles']):>5} {r['episodes']:>8} {r['map_landmarks']:>9.1f} "
              + " ".join(f"{_cell(r[name]):<40}" for name, _ in SCORES) + f" {spacing:>9} {off:>12}")
    result: dict[str, Any] = {"maps": args.maps, "seed": args.seed, "groups": rows}
    if pair is not None:
        pairs = paired_rows(episodes, *pair, args.maps, args.seed)
        if not pairs:
            parser.error(f"no episode that both {pair[0]} and {pair[1]} ran in those folders")
        for p in pairs:
            settings = settings_label(p, PAIR_GROUP_FIELDS, empty="none")
            print(f"\n{pair[0]} - {pair[1]} ({settings}), paired over {p['episodes']} episodes (95 % Student-t; "
                  "pairs): raw, and at equal size, the larger map cut at random to the smaller's size")
            print(f"{'score':<16} {'raw':>26} {'at equal size':>26}")
            for r in p["rows"]:
                print(f"{r['score']:<16} {_pm(r['difference'], r['ci95'], r['pairs']):>26} "
                      f"{_pm(r['equal_size_difference'], r['equal_size_ci95'], r['equal_size_pairs']):>26}")
        result["pairs"] = pairs
    if args.json is not None:
        write_json(args.json, result)
    return rows


if __name__ == "__main__":
    main()
