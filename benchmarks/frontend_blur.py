"""How the vision front-end sees one edge under the env's motion blur: a known limit, and
``FrontEndConfig.merge_ramps``, the option against it.

A single vertical step (gray 60 -> 180, or 180 -> 60) at a sub-pixel column, blurred
along the rows by the env's own ``envs.blur.motion_blur`` (a centred box of ``L`` px: it
shifts nothing) with the env's sensor noise on top (``envs.blur.add_sensor_noise``), goes
through ``FrontEnd.process``, once with the default front-end and once with
``merge_ramps=True`` (same strips). For each blur length and noise std, over ``--edges``
edge positions spread over 10 px near the image centre, both polarities:

* *detections per edge*: mean and largest number of detections within ``L / 2 + 3`` px
  of the true edge (1 is right; more are one edge reported several times, each with the
  front-end's fixed ``column_sigma_px``);
* *column RMS*: RMS distance from the true edge to the nearest detection, px, next to
  the sigma the front-end reports for it;
* *missed*: share of edges with no detection within that window.

What merging costs: two same-sign sharp steps (60 -> 120 -> 180) ``d`` px apart, at
10 sub-pixel phases, are kept as two edges in how many of the 10, for each front-end
(``merge_ramps`` at its default ``ramp_floor`` and at 0.6).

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
from filter.vision import FrontEnd, FrontEndConfig
from scenarios.cli import json_output, non_negative_int, positive_int
from scenarios.schema import scenario_for

BLUR_PX = (0.0, 2.0, 4.0, 8.0, 12.0, 16.0, 24.0, 33.0)
NOISE_STD = (2.0, 16.0)  # the built-in worlds' pixel_std, and images-x8's
SCENARIOS = ("Office", "Office-images-x4", "Office-images-x8")
TURN_RATES = (0.5, 1.5)
#: (label, config): the front-ends compared.
FRONT_ENDS = (("default", FrontEndConfig()), ("merge_ramps", FrontEndConfig(merge_ramps=True)))
#: The staircase test's front-ends and step separations, px.
STAIRCASE_FRONT_ENDS = FRONT_ENDS + (("merge_ramps floor 0.6", FrontEndConfig(merge_ramps=True, ramp_floor=0.6)),)
STAIRCASE_SEPARATIONS_PX = (2, 3, 4, 5, 6)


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
    """One row: every front-end of ``FRONT_ENDS`` on the same noisy strips."""
    camera = CameraModel()
    frontends = [FrontEnd(camera, config) for _, config in FRONT_ENDS]
    window = 0.5 * blur_px + 3.0
    counts: list[list[int]] = [[] for _ in frontends]
    errors: list[list[float]] = [[] for _ in frontends]
    columns = 100.0 + 10.0 * (np.arange(edges) + 0.5) / edges
    for column in columns:
        for rising in (True, False):
            strip = to_uint8(add_sensor_noise(motion_blur(edge_strip(camera, column, rising), blur_px), noise_std, rng))
            for frontend, count, error in zip(frontends, counts, errors):
                frontend.reset()
                found = frontend.process(strip).column_px
                near = found[np.abs(found - column) <= window]
                count.append(near.size)
                if near.size:
                    error.append(np.min(np.abs(near - column)))
    row = {"blur_px": blur_px, "noise_std": noise_std, "reported_sigma_px": frontends[0].config.column_sigma_px}
    for (label, _), count, error in zip(FRONT_ENDS, counts, errors):
        counts_a, errors_a = np.array(count), np.array(error)
        suffix = "" if label == "default" else "_" + label
        row["detections_per_edge_mean" + suffix] = float(counts_a.mean())
        row["detections_per_edge_max" + suffix] = int(counts_a.max())
        row["missed" + suffix] = float(np.mean(counts_a == 0))
        row["column_rms_px" + suffix] = float(np.sqrt(np.mean(errors_a**2))) if errors_a.size else float("nan")
    return row


def staircase() -> list[dict[str, object]]:
    """Two sharp rising steps ``d`` px apart: in how many of 10 sub-pixel phases each
    front-end of ``STAIRCASE_FRONT_ENDS`` reports two edges."""
    camera = CameraModel()
    centres = np.arange(camera.width_px) + 0.5
    rows = []
    for label, config in STAIRCASE_FRONT_ENDS:
        frontend = FrontEnd(camera, config)
        kept = []
        for d in STAIRCASE_SEPARATIONS_PX:
            two = 0
            for phase in np.linspace(0.0, 0.9, 10):
                # Area-sampled: each pixel takes the covered share of the levels it spans.
                a, b = 100.0 + phase, 100.0 + phase + d
                row = 60.0 + 60.0 * np.clip(centres + 0.5 - a, 0.0, 1.0) + 60.0 * np.clip(centres + 0.5 - b, 0.0, 1.0)
                strip = np.tile(np.rint(row).astype(np.uint8), (camera.height_px, 1))
                two += len(frontend.process(strip)) == 2
            kept.append(two)
        rows.append({"front_end": label, "separations_px": list(STAIRCASE_SEPARATIONS_PX), "kept_apart_of_10": kept})
    return rows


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
    parser.add_argument("--edges", type=positive_int, default=40, help="edge positions per setting, each both polarities (default 40)")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="noise seed (default 0)")
    parser.add_argument("--json", type=json_output, help="also write the tables to this JSON file")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    rows = [measure(b, n, args.edges, rng) for n in NOISE_STD for b in BLUR_PX]
    print("detections per edge (max), missed, column RMS px; default front-end | merge_ramps=True")
    print(" noise  blur px " + " | ".join(["  det/edge (max)  missed  col RMS"] * 2) + "  reported sigma px")
    for r in rows:
        cells = []
        for suffix in ("", "_merge_ramps"):
            cells.append(f"{r['detections_per_edge_mean' + suffix]:9.2f} ({r['detections_per_edge_max' + suffix]:2d})"
                         f" {r['missed' + suffix]:7.2f} {r['column_rms_px' + suffix]:8.2f}")
        print(f"{r['noise_std']:6.0f} {r['blur_px']:8.0f} " + " | ".join(cells) + f" {r['reported_sigma_px']:18.2f}")
    stairs = staircase()
    print("\ntwo sharp same-sign steps d px apart, kept as two edges in n of 10 sub-pixel phases:")
    print(f"  {'front-end':24s}" + "".join(f"  d={d}px" for d in STAIRCASE_SEPARATIONS_PX))
    for r in stairs:
        print(f"  {r['front_end']:24s}" + "".join(f"  {k:5d}" for k in r["kept_apart_of_10"]))
    blur = shipped_blur()
    print("\nblur length of the shipped scenarios, px:")
    for r in blur:
        print(f"  {r['scenario']:18s} at {r['turn_rate_radps']:.1f} rad/s: {r['blur_px']:5.1f}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump({"rows": rows, "staircase": stairs, "shipped_blur": blur}, f, indent=1)


if __name__ == "__main__":
    main()
