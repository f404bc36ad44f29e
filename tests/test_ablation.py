"""Ablation statistics: paired verdicts and the written summary, on scripted records."""

from __future__ import annotations

import numpy as np
import pytest

from scenarios.ablation import (
    ABLATION_FILTERS,
    LOW_N_FILTERS,
    POOR_IMAGES_FILTERS,
    TABLE_FIELDS,
    TESTS,
    _claim_verdict,
    _p_value,
    _verdict,
    analyse,
    holm_adjusted,
    paired,
    poor_images_scenarios,
    to_markdown,
)


def _records(filters, shift: dict[str, dict[str, float]], seeds: int = 4, particles: int = 200,
             noise: float = 0.0) -> list[dict]:
    """Records where each filter's score is a per-episode base value plus ``shift``."""
    rng = np.random.default_rng(0)
    fields = {t.field for t in TESTS} | {"final_position_error_m", "nees_in_bounds", "filter_ms_per_step"}
    rows = []
    for scenario in ("A", "B", "C"):
        for seed in range(seeds):
            base = {f: float(rng.uniform(0.2, 0.8)) for f in fields}
            for name in filters:
                row = {"scenario": scenario, "filter": name, "seed": seed, "status": "ok", "particles": particles,
                       "collapse_step": None}
                row.update({f: base[f] + shift.get(name, {}).get(f, 0.0) + noise * float(rng.normal())
                            for f in fields})
                rows.append(row)
    return rows


def _settings(**changes) -> dict:
    """``analyse``'s settings for the scripted records (scenarios A, B, C; 4 seeds), with ``changes``."""
    return {"scenarios": ["A", "B", "C"], "seeds": 4, "particles": 200, "low_particles": 50,
            "poor_images_scenarios": ["A-images-x8"], "max_steps": None, "measurements": "oracle", "root_seed": 0,
            **changes}


def test_paired_verdicts_follow_the_sign_of_the_advantage() -> None:
    test = next(t for t in TESTS if t.field == "association_accuracy")
    better = _records(["modified", "modified-no-diversified"], {"modified-no-diversified": {"association_accuracy": -0.1}})
    worse = _records(["modified", "modified-no-diversified"], {"modified-no-diversified": {"association_accuracy": +0.1}})
    same = _records(["modified", "modified-no-diversified"], {}, noise=0.0)
    r = paired(better, test)
    assert r["verdict"] == "reproduced" and r["n_pairs"] == 12
    assert abs(r["advantage_mean"] - 0.1) < 0.01 and r["share_backing"] == 1.0
    assert paired(worse, test)["verdict"] == "contradicted"
    assert paired(same, test)["verdict"] == "inconclusive"
    # A lower-is-better field: a variant with larger RMSE backs the claim.
    rmse = next(t for t in TESTS if t.field == "landmark_rmse_m" and t.variant == "modified-no-pair")
    assert paired(_records(["modified", "modified-no-pair"], {"modified-no-pair": {"landmark_rmse_m": 0.2}}),
                  rmse)["verdict"] == "reproduced"


def test_a_not_worse_test_needs_its_ci_inside_the_margin() -> None:
    test = next(t for t in TESTS if t.non_inferior and t.variant == "modified-no-crossover")
    same = _records(["modified", "modified-no-crossover"], {})
    assert paired(same, test)["verdict"] == "reproduced"
    worse = _records(["modified", "modified-no-crossover"], {"modified": {"landmark_rmse_m": 0.3}})
    assert paired(worse, test)["verdict"] == "contradicted"
    # Worse on average, the CI reaching past the margin but including 0 (claim 2's case:
    # -0.040 +- 0.052 against a mean of 0.466): not shown "not worse".
    result = {"n_pairs": 18, "reference_mean": 0.466, "advantage_mean": -0.040, "advantage_ci95": 0.052}
    assert _verdict(result, non_inferior=True) == "inconclusive"
    assert _verdict({**result, "advantage_mean": -0.005, "advantage_ci95": 0.03}, non_inferior=True) == "reproduced"
    # Wholly below 0 but inside the margin (-0.047): shown worse, so contradicted (the
    # documented precedence), not "not worse".
    assert _verdict({**result, "advantage_mean": -0.02, "advantage_ci95": 0.01}, non_inferior=True) == "contradicted"


def test_analysis_covers_every_claim_and_writes_markdown() -> None:
    main = _records(ABLATION_FILTERS, {"standard": {"landmark_diversity_final": -0.3}})
    main[0]["status"] = "failed"
    low = _records(LOW_N_FILTERS, {}, particles=50)
    low[-1]["status"] = "failed"  # failures of every batch are counted
    # w^Q matters only on the poor images: the main batch shows no difference.
    poor = _records(POOR_IMAGES_FILTERS, {"modified-no-wq": {"ess_ratio_mean": -0.1}})
    result = analyse({"main": main, "low_n": low, "poor_images": poor}, command="bearing-slam ablate --out X",
                      settings=_settings(measurements="frontend"))
    assert [c["claim"] for c in result["claims"]] == [1, 2, 3, 4, 5, 6, 7]
    assert result["failed_episodes"] == 2
    claim1 = result["claims"][0]
    assert claim1["tests"][0]["verdict"] == "reproduced"
    assert claim1["verdict"] == "partly reproduced"
    assert result["claims"][6]["tests"][0]["particles"] == 50
    claim4 = {(t["batch"], t["field"]): t for t in result["claims"][3]["tests"]}
    assert claim4["main", "ess_ratio_mean"]["advantage_mean"] == 0.0
    assert claim4["poor_images", "ess_ratio_mean"]["verdict"] == "reproduced"
    assert claim4["poor_images", "ess_ratio_mean"]["n_pairs"] == 12
    assert result["claims"][3]["verdict"] == "partly reproduced"
    row = next(r for r in result["filters"] if r["filter"] == "standard")
    assert row["episodes"] == 12 and row["ok"] == 11
    assert [r["filter"] for r in result["poor_images_filters"]] == list(POOR_IMAGES_FILTERS)
    md = to_markdown(result)
    assert "bearing-slam ablate --out X" in md and "### Claim 7" in md
    assert "## Claim 4 batch: poor images (A-images-x8; N = 200)" in md
    # The poor-images ESS row: 12 of 12 pairs back the claim.
    ess_row = next(line for line in md.splitlines() if line.startswith("| on poor images, w^Q keeps more effective"))
    *_, backing, p, p_holm, verdict = ess_row.split(" | ")
    assert (backing, verdict) == ("12/12", "reproduced |") and float(p) < float(p_holm) < 1e-100


def test_the_poor_images_batch_uses_each_scenarios_shipped_variant() -> None:
    assert poor_images_scenarios(["Office", "Loop"], None) == ["Office-images-x8", "Loop-images-x8"]
    assert poor_images_scenarios(["mine.toml"], ["mine-dark.toml"]) == ["mine-dark.toml"]
    with pytest.raises(ValueError, match="no shipped images-x8 variant of 'mine.toml'.*--poor-images-scenarios"):
        poor_images_scenarios(["Office", "mine.toml"], None)


def test_paired_means_and_ci_are_those_of_the_pairs() -> None:
    from scipy import stats

    test = next(t for t in TESTS if t.field == "association_accuracy")
    rows = _records(["modified", "modified-no-diversified"], {"modified-no-diversified": {"association_accuracy": -0.1}},
                    noise=0.05)
    ref = {(r["scenario"], r["seed"]): r["association_accuracy"] for r in rows if r["filter"] == "modified"}
    var = {(r["scenario"], r["seed"]): r["association_accuracy"] for r in rows if r["filter"] != "modified"}
    adv = np.array([ref[k] - var[k] for k in ref])  # better = +1: reference minus variant
    r = paired(rows, test)
    assert r["reference_mean"] == pytest.approx(np.mean(list(ref.values())))
    assert r["variant_mean"] == pytest.approx(np.mean(list(var.values())))
    assert r["advantage_mean"] == pytest.approx(adv.mean())
    half = stats.t.ppf(0.975, adv.size - 1) * adv.std(ddof=1) / np.sqrt(adv.size)
    assert r["advantage_ci95"] == pytest.approx(half, rel=1e-9)
    assert r["share_backing"] == pytest.approx(np.mean(adv > 0))


def test_a_test_against_a_constant_reads_the_reference_episodes_alone() -> None:
    from scipy import stats

    test = next(t for t in TESTS if t.against is not None)
    assert (test.claim, test.field, test.against) == (6, "pair_right_kept", 0.5)
    rows = _records(["modified", "modified-no-pair"], {}, noise=0.05)
    values = np.array([r["pair_right_kept"] for r in rows if r["filter"] == "modified"])
    rows.append({**rows[0], "seed": 99, "pair_right_kept": None})  # no resolved pair: left out
    # An empty (CSV) cell and an inf are left out too, as paired_difference does; the empty
    # cell raised TypeError here ("must be real number, not str").
    rows.append({**rows[0], "seed": 97, "pair_right_kept": ""})
    rows.append({**rows[0], "seed": 96, "pair_right_kept": float("inf")})
    rows.append({**rows[0], "seed": 98, "status": "failed"})
    r = paired(rows, test)
    adv = values - 0.5
    assert (r["n_pairs"], r["variant_mean"]) == (12, 0.5)
    assert r["reference_mean"] == pytest.approx(values.mean()) and r["advantage_mean"] == pytest.approx(adv.mean())
    half = stats.t.ppf(0.975, adv.size - 1) * adv.std(ddof=1) / np.sqrt(adv.size)
    assert r["advantage_ci95"] == pytest.approx(half, rel=1e-9)
    assert r["share_backing"] == pytest.approx(np.mean(adv > 0))
    high = [{**row, "pair_right_kept": 0.77 + 0.01 * row["seed"]} for row in rows[:24]]
    low = [{**row, "pair_right_kept": 0.3 - 0.01 * row["seed"]} for row in rows[:24]]
    assert paired(high, test)["verdict"] == "reproduced" and paired(low, test)["verdict"] == "contradicted"


def test_one_pair_is_inconclusive_and_no_pair_is_not_measured() -> None:
    test = next(t for t in TESTS if t.field == "association_accuracy")
    one = [r for r in _records(["modified", "modified-no-diversified"],
                               {"modified-no-diversified": {"association_accuracy": -0.3}}, seeds=1)
           if r["scenario"] == "A"]
    r = paired(one, test)
    assert (r["n_pairs"], r["verdict"], r["advantage_ci95"]) == (1, "inconclusive", None)
    assert r["advantage_mean"] == pytest.approx(0.3)
    none = paired([row for row in one if row["filter"] == "modified"], test)
    assert (none["n_pairs"], none["verdict"], none["advantage_mean"], none["share_backing"]) == (
        0, "not measured", None, None)


def test_claim_verdicts_combine_the_tests() -> None:
    assert _claim_verdict({"reproduced"}) == "reproduced"
    assert _claim_verdict({"reproduced", "inconclusive"}) == "partly reproduced"
    assert _claim_verdict({"reproduced", "not measured"}) == "partly reproduced"
    assert _claim_verdict({"reproduced", "contradicted"}) == "mixed (a test contradicts it)"
    assert _claim_verdict({"contradicted", "inconclusive"}) == "does not reproduce (contradicted)"
    assert _claim_verdict({"inconclusive", "not measured"}) == "does not reproduce (no significant difference)"
    # No test measured (e.g. every episode of a batch failed): not a failure to reproduce.
    assert _claim_verdict({"not measured"}) == "not measured"


def test_markdown_of_a_single_pair_and_of_an_unmeasured_test() -> None:
    main = [r for r in _records(ABLATION_FILTERS, {"modified-no-diversified": {"association_accuracy": -0.3}}, seeds=1)
            if r["scenario"] == "A"]
    result = analyse({"main": main, "low_n": [], "poor_images": []}, command="c",
                      settings=_settings(scenarios=["A"], seeds=1))
    lines = to_markdown(result).splitlines()
    # One pair: an advantage without a CI, and no verdict either way.
    row = next(line for line in lines if line.startswith("| diversified association has higher association accuracy |"))
    assert row.endswith("| +0.3000 | 1/1 | n/a | n/a | inconclusive |")
    # No pair (the low-N batch is empty): every number n/a.
    row = next(line for line in lines if line.startswith("| at low N, pairs keep more landmark diversity |"))
    assert row.endswith("| n/a | n/a | n/a | n/a | n/a | n/a | not measured |")
    assert result["claims"][6]["verdict"] == "not measured"
    assert "### Claim 7: not measured" in lines
    # One episode per filter: each score cell is a mean whose CI is undefined, and says so.
    std = next(line for line in lines if line.startswith("| standard | 1/1 |"))
    cells = std.split(" | ")[2:]
    assert cells.count("n/a") == 1  # revisit_recognition: no record carries it
    assert sum("(n=1, CI undefined)" in c for c in cells) == len(TABLE_FIELDS) - 1


def test_a_filter_cell_names_its_count_when_fewer_ok_episodes_gave_a_value() -> None:
    from scipy import stats

    main = _records(ABLATION_FILTERS, {}, noise=0.05)
    for i, r in enumerate(main):
        # five of the standard PF's twelve episodes had no revisit
        r["revisit_recognition"] = None if r["filter"] == "standard" and r["seed"] < 2 and r["scenario"] != "C" \
            or (r["filter"], r["scenario"], r["seed"]) == ("standard", "C", 0) else 0.1 + 0.05 * (i % 7)
    result = analyse({"main": main, "low_n": [], "poor_images": []}, command="c", settings=_settings())
    row = next(r for r in result["filters"] if r["filter"] == "standard")
    values = np.array([r["revisit_recognition"] for r in main if r["filter"] == "standard"
                       and r["revisit_recognition"] is not None])
    lo, hi = stats.t.interval(0.95, values.size - 1, loc=values.mean(), scale=stats.sem(values))
    assert row["revisit_recognition"]["n"] == 7 and row["ok"] == 12
    assert row["revisit_recognition"]["ci95"] == pytest.approx((hi - lo) / 2, rel=1e-12)
    line = next(x for x in to_markdown(result).splitlines() if x.startswith("| standard | 12/12 |"))
    cell = line.split(" | ")[2 + [f for f, _, _ in TABLE_FIELDS].index("revisit_recognition")]
    assert cell == f"{values.mean():.2f} ± {(hi - lo) / 2:.2f} (n=7)"
    assert line.count("(n=") == 1  # the other cells use all 12


def test_p_values_are_the_paired_t_tests_behind_the_verdicts() -> None:
    from scipy import stats

    rng = np.random.default_rng(3)
    test = next(t for t in TESTS if t.field == "association_accuracy")
    rows = _records(["modified", "modified-no-diversified"], {"modified-no-diversified": {"association_accuracy": -0.03}})
    for r in rows:
        r["association_accuracy"] += 0.05 * float(rng.normal())
    r = paired(rows, test)
    ref = [x["association_accuracy"] for x in rows if x["filter"] == "modified"]
    var = [x["association_accuracy"] for x in rows if x["filter"] == "modified-no-diversified"]
    assert r["p_value"] == pytest.approx(stats.ttest_rel(ref, var).pvalue, rel=1e-9)
    assert (r["p_value"] < 0.05) == (r["verdict"] in ("reproduced", "contradicted"))
    # A not-worse test is tested against its margin, unless its CI lies wholly below 0.
    ni = {"n_pairs": 18, "reference_mean": 0.466, "advantage_mean": -0.005, "advantage_ci95": 0.03}
    se = 0.03 / stats.t.ppf(0.975, 17)
    assert _p_value(ni, non_inferior=True) == pytest.approx(2 * stats.t.sf((0.0466 - 0.005) / se, 17))
    assert _p_value(ni, non_inferior=False) == pytest.approx(2 * stats.t.sf(0.005 / se, 17))
    below = {**ni, "advantage_mean": -0.02, "advantage_ci95": 0.01}
    assert _p_value(below, non_inferior=True) == _p_value(below, non_inferior=False) < 0.05
    # The CI edge and p = 0.05 agree.
    edge = {**ni, "advantage_mean": 0.03}
    assert _p_value(edge, non_inferior=False) == pytest.approx(0.05)
    assert _p_value({**ni, "n_pairs": 1, "advantage_ci95": None}, non_inferior=False) is None


def test_holm_adjusts_over_the_tests_that_have_a_p_value() -> None:
    # Sorted 0.005, 0.01, 0.03, 0.04: x4, x3, x2, x1 = 0.02, 0.03, 0.06, 0.04 -> running max.
    assert holm_adjusted([0.01, 0.04, None, 0.03, 0.005]) == pytest.approx([0.03, 0.06, None, 0.06, 0.02])
    assert holm_adjusted([0.6, 0.9]) == [1.0, 1.0]
    assert holm_adjusted([None]) == [None]


def test_a_test_that_loses_significance_under_holm_turns_its_claim_inconclusive() -> None:
    main = _records(ABLATION_FILTERS, {"standard": {"landmark_diversity_final": -0.3}})
    low = _records(LOW_N_FILTERS, {}, particles=50)
    poor = _records(POOR_IMAGES_FILTERS, {})
    # One weak effect: significant alone, not among 26 tests.
    rng = np.random.default_rng(5)
    for r in main:
        if r["filter"] == "modified-no-crossover":
            r["landmark_diversity_mean"] -= 0.02 + 0.03 * float(rng.normal())
    result = analyse({"main": main, "low_n": low, "poor_images": poor}, command="c", settings=_settings())
    tests = {t["field"]: t for t in result["claims"][1]["tests"]}
    weak = tests["landmark_diversity_mean"]
    assert weak["verdict"] == "reproduced" and 0.0 < weak["p_value"] < 0.05 <= weak["p_holm"]
    assert weak["verdict_holm"] == "inconclusive"
    strong = result["claims"][0]["tests"][0]
    assert strong["verdict"] == strong["verdict_holm"] == "reproduced" and strong["p_holm"] < 0.05
    claim2 = result["claims"][1]
    assert claim2["verdict"] != claim2["verdict_holm"]
    assert f"### Claim 2: {claim2['verdict']} (Holm-corrected: {claim2['verdict_holm']})" in to_markdown(result)
    assert all(t["p_holm"] >= t["p_value"] for c in result["claims"] for t in c["tests"] if t["p_value"] is not None)


def test_a_run_of_few_pairs_says_how_little_no_significant_difference_means() -> None:
    """At 2 seeds a claim read "does not reproduce (no significant difference)" as if it
    were shown false; the report now says the pairs are too few (below FEW_PAIRS)."""
    from scenarios.ablation import FEW_PAIRS, _few_pairs_note

    def note(n_pairs: list[int]) -> list[str]:
        return _few_pairs_note([{"tests": [{"n_pairs": n} for n in n_pairs]}])

    assert note([18, FEW_PAIRS]) == [] and note([0, 1]) == []  # enough, or nothing to judge
    assert note([18, 2, 0])[0].startswith("**Few pairs:** as few as 2 per test (a 95 % interval of 12.7 standard")
    assert note([FEW_PAIRS - 1])[0].startswith(f"**Few pairs:** as few as {FEW_PAIRS - 1} per test (a 95 % interval "
                                               "of 2.8 standard errors")
    main = _records(ABLATION_FILTERS, {})
    result = analyse({"main": main, "low_n": _records(LOW_N_FILTERS, {}, particles=50),
                      "poor_images": _records(POOR_IMAGES_FILTERS, {})},
                     command="bearing-slam ablate --out X", settings=_settings(measurements="frontend"))
    assert "**Few pairs:**" not in to_markdown(result)  # 12 pairs a test
    for claim in result["claims"]:
        for test in claim["tests"]:
            test["n_pairs"] = min(test["n_pairs"], 3)
    assert "**Few pairs:** as few as 3 per test" in to_markdown(result)


def test_a_run_of_single_pairs_says_its_tests_could_not_be_judged() -> None:
    """`ablate --seeds 1 --scenarios Office` read "Claim 1: does not reproduce (no
    significant difference)" for every claim with no note: one pair per test has no
    interval and no p-value (the Few-pairs note counts tests of two or more pairs)."""
    from scenarios.ablation import _single_pair_note

    def note(n_pairs: list[int]) -> list[str]:
        return _single_pair_note([{"tests": [{"n_pairs": n} for n in n_pairs]}])

    assert note([2, 3, 0]) == [] and note([0, 0]) == []
    assert note([1, 1, 0])[0].startswith("**One pair:** 2 of the 3 tests have a single pair")
    main = [r for r in _records(ABLATION_FILTERS, {"modified-no-diversified": {"association_accuracy": -0.3}}, seeds=1)
            if r["scenario"] == "A"]
    one = analyse({"main": main, "low_n": [], "poor_images": []}, command="c",
                  settings=_settings(scenarios=["A"], seeds=1))
    text = to_markdown(one)
    assert "**One pair:** " in text and "run two or more seeds" in text
    assert "### Claim 5: does not reproduce (no significant difference)" in text  # the verdicts stay
    full = analyse({"main": _records(ABLATION_FILTERS, {}), "low_n": _records(LOW_N_FILTERS, {}, particles=50),
                    "poor_images": _records(POOR_IMAGES_FILTERS, {})},
                   command="c", settings=_settings(measurements="frontend"))
    assert "**One pair:**" not in to_markdown(full)


def _pairs(reference: str, variant: str, field: str, shift: float) -> list[dict]:
    """Three scenarios x 4 seeds; the variant's ``field`` is the reference's plus ``shift``."""
    rng = np.random.default_rng(0)
    rows = []
    for scenario in ("A", "B", "C"):
        for seed in range(4):
            base = float(rng.uniform(0.2, 0.8))
            for name, value in ((reference, base), (variant, base + shift)):
                rows.append({"scenario": scenario, "filter": name, "seed": seed, "status": "ok", field: value})
    return rows


def test_pairs_backing_a_lower_is_better_claim_are_those_where_the_variant_is_larger() -> None:
    # Claim 6: pairs give lower landmark RMSE (better = -1). Every one of the 12 pairs
    # has the variant 0.2 m worse, so all 12 back the claim (share 1.0, "12/12" in the
    # report); the share of pairs where the variant is *smaller* would be 0.
    test = next(t for t in TESTS if t.field == "landmark_rmse_m" and t.variant == "modified-no-pair")
    assert test.better == -1
    r = paired(_pairs("modified", "modified-no-pair", "landmark_rmse_m", +0.2), test)
    assert (r["n_pairs"], r["verdict"], r["share_backing"]) == (12, "reproduced", 1.0)
    r = paired(_pairs("modified", "modified-no-pair", "landmark_rmse_m", -0.2), test)
    assert (r["verdict"], r["share_backing"]) == ("contradicted", 0.0)


def test_a_test_whose_pairs_all_agree_exactly_has_p_one_not_zero() -> None:
    # Every pair differs by exactly 0 (e.g. map_recall = 1.0 for both filters): CI
    # half-width 0, advantage 0, inconclusive; the p-value is 1 (the documented
    # "below 0.05 exactly when reproduced or contradicted"), never 0.
    test = next(t for t in TESTS if t.field == "association_accuracy")
    r = paired(_pairs(test.reference, test.variant, test.field, 0.0), test)
    assert (r["advantage_mean"], r["advantage_ci95"], r["verdict"]) == (0.0, 0.0, "inconclusive")
    assert r["p_value"] == 1.0
    # The same with a constant nonzero difference: certain, so p = 0 and reproduced.
    r = paired(_pairs(test.reference, test.variant, test.field, -0.1), test)
    assert r["advantage_ci95"] == pytest.approx(0.0, abs=1e-12) and r["verdict"] == "reproduced"
    assert r["p_value"] < 1e-6


def test_a_nonzero_half_width_never_prints_as_zero_in_ablation_md() -> None:
    """On /tmp/c5_36 (36 seeds) the standard PF's NEES-in-bounds cell read "0.01 ± 0.00"
    (0.0051 ± 0.00095) and its final landmark diversity "0.007 ± 0.000" (0.0066 ± 0.00044): a nonzero
    half-width gets the decimals of its first significant digit, the mean with it."""
    from scenarios.ablation import _fmt

    assert _fmt({"n": 108, "mean": 0.0051127, "ci95": 0.00095112}, 2, 108) == "0.0051 ± 0.0010"
    assert _fmt({"n": 108, "mean": 0.0065557, "ci95": 0.00043958}, 3, 108) == "0.0066 ± 0.0004"
    assert _fmt({"n": 36, "mean": 1.0, "ci95": 0.0}, 2, 36) == "1.00 ± 0.00"  # truly no spread
    assert _fmt({"n": 18, "mean": 0.318, "ci95": 0.048}, 3, 18) == "0.318 ± 0.048"
    # The claims' advantage column (4 decimals) likewise; a half-width of rounding noise
    # (every pair differs by the same 0.0003), too small to show at 3 decimals more, keeps
    # the column's 4.
    rng = np.random.default_rng(7)
    for shift, noise, cell in ((-0.0003, 0.0, "| +0.0003 ± 0.0000 |"), (-0.0003, 0.00005, None)):
        main = _records(ABLATION_FILTERS, {"modified-no-diversified": {"association_accuracy": shift}})
        for r in main:
            if r["filter"] == "modified-no-diversified":
                r["association_accuracy"] += noise * float(rng.normal())
        result = analyse({"main": main, "low_n": [], "poor_images": []}, command="c", settings=_settings())
        test = result["claims"][4]["tests"][0]
        lines = to_markdown(result).splitlines()
        row = next(line for line in lines if line.startswith("| diversified association has higher association accuracy |"))
        if cell is None:
            assert 0 < test["advantage_ci95"] < 0.00005  # "± 0.0000" at 4 decimals
            cell = f"| {test['advantage_mean']:+.5f} ± {test['advantage_ci95']:.5f} |"
        assert cell in row, row


def test_the_markdown_names_the_family_holm_adjusted_over() -> None:
    """``holm_adjusted`` leaves out the tests without a p-value (fewer than two pairs), so
    a run whose low-N and poor-images batches gave no pair adjusts over 20 tests, not the
    26 the text claimed; and a not-worse test's p is against its margin."""
    main = _records(ABLATION_FILTERS, {})
    part = analyse({"main": main, "low_n": [], "poor_images": []}, command="c", settings=_settings())
    tests = [t for c in part["claims"] for t in c["tests"]]
    present = [t["p_value"] for t in tests if t["p_value"] is not None]
    assert len(present) == 20 and len(tests) == len(TESTS) == 26
    assert [t["p_holm"] for t in tests if t["p_value"] is not None] == holm_adjusted(present)
    text = " ".join(to_markdown(part).split())
    assert "adjusted over the 20 tests of 26 that had two or more pairs" in text
    assert "adjusted over all 26 tests" not in text
    assert "a *not worse* test's is against its margin, not 0" in text
    # The pooled pairs are not independent draws: the text says so, and where to look.
    assert "take all the pairs as independent" in text and "--by-seed" in text
    full = analyse({"main": main, "low_n": _records(LOW_N_FILTERS, {}, particles=50),
                    "poor_images": _records(POOR_IMAGES_FILTERS, {})}, command="c", settings=_settings())
    assert "adjusted over all 26 tests" in " ".join(to_markdown(full).split())
