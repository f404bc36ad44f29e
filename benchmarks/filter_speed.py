"""Time per step of the modified particle filter against a minimal reference PF step.

For each ``(N, M)`` — particles, active landmarks — both run on the same shapes:

* **modified**: ``ParticleFilter(FilterConfig.modified(n_particles=N))``, one full step
  ``predict`` + ``update`` with 5 detections: sub-sample, diversified association against
  all M landmarks (all are in view, the costliest case), UIQI appearance gate, batch
  ``w^Q`` weighting, systematic resampling of the whole joint state, BLX-α crossover over
  all M landmarks, Gambler's-Ruin bookkeeping, distinct-value tracking, every collector.
  The M landmarks are M/2 near/far pairs created in one untimed update; their initial
  capital is set huge so no landmark is deleted while timing (the map-management code
  still runs each step) and M stays fixed.
* **reference**: the least a joint-state PF step can do — propagate the poses (eq. 2
  with control noise), the bearing log-likelihood of 5 measurements, log-sum-exp,
  systematic resampling that copies ``pose (N, 3)`` and ``landmarks (N, M, 2)``.

A third column times the modified step with ``track_diversity=False`` (the exact
distinct-value bookkeeping behind the ``landmark_diversity`` diagnostic switched off).
Everything runs with BLAS capped at one thread, as a batch's episodes do.

``--phases`` adds a second table: where the modified step's time goes (mean ms per
step of each phase, timed by wrapping the filter's phase methods on one instance, in a
separate pass so the wrappers do not touch the first table); with ``--json`` it is also
written as ``"phases": [{"N", "M", "ms_per_step": {phase: ms, ..., "other", "total"}}]``.

``--scaling`` adds a third table: how the cost grows, N from 500 to 16 000 at M = 40
and M from 20 to 640 at N = 1000 (each size twice the last), for the modified step, the
same without diversity tracking (``no-div``) and the reference. For each step kind: the
log-log slope of each doubling, ``log2(t(2x) / t(x))`` — 1 for a cost linear with nothing
fixed, below 1 while fixed per-step costs still count, above 1 for a cost that grows
faster than linearly — and the cost per added particle (or landmark) between the two
largest sizes, in µs, whose ratio to the reference's is what the step's ratio tends to
as that axis grows. With ``--json`` it is also written as ``"scaling": [{"axis",
"fixed", "sizes", "kinds": {kind: {"ms_per_step", "doubling_slopes", "us_per_unit",
"marginal_ratio"}}}]``, kinds ``modified``, ``no-div``, ``reference``.

Prints a table; ``--json PATH`` also writes ``{"rows": [{"N", "M", "ms_per_step",
"reference_ms_per_step", "ratio", "ms_per_step_no_diversity", "ratio_no_diversity",
"ms_per_step_min", "reference_ms_per_step_min", "ratio_min", "ratio_no_diversity_min"},
...]}``. ``ms_per_step`` figures are medians over ``--steps`` steps, ``*_min`` the
fastest step (the least disturbed on a loaded machine); the three kinds of step are
interleaved so that all see the same load.

    .venv/bin/python benchmarks/filter_speed.py --json /tmp/filter_speed.json
"""

from __future__ import annotations

import argparse
import time
from typing import Any, Callable

import numpy as np
from threadpoolctl import threadpool_limits

from envs.camera import CameraModel, wrap_angle
from filter.config import FilterConfig
from filter.measurements import Detections
import filter.particle_filter as pf_module
from filter.particle_filter import ParticleFilter
from scenarios.cli import json_output, positive_int, write_json

SIZES = ((500, 20), (1000, 40), (5000, 40), (1000, 200))
# (axis, the other axis held at, sizes): the --scaling series.
SCALING = (("N", 40, (500, 1000, 2000, 4000, 8000, 16000)), ("M", 1000, (20, 40, 80, 160, 320, 640)))
# (printed label, key in time_sizes' result): the step kinds of the --scaling table.
SCALING_KINDS = (("modified", "mod"), ("no-div", "bare"), ("reference", "ref"))
K_DETECTIONS = 5
DT_S = 0.1
SIGMA_RAD = 0.003
CAMERA = CameraModel(width_px=320, height_px=16, max_range_m=10.0)
TEMPLATE_W = 9


def _detections(bearings: np.ndarray, templates: np.ndarray, rng: np.random.Generator) -> Detections:
    k = bearings.size
    b = wrap_angle(bearings)
    return Detections(
        bearing_rad=b,
        sigma_rad=np.full(k, SIGMA_RAD),
        column_px=CAMERA.bearing_to_column(b),
        contrast=np.full(k, 40.0),
        polarity=np.ones(k, dtype=np.int8),
        templates=(templates + rng.normal(0.0, 3.0, templates.shape)).astype(np.float32),
    )


class ModifiedStep:
    """The modified filter with M landmarks; ``__call__`` times one ``predict`` + ``update``."""

    def __init__(self, n: int, m: int, seed: int = 0, track_diversity: bool = True) -> None:
        self.rng = np.random.default_rng(seed)
        cfg = FilterConfig.modified(
            n_particles=n,
            template_width_px=TEMPLATE_W,
            initial_capital=10**6,
            goal_capital=2 * 10**6,
            track_diversity=track_diversity,
        )
        self.m = m
        self.pf = ParticleFilter(cfg, CAMERA, np.random.default_rng(seed + 1))
        self.rays = np.linspace(-0.45, 0.45, m // 2)
        self.textures = self.rng.uniform(20.0, 235.0, size=(m // 2, CAMERA.height_px, TEMPLATE_W))
        created = self.pf.update(_detections(self.rays, self.textures, self.rng)).created_ids
        if created.size != m:
            raise RuntimeError(f"set-up made {created.size} landmarks, wanted {m}")
        self.step = 0

    def __call__(self) -> float:
        half = self.m // 2
        pick = (np.arange(K_DETECTIONS) * half // K_DETECTIONS + self.step) % half
        self.step += 1
        det = _detections(self.rays[pick] + SIGMA_RAD * self.rng.standard_normal(K_DETECTIONS), self.textures[pick], self.rng)
        t0 = time.perf_counter()
        self.pf.predict(np.array([0.0, 0.0]), DT_S)
        self.pf.update(det)
        elapsed = time.perf_counter() - t0
        if self.pf.estimate().landmark_ids.size != self.m:
            raise RuntimeError("landmark count changed while timing")
        return elapsed


class ReferenceStep:
    """The minimal joint-state PF step on ``pose (N, 3)``, ``landmarks (N, M, 2)``."""

    def __init__(self, n: int, m: int, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)
        self.n = n
        self.pose = np.zeros((n, 3))
        self.landmarks = self.rng.uniform(-5.0, 5.0, size=(n, m, 2))
        self.cols = np.arange(K_DETECTIONS) * m // K_DETECTIONS

    def __call__(self) -> float:
        n, rng, pose = self.n, self.rng, self.pose
        z = rng.uniform(-0.5, 0.5, K_DETECTIONS)
        t0 = time.perf_counter()
        v = 0.3 + 0.03 * rng.standard_normal(n)
        w = 0.1 + 0.02 * rng.standard_normal(n)
        phi = wrap_angle(pose[:, 2] + w * DT_S)
        pose[:, 0] += v * DT_S * np.cos(phi)
        pose[:, 1] += v * DT_S * np.sin(phi)
        pose[:, 2] = phi
        lm = self.landmarks[:, self.cols]
        pred = np.arctan2(lm[..., 1] - pose[:, 1:2], lm[..., 0] - pose[:, 0:1]) - pose[:, 2:3]
        nu = wrap_angle(z[None, :] - pred)
        lw = -0.5 * np.sum(nu * nu, axis=1) / SIGMA_RAD**2
        wts = np.exp(lw - lw.max())
        wts /= wts.sum()
        c = np.cumsum(wts)
        c[-1] = 1.0
        idx = np.minimum(np.searchsorted(c, (np.arange(n) + rng.random()) / n, side="right"), n - 1)
        self.pose = pose[idx]
        self.landmarks = self.landmarks[idx]
        return time.perf_counter() - t0


def time_sizes(n: int, m: int, steps: int) -> dict[str, float]:
    """Per-step ms of the modified step, the modified step without diversity tracking and
    the reference step, interleaved so that all three see the same machine load: the
    median of each (``mod``, ``bare``, ``ref``) and the minimum (``*_min``, the least
    disturbed step, for a loaded machine)."""
    kinds = (ModifiedStep(n, m), ModifiedStep(n, m, track_diversity=False), ReferenceStep(n, m))
    times: list[list[float]] = [[], [], []]
    for kind in kinds:
        kind()
    for _ in range(steps):
        for t, kind in zip(times, kinds):
            t.append(kind())
    out = {}
    for name, t in zip(("mod", "bare", "ref"), times):
        out[name] = 1e3 * float(np.median(t))
        out[name + "_min"] = 1e3 * float(np.min(t))
    return out


# (label, owner, attribute): the phases of one modified step, in the order they run.
# Owner "filter" is the ParticleFilter, "state" its ParticleState, "module" the
# particle_filter module (crossover_landmarks is a module-level function).
PHASES = (
    ("predict", "filter", "predict"),
    ("association", "filter", "_associate"),
    ("weight+resample", "filter", "_weight_and_resample"),
    ("crossover", "module", "crossover_landmarks"),
    ("crossover labels", "state", "mark_moved"),
    ("initialise", "filter", "_initialise"),
    ("map management", "filter", "_manage_map"),
    ("distinct count", "state", "count_distinct"),
    ("collectors", "filter", "_record"),
)


def time_phases(n: int, m: int, steps: int) -> dict[str, float]:
    """Mean ms per modified step of each phase in ``PHASES``, plus ``total`` (predict +
    update) and ``other`` (total minus the phases: argument checks, array set-up)."""
    step = ModifiedStep(n, m)
    spent = dict.fromkeys([label for label, _, _ in PHASES], 0.0)
    owners = {"filter": step.pf, "state": step.pf._state, "module": pf_module}
    originals = {(owner, attr): getattr(owners[owner], attr) for _, owner, attr in PHASES}

    def timed(label: str, fn: Callable) -> Callable:
        def run(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[label] += time.perf_counter() - t0
        return run

    step()  # warm-up, untimed
    try:
        for label, owner, attr in PHASES:
            setattr(owners[owner], attr, timed(label, originals[(owner, attr)]))
        total = sum(step() for _ in range(steps))
    finally:
        # Instance attributes are removed (the class method shows again); the module
        # function is put back.
        for (owner, attr), fn in originals.items():
            if owner == "module":
                setattr(pf_module, attr, fn)
            else:
                delattr(owners[owner], attr)
    out = {label: 1e3 * t / steps for label, t in spent.items()}
    out["total"] = 1e3 * total / steps
    out["other"] = out["total"] - sum(spent.values()) * 1e3 / steps
    return out


def time_scaling(steps: int) -> list[dict[str, Any]]:
    """The ``--scaling`` series: medians of each step kind at each size of ``SCALING``,
    their doubling slopes and marginal costs (see the module doc)."""
    out = []
    for axis, fixed, sizes in SCALING:
        shapes = [(x, fixed) if axis == "N" else (fixed, x) for x in sizes]
        timed = [time_sizes(n, m, steps) for n, m in shapes]
        x = np.array(sizes, dtype=float)
        kinds = {}
        for label, key in SCALING_KINDS:
            t = np.array([row[key] for row in timed])
            kinds[label] = {
                "ms_per_step": t.tolist(),
                "doubling_slopes": (np.log(t[1:] / t[:-1]) / np.log(x[1:] / x[:-1])).tolist(),
                "us_per_unit": 1e3 * float((t[-1] - t[-2]) / (x[-1] - x[-2])),
            }
        for kind in kinds.values():
            kind["marginal_ratio"] = kind["us_per_unit"] / kinds["reference"]["us_per_unit"]
        out.append({"axis": axis, "fixed": fixed, "sizes": list(sizes), "kinds": kinds})
    return out


def print_scaling(series: list[dict[str, Any]]) -> None:
    """Print ``time_scaling``'s series: the medians, then the slopes and marginal costs."""
    for s in series:
        other = "M" if s["axis"] == "N" else "N"
        unit = "particle" if s["axis"] == "N" else "landmark"
        sizes = s["sizes"]
        print(f"\ncost against {s['axis']} at {other} = {s['fixed']}, median ms per step:")
        print(f"{s['axis']:>10} " + " ".join(f"{x:>8}" for x in sizes))
        for label, kind in s["kinds"].items():
            print(f"{label:>10} " + " ".join(f"{t:>8.3f}" for t in kind["ms_per_step"]))
        print("log-log slope of each doubling:")
        print(f"{'':>10} " + " ".join(f"{f'{a}-{b}':>10}" for a, b in zip(sizes, sizes[1:]))
              + f" {f'us per {unit} at the top':>25} {'ratio':>6}")
        for label, kind in s["kinds"].items():
            print(f"{label:>10} " + " ".join(f"{v:>10.2f}" for v in kind["doubling_slopes"])
                  + f" {kind['us_per_unit']:>25.3f} {kind['marginal_ratio']:>6.2f}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=positive_int, default=60, help="timed steps per size (default 60)")
    parser.add_argument("--json", type=json_output, metavar="PATH", help="also write the rows as JSON to PATH")
    parser.add_argument("--phases", action="store_true", help="also print where the modified step's time goes")
    parser.add_argument("--scaling", action="store_true", help="also print how the cost grows with N and with M")
    args = parser.parse_args(argv)
    # One BLAS thread, as a batch runs each episode (scenarios.batch): the step's few BLAS
    # calls, and the untimed estimate() between steps, would otherwise leave a second
    # thread competing with the timed code on a 2-core machine.
    with threadpool_limits(limits=1, user_api="blas"):
        run(args)


def run(args: argparse.Namespace) -> None:
    """Time, print and (``--json``) write the tables ``args`` asks for."""
    rows = []
    print(
        f"{'N':>6} {'M':>5} {'modified ms':>12} {'reference ms':>13} {'ratio':>6} "
        f"{'no-div ms':>10} {'ratio':>6} {'ratio(min)':>10} {'no-div ratio(min)':>17}"
    )
    for n, m in SIZES:
        t = time_sizes(n, m, args.steps)
        rows.append({
            "N": n, "M": m, "ms_per_step": t["mod"], "reference_ms_per_step": t["ref"], "ratio": t["mod"] / t["ref"],
            "ms_per_step_no_diversity": t["bare"], "ratio_no_diversity": t["bare"] / t["ref"],
            "ms_per_step_min": t["mod_min"], "reference_ms_per_step_min": t["ref_min"],
            "ratio_min": t["mod_min"] / t["ref_min"], "ratio_no_diversity_min": t["bare_min"] / t["ref_min"],
        })
        print(
            f"{n:>6} {m:>5} {t['mod']:>12.3f} {t['ref']:>13.3f} {t['mod'] / t['ref']:>6.2f} "
            f"{t['bare']:>10.3f} {t['bare'] / t['ref']:>6.2f} {t['mod_min'] / t['ref_min']:>10.2f} "
            f"{t['bare_min'] / t['ref_min']:>17.2f}"
        )
    out: dict[str, list] = {"rows": rows}
    if args.phases:
        labels = [label for label, _, _ in PHASES] + ["other", "total"]
        print("\nmodified step by phase, mean ms per step:")
        print(f"{'phase':>17} " + " ".join(f"{f'{n}, {m}':>11}" for n, m in SIZES))
        table = [time_phases(n, m, args.steps) for n, m in SIZES]
        for label in labels:
            print(f"{label:>17} " + " ".join(f"{t[label]:>11.3f}" for t in table))
        out["phases"] = [{"N": n, "M": m, "ms_per_step": t} for (n, m), t in zip(SIZES, table)]
    if args.scaling:
        out["scaling"] = time_scaling(args.steps)
        print_scaling(out["scaling"])
    if args.json:
        write_json(args.json, out)


if __name__ == "__main__":
    main()
