"""How fast new landmarks converge with near/far pairs and without (claim 6, first half).

Not a speed figure: a reading of saved episodes. For each age in
``scenarios.scoring.LANDMARK_AGES_S`` (1 and 3 s), two readings of an episode's landmark
error at that age [m]:

* ``every member``: the records' ``landmark_error_<age>s_m``, where both members of a
  pair count while they live;
* ``best of pair``: ``scoring.landmark_errors_at_ages(log, best_of_pair=True)``, each
  pair counted once, by its member nearer the true landmark (the most favourable reading
  for pairs; a single-guess landmark is its own best).

Each is paired between ``--variant`` (default ``modified``) and ``--reference`` (default
``modified-no-pair``) over the episodes both ran (``scenarios.intervals.paired_difference``:
same scenario, seed, root seed and step cap; filters named as the report names them, so
``modified [particles=100]`` when a folder holds several settings): each filter's mean,
the difference ``variant - reference`` ± 95 % Student-t half-width (``--by-seed``: over
seeds, as ``bearing-slam report --by-seed``), and the pairs where the variant's error is
the smaller. ``--json PATH`` also writes ``{"variant", "reference", "rows": [...]}``.

    .venv/bin/python benchmarks/pair_convergence.py runs/ablation
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from scenarios.cli import json_output, write_json
from scenarios.episode_log import EpisodeLog
from scenarios.intervals import paired_difference
from scenarios.results import label_variants, load_episodes
from scenarios.scoring import LANDMARK_AGES_S, landmark_errors_at_ages

#: Prefix of the fields holding the best-of-pair readings in the rows this script builds.
BEST = "best_of_pair_"


def with_best_of_pair(rows: list[dict[str, Any]], results_dir: Path, filters: set[str]) -> list[dict[str, Any]]:
    """The ``ok`` rows of ``filters``, each with ``best_of_pair_landmark_error_<age>s_m``
    read from its episode log in ``results_dir``."""
    out = []
    for row in rows:
        if row.get("status") == "ok" and row["filter"] in filters:
            log = EpisodeLog.load(results_dir / row["log"])
            best = landmark_errors_at_ages(log, best_of_pair=True)
            out.append({**row, **{BEST + name: value for name, value in best.items()}})
    return out


def convergence_rows(rows: list[dict[str, Any]], variant: str, reference: str, by_seed: bool) -> list[dict[str, Any]]:
    """One row per age and reading: the two means, the paired difference and its CI."""
    out = []
    for age in LANDMARK_AGES_S:
        field = f"landmark_error_{age:g}s_m"
        for reading, name in (("every member", field), ("best of pair", BEST + field)):
            d = paired_difference(rows, reference, variant, name, by_seed)
            out.append({
                "age_s": age, "reading": reading, "pairs": d.n_pairs, "n": d.difference.n,
                "variant_mean": d.variant_mean, "reference_mean": d.reference_mean,
                "difference": d.difference.mean, "ci95": d.difference.ci_half_width, "variant_smaller": d.n_smaller,
            })  # fmt: skip
    return out


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    parser = argparse.ArgumentParser(description="New landmarks' error at 1 s and 3 s, with pairs and without.")
    parser.add_argument("dir", type=Path, help="results folder (bearing-slam run / ablate)")
    parser.add_argument("--variant", default="modified", help="filter name (default modified)")
    parser.add_argument("--reference", default="modified-no-pair", help="filter name (default modified-no-pair)")
    parser.add_argument("--by-seed", action="store_true", help="intervals over seeds, not episodes")
    parser.add_argument("--json", type=json_output, default=None, help="also write the table to this JSON file")
    args = parser.parse_args(argv)
    if args.variant == args.reference:
        parser.error("--variant and --reference name the same filter")
    try:
        records = label_variants(load_episodes(args.dir))
    except (FileNotFoundError, ValueError) as exc:
        parser.error(str(exc))
    names = sorted({r["filter"] for r in records})
    for flag, name in (("--variant", args.variant), ("--reference", args.reference)):
        if name not in names:
            parser.error(f"{flag} {name!r} is not a filter of {args.dir}; it holds {names}")
    try:
        scored = with_best_of_pair(records, args.dir, {args.variant, args.reference})
    except ValueError as exc:  # a damaged episode log, named
        parser.error(str(exc))
    rows = convergence_rows(scored, args.variant, args.reference, args.by_seed)
    if not rows[0]["pairs"]:
        parser.error(f"no episode that both {args.variant} and {args.reference} ran in {args.dir}")
    over = "seeds" if args.by_seed else "pairs"
    print(f"{args.variant} against {args.reference}: median error [m] of new landmarks at each age "
          f"(mean over episodes; difference paired, 95 % Student-t over {over}; smaller: {over} where "
          f"{args.variant}'s error is the smaller)")
    print(f"{'age s':>5} {'reading':>13} {args.variant:>24} {args.reference:>24} {'difference':>18} {'smaller':>8}")
    for r in rows:
        if r["difference"] is None:
            print(f"{r['age_s']:>5g} {r['reading']:>13} {'no pairs':>24}")
            continue
        half = "n/a" if r["ci95"] is None else f"{r['ci95']:.3f}"
        print(f"{r['age_s']:>5g} {r['reading']:>13} {r['variant_mean']:>24.3f} {r['reference_mean']:>24.3f} "
              f"{r['difference']:>+10.3f} ± {half:>5} {r['variant_smaller']:>4}/{r['n']:<3}")
    if args.json is not None:
        write_json(args.json, {"variant": args.variant, "reference": args.reference, "rows": rows})
    return rows


if __name__ == "__main__":
    main()
