"""How often ``new_landmark_test="all"`` (§5.1 as written) changes a decision: the
detections it turns from a new landmark into an ambiguous, unused one, because they lie
within γ2 of a landmark no particle of the association sub-sample sees.

On the ablation's episodes (root seed 0, front-end measurements), each filter runs with
``--set new_landmark_test=all`` and counts, per episode, the detections the rule
blocked and the new-landmark decisions left. The episodes are those of
``bearing-slam run ... --set new_landmark_test=all`` to the last digit (counting changes
no draw). Prints, per filter, the blocked detections in all and per episode (mean,
median, largest), the episodes with none, and the blocked share of the decisions the
rule looked at (blocked + new). ``--json PATH`` also writes
``{"episodes": [...], "summary": [...]}``.

    .venv/bin/python benchmarks/new_landmark_blocks.py        # 36 episodes, ~3 min on 2 cores
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from filter import association as assoc
from filter.particle_filter import ParticleFilter
from scenarios.cli import parse_episode_grid, write_json
from scenarios.runner import EpisodeSpec, run_wrapped_episode

FILTERS = ("standard", "modified")
OVERRIDES = (("new_landmark_test", "all"),)


class BlockCountingFilter(ParticleFilter):
    """A particle filter that counts the detections ``new_landmark_test="all"`` blocks."""

    def __init__(self, pf: ParticleFilter, rng: np.random.Generator) -> None:
        super().__init__(pf.config, pf.camera, rng)
        self.blocked = 0

    def _block_new_near_unseen(self, frame: assoc.FrameAssociation, *args: Any) -> assoc.FrameAssociation:
        out = super()._block_new_near_unseen(frame, *args)
        self.blocked += int(np.count_nonzero((frame.code == assoc.NEW_LANDMARK) & (out.code == assoc.AMBIGUOUS)))
        return out


def run_one(args: tuple[str, str, int, int, int | None]) -> dict[str, Any]:
    """One episode: ``(scenario, filter, seed index, particles, max_steps)``."""
    scenario, name, seed, particles, max_steps = args
    spec = EpisodeSpec(scenario=scenario, filter=name, seed_index=seed, particles=particles, max_steps=max_steps,
                       overrides=OVERRIDES)
    record, log, pf = run_wrapped_episode(spec, BlockCountingFilter)
    return {"scenario": scenario, "filter": name, "seed": seed, "status": record["status"],
            "position_rmse_m": record["position_rmse_m"], "blocked": pf.blocked,
            "new_landmark_decisions": int(np.count_nonzero(log["det_association"] == assoc.NEW_LANDMARK))}


def main(argv: list[str] | None = None) -> None:
    args, scenarios, filters = parse_episode_grid(
        'How many detections new_landmark_test="all" turns from new landmarks into ambiguous ones.', argv, FILTERS
    )
    jobs = [(sc, f, s, args.particles, args.max_steps) for f in filters for sc in scenarios for s in range(args.seeds)]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        episodes = list(pool.map(run_one, jobs))
    print(f"{'filter':>9} {'episodes':>8} {'blocked':>7} {'per ep':>6} {'median':>6} {'max':>5} {'none':>5} "
          f"{'new/ep':>7} {'blocked share':>13}")
    summary = []
    for name in filters:
        mine = [e for e in episodes if e["filter"] == name]
        blocked = np.array([e["blocked"] for e in mine])
        new = np.array([e["new_landmark_decisions"] for e in mine])
        row = {"filter": name, "episodes": len(mine), "blocked": int(blocked.sum()),
               "blocked_per_episode": float(blocked.mean()), "blocked_median": float(np.median(blocked)),
               "blocked_max": int(blocked.max()), "episodes_without": int(np.count_nonzero(blocked == 0)),
               "new_landmark_decisions_per_episode": float(new.mean()),
               "blocked_share": float(blocked.sum() / max(blocked.sum() + new.sum(), 1))}
        summary.append(row)
        print(f"{name:>9} {row['episodes']:>8} {row['blocked']:>7} {row['blocked_per_episode']:>6.1f} "
              f"{row['blocked_median']:>6.1f} {row['blocked_max']:>5} {row['episodes_without']:>5} "
              f"{row['new_landmark_decisions_per_episode']:>7.1f} {row['blocked_share']:>13.4f}")
    if args.json:
        write_json(args.json, {"episodes": episodes, "summary": summary})


if __name__ == "__main__":
    main()
