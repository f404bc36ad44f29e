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

Prints a table; ``--json PATH`` also writes ``{"rows": [{"N", "M", "ms_per_step",
"reference_ms_per_step", "ratio"}, ...]}``. Figures are medians over ``--steps`` steps.

    .venv/bin/python benchmarks/filter_speed.py --json /tmp/filter_speed.json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from envs.camera import CameraModel, wrap_angle
from filter.config import FilterConfig
from filter.measurements import Detections
from filter.particle_filter import ParticleFilter

SIZES = ((500, 20), (1000, 40), (5000, 40), (1000, 200))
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


def time_modified(n: int, m: int, steps: int, seed: int = 0) -> float:
    """Median ms of one ``predict`` + ``update`` of the modified filter with M landmarks."""
    rng = np.random.default_rng(seed)
    cfg = FilterConfig.modified(
        n_particles=n, template_width_px=TEMPLATE_W, initial_capital=10**6, goal_capital=2 * 10**6
    )
    pf = ParticleFilter(cfg, CAMERA, np.random.default_rng(seed + 1))
    rays = np.linspace(-0.45, 0.45, m // 2)
    textures = rng.uniform(20.0, 235.0, size=(m // 2, CAMERA.height_px, TEMPLATE_W))
    created = pf.update(_detections(rays, textures, rng)).created_ids
    if created.size != m:
        raise RuntimeError(f"set-up made {created.size} landmarks, wanted {m}")
    times = []
    for step in range(steps):
        pick = (np.arange(K_DETECTIONS) * (m // 2) // K_DETECTIONS + step) % (m // 2)
        det = _detections(rays[pick] + SIGMA_RAD * rng.standard_normal(K_DETECTIONS), textures[pick], rng)
        t0 = time.perf_counter()
        pf.predict(np.array([0.0, 0.0]), DT_S)
        pf.update(det)
        times.append(time.perf_counter() - t0)
    if pf.estimate().landmark_ids.size != m:
        raise RuntimeError("landmark count changed while timing")
    return 1e3 * float(np.median(times))


def time_reference(n: int, m: int, steps: int, seed: int = 0) -> float:
    """Median ms of the minimal joint-state PF step on ``pose (N, 3)``, ``landmarks (N, M, 2)``."""
    rng = np.random.default_rng(seed)
    pose = np.zeros((n, 3))
    landmarks = rng.uniform(-5.0, 5.0, size=(n, m, 2))
    cols = np.arange(K_DETECTIONS) * m // K_DETECTIONS
    times = []
    for _ in range(steps):
        z = rng.uniform(-0.5, 0.5, K_DETECTIONS)
        t0 = time.perf_counter()
        v = 0.3 + 0.03 * rng.standard_normal(n)
        w = 0.1 + 0.02 * rng.standard_normal(n)
        phi = wrap_angle(pose[:, 2] + w * DT_S)
        pose[:, 0] += v * DT_S * np.cos(phi)
        pose[:, 1] += v * DT_S * np.sin(phi)
        pose[:, 2] = phi
        lm = landmarks[:, cols]
        pred = np.arctan2(lm[..., 1] - pose[:, 1:2], lm[..., 0] - pose[:, 0:1]) - pose[:, 2:3]
        nu = wrap_angle(z[None, :] - pred)
        lw = -0.5 * np.sum(nu * nu, axis=1) / SIGMA_RAD**2
        wts = np.exp(lw - lw.max())
        wts /= wts.sum()
        c = np.cumsum(wts)
        c[-1] = 1.0
        idx = np.minimum(np.searchsorted(c, (np.arange(n) + rng.random()) / n, side="right"), n - 1)
        pose = pose[idx]
        landmarks = landmarks[idx]
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60, help="timed steps per size (default 60)")
    parser.add_argument("--json", metavar="PATH", help="also write the rows as JSON to PATH")
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error("--steps must be >= 1")
    rows = []
    print(f"{'N':>6} {'M':>5} {'modified ms':>12} {'reference ms':>13} {'ratio':>7}")
    for n, m in SIZES:
        ref = time_reference(n, m, args.steps)
        mod = time_modified(n, m, args.steps)
        rows.append({"N": n, "M": m, "ms_per_step": mod, "reference_ms_per_step": ref, "ratio": mod / ref})
        print(f"{n:>6} {m:>5} {mod:>12.3f} {ref:>13.3f} {mod / ref:>7.2f}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"rows": rows}, fh, indent=2)
            fh.write("\n")


if __name__ == "__main__":
    main()
