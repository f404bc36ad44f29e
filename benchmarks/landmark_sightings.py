"""The env's landmark sightings along each route, and what the filters' model of them misses.

Not a speed figure: the counts behind README's Known limitations. Each scenario's route
is driven once as the runner drives it (``run_episode``: seed index 0 of ``--seed``,
the oracle's measurements, the standard PF at N = 10 as a passenger whose estimates are
not read), and every frame from the reset frame on is read through the runner's
observer hook:

* **sightings**: the env's visible landmarks (``info["visible_ids"]``) summed over the
  frames, and those seen without an edge (``visible_contrast`` 0: the oracle detects
  them, the front-end cannot), over the whole route and over its first
  ``--first-steps`` steps;
* **past the field of view**: the oracle's detections whose noisy bearing lies beyond
  ``hfov_rad / 2`` (noise on an edge at the border), which no filter predicts a
  landmark at;
* **range against depth**: over the first ``--range-steps`` steps, the sightings that
  ``CameraModel.sees`` (the filters' predicted visibility, by range) refuses though the
  env reports them (by depth along the optical axis), and the farthest sighting.

Prints one row per scenario; ``--json PATH`` also writes ``{"rows": [...]}``.

    .venv/bin/python benchmarks/landmark_sightings.py --scenarios Office,Corridor,Hall
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from scenarios.cli import int_at_least, json_output, write_json
from scenarios.runner import EpisodeSpec, run_episode
from scenarios.schema import BUILTIN_NAMES, scenario_for


def sightings(scenario: str, seed: int, first_steps: int, range_steps: int, max_steps: int | None) -> dict[str, Any]:
    """The counts of one scenario's route (see the module docstring); frames are the
    reset frame (step 0) and the steps after it, ``first_steps`` means steps 0 to
    ``first_steps``."""
    camera = scenario_for(scenario).camera.model
    frames: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []

    def observe(step: int, obs: Any, info: dict, filt: Any, labelled: Any) -> None:
        detected = np.zeros(0) if labelled is None else np.asarray(labelled.detections.bearing_rad)
        frames.append((step, np.asarray(info["visible_contrast"]), np.asarray(info["visible_bearings_rad"]),
                       np.asarray(info["visible_ranges_m"]), detected))

    spec = EpisodeSpec(scenario=scenario, filter="standard", particles=10, source="oracle", seed=seed,
                       max_steps=max_steps)
    record, _ = run_episode(spec, observer=observe)
    if record["status"] != "ok":
        raise RuntimeError(f"{scenario}: the episode failed: {record.get('error')}")

    def counted(upto: int | None) -> tuple[int, int]:
        rows = [f for f in frames if upto is None or f[0] <= upto]
        return sum(f[1].size for f in rows), sum(int(np.count_nonzero(f[1] == 0)) for f in rows)

    seen, edgeless = counted(None)
    seen_first, edgeless_first = counted(first_steps)
    detected = np.concatenate([f[4] for f in frames])
    in_range = [f for f in frames if f[0] <= range_steps]
    bearings = np.concatenate([f[2] for f in in_range])
    ranges = np.concatenate([f[3] for f in in_range])
    refused = ~camera.sees(bearings, ranges**2)
    return {
        "scenario": scenario, "frames": len(frames), "sightings": seen, "edgeless": edgeless,
        "edgeless_share": edgeless / seen if seen else None,
        "first_steps": first_steps, "sightings_first": seen_first, "edgeless_first": edgeless_first,
        "edgeless_share_first": edgeless_first / seen_first if seen_first else None,
        "oracle_detections": int(detected.size),
        "past_field_of_view": int(np.count_nonzero(np.abs(detected) > 0.5 * camera.hfov_rad)),
        "range_steps": range_steps, "sightings_in_range_steps": int(bearings.size),
        "refused_by_sees": int(np.count_nonzero(refused)),
        "refused_share": float(np.mean(refused)) if bearings.size else None,
        "farthest_sighting_m": float(ranges.max()) if ranges.size else None,
        "max_range_m": float(camera.max_range_m),
    }  # fmt: skip


def _share(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.1f} %"


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    parser = argparse.ArgumentParser(description="The env's landmark sightings along each route.")
    parser.add_argument("--scenarios", default=",".join(BUILTIN_NAMES),
                        help="comma-separated scenario names or .toml files (default: the built-in worlds)")
    parser.add_argument("--seed", type=int_at_least(0), default=0, help="root seed (default 0)")
    parser.add_argument("--first-steps", type=int_at_least(1), default=150,
                        help="the first steps counted apart (default 150)")
    parser.add_argument("--range-steps", type=int_at_least(1), default=400,
                        help="the steps the range-against-depth count covers (default 400)")
    parser.add_argument("--max-steps", type=int_at_least(1), default=None, help="stop each route after this many steps")
    parser.add_argument("--json", type=json_output, default=None, help="also write the rows to this JSON file")
    args = parser.parse_args(argv)
    names = [s for s in args.scenarios.split(",") if s]
    if not names:
        parser.error("--scenarios names no scenario")
    for name in names:
        try:
            scenario_for(name)
        except (ValueError, OSError) as exc:
            parser.error(f"--scenarios: {exc}")
    rows = [sightings(n, args.seed, args.first_steps, args.range_steps, args.max_steps) for n in names]
    print(f"{'scenario':<14} {'frames':>6} {'sightings':>9} {'no edge':>13} {'first steps, no edge':>22} "
          f"{'past fov':>13} {'refused by sees (range)':>26} {'farthest m':>11}")
    for r in rows:
        print(f"{r['scenario']:<14} {r['frames']:>6} {r['sightings']:>9} "
              f"{r['edgeless']:>5} {_share(r['edgeless_share']):>7} "
              f"{r['edgeless_first']:>5} of {r['sightings_first']:<5} {_share(r['edgeless_share_first']):>7} "
              f"{r['past_field_of_view']:>4} of {r['oracle_detections']:<5} "
              f"{r['refused_by_sees']:>5} of {r['sightings_in_range_steps']:<6} {_share(r['refused_share']):>7}   "
              f"{r['farthest_sighting_m']:>6.2f} / {r['max_range_m']:g}")
    if args.json is not None:
        write_json(args.json, {"rows": rows})
    return rows


if __name__ == "__main__":
    main()
