"""``bearing-slam compare``: the particle filters beside FastSLAM 2.0 and the GTSAM smoother.

Usage::

    bearing-slam compare --out DIR [--scenarios Office,...] [--seeds 10] [--particles 200]
        [--measurements frontend[:FIELD=VALUE,...]|oracle[:correlation=RHO]] [--jobs N] [--root-seed S] [--max-steps T]
        [--cost-particles 100,500,1000] [--cost-scenario Office] [--cost-steps 300]
        [--executor local|dask] [--scheduler ADDRESS] [--retry-failed] [--no-progress]
        [--filters NAME,...]   (more filters beside the three: built-in names or module:function)

What it does:

1. **Accuracy.** One batch (``scenarios.batch.run_batch``, resumable, into ``DIR``) of
   the standard PF, the modified PF and FastSLAM 2.0 (and the ``--filters`` given: a
   variant or a filter of your own) on every scenario x seed. Seed index ``i`` is the
   same child of the root ``SeedSequence`` for every filter, so all see *identical episodes* (route, env noise and measurements do not depend on
   the filter). Each episode's log also keeps the measured odometry and every
   detection's bearing and sigma (``odometry``, ``det_bearing_rad``, ``det_sigma_rad``).
2. **Smoother.** For each scenario x seed, the GTSAM batch smoother
   (``filter.smoother``) runs on that episode's odometry and the detections' *true*
   labels (detections labelled spurious are left out), with the scenario's odometry
   noise. It is scored with the runner's scorer functions (``scenarios.scoring``). A
   smoother that did not converge gives no numbers (its row says so); records go to
   ``DIR/smoother.jsonl``.
3. **Cost.** Filter time per step (``predict`` + ``update``) of every filter at
   each ``--cost-particles`` N, on the first ``--cost-steps`` steps of seed 0 of
   ``--cost-scenario``, run one episode at a time (``DIR/cost``) so timings do not
   compete for cores; as ratios to the standard PF at the same N. The smoother's cost is
   its solve time per step over the accuracy episodes, as a ratio to the standard PF at
   ``--particles``.

Accuracy figures are means over seeds; each ratio to the smoother is the ratio of the
means over the seeds where both the method's episode is ``ok`` and the smoother
converged. A ``dead-reckoning`` row per scenario (the odometry alone, composed by eq. 2)
gives the position RMSE any estimator should beat. Outputs: ``DIR/compare.md`` and
``DIR/compare.json``::

    {"settings": {...},
     "accuracy": [{"scenario", "method", "episodes", "ok", "position_rmse_m",
                   "position_rmse_m_ratio_to_smoother", "landmark_rmse_m", ...}],
     "cost": [{"method", "N", "ms_per_step", "ratio_to_standard"}],
     "smoother": [one record per scenario x seed]}
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from envs.camera import wrap_angle
from scenarios.episode_log import EpisodeLog, atomic_write_bytes

METHODS = ("standard", "modified", "fastslam2")
SMOOTHER = "smoother"
#: Context row: the odometry alone, composed by eq. 2 (no estimator).
DEAD_RECKONING = "dead-reckoning"
#: Accuracy fields of the tables: (field, header, decimals).
ACCURACY_COLUMNS = (
    ("position_rmse_m", "pos RMSE m", 3),
    ("landmark_rmse_m", "lm RMSE m", 3),
    ("map_precision", "map P", 2),
    ("map_recall", "map R", 2),
    ("nees_mean", "NEES", 2),
)
#: Fields averaged per scenario x method in ``compare.json`` (ratios only for the table's).
SUMMARY_FIELDS = tuple(f for f, _, _ in ACCURACY_COLUMNS) + (
    "nees_in_bounds", "association_accuracy", "revisit_recognition",
)
SMOOTHER_JSONL = "smoother.jsonl"
COST_DIR = "cost"


# ------------------------------------------------------------------ the batch job


class _Capture:
    """Observer for ``run_episode``: the measured odometry and each detection's bearing."""

    def __init__(self) -> None:
        self.odometry: list[np.ndarray] = []
        self.bearing: list[np.ndarray] = []
        self.sigma: list[np.ndarray] = []

    def __call__(self, step: int, obs: Mapping[str, Any], info: Any, filt: Any, labelled: Any) -> None:
        if step > 0:
            self.odometry.append(np.asarray(obs["odometry"], dtype=np.float64).reshape(2))
        self.bearing.append(np.asarray(labelled.detections.bearing_rad, dtype=np.float64))
        self.sigma.append(np.asarray(labelled.detections.sigma_rad, dtype=np.float64))

    def arrays(self, log: EpisodeLog) -> dict[str, np.ndarray]:
        n_detections = int(log["det_step"].shape[0])
        bearing = np.concatenate(self.bearing) if self.bearing else np.zeros(0)
        if bearing.shape[0] != n_detections:
            raise ValueError(f"captured {bearing.shape[0]} detections, the log has {n_detections}")
        return {
            "odometry": np.stack(self.odometry) if self.odometry else np.zeros((0, 2)),
            "det_bearing_rad": bearing,
            "det_sigma_rad": np.concatenate(self.sigma) if self.sigma else np.zeros(0),
        }


def compare_job(spec: Any) -> tuple[dict[str, Any], bytes | None]:
    """``scenarios.batch.run_job`` plus the odometry and bearings the smoother needs."""
    from scenarios.batch import run_job

    return run_job(spec, recorder=_Capture)


# ------------------------------------------------------------------ the smoother


def smoother_config_for(scenario: Any) -> Any:
    """``SmootherConfig`` with the scenario's odometry noise (as the filters get it)."""
    from filter.smoother import SmootherConfig

    noise = scenario.noise
    return SmootherConfig(
        speed_noise_frac=noise.speed_prop,
        speed_noise_mps=noise.speed_mps,
        turn_noise_frac=noise.turn_prop,
        turn_noise_radps=noise.turn_radps,
    )


def smooth_log(log: EpisodeLog, config: Any) -> tuple[dict[str, Any], Any]:
    """Run the smoother on an episode log and score it like the filters.

    Returns ``(record, SmootherResult)``. The record has the episode's
    ``EPISODE_FIELDS``, ``method = "smoother"``, ``steps``, ``converged``, ``message``,
    ``excluded_landmarks``, ``iterations``, ``final_error``, ``solve_ms_per_step``,
    ``dead_reckoning_position_rmse_m`` and, only when converged, the
    accuracy fields of ``scenarios.scoring`` that apply (no association: it is given the
    true one).
    """
    from filter.smoother import BearingObservations, smooth
    from scenarios.runner import to_world_covs, to_world_points, to_world_poses
    from scenarios.scoring import map_scores, nees, nees_in_bounds

    for key in ("odometry", "det_bearing_rad", "det_sigma_rad"):
        if key not in log:
            raise ValueError(f"episode log lacks {key!r}: it was not written by bearing-slam compare")
    label = log["det_true_id"]
    keep = label >= 0
    obs = BearingObservations(
        pose_index=log["det_step"][keep],
        landmark_id=label[keep],
        bearing_rad=log["det_bearing_rad"][keep],
        sigma_rad=log["det_sigma_rad"][keep],
    )
    result = smooth(log["odometry"], float(log["dt_s"]), obs, config)
    steps = int(log["odometry"].shape[0])
    start = log["start_pose"]
    dr = to_world_poses(result.dead_reckoning, start)
    dr_err = np.linalg.norm(dr[1:, :2] - log["true_pose"][1:, :2], axis=1)
    record: dict[str, Any] = {
        "scenario": log.meta.get("scenario"),
        "method": SMOOTHER,
        "seed": log.meta.get("seed"),
        "root_seed": log.meta.get("root_seed"),
        "source": log.meta.get("source"),
        "max_steps": log.meta.get("max_steps"),
        "steps": steps,
        "converged": bool(result.converged),
        "message": result.message,
        "bearings_used": int(result.n_bearings),
        "landmarks_solved": int(result.landmark_ids.size),
        "excluded_landmarks": int(result.excluded_ids.size),
        "iterations": int(result.iterations),
        "final_error": _finite(result.final_error),
        "solve_ms_per_step": 1e3 * result.solve_time_s / max(steps, 1),
        "dead_reckoning_position_rmse_m": _finite(np.sqrt(np.mean(dr_err**2))),
    }
    fields = dict.fromkeys(SUMMARY_FIELDS + ("final_position_error_m", "heading_rmse_rad"))
    if result.converged:
        est = to_world_poses(result.trajectory, start)
        covs = (
            to_world_covs(result.pose_covs, start)
            if result.pose_covs is not None
            else np.full((est.shape[0], 3, 3), np.nan)
        )
        scored = EpisodeLog(
            arrays={
                "true_pose": log["true_pose"],
                "est_pose": est,
                "est_pose_cov": covs,
                "map_means": to_world_points(result.landmark_positions, start),
                "true_landmark_ids": log["true_landmark_ids"],
                "true_landmark_positions": log["true_landmark_positions"],
                "seen_true_ids": log["seen_true_ids"],
            }
        )
        err = np.linalg.norm(est[1:, :2] - log["true_pose"][1:, :2], axis=1)
        head = wrap_angle(est[1:, 2] - log["true_pose"][1:, 2])
        fields.update(
            position_rmse_m=_finite(np.sqrt(np.mean(err**2))),
            final_position_error_m=_finite(err[-1]),
            heading_rmse_rad=_finite(np.sqrt(np.mean(head**2))),
            **{k: v for k, v in map_scores(scored).items() if k in ("landmark_rmse_m", "map_precision", "map_recall")},
        )
        if result.pose_covs is not None:
            e = nees(scored)[1:]
            fields.update(
                nees_mean=_finite(np.mean(e)),
                nees_in_bounds=nees_in_bounds(e),
            )
    record.update(fields)
    return record, result


def _finite(x: Any) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


#: What makes an episode (the env's world, noise and route, the measurements): the
#: record fields a smoother row shares with the filter records of its episode.
EPISODE_FIELDS = ("scenario", "seed", "root_seed", "source", "max_steps")


def _episode(row: dict[str, Any]) -> tuple[Any, ...]:
    return tuple(row.get(name) for name in EPISODE_FIELDS)


def _smoother_records(records: Sequence[dict[str, Any]], out_dir: Path) -> list[dict[str, Any]]:
    """Smoother records for every episode (``EPISODE_FIELDS``) with an ok filter log;
    resumable (rows of ``smoother.jsonl`` from other episodes, or from before rows
    carried every episode field, are not reused)."""
    from scenarios.result_store import append_jsonl, load_jsonl
    from scenarios.schema import scenario_for

    path = out_dir / SMOOTHER_JSONL
    done = {_episode(row): row for row in load_jsonl(path)}
    logs: dict[tuple[Any, ...], str] = {}
    for r in records:  # any filter's log holds the same episode; take the first ok one
        if r.get("status") == "ok" and r.get("log"):
            logs.setdefault(_episode(r), str(r["log"]))
    out = []
    configs: dict[str, Any] = {}
    for key in sorted(logs, key=repr):
        if key not in done:
            scenario = key[0]
            if scenario not in configs:
                configs[scenario] = smoother_config_for(scenario_for(scenario))
            try:
                record, _ = smooth_log(EpisodeLog.load(out_dir / logs[key]), configs[scenario])
            except (ValueError, RuntimeError) as exc:  # a bad log or a GTSAM failure: no floor
                record = {**dict(zip(EPISODE_FIELDS, key)), "method": SMOOTHER, "converged": False,
                          "message": f"{type(exc).__name__}: {exc}", "excluded_landmarks": None}
            append_jsonl(path, record)
            done[key] = record
        out.append(done[key])
    return out


# ------------------------------------------------------------------ aggregation


def _mean(values: Sequence[Any]) -> float | None:
    arr = np.array([np.nan if v is None else float(v) for v in values], dtype=np.float64)
    arr = arr[np.isfinite(arr)]
    return float(arr.mean()) if arr.size else None


def accuracy_rows(records: Sequence[dict[str, Any]], smoother: Sequence[dict[str, Any]],
                  methods: Sequence[str] = METHODS) -> list[dict[str, Any]]:
    """Per scenario x method (filter names ``methods``, in order, then the smoother) means
    and ratios to the smoother (see the module docstring)."""
    # Paired by episode (EPISODE_FIELDS): the same scenario and seed under another root
    # seed or step cap is another episode.
    floor = {_episode(s): s for s in smoother if s.get("converged")}
    rows = []
    scenarios = sorted({str(r["scenario"]) for r in records} | {str(s["scenario"]) for s in smoother})
    for scenario in scenarios:
        groups: dict[str, list[dict[str, Any]]] = {m: [] for m in methods}
        for r in records:
            if str(r["scenario"]) == scenario and r.get("filter") in groups:
                groups[str(r["filter"])].append(r)
        sm = [s for s in smoother if str(s["scenario"]) == scenario]
        for method, eps in [*groups.items(), (SMOOTHER, sm)]:
            if not eps:
                continue
            ok = [e for e in eps if (e.get("converged") if method == SMOOTHER else e.get("status") == "ok")]
            row: dict[str, Any] = {"scenario": scenario, "method": method, "episodes": len(eps), "ok": len(ok)}
            for fld in SUMMARY_FIELDS:
                row[fld] = _mean([e.get(fld) for e in ok])
            for fld, _, _ in ACCURACY_COLUMNS:
                paired = [(e.get(fld), floor[_episode(e)].get(fld)) for e in ok if _episode(e) in floor]
                paired = [(a, b) for a, b in paired if a is not None and b is not None]
                num, den = _mean([a for a, _ in paired]), _mean([b for _, b in paired])
                row[f"{fld}_ratio_to_smoother"] = num / den if num is not None and den else None
            rows.append(row)
        if sm:
            rows.append(_dead_reckoning_row(scenario, sm, floor))
    return rows


def _dead_reckoning_row(scenario: str, smoother: Sequence[dict[str, Any]],
                        floor: Mapping[tuple[Any, ...], dict[str, Any]]) -> dict[str, Any]:
    """Odometry alone (eq. 2 composed), for context: position RMSE only."""
    values = [s.get("dead_reckoning_position_rmse_m") for s in smoother]
    row: dict[str, Any] = {"scenario": scenario, "method": DEAD_RECKONING, "episodes": len(smoother),
                           "ok": sum(v is not None for v in values)}
    row.update(dict.fromkeys(SUMMARY_FIELDS))
    row.update({f"{f}_ratio_to_smoother": None for f, _, _ in ACCURACY_COLUMNS})
    row["position_rmse_m"] = _mean(values)
    paired = [(s.get("dead_reckoning_position_rmse_m"), floor[_episode(s)]["position_rmse_m"])
              for s in smoother if _episode(s) in floor]
    paired = [(a, b) for a, b in paired if a is not None and b is not None]
    num, den = _mean([a for a, _ in paired]), _mean([b for _, b in paired])
    row["position_rmse_m_ratio_to_smoother"] = num / den if num is not None and den else None
    return row


def cost_rows(cost_records: Sequence[dict[str, Any]], smoother: Sequence[dict[str, Any]],
              accuracy_records: Sequence[dict[str, Any]], particles: int,
              methods: Sequence[str] = METHODS) -> list[dict[str, Any]]:
    """Filter ms per step per method (``methods``) x N (ratio to standard at that N), then
    the smoother."""
    ms: dict[tuple[str, int], float | None] = {}
    for r in cost_records:
        if r.get("status") == "ok":
            ms[(str(r["filter"]), int(r["particles"]))] = r.get("filter_ms_per_step")
    rows = []
    for n in sorted({n for _, n in ms}):
        ref = ms.get(("standard", n))
        for method in methods:
            value = ms.get((method, n))
            rows.append({"method": method, "N": n, "ms_per_step": value,
                         "ratio_to_standard": value / ref if value is not None and ref else None})
    solve = _mean([s.get("solve_ms_per_step") for s in smoother])
    std = _mean([r.get("filter_ms_per_step") for r in accuracy_records
                 if r.get("filter") == "standard" and r.get("status") == "ok"])
    if solve is not None:
        rows.append({"method": SMOOTHER, "N": None, "ms_per_step": solve,
                     "ratio_to_standard": solve / std if std else None,
                     "note": f"batch solve time / steps; ratio to the standard PF at N = {particles} "
                             "in the accuracy episodes"})
    return rows


# ------------------------------------------------------------------ tables


def _fmt(value: Any, dec: int) -> str:
    """``dec`` decimals, or from 1e5 up 3 significant digits (a collapsed PF's NEES), as the report's."""
    from scenarios.intervals import format_number

    return "n/a" if value is None else format_number(value, dec)


def _table(header: Sequence[str], body: Sequence[Sequence[str]]) -> str:
    """A Markdown table (readable as plain text too)."""
    widths = [max(len(str(x)) for x in col) for col in zip(header, *body)]
    line = lambda cells: "| " + " | ".join(str(c).ljust(w) for c, w in zip(cells, widths)) + " |"  # noqa: E731
    return "\n".join([line(header), "|" + "|".join("-" * (w + 2) for w in widths) + "|", *map(line, body)])


def accuracy_table(rows: Sequence[dict[str, Any]]) -> str:
    """Markdown table of the accuracy rows: each ``ACCURACY_COLUMNS`` score with its ratio
    to the smoother's in brackets."""
    header = ["scenario", "method", "ok/n", *(f"{h} (x smoother)" for _, h, _ in ACCURACY_COLUMNS)]
    body = []
    for r in rows:
        cells = [r["scenario"], r["method"], f"{r['ok']}/{r['episodes']}"]
        for fld, _, dec in ACCURACY_COLUMNS:
            ratio = r.get(f"{fld}_ratio_to_smoother")
            cells.append(f"{_fmt(r.get(fld), dec)} ({_fmt(ratio, 2)})")
        body.append(cells)
    return _table(header, body)


def cost_table(rows: Sequence[dict[str, Any]]) -> str:
    """Markdown table of the cost rows (method, N, ms/step, ratio to the standard PF),
    followed by the rows' notes."""
    header = ["method", "N", "ms/step", "x standard"]
    body = [[r["method"], "-" if r["N"] is None else str(r["N"]), _fmt(r["ms_per_step"], 2),
             _fmt(r["ratio_to_standard"], 2)] for r in rows]
    # The smoother's row is not at a cost N: its note says what its ratio is against.
    notes = [f"{r['method']}: {r['note']}." for r in rows if r.get("note")]
    return _table(header, body) + "".join(f"\n\n{n}" for n in notes)


# ------------------------------------------------------------------ command line


def _particle_counts(text: str) -> list[int]:
    """argparse type of ``--cost-particles``: particle counts in ``[1, cli.MAX_PARTICLES]``."""
    from scenarios.cli import MAX_PARTICLES, _refuse_repeats

    try:
        values = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values or min(values) < 1 or max(values) > MAX_PARTICLES:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers in [1, {MAX_PARTICLES}], got {text!r}")
    _refuse_repeats(values, text)  # as --scenarios and --filters
    return values


def build_parser() -> argparse.ArgumentParser:
    """The ``bearing-slam compare`` parser."""
    from scenarios.cli import _Parser, _csv_list, positive_int, add_batch_arguments
    from scenarios.schema import BUILTIN_NAMES

    p = _Parser(prog="bearing-slam compare",
                description="Standard PF, modified PF, FastSLAM 2.0 and the GTSAM smoother on identical episodes.")
    p.add_argument("--scenarios", type=_csv_list, default=list(BUILTIN_NAMES),
                   help="comma-separated scenario names (built-in or variants) or .toml files (default: all built-in)")
    add_batch_arguments(p, defaults={"seeds": 10, "particles": 200})
    p.add_argument("--cost-particles", type=_particle_counts, default=[100, 500, 1000],
                   help="particle counts of the cost table (default 100,500,1000)")
    p.add_argument("--cost-scenario", default="Office", help="scenario of the cost episodes (default Office)")
    p.add_argument("--cost-steps", type=positive_int, default=300, help="steps of each cost episode (default 300)")
    p.add_argument("--filters", type=_csv_list, default=[],
                   help="more filters beside standard, modified and fastslam2 (which are run once whether "
                        "named or not), on the same episodes and in the cost table: names of `bearing-slam "
                        "list` or module:function factories of your own")
    return p


def compare_arguments(argv: Sequence[str]) -> argparse.Namespace:
    """Parse ``bearing-slam compare``'s arguments and check them (scenarios, particle
    counts, executor, the gtsam extra) before any episode runs; ``UsageError`` names the
    bad one. The result keeps ``argv`` (for the command line ``compare.md`` records)."""
    from scenarios.cli import (
        UsageError, _check_executor, check_factories, validate_filter_names, validate_particle_counts, validate_scenarios,
        validate_source, validate_template_widths,
    )

    args = build_parser().parse_args(list(argv))
    args.methods = (*METHODS, *dict.fromkeys(f for f in args.filters if f not in METHODS))
    validate_scenarios([*args.scenarios, args.cost_scenario])
    validate_source(args.measurements, [*args.scenarios, args.cost_scenario])
    validate_filter_names(args.methods)  # before the particle counts, which an unknown name has nothing to do with
    validate_particle_counts(args.methods, "--particles", [args.particles])
    validate_particle_counts(args.methods, "--cost-particles", args.cost_particles)
    validate_template_widths(args.methods, args.particles, (), args.measurements)
    for n in sorted({args.particles, *args.cost_particles}):
        check_factories(args.methods, args.cost_scenario, n, ())
    _check_executor(args)
    try:
        import gtsam  # noqa: F401
    except ImportError:
        raise UsageError("compare needs the optional gtsam extra: pip install 'bearing-slam[gtsam]'") from None
    args.argv = list(argv)
    return args


def main_compare(argv: Sequence[str]) -> int:
    """Run the comparison (see the module docstring); returns the exit status."""
    return run_compare(compare_arguments(argv))


def run_compare(args: argparse.Namespace) -> int:
    """Run the comparison ``compare_arguments`` parsed; returns the exit status."""
    from scenarios.batch import BatchSpec, run_batch

    out: Path = args.out
    run = dict(jobs=args.jobs, executor=args.executor, scheduler=args.scheduler,
               progress=not args.no_progress, retry_failed=args.retry_failed, job=compare_job,
               command=getattr(args, "command_line", None))
    batch = BatchSpec(scenarios=tuple(args.scenarios), filters=args.methods, seeds=args.seeds,
                      particles=args.particles, source=args.measurements, root_seed=args.root_seed,
                      max_steps=args.max_steps)
    records = run_batch(batch, out, **run)
    smoother = _smoother_records(records, out)
    cost_specs = [
        spec
        for n in args.cost_particles
        for spec in BatchSpec(scenarios=(args.cost_scenario,), filters=args.methods, seeds=1, particles=n,
                              source=args.measurements, root_seed=args.root_seed,
                              max_steps=args.cost_steps).episodes()
    ]
    cost_records = run_batch(cost_specs, out / COST_DIR, **dict(run, jobs=1, executor="local"))

    acc = accuracy_rows(records, smoother, args.methods)
    cost = cost_rows(cost_records, smoother, records, args.particles, args.methods)
    settings = {
        "scenarios": list(args.scenarios), "seeds": args.seeds, "particles": args.particles,
        "measurements": args.measurements, "root_seed": args.root_seed, "max_steps": args.max_steps,
        "cost_particles": list(args.cost_particles), "cost_scenario": args.cost_scenario,
        "cost_steps": args.cost_steps, "filters": list(args.methods),
    }  # fmt: skip
    command = " ".join(["bearing-slam compare", *map(str, args.argv)])
    failed = [r for r in [*records, *cost_records] if r.get("status") != "ok"]
    not_converged = [s for s in smoother if not s.get("converged")]
    text = "\n".join([
        "# Standard PF, modified PF, FastSLAM 2.0" + "".join(f", {m}" for m in args.methods[len(METHODS):])
        + " and the GTSAM smoother",
        "",
        f"Command: `{command}`",
        "",
        f"Settings: {json.dumps(settings)}",
        "",
        "## Accuracy (mean over seeds; in brackets the ratio to the smoother on the same seeds)",
        "",
        accuracy_table(acc),
        "",
        f"Failed episodes: {len(failed)}. Smoother not converged (no numbers): {len(not_converged)} of "
        f"{len(smoother)}" + (":" if not_converged else ".")
        + "".join(f"\n- {s['scenario']} seed {s['seed']}: {s['message']}" for s in not_converged),
        "",
        f"Smoother landmarks left out (too few bearings or parallax), mean per episode: "
        f"{_fmt(_mean([s['excluded_landmarks'] for s in smoother]), 1)}.",
        "",
        f"## Cost (filter ms per step, {args.cost_scenario}, {args.cost_steps} steps; ratio to the standard PF)",
        "",
        cost_table(cost),
        "",
    ])  # fmt: skip
    atomic_write_bytes(out / "compare.md", text.encode("utf-8"))
    payload = {"settings": settings, "accuracy": acc, "cost": cost, "smoother": smoother}
    atomic_write_bytes(out / "compare.json", json.dumps(payload, indent=2, allow_nan=False).encode("utf-8"))
    print(text)
    return 0
