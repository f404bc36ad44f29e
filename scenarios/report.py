"""Aggregate a results folder into ``report.md`` and PNG plots.

A results folder (written by ``bearing-slam run``, read by ``scenarios.results``) holds
``episodes.jsonl`` (one flat score record per episode, fields ``scenarios.scoring.FIELDS``)
and per-episode ``.npz`` logs. The report gives, per scenario x filter, the mean and the 95 % confidence interval over
seeds of the key scores (Student t with ``n - 1`` degrees of freedom; with ``n = 1`` the
interval is undefined and the table says so), lists the failed episodes and the batches
that wrote them (``batches.jsonl``, ``scenarios.provenance``), and links the plots (see
``scenarios.plots``).

Only ``ok`` episodes enter the statistics; a score that is ``null``/NaN in a record (for
example ``landmark_rmse_m`` of an episode that matched no landmark) is left out of that
score's mean, and the cell shows its own ``n`` when it differs from the group's.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from envs.camera import wrap_angle
from scenarios import plots
from scenarios.episode_log import EpisodeLog
from scenarios.intervals import (
    CONFIDENCE,
    Interval,
    finite_values,
    format_number,
    interval_decimals,
    mean_ci,
    paired_difference,
)
from scenarios.provenance import BATCHES_JSONL, describe_code, recorded_batches
from scenarios.result_store import EPISODES_JSONL
from scenarios.results import (
    SCORE_FIELDS,
    VARIANT_FIELDS,
    find_episode_log,
    label_variants,
    pooled_episodes,
    torn_tail,
    warn_of_log,
)
from scenarios.schema import SCENARIO_NAMES
from scenarios.scoring import LANDMARK_GATE_M, ancestry_depth_s

REPORT_FILE = "report.md"
PLOTS_DIR = "plots"


@dataclass(frozen=True)
class Metric:
    """A score shown in the report: its record field, column header (with units), decimals,
    and the bounds of its values (None: unbounded) that cut a chart's axis."""

    field: str
    header: str
    decimals: int
    domain: tuple[float | None, float | None] = (None, None)


#: The landmark RMSE covers only the landmarks matched within the gate: say so where it is shown.
_LANDMARK_RMSE = f"landmark RMSE, matched within {LANDMARK_GATE_M:g} m [m]"
ACCURACY = (
    Metric("position_rmse_m", "position RMSE [m]", 3),
    Metric("final_position_error_m", "final position error [m]", 3),
    Metric("heading_rmse_rad", "heading RMSE [rad]", 3),
    Metric("landmark_rmse_m", _LANDMARK_RMSE, 3),
    Metric("nees_mean", "pose NEES mean [-]", 2),
    Metric("nees_in_bounds", "NEES in 95 % bounds [share]", 2),
)
MAPPING = (
    Metric("map_precision", "map precision [share]", 2),
    Metric("map_recall", "map recall [share]", 2),
    Metric("landmark_error_1s_m", "new landmark error at 1 s [m]", 3),
    Metric("landmark_error_3s_m", "new landmark error at 3 s [m]", 3),
    Metric("pair_right_kept", "pairs resolved to the right member [share]", 2),
    Metric("spurious_landmarks", "spurious landmarks [count]", 1),
    Metric("duplicate_landmarks", "duplicate landmarks [count]", 1),
    Metric("association_accuracy", "association accuracy [share]", 2),
    Metric("association_accuracy_young", "association accuracy, landmarks < 3 s old [share]", 2),
    Metric("revisit_recognition", "revisit recognition [share]", 2),
    Metric("revisit_misassociation", "revisit misassociation [share]", 2),
)
IMPOVERISHMENT = (
    Metric("ess_ratio_mean", "ESS/N mean [-]", 3),
    Metric("ess_ratio_min", "ESS/N min [-]", 3),
    Metric("unique_ancestor_ratio_mean", "unique ancestors / N mean [-]", 3),
    Metric("landmark_diversity_mean", "landmark diversity mean [-]", 3),
    Metric("landmark_diversity_final", "landmark diversity final [-]", 3),
    Metric("ancestry_depth_mean_s", "ancestry depth mean [s]", 2),
    Metric("spread_to_error", "spread / error [-]", 2),
)
COST = (
    Metric("filter_ms_per_step", "filter [ms/step]", 2),
    Metric("frontend_ms_per_step", "front-end [ms/step]", 2),
    Metric("env_ms_per_step", "env [ms/step]", 2),
)
#: Every score a table shows, by field: what ``paired_fields`` may name.
METRICS = {m.field: m for m in (*ACCURACY, *MAPPING, *IMPOVERISHMENT, *COST)}
#: Scores of the paired-differences table (each filter against the reference filter) by default.
PAIRED = ("position_rmse_m", "final_position_error_m", "landmark_rmse_m", "map_precision", "association_accuracy",
          "ess_ratio_mean", "landmark_diversity_mean", "landmark_diversity_final", "ancestry_depth_mean_s",
          "spread_to_error")
_SHARE, _NON_NEGATIVE = (0.0, 1.0), (0.0, None)
#: Scores drawn as comparison bar charts (one PNG each), with their values' bounds.
COMPARED = (
    Metric("position_rmse_m", "position RMSE [m]", 3, _NON_NEGATIVE),
    Metric("landmark_rmse_m", _LANDMARK_RMSE, 3, _NON_NEGATIVE),
    # Next to the RMSE: a map of many copies of each landmark scores a low RMSE (its best
    # copy is matched), and its precision shows the copies.
    Metric("map_precision", "map precision [share]", 2, _SHARE),
    Metric("association_accuracy", "association accuracy [share]", 2, _SHARE),
    Metric("revisit_recognition", "revisit recognition [share]", 2, _SHARE),
    Metric("ess_ratio_mean", "ESS/N mean [-]", 3, _SHARE),
    Metric("landmark_diversity_final", "landmark diversity final [-]", 3, _SHARE),
)


# ----------------------------------------------------------------------- episode logs


@dataclass(frozen=True)
class PlottedEpisode:
    """The arrays of one episode log that the plots draw (world frame, metres, radians).

    Attributes:
        true_pose, est_pose: ``(T, 3)`` ``[x, y, phi]`` per row.
        map_means: ``(M, 2)`` final landmark means; ``map_covs`` ``(M, 2, 2)``.
        true_landmarks: ``(L, 2)``; ``walls`` ``(W, 4)``.
        particle_pose: ``(N, 3)`` final particle poses; ``particle_landmarks`` ``(N, M, 2)``.
        position_error_m, heading_error_rad: ``(T,)`` Euclidean position error [m] and
            absolute wrapped heading error [rad] of the estimate.
        ess_ratio, landmark_diversity: ``(T,)`` the filter's diagnostics.
        ancestry_depth_s: ``(T,)`` the runner's ancestry depth in seconds
            (``scoring.ancestry_depth_s``), or None (a log from before it was recorded).
        dt_s: step length, seconds.
    """

    true_pose: np.ndarray
    est_pose: np.ndarray
    map_means: np.ndarray
    map_covs: np.ndarray
    true_landmarks: np.ndarray
    walls: np.ndarray
    particle_pose: np.ndarray
    particle_landmarks: np.ndarray
    position_error_m: np.ndarray
    heading_error_rad: np.ndarray
    ess_ratio: np.ndarray
    landmark_diversity: np.ndarray
    ancestry_depth_s: np.ndarray | None
    dt_s: float


_LOG_KEYS = ("true_pose", "est_pose", "map_means", "map_covs", "true_landmark_positions",
             "walls", "particle_pose", "particle_landmarks", "diag_ess_ratio",
             "diag_landmark_diversity", "dt_s")


def plotted_episode(log: EpisodeLog, name: str = "<log>") -> PlottedEpisode:
    """The arrays of ``log`` the plots need; ``name`` labels errors.

    Raises:
        ValueError: a missing key, inconsistent row counts or an unreadable value (a
            damaged log), naming ``name``.
    """
    try:
        return _plotted_episode(log, name)
    except (KeyError, TypeError, IndexError, AttributeError, ValueError) as exc:
        if isinstance(exc, ValueError) and str(exc).startswith(f"episode log {name}"):
            raise
        raise ValueError(f"episode log {name} cannot be read ({type(exc).__name__}: {exc})") from None


def _plotted_episode(log: EpisodeLog, name: str) -> PlottedEpisode:
    missing = [k for k in _LOG_KEYS if k not in log]
    if missing:
        raise ValueError(f"episode log {name} lacks {', '.join(repr(k) for k in missing)}")

    def arr(key: str, trailing: tuple[int, ...]) -> np.ndarray:
        value = np.asarray(log[key], dtype=np.float64)
        if value.ndim != 1 + len(trailing) or value.shape[1:] != trailing:
            want = "(*" + "".join(f", {t}" for t in trailing) + ")"
            raise ValueError(f"episode log {name}: {key!r} has shape {value.shape}, expected {want}")
        return value

    true, est = arr("true_pose", (3,)), arr("est_pose", (3,))
    ess, diversity = arr("diag_ess_ratio", ()), arr("diag_landmark_diversity", ())
    if not (len(true) == len(est) == len(ess) == len(diversity) >= 1):
        raise ValueError(
            f"episode log {name}: true_pose, est_pose, diag_ess_ratio and diag_landmark_diversity "
            f"need the same T >= 1 rows, got {len(true)}, {len(est)}, {len(ess)}, {len(diversity)}"
        )
    depth = None
    if "ancestry_depth" in log:  # logs from before it was recorded lack it
        depth = ancestry_depth_s(arr("ancestry_depth", ()), float(log["dt_s"]))
        if len(depth) != len(true):
            raise ValueError(f"episode log {name}: ancestry_depth has {len(depth)} rows, true_pose {len(true)}")
    return PlottedEpisode(
        true_pose=true,
        est_pose=est,
        map_means=arr("map_means", (2,)),
        map_covs=arr("map_covs", (2, 2)),
        true_landmarks=arr("true_landmark_positions", (2,)),
        walls=arr("walls", (4,)),
        particle_pose=arr("particle_pose", (3,)),
        particle_landmarks=np.asarray(log["particle_landmarks"], dtype=np.float64),
        position_error_m=np.linalg.norm(est[:, :2] - true[:, :2], axis=1),
        heading_error_rad=np.abs(wrap_angle(est[:, 2] - true[:, 2])),
        ess_ratio=ess,
        landmark_diversity=diversity,
        ancestry_depth_s=depth,
        dt_s=float(log["dt_s"]),
    )


# ------------------------------------------------------------------------- summaries


@dataclass(frozen=True)
class GroupSummary:
    """The episodes of one scenario x filter.

    Attributes:
        scenario, filter: the group.
        seeds_ok: seeds of the ``ok`` episodes, ascending.
        n_failed: number of failed episodes.
        particles: distinct particle counts of the ok episodes.
        scores: score field -> its ``Interval`` over the ok episodes.
        n_collapsed: ok episodes whose landmark diversity collapsed (``collapse_step`` set).
    """

    scenario: str
    filter: str
    seeds_ok: tuple[int, ...]
    n_failed: int
    particles: tuple[int, ...]
    scores: Mapping[str, Interval]
    n_collapsed: int


def summarise(rows: Sequence[Mapping]) -> list[GroupSummary]:
    """One ``GroupSummary`` per scenario x filter, sorted by scenario, then filter."""
    groups: dict[tuple[str, str], list[Mapping]] = {}
    for row in rows:
        groups.setdefault((row["scenario"], row["filter"]), []).append(row)
    out = []
    for (scenario, name), members in sorted(groups.items()):
        ok = sorted((r for r in members if r["status"] == "ok"), key=lambda r: r["seed"])
        fields = ("steps", *SCORE_FIELDS)
        out.append(GroupSummary(
            scenario=scenario,
            filter=name,
            seeds_ok=tuple(r["seed"] for r in ok),
            n_failed=len(members) - len(ok),
            particles=tuple(sorted({int(r["particles"]) for r in ok if r["particles"] is not None})),
            scores={f: mean_ci(r[f] for r in ok) for f in fields},
            n_collapsed=sum(1 for r in ok if r["collapse_step"] not in (None, "")),
        ))
    return out


# -------------------------------------------------------------------------- markdown


def format_interval(interval: Interval, decimals: int, group_n: int) -> str:
    """``mean ± half`` for a table cell; says when the CI is undefined or ``n`` differs.
    A nonzero half-width that would round to zero gets the decimals of its first
    significant digit, and the mean with it (``interval_decimals``)."""
    if interval.n == 0 or interval.mean is None:
        return "n/a"
    decimals = interval_decimals(interval.ci_half_width, decimals)
    text = format_number(interval.mean, decimals)
    if interval.ci_half_width is None:
        return f"{text} (n={interval.n}, CI undefined)"
    text += f" ± {format_number(interval.ci_half_width, decimals)}"
    if interval.n != group_n:
        text += f" (n={interval.n})"
    return text


def _cell(text: object) -> str:
    """Make ``text`` safe inside one Markdown table cell (one line, no bare pipes)."""
    return " ".join(str(text).split()).replace("|", "\\|")


def _table(headers: Sequence[str], body: Iterable[Sequence[object]]) -> list[str]:
    lines = ["| " + " | ".join(_cell(h) for h in headers) + " |",
             "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in body]
    return lines


def _score_table(summaries: Sequence[GroupSummary], metrics: Sequence[Metric]) -> list[str]:
    headers = ["scenario", "filter", "n", *(m.header for m in metrics)]
    body = [
        [s.scenario, s.filter, len(s.seeds_ok),
         *(format_interval(s.scores[m.field], m.decimals, len(s.seeds_ok)) for m in metrics)]
        for s in summaries
    ]
    return _table(headers, body)


def _paired_table(
    rows: Sequence[Mapping], reference: str, fields: Sequence[str] = PAIRED, by_seed: bool = False
) -> list[str]:
    """Each other filter minus ``reference`` on ``fields``, paired by episode
    (``paired_difference``, over seeds with ``by_seed``) over all scenarios."""
    others = sorted({r["filter"] for r in rows} - {reference})
    metrics = [METRICS[f] for f in fields]
    body = []
    for name in others:
        cells = []
        for m in metrics:
            d = paired_difference(rows, reference, name, m.field, by_seed)
            if d.difference.mean is None:  # no pair
                cells.append("n/a")
                continue
            dec = interval_decimals(d.difference.ci_half_width, m.decimals)
            text = format_number(d.difference.mean, dec, signed=True)
            if d.difference.ci_half_width is not None:
                text += f" ± {format_number(d.difference.ci_half_width, dec)}"
            cells.append(f"{text} ({d.n_larger}/{d.difference.n})")
        body.append([name, *cells])
    return _table(["filter", *(m.header for m in metrics)], body)


def _episodes_table(summaries: Sequence[GroupSummary]) -> list[str]:
    headers = ["scenario", "filter", "ok episodes", "failed episodes", "particles [count]",
               "steps [count]", "collapsed [episodes]", "collapse step [step]"]
    body = []
    for s in summaries:
        n = len(s.seeds_ok)
        body.append([
            s.scenario, s.filter, n, s.n_failed,
            ", ".join(str(p) for p in s.particles) or "n/a",
            format_interval(s.scores["steps"], 0, n),
            f"{s.n_collapsed}/{n}",
            format_interval(s.scores["collapse_step"], 0, s.n_collapsed),
        ])
    return _table(headers, body)


def _settings_line(rows: Sequence[Mapping]) -> str:
    """The settings shared by every episode (those that differ are in the filter labels)."""
    shared = []
    for field in VARIANT_FIELDS:
        values = {json.dumps(r.get(field)) for r in rows}
        if len(values) == 1 and rows[0].get(field) not in (None, ""):
            shared.append(f"{field} = {rows[0][field]}")
    return ("Settings of every episode: " + ", ".join(shared) + ".") if shared else ""


def _batch_lines(records: tuple[int, int] | None, kept: int | None) -> str:
    """The Batches table's ``records (lines)`` cell: ``3–7``, ``3–7 (2 superseded)``,
    ``none`` (a batch stopped before its first record) or ``?``."""
    if records is None:
        return "?"
    first, last = records
    if last < first:
        return "none"
    superseded = last - first + 1 - (kept or 0)
    return f"{first}–{last}" + (f" ({superseded} superseded)" if superseded else "")


def _batches_section(folders: Sequence[Path]) -> tuple[list[str], list[str]]:
    """The report's lines on the batches that wrote ``folders`` (``batches.jsonl``,
    ``scenarios.provenance``), and its notes: a folder without the file, or whose first
    records are older than it, and episodes of more than one version of the code (counted
    over the batches whose records the report still uses: not one that wrote none, nor one
    whose every record a ``--retry-failed`` rerun superseded)."""
    body, notes, digests = [], [], {}
    for folder in folders:
        batches = recorded_batches(folder)
        if not batches:
            notes.append(f"{folder.name} has no {BATCHES_JSONL}: which code wrote its episodes is not recorded "
                         "(a folder written before bearing-slam recorded it)")
        elif isinstance(batches[0]["records"], tuple) and batches[0]["records"][0] > 1:
            notes.append(f"lines 1–{batches[0]['records'][0] - 1} of {folder.name}/{EPISODES_JSONL} are older than "
                         f"its {BATCHES_JSONL}: which code wrote them is not recorded")
        for b in batches:
            code = b.get("code") if isinstance(b.get("code"), dict) else {}
            if b["kept"] is None or b["kept"] > 0:
                digests.setdefault(str(code.get("digest")), describe_code(code))
            packages = b.get("packages") if isinstance(b.get("packages"), dict) else {}
            body.append([folder.name, _batch_lines(b["records"], b["kept"]), b.get("started_utc") or "?",
                         describe_code(code), b.get("python") or "?", packages.get("numpy") or "?",
                         f"`{b['command']}`" if isinstance(b.get("command"), str) else "(from Python)"])
    if len(digests) > 1:
        notes.append(f"the episodes were written by {len(digests)} versions of the code (" + "; ".join(digests.values())
                     + "): scores pooled over them mix them")
    if not body:
        return ["None recorded."], notes
    return _table(["folder", "records (lines)", "started (UTC)", "code", "Python", "numpy", "command"], body), notes


def _failed_table(rows: Sequence[Mapping]) -> list[str]:
    failed = sorted((r for r in rows if r["status"] != "ok"),
                    key=lambda r: (r["scenario"], r["filter"], r["seed"]))
    if not failed:
        return ["None."]
    return _table(["scenario", "filter", "seed", "error"],
                  [[r["scenario"], r["filter"], r["seed"], r.get("error") or "(no message)"]
                   for r in failed])


# ----------------------------------------------------------------------------- plots


def display_name(scenario: str) -> str:
    """A scenario as shown in titles: its name (built-in or variant), or a scenario file's stem."""
    return scenario if scenario in SCENARIO_NAMES else Path(scenario).stem or scenario


def file_stems(names: Iterable[str], shorten: bool = False) -> dict[str, str]:
    """A distinct file-name-safe stem per name (``_2``, ``_3``, ... on clashes, in sorted
    order); ``shorten`` first reduces scenario file paths to ``display_name``."""
    stems: dict[str, str] = {}
    used: set[str] = set()
    for name in sorted(set(names)):
        short = display_name(name) if shorten else name
        base = re.sub(r"[^A-Za-z0-9_.-]+", "_", short).strip("_.") or "unnamed"
        stem, k = base, 1
        while stem in used:
            k += 1
            stem = f"{base}_{k}"
        used.add(stem)
        stems[name] = stem
    return stems


def _comparison_plots(summaries: Sequence[GroupSummary], rows: Sequence[Mapping], out_dir: Path,
                      filters: Sequence[str]) -> list[Path]:
    """One bar chart per ``COMPARED`` score; each bar carries its ok episodes' values.
    ``filters``: every filter of the report, in bar and colour order."""
    scenarios = sorted({s.scenario for s in summaries})
    ok: dict[tuple[str, str], list[Mapping]] = {}
    for row in sorted((r for r in rows if r["status"] == "ok"), key=lambda r: r["seed"]):
        ok.setdefault((row["scenario"], row["filter"]), []).append(row)
    paths = []
    for metric in COMPARED:
        values = {}
        for s in summaries:
            score = s.scores[metric.field]
            episodes = finite_values(r.get(metric.field) for r in ok.get((s.scenario, s.filter), []))
            values[(s.scenario, s.filter)] = plots.BarValue(score.mean, score.ci_half_width, score.n,
                                                            tuple(episodes.tolist()))
        paths.append(plots.plot_comparison(
            out_dir / f"compare_{metric.field}.png", values, scenarios=scenarios,
            filters=filters, ylabel=metric.header, title=metric.header.split(" [")[0],
            scenario_labels=[display_name(name) for name in scenarios], domain=metric.domain,
            colour_order=filters))
    return paths


def _episode_plots(results_dir: Path, rows: Sequence[Mapping], out_dir: Path, filters: Sequence[str]
                   ) -> tuple[list[Path], list[str]]:
    """Per-scenario time series over all seeds; a map of each group's lowest-seed episode.
    ``filters``: every filter of the report in colour order (also those without a curve
    here, so that each keeps the colour of its bars).

    Returns the PNG paths and notes on ok episodes left out (no log).
    """
    ok = sorted((r for r in rows if r["status"] == "ok"),
                key=lambda r: (r["scenario"], r["filter"], r["seed"]))
    paths: list[Path] = []
    notes: list[str] = []
    by_scenario: dict[str, dict[str, list[plots.EpisodeSeries]]] = {}
    dt_by_scenario: dict[str, float] = {}
    mapped: set[tuple[str, str]] = set()
    scenario_stem = file_stems((r["scenario"] for r in ok), shorten=True)
    filter_stem = file_stems(r["filter"] for r in ok)
    for row in ok:
        log_path = find_episode_log(results_dir, row)
        problem = None
        if log_path is None:
            problem = (f"no episode log for {row['scenario']} / {row['filter']} / seed {row['seed']} "
                       f"(log field {row.get('log')!r})")
        else:
            try:
                episode = plotted_episode(EpisodeLog.load(log_path), str(log_path))
            except (OSError, ValueError) as exc:  # damaged or unreadable: one episode's plots, not the report
                problem = f"{exc} ({row['scenario']} / {row['filter']} / seed {row['seed']})"
        if problem is not None:
            notes.append(f"{problem}: left out of the plots")
            warn_of_log(notes[-1])
            continue
        by_scenario.setdefault(row["scenario"], {}).setdefault(row["filter"], []).append(
            plots.EpisodeSeries(row["seed"], episode.position_error_m, episode.heading_error_rad,
                                episode.ess_ratio, episode.landmark_diversity, episode.ancestry_depth_s))
        dt_by_scenario.setdefault(row["scenario"], episode.dt_s)
        group = (row["scenario"], row["filter"])
        if group in mapped:
            continue
        mapped.add(group)
        paths.append(plots.plot_trajectory_map(
            out_dir / f"map_{scenario_stem[row['scenario']]}_{filter_stem[row['filter']]}.png",
            walls=episode.walls, true_landmarks=episode.true_landmarks,
            true_poses=episode.true_pose, est_poses=episode.est_pose,
            landmark_means=episode.map_means, landmark_covs=episode.map_covs,
            particle_poses=episode.particle_pose, particle_landmarks=episode.particle_landmarks,
            title=f"{display_name(row['scenario'])} / {row['filter']} / seed {row['seed']}: final map",
            ellipse_label=plots.ellipse_label(row["filter"]),
        ))
    for name, by_filter in by_scenario.items():
        paths.append(plots.plot_time_series(
            out_dir / f"series_{scenario_stem[name]}.png", by_filter,
            title=f"{display_name(name)}: errors and impoverishment over time",
            dt_s=dt_by_scenario[name], colour_order=filters))
    return paths, notes


#: The names of the PNGs a report draws (``_comparison_plots``, ``_episode_plots``).
_PLOT_PATTERNS = ("compare_*.png", "map_*.png", "series_*.png")


def _remove_stale_plots(plot_dir: Path, drawn: Sequence[Path]) -> None:
    """Delete the report's PNGs in ``plot_dir`` that this report did not draw: an earlier
    report's, of groups named otherwise then (``--with`` names them by their settings) or
    since gone, which no ``report.md`` links. Other files are left alone."""
    keep = {Path(p).name for p in drawn}
    for pattern in _PLOT_PATTERNS:
        for path in plot_dir.glob(pattern):
            if path.name not in keep:
                path.unlink(missing_ok=True)


# ----------------------------------------------------------------------------- entry


def write_report(
    results_dir: Path,
    reference: str | Sequence[str] | None = None,
    paired_fields: Sequence[str] | None = None,
    by_seed: bool = False,
    also: Sequence[Path] = (),
) -> Path:
    """Write ``results_dir/report.md`` and its PNGs under ``results_dir/plots``.

    ``reference``: the filter the paired-differences table compares every other filter
    against, or several (one table each, in the order given; default: the first filter
    name in alphabetical order); the table is left out when the folder holds one filter. ``paired_fields``: the scores of that table,
    any of ``METRICS`` (default ``PAIRED``). ``by_seed``: that table's intervals are
    over seeds, each the mean of its worlds' pairs (``paired_difference``), for folders
    whose worlds share seeds. ``also``: more results folders whose episodes join
    ``results_dir``'s (``pooled_episodes``), so that filters run into different folders
    can be paired; the report is still written into ``results_dir``.

    Deterministic: the same results folder gives the same files (groups sorted by
    name, no timestamps); an earlier report's PNGs that this one does not draw are
    removed (``_remove_stale_plots``), so ``plots/`` holds what ``report.md`` links.

    Returns:
        The path of ``report.md``.

    Raises:
        FileNotFoundError: missing folder or ``episodes.jsonl``.
        ValueError: a malformed record, naming the file, a ``reference`` the folder
            does not hold, an unknown paired field, or an episode found in two of the
            folders. A missing or unreadable episode log is not an error: that episode
            is left out of the plots, with a note in the report and a warning on stderr
            naming the log.
    """
    paired_fields = PAIRED if paired_fields is None else tuple(paired_fields)
    unknown = [f for f in paired_fields if f not in METRICS]
    if unknown or not paired_fields:
        raise ValueError(f"unknown score {unknown[0]!r} for the paired table; choose from {', '.join(METRICS)}"
                         if unknown else "the paired table needs at least one score")
    results_dir = Path(results_dir)
    folders = [results_dir, *(Path(d) for d in also)]
    rows = label_variants(pooled_episodes(folders))
    names = sorted({r["filter"] for r in rows})
    references = [reference] if isinstance(reference, str) else list(dict.fromkeys(reference or names[:1]))
    for ref in references:
        if ref not in names:
            where = results_dir if not also else " + ".join(str(d) for d in folders)
            raise ValueError(f"--reference {ref!r} is not a filter of {where}; it holds {names}")
    summaries = summarise(rows)
    plot_dir = results_dir / PLOTS_DIR
    # Bars need at least one ok episode; an all-failed folder gets its tables only.
    # One colour per filter across every chart: its place among all the report's filters.
    compare_paths = (_comparison_plots(summaries, rows, plot_dir, names) if any(s.seeds_ok for s in summaries)
                     else [])
    episode_paths, notes = _episode_plots(results_dir, rows, plot_dir, names)
    _remove_stale_plots(plot_dir, [*compare_paths, *episode_paths])
    batch_lines, batch_notes = _batches_section(folders)
    notes += batch_notes

    n_ok = sum(1 for r in rows if r["status"] == "ok")
    level = f"{CONFIDENCE * 100:g} %"
    lines = [
        f"# bearing-slam report: {results_dir.name}",
        "",
        f"{len(rows)} episode{'s' if len(rows) != 1 else ''} ({n_ok} ok, {len(rows) - n_ok} failed) "
        f"from `{EPISODES_JSONL}`"
        + ("." if not also else " and from " + ", ".join(f"`{Path(d) / EPISODES_JSONL}`" for d in also) + "."),
        _settings_line(rows),
        "",
        f"Cells are `mean ± half-width` of the {level} Student-t confidence interval over the",
        "seeds of the ok episodes (`n` of them); with one seed the interval is undefined and",
        "the cell says so. `n/a`: no episode gave a value.",
        "",
        "## Episodes",
        "",
        *_episodes_table(summaries),
        "",
        "## Accuracy",
        "",
        *_score_table(summaries, ACCURACY),
        "",
        "## Map and data association",
        "",
        *_score_table(summaries, MAPPING),
        "",
        "## Sample impoverishment",
        "",
        *_score_table(summaries, IMPOVERISHMENT),
        "",
        "## Cost",
        "",
        *_score_table(summaries, COST),
        "",
        *(line for ref in (references if len(names) > 1 else []) for line in [
            f"## Paired differences against {ref}",
            "",
            f"Each filter minus {ref} on the same episodes (scenario, seed, root seed and step",
            f"cap: the same world, route and env noise), pooled over the scenarios: mean ± {level}",
            *(["Student-t half-width over the seeds of each seed's mean difference (the worlds of one",
               "seed share its noise), and in brackets the seeds whose mean difference is positive."]
              if by_seed else
              ["Student-t half-width of the differences, and in brackets the pairs where the filter's",
               "value is the larger."]),
            "`n/a`: no pair of episodes with a value in both (the filters ran other seeds or step caps,",
            "or neither gave the score).",
            "",
            *_paired_table(rows, ref, paired_fields, by_seed),
            ""]),
        "## Failed episodes",
        "",
        *_failed_table(rows),
        "",
        "## Batches",
        "",
        f"The code, Python and numpy of each batch that wrote episodes (`{BATCHES_JSONL}`; every library's",
        "version is in that file), and the lines of `episodes.jsonl` it wrote.",
        "",
        *batch_lines,
        "",
        "## Plots",
        "",
    ]
    sections = (
        ("Comparison across filters (mean and 95 % CI over seeds)", compare_paths),
        ("Final maps (lowest-seed episode of each scenario x filter)",
         [p for p in episode_paths if p.name.startswith("map_")]),
        ("Errors and impoverishment over time (all seeds)",
         [p for p in episode_paths if p.name.startswith("series_")]),
    )
    if not any(paths for _, paths in sections):
        lines += ["None: no episode ended ok.", ""]
    for heading, paths in sections:
        if paths:
            lines += [f"### {heading}", ""]
        for path in paths:
            lines += [f"![{path.stem}]({path.relative_to(results_dir).as_posix()})", ""]
    for folder in reversed(folders):
        if torn_tail(folder):
            name = EPISODES_JSONL if folder == results_dir else Path(folder) / EPISODES_JSONL
            notes.insert(0, f"the unfinished last line of {name} (a run interrupted while "
                            "writing it) was ignored; resuming the run redoes that episode")
    lines += [f"- Note: {note}." for note in notes]
    report = results_dir / REPORT_FILE
    tmp = report.with_suffix(".md.tmp")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    tmp.replace(report)
    return report
