"""How the vision front-end sees one edge under the env's motion blur: a known limit.

A single vertical step (gray 60 -> 180, or 180 -> 60) at a sub-pixel column, blurred
along the rows by the env's own ``envs.blur.motion_blur`` (a centred box of ``L`` px: it
shifts nothing) with the env's sensor noise on top (``envs.blur.add_sensor_noise``), goes
through ``FrontEnd.process``. For each blur length and noise std, over ``--edges`` edge
positions spread over 10 px near the image centre, both polarities:

* *detections per edge*: mean and largest number of detections within ``L / 2 + 3`` px
  of the true edge (1 is right; more are one edge reported several times, each with the
  front-end's fixed ``column_sigma_px``);
* *column RMS*: RMS distance from the true edge to the nearest detection, px, next to
  the sigma the front-end reports for it;
* *missed*: share of edges with no detection within that window.

Where these blur lengths occur: ``|omega| * exposure_s * focal_px``; the built-in worlds'
exposure (10 ms) gives 4.2 px at the top turn rate (1.5 rad/s), their ``images-x4`` and
``images-x8`` variants (40 and 80 ms) 16.6 and 33.3 px, and already 5.5 and 11.1 px at
0.5 rad/s (printed below from the shipped scenarios).

    .venv/bin/python benchmarks/frontend_blur.py --json /tmp/frontend_blur.json
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from envs.blur import add_sensor_noise, blur_length_px, motion_blur, to_uint8
from envs.camera import CameraModel
from filter.vision import FrontEnd
from scenarios.schema import scenario_for

BLUR_PX = (0.0, 2.0, 4.0, 8.0, 12.0, 16.0, 24.0, 33.0)
NOISE_STD = (2.0, 16.0)  # the built-in worlds' pixel_std, and images-x8's
SCENARIOS = ("Office", "Office-images-x4", "Office-images-x8")
TURN_RATES = (0.5, 1.5)


def edge_strip(camera: CameraModel, column_px: float, rising: bool) -> np.ndarray:
    """``(H, W)`` float32 strip with one vertical step at continuous ``column_px``."""
    centres = np.arange(camera.width_px) + 0.5  # pixel i covers [i, i + 1)
    low, high = (60.0, 180.0) if rising else (180.0, 60.0)
    row = np.where(centres < column_px, low, high).astype(np.float32)
    # The pixel the step crosses takes the covered share of each side.
    i = int(np.floor(column_px))
    row[i] = low * (column_px - i) + high * (1.0 - (column_px - i))
    return np.tile(row, (camera.height_px, 1))


def measure(blur_px: float, noise_std: float, edges: int, rng: np.random.Generator) -> dict[str, float]:
    camera = CameraModel()
    frontend = FrontEnd(camera)
    window = 0.5 * blur_px + 3.0
    counts, errors = [], []
    columns = 100.0 + 10.0 * (np.arange(edges) + 0.5) / edges
    for column in columns:
        for rising in (True, False):
            frontend.reset()
            strip = to_uint8(add_sensor_noise(motion_blur(edge_strip(camera, column, rising), blur_px), noise_std, rng))
            found = frontend.process(strip).column_px
            near = found[np.abs(found - column) <= window]
            counts.append(near.size)
            if near.size:
                errors.append(np.min(np.abs(near - column)))
    counts_a, errors_a = np.array(counts), np.array(errors)
    return {
        "blur_px": blur_px,
        "noise_std": noise_std,
        "detections_per_edge_mean": float(counts_a.mean()),
        "detections_per_edge_max": int(counts_a.max()),
        "missed": float(np.mean(counts_a == 0)),
        "column_rms_px": float(np.sqrt(np.mean(errors_a**2))) if errors_a.size else float("nan"),
        "reported_sigma_px": frontend.config.column_sigma_px,
    }


def shipped_blur() -> list[dict[str, float]]:
    """Blur lengths of the shipped Office world and its poor-image variants."""
    rows = []
    for name in SCENARIOS:
        s = scenario_for(name)
        for rate in TURN_RATES:
            rows.append({"scenario": name, "turn_rate_radps": rate,
                         "blur_px": float(blur_length_px(rate, s.noise.exposure_s, s.camera_model.focal_px))})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--edges", type=int, default=40, help="edge positions per setting, each both polarities (default 40)")
    parser.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    parser.add_argument("--json", help="also write the tables to this JSON file")
    args = parser.parse_args()
    if args.edges < 1:
        parser.error(f"--edges must be >= 1, got {args.edges}")
    rng = np.random.default_rng(args.seed)
    rows = [measure(b, n, args.edges, rng) for n in NOISE_STD for b in BLUR_PX]
    print(" noise  blur px  detections/edge (max)  missed  column RMS px  reported sigma px")
    for r in rows:
        print(f"{r['noise_std']:6.0f} {r['blur_px']:8.0f} {r['detections_per_edge_mean']:16.2f} ({r['detections_per_edge_max']:2d})"
              f" {r['missed']:7.2f} {r['column_rms_px']:14.2f} {r['reported_sigma_px']:18.2f}")
    blur = shipped_blur()
    print("\nblur length of the shipped scenarios, px:")
    for r in blur:
        print(f"  {r['scenario']:18s} at {r['turn_rate_radps']:.1f} rad/s: {r['blur_px']:5.1f}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump({"rows": rows, "shipped_blur": blur}, f, indent=1)


if __name__ == "__main__":
    main()
