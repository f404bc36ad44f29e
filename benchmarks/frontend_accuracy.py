"""Vision front-end against the environment's ground truth, on every built-in scenario.

Three measurements, all in one run:

1. **Detection accuracy** (blur and sensor noise off). Each scenario's route is driven
   with ``scenarios.route.RouteController``; in every frame the detections are matched
   one-to-one to the truly visible landmarks of ``info`` by nearest column, greedily by
   distance, within ``--gate-px``.

   * *recall*: matched / eligible landmarks. Eligible: ``visible_contrast`` at least the
     front-end's ``min_contrast_gray``, true column at least ``BORDER_MARGIN_PX`` inside
     the image (a step needs pixels on both sides), and no other visible landmark within
     ``--min-separation-px`` (two edges closer than that merge into one gradient peak at
     this resolution; they are counted in ``recall_all``, which drops this condition).
   * *precision*: detections matched to any visible landmark (any contrast) / detections.
     Unmatched detections are split by cause: ``range_clip`` when one side of the edge
     looks at a wall and the other at nothing within ``camera.max_range_m`` (the
     renderer's far plane cuts the wall there, an edge with no landmark behind it),
     ``other`` otherwise. ``precision_without_range_clip`` leaves the first kind out.
   * *bearing error*: column (px) and wrapped bearing (deg) of matched eligible pairs, RMS;
     its RMS over the column sigma the front-end reports (``column_sigma_px``); and its
     autocorrelation in time: the Pearson correlation of a landmark's column error with
     its own error ``lag`` frames later, over the pairs of frames that both matched it
     (a filter treats each frame's bearing as an independent measurement). The last two
     also for every matched detection (``*_all``: crowded and faint landmarks too, as the
     filter gets them).
   * *template Q*: ``uiqi_pairs`` of each matched detection's template against the same
     landmark's template at its previous match and at its first match, and against
     another landmark's (what the filter's appearance gate must tell apart).

   The same figures with blur and noise on are printed after, for information
   (``*_with_effects`` in the JSON).

2. **Frame quality against turn rate** (blur and noise on). From each scenario's start,
   the robot turns on the spot at fixed commanded rates; the mean ``frame_quality`` over
   the frames after the first is tabulated per rate and checked for monotonic decrease,
   next to the recall and column RMS of those frames (defined as in 1).

3. **Cost**: front-end time per frame over the env's render time per frame in the same
   run (``strip_without_effects()``, a pure render of the same pose), and over the whole
   ``env.step``.

Run: ``.venv/bin/python benchmarks/frontend_accuracy.py [--json PATH]``.
"""

from __future__ import annotations

import argparse
import sys
import time

import gymnasium as gym
import numpy as np

import envs  # noqa: F401  (registers BearingSlam/<Name>-v0)
from envs.camera import wrap_angle
from envs.visibility import cast_rays
from filter.config import replace_with_overrides
from filter.vision import FrontEnd, FrontEndConfig, uiqi_pairs
from scenarios.cli import json_output, non_negative_float, non_negative_int, positive_float, positive_int, write_json
from scenarios.route import RouteController
from scenarios.schema import BUILTIN_NAMES, SCENARIO_NAMES

#: A true column closer than this to either image border is not expected to be found.
BORDER_MARGIN_PX = 1.5
#: Columns either side of an unmatched detection probed for what the camera sees, px.
PROBE_PX = 2.0
TURN_RATES_RADPS = (0.0, 0.05, 0.1, 0.2, 0.4, 0.8, 1.5)
#: Frame lags of the column-error autocorrelation.
ERROR_LAGS = (1, 2, 5, 10, 20, 40)


def match_columns(detected: np.ndarray, true: np.ndarray, gate_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Greedy one-to-one matching by distance within the gate: ``(det_idx, true_idx)``."""
    if detected.size == 0 or true.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    dist = np.abs(detected[:, None] - true[None, :])
    di, ti = np.nonzero(dist <= gate_px)
    order = np.argsort(dist[di, ti], kind="stable")
    used_d, used_t, out_d, out_t = set(), set(), [], []
    for k in order:
        if di[k] not in used_d and ti[k] not in used_t:
            used_d.add(di[k])
            used_t.add(ti[k])
            out_d.append(di[k])
            out_t.append(ti[k])
    return np.asarray(out_d, np.int64), np.asarray(out_t, np.int64)


def lagged_errors(frames: np.ndarray, ids: np.ndarray, errors: np.ndarray, lag: int) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of one landmark's errors ``lag`` frames apart.

    Args:
        frames, ids, errors: ``(P,)`` frame index, landmark id and error of each matched
            detection (at most one per landmark and frame).
        lag: frames apart, >= 1.

    Returns:
        ``(earlier, later)``, each ``(Q,)``: the errors of every landmark matched in both
        frame ``f`` and frame ``f + lag``.
    """
    span = int(frames.max()) + lag + 1 if frames.size else 1
    key = ids.astype(np.int64) * span + frames.astype(np.int64)
    order = np.argsort(key)
    key, errors = key[order], errors[order]
    at = np.searchsorted(key, key + lag)
    found = at < key.size
    found[found] = key[at[found]] == key[found] + lag
    return errors[found], errors[at[found]]


def nearest_other_px(columns: np.ndarray) -> np.ndarray:
    """For each column, the distance to the nearest other column (inf when alone)."""
    if columns.size < 2:
        return np.full(columns.shape, np.inf)
    d = np.abs(columns[:, None] - columns[None, :])
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1)


def is_range_clip(env: gym.Env, pose: np.ndarray, column_px: float) -> bool:
    """True when exactly one side of the column sees a wall within the camera's range."""
    u = env.unwrapped
    cam = u.camera
    sides = cam.column_to_bearing(np.array([column_px - PROBE_PX, column_px + PROBE_PX]))
    wall, _ = cast_rays(pose[:2], pose[2] + sides, cam.max_range_m / np.cos(sides), u.walls)
    return bool((wall[0] >= 0) != (wall[1] >= 0))


def make_env(name: str, **kwargs: object) -> gym.Env:
    """The env of a built-in scenario or of a shipped variant (``Custom-v0``), by name."""
    if name in BUILTIN_NAMES:
        return gym.make(f"BearingSlam/{name}-v0", **kwargs)
    return gym.make("BearingSlam/Custom-v0", scenario=name, **kwargs)


def config_with_overrides(pairs: list[str], parser: argparse.ArgumentParser) -> FrontEndConfig:
    """``FrontEndConfig()`` with ``FIELD=VALUE`` overrides, each value read as the field's type."""
    changes = {}
    for pair in pairs:
        field, sep, value = pair.partition("=")
        if not sep:
            parser.error(f"--set {pair!r}: expected FIELD=VALUE with FIELD a FrontEndConfig field")
        changes[field] = value
    try:
        return replace_with_overrides(FrontEndConfig(), changes)
    except ValueError as exc:
        parser.error(f"--set: {exc}")


def match_frame(d, info: dict, width_px: int, config: FrontEndConfig, args: argparse.Namespace) -> dict:
    """Match one frame's detections ``d`` to ``info``'s truth; counts, matched indices, errors."""
    cols = np.asarray(info["visible_columns_px"], np.float64)
    bearings = np.asarray(info["visible_bearings_rad"], np.float64)
    contrast = np.asarray(info["visible_contrast"], np.float64)
    base = (contrast >= config.min_contrast_gray) & (cols >= BORDER_MARGIN_PX) & (cols <= width_px - BORDER_MARGIN_PX)
    eligible = base & (nearest_other_px(cols) >= args.min_separation_px)
    det_i, true_i = match_columns(d.column_px, cols, args.gate_px)
    matched = np.zeros(cols.shape, bool)
    matched[true_i] = True
    good = eligible[true_i]
    return {
        "eligible": int(eligible.sum()),
        "matched": int((matched & eligible).sum()),
        "eligible_all": int(base.sum()),
        "matched_all": int((matched & base).sum()),
        "true_det": int(det_i.size),
        "det_i": det_i,
        "true_i": true_i,
        "good": good,
        "col_err": d.column_px[det_i[good]] - cols[true_i[good]],
        "col_err_all": d.column_px[det_i] - cols[true_i],
        "ids_all": np.asarray(info["visible_ids"], np.int64)[true_i],
        "bearing_err": wrap_angle(d.bearing_rad[det_i[good]] - bearings[true_i[good]]),
    }


def accuracy_run(name: str, config: FrontEndConfig, args: argparse.Namespace, effects: bool = False) -> dict:
    """Drive the route once; detection counts, errors and timings. ``effects``: blur and noise on."""
    env = make_env(name, motion_blur=effects, sensor_noise=effects)
    u = env.unwrapped
    fe = FrontEnd(u.camera, config)
    controller = RouteController(u.scenario)
    obs, info = env.reset(seed=args.seed)
    r = dict(eligible=0, matched=0, eligible_all=0, matched_all=0, detections=0, true_det=0,
             range_clip=0, other_fp=0, frames=0, fe_s=0.0, render_s=0.0, step_s=0.0)
    bearing_err = []
    # Every matched detection (crowded and faint landmarks too); ``good_all`` marks the
    # eligible ones.
    err_all, ids_all, frames_all, good_all = [], [], [], []
    # Template quality Q of a matched detection against the same landmark's template from
    # its previous match and from its first match, and against another landmark's.
    last_tpl: dict[int, np.ndarray] = {}
    first_tpl: dict[int, np.ndarray] = {}
    q_prev, q_first, q_other = [], [], []
    while True:
        t0 = time.perf_counter()
        d = fe.process(obs["strip"])
        r["fe_s"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        u.strip_without_effects()
        r["render_s"] += time.perf_counter() - t0
        r["frames"] += 1

        m = match_frame(d, info, u.camera.width_px, config, args)
        for key in ("eligible", "matched", "eligible_all", "matched_all", "true_det"):
            r[key] += m[key]
        r["detections"] += len(d)
        det_i, true_i, good = m["det_i"], m["true_i"], m["good"]
        bearing_err.append(m["bearing_err"])
        err_all.append(m["col_err_all"])
        ids_all.append(m["ids_all"])
        frames_all.append(np.full(m["ids_all"].size, r["frames"]))
        good_all.append(m["good"])
        ids = np.asarray(info["visible_ids"], np.int64)
        template_q(d.templates[det_i[good]], ids[true_i[good]], last_tpl, first_tpl, q_prev, q_first, q_other)
        unmatched = np.setdiff1d(np.arange(len(d)), det_i)
        for j in unmatched:
            if is_range_clip(env, info["pose"], float(d.column_px[j])):
                r["range_clip"] += 1
            else:
                r["other_fp"] += 1

        if controller.done or (args.max_steps and r["frames"] > args.max_steps):
            break
        action = controller.action(info["pose"])
        t0 = time.perf_counter()
        obs, _, terminated, truncated, info = env.step(action)
        r["step_s"] += time.perf_counter() - t0
        if terminated or truncated:
            break
    env.close()
    r["bearing_err"] = np.concatenate(bearing_err)
    r["good_all"] = np.concatenate(good_all)
    r["err_all"], r["ids_all"], r["frames_all"] = (np.concatenate(x) for x in (err_all, ids_all, frames_all))
    r["col_err"] = r["err_all"][r["good_all"]]
    r["q_prev"], r["q_first"], r["q_other"] = (np.asarray(q, np.float64) for q in (q_prev, q_first, q_other))
    return r


def template_q(templates: np.ndarray, ids: np.ndarray, last: dict, first: dict,
               q_prev: list, q_first: list, q_other: list) -> None:
    """Append this frame's template qualities (see ``accuracy_run``), then store the templates."""
    known = [k for k, i in enumerate(ids) if int(i) in last]
    if known:
        kk = np.asarray(known)
        q_prev.extend(uiqi_pairs(np.stack([last[int(ids[k])] for k in known]), templates[kk]))
        q_first.extend(uiqi_pairs(np.stack([first[int(ids[k])] for k in known]), templates[kk]))
        others = sorted(last)
        # Deterministic impostor: the stored landmark id after this one (cyclically).
        imp = [others[(others.index(int(ids[k])) + 1) % len(others)] for k in known]
        keep = [j for j, (k, o) in enumerate(zip(known, imp)) if o != int(ids[k])]
        if keep:
            q_other.extend(uiqi_pairs(np.stack([last[imp[j]] for j in keep]), templates[kk[keep]]))
    for k, i in enumerate(ids):
        last[int(i)] = templates[k]
        first.setdefault(int(i), templates[k])


def quality_run(name: str, config: FrontEndConfig, args: argparse.Namespace) -> list[dict]:
    """Per turn rate, ``--turn-steps`` frames turning on the spot: frame Q, matches, errors."""
    env = make_env(name)
    fe = FrontEnd(env.unwrapped.camera, config)
    width = env.unwrapped.camera.width_px
    out = []
    for omega in TURN_RATES_RADPS:
        obs, _ = env.reset(seed=args.seed)
        fe.reset()
        fe.process(obs["strip"])
        rate = {"q": [], "eligible": 0, "matched": 0, "col_err": []}
        for _ in range(args.turn_steps):
            obs, _, _, _, info = env.step(np.array([0.0, omega], np.float32))
            d = fe.process(obs["strip"])
            m = match_frame(d, info, width, config, args)
            rate["q"].append(d.frame_quality)
            rate["eligible"] += m["eligible"]
            rate["matched"] += m["matched"]
            rate["col_err"].append(m["col_err"])
        out.append(rate)
    env.close()
    return out


def quantiles(x: np.ndarray) -> dict:
    """Mean and 5/50/95 % quantiles of ``x`` (NaN when empty)."""
    if x.size == 0:
        return {"mean": float("nan"), "p05": float("nan"), "p50": float("nan"), "p95": float("nan")}
    p05, p50, p95 = np.percentile(x, [5, 50, 95])
    return {"mean": float(x.mean()), "p05": float(p05), "p50": float(p50), "p95": float(p95)}


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def error_statistics(runs: dict, eligible_only: bool, sigma_px: float) -> tuple[float, dict[str, float]]:
    """RMS of the matched detections' column error over ``sigma_px``, and its
    autocorrelation at each of ``ERROR_LAGS`` (pairs found per scenario, since landmark ids
    repeat across worlds, then pooled)."""
    picked = [{k: r[k][r["good_all"]] if eligible_only else r[k] for k in ("err_all", "ids_all", "frames_all")}
              for r in runs.values()]
    ratio = rms(np.concatenate([p["err_all"] for p in picked])) / sigma_px
    autocorr = {}
    for lag in ERROR_LAGS:
        pairs = [lagged_errors(p["frames_all"], p["ids_all"], p["err_all"], lag) for p in picked]
        earlier, later = (np.concatenate(side) for side in zip(*pairs))
        autocorr[str(lag)] = float(np.corrcoef(earlier, later)[0, 1]) if earlier.size >= 3 else float("nan")
    return ratio, autocorr


def accuracy_table(names: list[str], config: FrontEndConfig, args: argparse.Namespace, effects: bool) -> dict:
    """Run every scenario's route, print one row each and a total; return the summary figures."""
    runs = {}
    print(f"{'scenario':14s} {'frames':>6s} {'recall':>7s} {'rec_all':>7s} {'prec':>7s} {'prec_nc':>7s} "
          f"{'clipFP':>6s} {'othFP':>6s} {'rms_px':>7s} {'rms_deg':>8s}")
    for name in names:
        r = accuracy_run(name, config, args, effects)
        runs[name] = r
        fp_other = r["other_fp"]
        print(f"{name:14s} {r['frames']:6d} {r['matched'] / max(r['eligible'], 1):7.4f} "
              f"{r['matched_all'] / max(r['eligible_all'], 1):7.4f} {r['true_det'] / max(r['detections'], 1):7.4f} "
              f"{r['true_det'] / max(r['true_det'] + fp_other, 1):7.4f} {r['range_clip']:6d} {fp_other:6d} "
              f"{rms(r['col_err']):7.3f} {np.rad2deg(rms(r['bearing_err'])):8.4f}")
    tot = {k: sum(r[k] for r in runs.values()) for k in
           ("eligible", "matched", "eligible_all", "matched_all", "detections", "true_det", "range_clip",
            "other_fp", "frames", "fe_s", "render_s", "step_s")}
    col_err = np.concatenate([r["col_err"] for r in runs.values()])
    bearing_err = np.concatenate([r["bearing_err"] for r in runs.values()])
    summary = {
        "recall": tot["matched"] / max(tot["eligible"], 1),
        "precision": tot["true_det"] / max(tot["detections"], 1),
        "bearing_rms_px": rms(col_err),
        "bearing_rms_deg": float(np.rad2deg(rms(bearing_err))),
        "recall_all": tot["matched_all"] / max(tot["eligible_all"], 1),
        "precision_without_range_clip": tot["true_det"] / max(tot["true_det"] + tot["other_fp"], 1),
        "false_positives_range_clip": tot["range_clip"],
        "false_positives_other": tot["other_fp"],
        "eligible_landmarks": tot["eligible"],
        "eligible_landmarks_all": tot["eligible_all"],
        "frames": tot["frames"],
        "template_q_prev_match": quantiles(np.concatenate([r["q_prev"] for r in runs.values()])),
        "template_q_first_match": quantiles(np.concatenate([r["q_first"] for r in runs.values()])),
        "template_q_other_landmark": quantiles(np.concatenate([r["q_other"] for r in runs.values()])),
        "bearing_bias_px": float(col_err.mean()) if col_err.size else float("nan"),
        "bearing_max_abs_px": float(np.abs(col_err).max()) if col_err.size else float("nan"),
    }
    for suffix, eligible_only in (("", True), ("_all", False)):
        summary[f"bearing_rms_over_sigma{suffix}"], summary[f"bearing_error_autocorrelation{suffix}"] = (
            error_statistics(runs, eligible_only, config.column_sigma_px)
        )
    print(f"{'all':14s} {tot['frames']:6d} {summary['recall']:7.4f} {summary['recall_all']:7.4f} "
          f"{summary['precision']:7.4f} {summary['precision_without_range_clip']:7.4f} {tot['range_clip']:6d} "
          f"{tot['other_fp']:6d} {summary['bearing_rms_px']:7.3f} {summary['bearing_rms_deg']:8.4f}")

    for suffix, label in (("", "eligible"), ("_all", "every matched, crowded and faint too")):
        autocorr = summary[f"bearing_error_autocorrelation{suffix}"]
        print(f"  column error / reported sigma ({config.column_sigma_px} px), {label}: "
              f"RMS {summary[f'bearing_rms_over_sigma{suffix}']:.3f}; autocorrelation at lags "
              + ", ".join(f"{lag}: {c:.3f}" for lag, c in autocorr.items()) + " frames")
    for key, label in (("template_q_prev_match", "same landmark, previous match"),
                       ("template_q_first_match", "same landmark, first match"),
                       ("template_q_other_landmark", "another landmark")):
        qd = summary[key]
        print(f"  template Q vs {label:30s}: mean {qd['mean']:.3f}  p05 {qd['p05']:.3f}  "
              f"p50 {qd['p50']:.3f}  p95 {qd['p95']:.3f}")
    summary["frontend_ms"] = 1e3 * tot["fe_s"] / tot["frames"]
    summary["render_ms"] = 1e3 * tot["render_s"] / tot["frames"]
    summary["step_ms"] = 1e3 * tot["step_s"] / max(tot["frames"] - len(names), 1)
    return summary


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenarios", default=",".join(BUILTIN_NAMES), help="comma-separated scenario names: built-ins (the default, all of them) and "
                   "their shipped variants, e.g. Office-images-x8")
    p.add_argument("--gate-px", type=positive_float, default=2.0, help="matching gate, pixels")
    p.add_argument("--min-separation-px", type=non_negative_float, default=3.0,
                   help="eligible landmarks have no other visible landmark closer than this, px "
                        "(0: no such condition)")
    p.add_argument("--max-steps", type=non_negative_int, default=0, help="cap on route steps per scenario (0: whole route)")
    p.add_argument("--turn-steps", type=positive_int, default=30, help="frames per commanded turn rate")
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="override a FrontEndConfig field (repeatable), e.g. --set nms_radius_px=2")
    p.add_argument("--json", type=json_output, help="write the summary figures here")
    args = p.parse_args(argv)
    names = [n.strip() for n in args.scenarios.split(",") if n.strip()]
    unknown = sorted(set(names) - set(SCENARIO_NAMES))
    if unknown:
        p.error(f"unknown scenarios {unknown}; choose from {list(SCENARIO_NAMES)}")
    config = config_with_overrides(args.set, p)
    print(f"front-end config: {config}")

    print("\n1. detection accuracy (motion_blur=False, sensor_noise=False), gate "
          f"{args.gate_px} px, separation >= {args.min_separation_px} px")
    summary = accuracy_table(names, config, args, effects=False)
    print("\n1b. the same with motion blur and sensor noise on (for information)")
    with_effects = accuracy_table(names, config, args, effects=True)
    for key in ("recall", "precision", "bearing_rms_px", "bearing_rms_deg", "recall_all",
                "bearing_rms_over_sigma", "bearing_error_autocorrelation",
                "bearing_rms_over_sigma_all", "bearing_error_autocorrelation_all",
                "template_q_prev_match", "template_q_first_match", "template_q_other_landmark"):
        summary[f"{key}_with_effects"] = with_effects[key]

    print(f"\n2. frame quality Q vs commanded turn rate (blur and noise on), {args.turn_steps} frames "
          "per rate, turning on the spot from each start pose; recall and column RMS as in 1")
    per_rate = [{"q": [], "eligible": 0, "matched": 0, "col_err": []} for _ in TURN_RATES_RADPS]
    for name in names:
        for acc, rate in zip(per_rate, quality_run(name, config, args)):
            for key in acc:
                acc[key] += rate[key]
    table = [[float(w), float(np.mean(acc["q"]))] for w, acc in zip(TURN_RATES_RADPS, per_rate)]
    u = make_env(names[0]).unwrapped
    for (w, q), acc in zip(table, per_rate):
        blur = w * u.scenario.noise.exposure_s * u.camera.focal_px
        shift = w * u.dt_s * u.camera.focal_px
        err = np.concatenate(acc["col_err"])
        print(f"  |omega| {w:5.2f} rad/s  blur {blur:5.2f} px  shift/frame {shift:5.1f} px  "
              f"Q mean {q:.4f} (sd {np.std(acc['q']):.4f}, n {len(acc['q'])})  "
              f"recall {acc['matched'] / max(acc['eligible'], 1):.4f}  rms {rms(err):.3f} px")
    qs = [q for _, q in table]
    monotonic = all(a > b for a, b in zip(qs, qs[1:]))
    print(f"  falls monotonically: {'yes' if monotonic else 'NO'}")
    summary["quality_by_turn_rate"] = table
    summary["quality_monotonic"] = monotonic

    fe_ms, render_ms, step_ms = (summary.pop(k) for k in ("frontend_ms", "render_ms", "step_ms"))
    summary["frontend_to_render_time"] = fe_ms / render_ms
    summary["frontend_to_step_time"] = fe_ms / step_ms
    print(f"\n3. cost per frame: front-end {fe_ms:.3f} ms, render {render_ms:.3f} ms, env.step {step_ms:.3f} ms; "
          f"front-end / render = {summary['frontend_to_render_time']:.3f}, "
          f"front-end / step = {summary['frontend_to_step_time']:.3f}")

    ok = (summary["recall"] >= 0.95 and summary["precision"] >= 0.95 and summary["bearing_rms_px"] <= 0.5
          and monotonic)
    print(f"\ntargets (recall >= 0.95, precision >= 0.95, RMS <= 0.5 px, Q monotonic): {'met' if ok else 'NOT met'}")
    if args.json:
        write_json(args.json, summary)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
