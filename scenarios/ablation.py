"""``bearing-slam ablate``: the paper's claims (scenarios/RESULTS.md, Ablation) as measured ablations.

One batch runs the standard preset, the modified preset, and the modified preset with
each modification switched off in turn (``scenarios.runner.FILTER_VARIANTS``:
``modified-no-crossover``, ``-no-batch``, ``-no-wq``, ``-no-diversified``,
``-no-appearance``, ``-no-pair``, ``-no-map-management``) on the same episodes (same
scenarios, same seed indices, so the same env noise and routes). A second, smaller batch
(``DIR/low_n``) runs ``modified`` and ``modified-no-pair`` at ``--low-particles`` for
claim 7. A third (``DIR/poor_images``) runs ``modified`` and ``modified-no-wq`` on poor
images, for claim 4's "when images are poor": by default each scenario's shipped
``images-x8`` variant (8x the sensor noise and the motion blur, a flickering lighting
gain; ``scenarios/variants/images-x8``), or ``--poor-images-scenarios``.

Writes ``DIR/ablation.json`` and ``DIR/ablation.md``:

* per filter, pooled over scenarios and seeds, the mean and 95 % Student-t confidence
  interval of the key scores (``scenarios.intervals.mean_ci``);
* claim by claim, the *paired* difference (variant minus reference, paired by scenario
  and seed) of the score that tests it, with its 95 % CI, and a verdict:
  ``reproduced`` when the CI excludes 0 in the claimed direction, ``contradicted`` when
  it excludes 0 the other way, ``inconclusive`` otherwise (a "not worse" test is
  reproduced when the CI rules out the reference's being worse by more than
  ``NON_INFERIORITY_MARGIN``, 10 % of its mean, and does not lie wholly below 0: a CI
  wholly below 0 is ``contradicted`` even inside the margin);
* per claim, a verdict from its tests' (``_claim_verdict``). Each test is judged on its
  own 95 % CI, with no correction for the number of tests (26): about one null test in
  twenty comes out significant, and one test can make a claim partly reproduced or mixed.
  So each test also gets the two-sided p-value of its paired t-test (``p_value``), that
  p Holm-adjusted over the run's tests that have one (two or more pairs; ``p_holm``)
  and the verdict that keeps (``verdict_holm``: inconclusive where ``p_holm >= 0.05``),
  and each claim a ``verdict_holm`` from those: verdicts whose family-wise error rate is
  5 %.

The default settings finish in about 15 minutes on 2 cores; the command
that made a result is stored in both files.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

ABLATION_FILTERS = (
    "standard",
    "modified",
    "modified-no-crossover",
    "modified-no-batch",
    "modified-no-wq",
    "modified-no-diversified",
    "modified-no-appearance",
    "modified-no-pair",
    "modified-no-map-management",
)
LOW_N_FILTERS = ("modified", "modified-no-pair")
POOR_IMAGES_FILTERS = ("modified", "modified-no-wq")
#: The shipped variant kind of the poor-images batch (``<scenario>-images-x8``).
POOR_IMAGES_KIND = "images-x8"
DEFAULT_SCENARIOS = ("Office", "Corridor", "Loop")
DEFAULTS = {"seeds": 6, "particles": 200, "low_particles": 50, "max_steps": None, "measurements": "frontend"}

#: Scores shown per filter: (field, header, decimals).
TABLE_FIELDS = (
    ("position_rmse_m", "pos RMSE [m]", 3),
    ("final_position_error_m", "final pos err [m]", 3),
    ("landmark_rmse_m", "lm RMSE [m]", 3),
    ("landmark_error_1s_m", "lm err 1 s [m]", 3),
    ("landmark_error_3s_m", "lm err 3 s [m]", 3),
    ("map_recall", "map recall", 2),
    ("map_precision", "map precision", 2),
    ("association_accuracy", "assoc acc", 3),
    ("association_accuracy_young", "assoc acc young", 3),
    ("revisit_recognition", "revisit rec", 2),
    ("nees_in_bounds", "NEES in 95 %", 2),
    ("ess_ratio_mean", "ESS/N", 3),
    ("unique_ancestor_ratio_mean", "uniq anc/N", 3),
    ("landmark_diversity_mean", "lm div mean", 3),
    ("landmark_diversity_final", "lm div final", 3),
    ("ancestry_depth_mean_s", "anc depth [s]", 2),
    ("spread_to_error", "spread/error", 2),
    ("filter_ms_per_step", "filter ms/step", 1),
)


@dataclass(frozen=True)
class Test:
    """One measured test of a claim: ``variant`` minus ``reference`` on ``field``.

    ``better`` is ``+1`` when the claim says the reference should have the *larger*
    value (so ``reference - variant`` should be positive), ``-1`` when smaller.
    ``non_inferior``: the claim is only that the reference is *not worse* (reproduced
    when the CI rules out its being worse by more than ``NON_INFERIORITY_MARGIN``, unless
    the CI lies wholly below 0, which contradicts it). ``batch``: the records it is
    measured on, ``"main"``, ``"low_n"`` (``--low-particles``) or ``"poor_images"``.
    ``against``: a test of the reference alone, its episodes' ``field`` against this
    constant instead of a variant (``variant`` then only names it, e.g. ``chance``).
    """

    claim: int
    text: str
    reference: str
    variant: str
    field: str
    better: int
    batch: str = "main"
    non_inferior: bool = False
    against: float | None = None


CLAIMS = {
    1: "the standard PF impoverishes (landmark particles collapse) and fails over long runs; "
       "the modified PF keeps working over extended time",
    2: "BLX-alpha fills unsupported parts of the PDF while keeping its dominant shape",
    3: "batch update impoverishes less than sequential update",
    4: "w^Q makes the filter conservative when images are poor",
    5: "diversified association associates better than plain nearest neighbour while landmarks are uncertain",
    6: "near/far pair initialisation converges faster than a single guess, and the wrong member of each pair is removed",
    7: "pairs let fewer particles keep enough density",
}
TESTS = (
    Test(1, "landmark diversity at the end is higher with the modified PF", "modified", "standard", "landmark_diversity_final", +1),
    Test(1, "final position error is lower with the modified PF", "modified", "standard", "final_position_error_m", -1),
    Test(1, "position RMSE is lower with the modified PF", "modified", "standard", "position_rmse_m", -1),
    Test(1, "the modified PF's particles share a common ancestor further back", "modified", "standard",
         "ancestry_depth_mean_s", +1),
    Test(2, "crossover raises landmark diversity (fills the PDF)", "modified", "modified-no-crossover", "landmark_diversity_mean", +1),
    Test(2, "crossover does not worsen landmark RMSE (keeps the dominant shape)", "modified", "modified-no-crossover", "landmark_rmse_m", -1,
         non_inferior=True),
    Test(3, "batch update keeps more unique ancestors", "modified", "modified-no-batch", "unique_ancestor_ratio_mean", +1),
    Test(3, "batch update keeps more landmark diversity", "modified", "modified-no-batch", "landmark_diversity_mean", +1),
    Test(3, "batch update keeps a deeper ancestry", "modified", "modified-no-batch", "ancestry_depth_mean_s", +1),
    Test(4, "w^Q keeps more effective particles (flatter likelihood)", "modified", "modified-no-wq", "ess_ratio_mean", +1),
    Test(4, "w^Q widens the cloud relative to the error (conservative)", "modified", "modified-no-wq", "spread_to_error", +1),
    Test(4, "w^Q keeps a deeper ancestry (fewer particles discarded)", "modified", "modified-no-wq", "ancestry_depth_mean_s", +1),
    Test(4, "on poor images, w^Q keeps more effective particles", "modified", "modified-no-wq", "ess_ratio_mean", +1,
         batch="poor_images"),
    Test(4, "on poor images, w^Q widens the cloud relative to the error", "modified", "modified-no-wq",
         "spread_to_error", +1, batch="poor_images"),
    Test(4, "on poor images, w^Q keeps a deeper ancestry", "modified", "modified-no-wq", "ancestry_depth_mean_s", +1,
         batch="poor_images"),
    Test(5, "diversified association has higher association accuracy", "modified", "modified-no-diversified", "association_accuracy", +1),
    Test(5, "diversified association has higher association accuracy on landmarks mapped < 3 s before (uncertain)",
         "modified", "modified-no-diversified", "association_accuracy_young", +1),
    Test(6, "pair initialisation gives lower landmark RMSE", "modified", "modified-no-pair", "landmark_rmse_m", -1),
    Test(6, "pair initialisation gives higher map recall", "modified", "modified-no-pair", "map_recall", +1),
    Test(6, "pair initialisation converges faster: new landmarks are nearer the truth 1 s after creation",
         "modified", "modified-no-pair", "landmark_error_1s_m", -1),
    Test(6, "pair initialisation converges faster: new landmarks are nearer the truth 3 s after creation",
         "modified", "modified-no-pair", "landmark_error_3s_m", -1),
    Test(6, "the wrong pair member is removed: resolved pairs keep the right member more often than chance",
         "modified", "chance (0.5)", "pair_right_kept", +1, against=0.5),
    Test(6, "pairs leave the map no less precise than single guesses", "modified", "modified-no-pair", "map_precision", +1,
         non_inferior=True),
    Test(7, "at low N, pairs keep more landmark diversity", "modified", "modified-no-pair", "landmark_diversity_mean", +1, batch="low_n"),
    Test(7, "at low N, pairs give lower position RMSE", "modified", "modified-no-pair", "position_rmse_m", -1, batch="low_n"),
    Test(7, "at low N, pairs keep a deeper ancestry", "modified", "modified-no-pair", "ancestry_depth_mean_s", +1, batch="low_n"),
)


def add_ablation_arguments(p: argparse.ArgumentParser) -> None:
    """Add the ``ablate`` options (scenarios, claim-7 N, poor-images scenarios and the
    batch options) to ``p``."""
    from scenarios.cli import _csv_list, positive_int, add_batch_arguments

    p.add_argument("--scenarios", type=_csv_list, default=list(DEFAULT_SCENARIOS),
                   help=f"comma-separated scenarios (default {','.join(DEFAULT_SCENARIOS)})")
    p.add_argument("--low-particles", type=positive_int, default=DEFAULTS["low_particles"],
                   help=f"N of the claim-7 batch (default {DEFAULTS['low_particles']})")
    p.add_argument("--poor-images-scenarios", type=_csv_list, default=None,
                   help=f"comma-separated scenarios of the claim-4 poor-images batch (default: each "
                        f"scenario's {POOR_IMAGES_KIND} variant, e.g. Office-{POOR_IMAGES_KIND})")
    add_batch_arguments(p, defaults=DEFAULTS)


# ------------------------------------------------------------------------ statistics


def mean_ci(values: Sequence[float | None]) -> dict[str, Any]:
    """``{"n", "mean", "ci95"}`` (half-width; ``None`` when undefined); null or empty
    values are dropped."""
    from scenarios.intervals import mean_ci as interval_of

    iv = interval_of(values)
    return {"n": iv.n, "mean": iv.mean, "ci95": iv.ci_half_width}


def summarise(records: Sequence[dict[str, Any]], filters: Sequence[str]) -> list[dict[str, Any]]:
    """Per filter, pooled over scenarios and seeds: ``mean_ci`` of each table field."""
    out = []
    for name in filters:
        ok = [r for r in records if r["filter"] == name and r.get("status") == "ok"]
        n_all = sum(1 for r in records if r["filter"] == name)
        out.append({"filter": name, "episodes": n_all, "ok": len(ok),
                    **{f: mean_ci([r.get(f) for r in ok]) for f, _, _ in TABLE_FIELDS}})
    return out


def paired(records: Sequence[dict[str, Any]], test: Test) -> dict[str, Any]:
    """Paired ``better * (reference - variant)`` over (scenario, seed); > 0 backs the claim.
    With ``test.against``: ``better * (reference - against)`` over the reference's episodes."""
    from scenarios.intervals import finite_values, mean_ci, paired_difference

    if test.against is not None:
        # Null, empty (a CSV cell), NaN and inf values left out, as paired_difference does.
        values = finite_values(r.get(test.field) for r in records
                               if r["filter"] == test.reference and r.get("status") == "ok").tolist()
        advantage = mean_ci([test.better * (v - test.against) for v in values])
        n = len(values)
        result: dict[str, Any] = {
            "reference_mean": float(np.mean(values)) if n else None, "variant_mean": test.against, "n_pairs": n,
            "advantage_mean": advantage.mean, "advantage_ci95": advantage.ci_half_width,
            "share_backing": sum(test.better * (v - test.against) > 0 for v in values) / n if n else None,
        }  # fmt: skip
        return _judged(result, test.non_inferior)
    d = paired_difference(records, test.reference, test.variant, test.field)
    n = d.n_pairs
    result = {
        "reference_mean": d.reference_mean, "variant_mean": d.variant_mean, "n_pairs": n,
        "advantage_mean": -test.better * d.difference.mean if n else None,
        "advantage_ci95": d.difference.ci_half_width,
        "share_backing": (d.n_smaller if test.better > 0 else d.n_larger) / n if n else None,
    }  # fmt: skip
    return _judged(result, test.non_inferior)


def _judged(result: dict[str, Any], non_inferior: bool) -> dict[str, Any]:
    """``result`` with its ``verdict`` and ``p_value``."""
    return {**result, "verdict": _verdict(result, non_inferior), "p_value": _p_value(result, non_inferior)}


#: A *not worse* test's margin, as a share of the reference's mean: the reference is
#: shown not worse only when the CI rules out its being worse by more than this.
NON_INFERIORITY_MARGIN = 0.10


#: Family-wise error rate of the Holm-corrected verdicts (``verdict_holm``).
HOLM_ALPHA = 0.05


def _threshold(result: dict[str, Any], non_inferior: bool) -> float:
    """The advantage the verdict tests against: 0, or for a not-worse test whose CI does
    not lie wholly below 0, ``-NON_INFERIORITY_MARGIN * |reference mean|``."""
    if not non_inferior or result["advantage_mean"] + result["advantage_ci95"] < 0:
        return 0.0
    return -NON_INFERIORITY_MARGIN * abs(result["reference_mean"])


def _verdict(result: dict[str, Any], non_inferior: bool) -> str:
    """``reproduced`` / ``contradicted`` / ``inconclusive`` from the advantage's 95 % CI
    (``not measured`` without a pair, ``inconclusive`` with one). A CI wholly below 0 is
    ``contradicted``, for a not-worse test too (even inside the margin). Otherwise a
    not-worse test is reproduced when the CI's lower end lies above
    ``-NON_INFERIORITY_MARGIN * |reference mean|``: a CI that merely includes 0 does not
    show "not worse"."""
    n = result["n_pairs"]
    if n < 2:
        return "not measured" if n == 0 else "inconclusive"
    half = result["advantage_ci95"]
    lo, hi = result["advantage_mean"] - half, result["advantage_mean"] + half
    if hi < 0:
        return "contradicted"
    return "reproduced" if lo > _threshold(result, non_inferior) else "inconclusive"


def _p_value(result: dict[str, Any], non_inferior: bool) -> float | None:
    """Two-sided p of the paired t-test behind ``_verdict`` (the advantage against
    ``_threshold``): below 0.05 exactly when the verdict is reproduced or contradicted.
    None with fewer than two pairs."""
    from scipy import stats

    n = result["n_pairs"]
    if n < 2:
        return None
    gap = abs(result["advantage_mean"] - _threshold(result, non_inferior))
    # The CI half-width is t_{0.975, n-1} standard errors (scenarios.intervals.mean_ci).
    se = result["advantage_ci95"] / float(stats.t.ppf(0.975, df=n - 1))
    if se == 0.0:  # every pair differs by the same amount
        return 0.0 if gap > 0.0 else 1.0
    return float(2.0 * stats.t.sf(gap / se, df=n - 1))


def holm_adjusted(p_values: Sequence[float | None]) -> list[float | None]:
    """Holm's step-down adjusted p-values over the family of the non-None ``p_values``
    (None entries stay None and do not count): the ``i``-th smallest of ``m`` becomes
    ``max_{j <= i} min(1, (m - j + 1) p_(j))``. Rejecting where the adjusted p is below
    alpha keeps the family-wise error rate at alpha."""
    present = [i for i, p in enumerate(p_values) if p is not None]
    m = len(present)
    out: list[float | None] = [None] * len(p_values)
    running = 0.0
    for rank, i in enumerate(sorted(present, key=lambda i: p_values[i])):
        running = max(running, min(1.0, (m - rank) * p_values[i]))
        out[i] = running
    return out


# ----------------------------------------------------------------------------- run


def poor_images_scenarios(scenarios: Sequence[str], given: Sequence[str] | None) -> list[str]:
    """The poor-images batch's scenarios: ``given``, or the ``images-x8`` variant of each of
    ``scenarios`` (``ValueError`` naming a scenario that has none)."""
    from scenarios.schema import VARIANT_NAMES

    if given is not None:
        return list(given)
    names = [f"{s}-{POOR_IMAGES_KIND}" for s in scenarios]
    missing = [s for s, v in zip(scenarios, names) if v not in VARIANT_NAMES]
    if missing:
        raise ValueError(f"no shipped {POOR_IMAGES_KIND} variant of {', '.join(map(repr, missing))}; "
                         "give the claim-4 batch's scenarios with --poor-images-scenarios")
    return names


def run_ablation(args: argparse.Namespace) -> int:
    """The ``ablate`` subcommand (arguments from ``add_ablation_arguments``; ``args.poor_images_scenarios``
    already resolved by :func:`poor_images_scenarios`)."""
    from scenarios.batch import BatchSpec, run_batch
    from scenarios.episode_log import atomic_write_bytes
    from scenarios.results import with_missing_scores

    command = "bearing-slam ablate " + " ".join(shlex.quote(a) for a in _argv_of(args))
    common = dict(scenarios=tuple(args.scenarios), seeds=args.seeds, source=args.measurements,
                  root_seed=args.root_seed, max_steps=args.max_steps)
    run_kw = dict(jobs=args.jobs, executor=args.executor, scheduler=args.scheduler,
                  progress=not args.no_progress, retry_failed=args.retry_failed,
                  command=getattr(args, "command_line", command))
    print(f"ablation: {command}", file=sys.stderr)
    t0 = time.perf_counter()
    out = Path(args.out)
    main = run_batch(BatchSpec(filters=ABLATION_FILTERS, particles=args.particles, **common), out, **run_kw)
    low = run_batch(BatchSpec(filters=LOW_N_FILTERS, particles=args.low_particles, **common), out / "low_n", **run_kw)
    poor = run_batch(BatchSpec(filters=POOR_IMAGES_FILTERS, particles=args.particles,
                               **{**common, "scenarios": tuple(args.poor_images_scenarios)}),
                     out / "poor_images", **run_kw)
    wall_s = time.perf_counter() - t0
    batches = {"main": (main, out), "low_n": (low, out / "low_n"), "poor_images": (poor, out / "poor_images")}
    # Episodes recorded before a score field existed get it from their logs.
    records = {name: [with_missing_scores(r, folder, str(folder / "episodes.jsonl")) for r in rows]
               for name, (rows, folder) in batches.items()}
    result = analyse(records, command=command, settings={
        "scenarios": list(args.scenarios), "seeds": args.seeds, "particles": args.particles,
        "low_particles": args.low_particles, "poor_images_scenarios": list(args.poor_images_scenarios),
        "max_steps": args.max_steps, "measurements": args.measurements, "root_seed": args.root_seed,
    }, wall_s=wall_s)
    atomic_write_bytes(out / "ablation.json", (json.dumps(result, indent=2) + "\n").encode())
    md = to_markdown(result)
    atomic_write_bytes(out / "ablation.md", md.encode())
    print(md)
    return 0


def _argv_of(args: argparse.Namespace) -> list[str]:
    argv = ["--out", str(args.out), "--scenarios", ",".join(args.scenarios), "--seeds", str(args.seeds),
            "--particles", str(args.particles), "--low-particles", str(args.low_particles),
            "--poor-images-scenarios", ",".join(args.poor_images_scenarios),
            "--measurements", args.measurements, "--root-seed", str(args.root_seed)]
    if args.max_steps is not None:
        argv += ["--max-steps", str(args.max_steps)]
    if args.jobs is not None:
        argv += ["--jobs", str(args.jobs)]
    return argv


def analyse(batches: dict[str, Sequence[dict[str, Any]]], *, command: str,
            settings: dict[str, Any], wall_s: float | None = None) -> dict[str, Any]:
    """The ``ablation.json`` content from the batches' records, keyed ``"main"``, ``"low_n"``
    and ``"poor_images"`` (``Test.batch``)."""
    claims = []
    for number, text in CLAIMS.items():
        tests = []
        for t in (t for t in TESTS if t.claim == number):
            tests.append({"test": t.text, "field": t.field, "reference": t.reference, "variant": t.variant,
                          "batch": t.batch,
                          "particles": settings["low_particles"] if t.batch == "low_n" else settings["particles"],
                          **paired(batches[t.batch], t)})
        claims.append({"claim": number, "text": text, "verdict": _claim_verdict({t["verdict"] for t in tests}),
                       "tests": tests})
    _add_holm(claims)
    return {
        "command": command,
        "settings": settings,
        "wall_time_s": wall_s,
        "failed_episodes": sum(1 for records in batches.values() for r in records if r.get("status") != "ok"),
        "filters": summarise(batches["main"], ABLATION_FILTERS),
        "low_n_filters": summarise(batches["low_n"], LOW_N_FILTERS),
        "poor_images_filters": summarise(batches["poor_images"], POOR_IMAGES_FILTERS),
        "claims": claims,
    }


def _add_holm(claims: list[dict[str, Any]]) -> None:
    """Give every test ``p_holm`` (Holm-adjusted over the run's tests with a p-value) and
    ``verdict_holm`` (its verdict where ``p_holm < HOLM_ALPHA``, else inconclusive), and
    every claim ``verdict_holm`` from its tests'."""
    tests = [t for c in claims for t in c["tests"]]
    for t, p in zip(tests, holm_adjusted([t["p_value"] for t in tests])):
        t["p_holm"] = p
        significant = t["verdict"] in ("reproduced", "contradicted")
        t["verdict_holm"] = "inconclusive" if significant and p >= HOLM_ALPHA else t["verdict"]
    for c in claims:
        c["verdict_holm"] = _claim_verdict({t["verdict_holm"] for t in c["tests"]})


#: Below this many pairs per test the report says how little "no significant difference" means.
FEW_PAIRS = 6


def _few_pairs_note(claims: Sequence[dict[str, Any]]) -> list[str]:
    """A warning when the tests' fewest pairs (of those with two or more) is below
    ``FEW_PAIRS``: over so few a paired t interval is too wide for a claim's "does not
    reproduce (no significant difference)" to say much (at 2 pairs, t_{0.975, 1} = 12.7)."""
    from scipy import stats

    counts = [t["n_pairs"] for c in claims for t in c["tests"] if t["n_pairs"] >= 2]
    if not counts or min(counts) >= FEW_PAIRS:
        return []
    n = min(counts)
    return [f"**Few pairs:** as few as {n} per test (a 95 % interval of {stats.t.ppf(0.975, n - 1):.1f} standard "
            "errors each side): a claim that does not reproduce for want of a significant difference is not "
            "shown false here; run more seeds (`--seeds`).", ""]


def _single_pair_note(claims: Sequence[dict[str, Any]]) -> list[str]:
    """A warning when tests have a single pair (one seed of one scenario, or the rest
    failed): one difference has no interval and no p-value, so such a test is
    inconclusive whatever it is, and a claim of such tests "does not reproduce (no
    significant difference)" untested. ``_few_pairs_note`` counts only tests of two or more."""
    tests = [t for c in claims for t in c["tests"]]
    single = sum(1 for t in tests if t["n_pairs"] == 1)
    if not single:
        return []
    return [f"**One pair:** {single} of the {len(tests)} tests have a single pair: one difference has no "
            "interval and no p-value, so such a test is inconclusive whatever it is, and a claim that does not "
            "reproduce for want of a significant difference was not tested; run two or more seeds (`--seeds`).", ""]


def _claim_verdict(verdicts: set[str]) -> str:
    """One claim's verdict from its tests' verdicts: ``not measured`` when no test of it
    had a pair (a claim without a measurement is not one that failed to reproduce)."""
    if verdicts <= {"not measured"}:
        return "not measured"
    if verdicts == {"reproduced"}:
        return "reproduced"
    if "reproduced" in verdicts:
        return "mixed (a test contradicts it)" if "contradicted" in verdicts else "partly reproduced"
    if "contradicted" in verdicts:
        return "does not reproduce (contradicted)"
    return "does not reproduce (no significant difference)"


def _fmt(stat: dict[str, Any], dec: int, n_ok: int) -> str:
    """``mean ± half``; says when the CI is undefined (one value) or when fewer than the
    ``n_ok`` ok episodes gave a value."""
    if stat["mean"] is None:
        return "n/a"
    if stat["ci95"] is None:
        return f"{stat['mean']:.{dec}f} (n={stat['n']}, CI undefined)"
    from scenarios.intervals import interval_decimals

    dec = interval_decimals(stat["ci95"], dec)  # a nonzero half-width never shows as 0
    text = f"{stat['mean']:.{dec}f} ± {stat['ci95']:.{dec}f}"
    return text if stat["n"] == n_ok else f"{text} (n={stat['n']})"


def _table(rows: Sequence[dict[str, Any]]) -> list[str]:
    head = ["filter", "ok/episodes", *(h for _, h, _ in TABLE_FIELDS)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["filter"], f"{r['ok']}/{r['episodes']}", *(_fmt(r[f], d, r["ok"]) for f, _, d in TABLE_FIELDS)]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def to_markdown(result: dict[str, Any]) -> str:
    """The ablation's Markdown report from the result ``run_ablation`` builds (command,
    settings, per-filter score table and the claims' tests)."""
    from scenarios.intervals import interval_decimals

    s = result["settings"]
    # Episodes a resumed run found recorded cost it nothing: the time is this invocation's.
    wall = f", this invocation's wall time {result['wall_time_s'] / 60:.1f} min" if result.get("wall_time_s") else ""
    lines = [
        "# Ablation: the modifications of Kwok & Rad (2006), one at a time",
        "",
        f"Command: `{result['command']}`",
        "",
        f"Scenarios {', '.join(s['scenarios'])}; {s['seeds']} seeds each; N = {s['particles']} "
        f"(claim 7: N = {s['low_particles']}); step cap {s['max_steps']}; measurements: "
        f"{s['measurements']}; root seed {s['root_seed']}{wall}; failed episodes: {result['failed_episodes']}.",
        "Cells: mean ± 95 % Student-t CI half-width, pooled over scenarios × seeds; `(n=K)` when",
        "only K of the ok episodes gave a value, `CI undefined` when one did.",
        "",
        f"## Scores per filter (N = {s['particles']})",
        "",
        *_table(result["filters"]),
        "",
        f"## Claim 7 batch (N = {s['low_particles']})",
        "",
        *_table(result["low_n_filters"]),
        "",
        f"## Claim 4 batch: poor images ({', '.join(s['poor_images_scenarios'])}; N = {s['particles']})",
        "",
        *_table(result["poor_images_filters"]),
        "",
        "## Claim by claim",
        "",
        "Each test is the paired difference over (scenario, seed), signed so that a positive",
        "advantage backs the claim: `reproduced` when its 95 % CI lies above 0,",
        "`contradicted` when it lies below 0, `inconclusive` otherwise. A *not worse* test",
        "(non-inferiority) is contradicted when its CI lies below 0 (even inside the margin),",
        f"else reproduced when its CI lies above -{NON_INFERIORITY_MARGIN:.0%} of the reference's mean (it",
        "rules out the reference being worse by more), inconclusive otherwise. A test against a",
        "constant (variant `chance (0.5)`) compares the reference's episodes with it.",
        "A claim is reproduced when every test is, partly reproduced when some are and none",
        "contradicts it, mixed when tests go both ways, does not reproduce when none is, and not",
        "measured when no test had a pair. Each test is judged on its own 95 % CI, with no",
        f"correction for the {len(TESTS)} tests: about one null test in twenty comes out significant.",
        "So `p` is each test's two-sided paired-t p-value (below 0.05 exactly when its verdict is",
        "reproduced or contradicted; a *not worse* test's is against its margin, not 0, unless its CI",
        f"lies wholly below 0), `Holm p` that p adjusted over {_holm_family(result['claims'])} (Holm's step-down",
        f"method), and a claim's heading adds the verdict when only tests with `Holm p` < {HOLM_ALPHA} count",
        "(a family-wise error rate of 5 %) where that differs.",
        "The pairs of one seed share its noise in every world (README, Known limitations), yet the",
        "intervals and p-values take all the pairs as independent; `bearing-slam report DIR",
        "--reference modified --by-seed` gives the intervals over seeds, each its worlds' mean.",
        "",
        *_few_pairs_note(result["claims"]),
        *_single_pair_note(result["claims"]),
    ]
    for c in result["claims"]:
        holm = "" if c["verdict_holm"] == c["verdict"] else f" (Holm-corrected: {c['verdict_holm']})"
        lines += [f"### Claim {c['claim']}: {c['verdict']}{holm}", "", f"*{c['text']}*", "",
                  "| test | field | reference | variant | N | reference mean | variant mean | advantage (95 % CI) "
                  "| pairs backing | p | Holm p | verdict |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for t in c["tests"]:
            if t["n_pairs"] == 0:
                nums = ["n/a"] * 6
            else:
                dec = interval_decimals(t["advantage_ci95"], 4)
                adv = f"{t['advantage_mean']:+.{dec}f}" + (f" ± {t['advantage_ci95']:.{dec}f}" if t["advantage_ci95"] is not None else "")
                nums = [f"{t['reference_mean']:.4f}", f"{t['variant_mean']:.4f}", adv,
                        f"{t['share_backing'] * t['n_pairs']:.0f}/{t['n_pairs']}", _p(t["p_value"]), _p(t["p_holm"])]
            lines.append(f"| {t['test']} | `{t['field']}` | {t['reference']} | {t['variant']} | {t['particles']} | "
                         + " | ".join(nums) + f" | {t['verdict']} |")
        lines.append("")
    return "\n".join(lines)


def _holm_family(claims: Sequence[dict[str, Any]]) -> str:
    """The tests ``p_holm`` was adjusted over, in words: those with a p-value (two or more
    pairs), all ``len(TESTS)`` in a full run."""
    m = sum(1 for c in claims for t in c["tests"] if t["p_value"] is not None)
    n = sum(len(c["tests"]) for c in claims)
    return f"all {n} tests" if m == n else f"the {m} tests of {n} that had two or more pairs"


def _p(p: float | None) -> str:
    """A p-value in two significant digits (``n/a`` when undefined)."""
    return "n/a" if p is None else f"{p:.2g}"
