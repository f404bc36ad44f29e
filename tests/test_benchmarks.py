"""The benchmark scripts run and write what they promise (a few steps each; no timing
is judged here — speed figures come from running the scripts in full)."""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _benchmark_module(name: str):
    """Import ``benchmarks/<name>.py`` (the folder is not a package)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(script: str, *args: str) -> str:
    done = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / script), *args],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def _refused(script: str, *args: str) -> str:
    """The stderr of ``benchmarks/script args``, which must exit 2 (a usage error) without a traceback."""
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), *args],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    return done.stderr


def test_filter_speed_writes_every_size_and_the_phase_table(tmp_path: Path) -> None:
    out = _run("filter_speed.py", "--steps", "2", "--phases", "--json", str(tmp_path / "f.json"))
    rows = json.loads((tmp_path / "f.json").read_text())["rows"]
    assert [(r["N"], r["M"]) for r in rows] == [(500, 20), (1000, 40), (5000, 40), (1000, 200)]
    for r in rows:
        assert r["ms_per_step"] > 0 and r["reference_ms_per_step"] > 0
        assert math.isclose(r["ratio"], r["ms_per_step"] / r["reference_ms_per_step"])
        assert math.isclose(r["ratio_no_diversity"], r["ms_per_step_no_diversity"] / r["reference_ms_per_step"])
    phases = json.loads((tmp_path / "f.json").read_text())["phases"]
    assert [(p["N"], p["M"]) for p in phases] == [(r["N"], r["M"]) for r in rows]
    for p in phases:
        ms = p["ms_per_step"]
        parts = sum(v for k, v in ms.items() if k != "total")
        assert ms["association"] > 0 and math.isclose(parts, ms["total"], rel_tol=1e-9)
    phase_lines = out.split("by phase")[1].splitlines()
    assert any(line.split()[0] == "association" for line in phase_lines if line.strip())
    total = next(line for line in phase_lines if line.strip().startswith("total"))
    assert all(float(v) > 0 for v in total.split()[1:])


def test_filter_speed_scaling_reports_slopes_and_marginal_ratios(tmp_path: Path) -> None:
    out = _run("filter_speed.py", "--steps", "2", "--scaling", "--json", str(tmp_path / "f.json"))
    series = json.loads((tmp_path / "f.json").read_text())["scaling"]
    assert [(s["axis"], s["fixed"]) for s in series] == [("N", 40), ("M", 1000)]
    for s in series:
        x = np.array(s["sizes"], dtype=float)
        assert np.all(x[1:] == 2 * x[:-1])
        assert list(s["kinds"]) == ["modified", "no-div", "reference"]
        ref = s["kinds"]["reference"]
        for kind in s["kinds"].values():
            t = np.array(kind["ms_per_step"])
            assert t.shape == x.shape and np.all(t > 0)
            np.testing.assert_allclose(kind["doubling_slopes"], np.log2(t[1:] / t[:-1]))
            assert math.isclose(kind["us_per_unit"], 1e3 * (t[-1] - t[-2]) / (x[-1] - x[-2]))
            assert math.isclose(kind["marginal_ratio"], kind["us_per_unit"] / ref["us_per_unit"])
    assert "cost against N at M = 40" in out and "us per landmark at the top" in out


@pytest.mark.parametrize(("script", "args", "message"), [
    ("filter_speed.py", ["--steps", "0"], "argument --steps: expected an integer >= 1, got 0"),
    ("env_speed.py", ["--json", "/nonexistent/x.json"], "is in /nonexistent, which is not an existing folder"),
    ("frontend_accuracy.py", ["--turn-steps", "0"], "argument --turn-steps: expected an integer >= 1"),
    ("frontend_accuracy.py", ["--max-steps", "-3"], "argument --max-steps: expected an integer >= 0, got -3"),
    ("frontend_accuracy.py", ["--gate-px", "-1"], "argument --gate-px: expected a finite number > 0"),
    ("frontend_accuracy.py", ["--min-separation-px", "-1"], "argument --min-separation-px: expected a finite number >= 0"),
    ("frontend_accuracy.py", ["--min-separation-px", "inf"], "argument --min-separation-px: expected a finite number,"),
    ("frontend_blur.py", ["--json", str(ROOT)], "is a folder"),
    ("rescued_associations.py", ["--particles", "5"], "argument --particles: expected an integer >= 10, got 5"),
    ("batch_threads.py", ["--repeats", "0"], "argument --repeats: expected an integer >= 1"),
    ("spurious_detections.py", [str(ROOT), "--json", "/nonexistent/x.json"], "not an existing folder"),
    ("landmark_sightings.py", ["--first-steps", "0"], "argument --first-steps: expected an integer >= 1, got 0"),
    ("landmark_sightings.py", ["--scenarios", "Nope"], "--scenarios: unknown scenario 'Nope'"),
])
def test_benchmark_scripts_refuse_bad_arguments_before_any_work(script: str, args: list, message: str) -> None:
    assert message in _refused(script, *args)


def test_a_non_negative_option_takes_zero_and_refuses_what_is_not_a_finite_number() -> None:
    # frontend_accuracy.py --min-separation-px 0 (benchmarks/README.md: every landmark
    # counted, however crowded) was refused by a positive-only type.
    import argparse

    from scenarios.cli import non_negative_float, positive_float

    assert non_negative_float("0") == 0.0 and non_negative_float("2.5") == 2.5
    for bad in ("-0.5", "nan", "inf", "x"):
        with pytest.raises(argparse.ArgumentTypeError):
            non_negative_float(bad)
    with pytest.raises(argparse.ArgumentTypeError, match="> 0"):
        positive_float("0")


def test_table_columns_are_as_wide_as_their_longest_entry() -> None:
    from scenarios.cli import column_widths

    rows = [{"filter": "modified-no-map-management", "overrides": None}, {"filter": "standard", "overrides": ""}]
    assert column_widths(rows, ("filter", "overrides")) == (26, 24)
    assert column_widths([], ("filter",), least=6) == (6,)


def test_env_speed_writes_its_figures(tmp_path: Path) -> None:
    _run("env_speed.py", "--steps", "5", "--json", str(tmp_path / "e.json"))
    fig = json.loads((tmp_path / "e.json").read_text())
    assert fig["steps_per_s"] > 0 and 0.0 < fig["render_share"] < 1.0
    assert math.isclose(fig["ratio"], fig["reference_steps_per_s"] / fig["steps_per_s"])


def test_frontend_accuracy_writes_its_figures(tmp_path: Path) -> None:
    # 20 steps after the reset frame.
    _run("frontend_accuracy.py", "--scenarios", "Office", "--max-steps", "20", "--json", str(tmp_path / "a.json"))
    fig = json.loads((tmp_path / "a.json").read_text())
    assert 0.0 <= fig["recall"] <= 1.0 and 0.0 <= fig["precision"] <= 1.0
    assert fig["frames"] == 21 and fig["bearing_rms_px"] >= 0.0
    assert math.isclose(fig["bearing_rms_over_sigma"], fig["bearing_rms_px"] / 0.5)
    autocorr = fig["bearing_error_autocorrelation"]
    assert list(autocorr) == ["1", "2", "5", "10", "20", "40"]
    # 21 frames: lags 1 to 10 have pairs; lag 40 has none.
    assert all(-1.0 <= autocorr[lag] <= 1.0 for lag in ("1", "2", "5", "10"))
    assert math.isnan(autocorr["40"])


def test_lagged_errors_pairs_a_landmark_with_itself_lag_frames_later() -> None:
    module = _benchmark_module("frontend_accuracy")
    frames = np.array([2, 0, 1, 0, 2])
    ids = np.array([7, 7, 7, 9, 9])
    errors = np.array([3.0, 1.0, 2.0, 4.0, 5.0])
    earlier, later = module.lagged_errors(frames, ids, errors, 1)
    assert earlier.tolist() == [1.0, 2.0] and later.tolist() == [2.0, 3.0]
    earlier, later = module.lagged_errors(frames, ids, errors, 2)
    assert earlier.tolist() == [1.0, 4.0] and later.tolist() == [3.0, 5.0]
    assert module.lagged_errors(frames, ids, errors, 3)[0].size == 0


def test_rescued_associations_splits_the_modified_pf_without_changing_its_episodes(tmp_path: Path) -> None:
    from scenarios.runner import EpisodeSpec, run_episode

    _run("rescued_associations.py", "--scenarios", "Office", "--seeds", "2", "--particles", "50",
         "--max-steps", "80", "--jobs", "1", "--json", str(tmp_path / "r.json"))
    episodes = json.loads((tmp_path / "r.json").read_text())["episodes"]
    by = {(e["drop"], e["seed"]): e for e in episodes}
    assert len(by) == 12 and all(e["status"] == "ok" for e in episodes)
    for seed in (0, 1):
        assert by["none", seed]["rescued"] > 0 and by["none", seed]["dropped"] == 0
        assert by["all", seed]["dropped"] == by["all", seed]["rescued"]
        assert by["wrong", seed]["dropped"] == by["wrong", seed]["rescued"] - by["wrong", seed]["rescued_right"]
        assert by["right", seed]["dropped"] == by["right", seed]["rescued_right"]
        # By the filter's landmark age: some but not all; fewer past 10 s than past 3 s.
        assert 0 < by["over 3 s", seed]["dropped"] < by["over 3 s", seed]["rescued"]
    assert sum(by["over 10 s", s]["dropped"] for s in (0, 1)) < sum(by["over 3 s", s]["dropped"] for s in (0, 1))
    # Every rescue lands in one age bin (or has no age), whatever was dropped.
    for e in episodes:
        assert sum(cell[1] for row in e["rescued_by_age"] for cell in row) == e["rescued"]
        assert sum(cell[0] for row in e["rescued_by_age"] for cell in row) == e["rescued_right"]
    by_age = json.loads((tmp_path / "r.json").read_text())["by_age"]
    assert [r["age"] for r in by_age] == ["young (< 3 s)", "3-10 s", "over 10 s", "no age"]
    assert all(sum(n for _, n in e["others_by_age"]) > 0 for e in episodes)
    assert all(0 <= r["other_right"] <= r["other_associations"] for r in by_age)
    assert sum(r["other_associations"] for r in by_age) == sum(n for s in (0, 1) for _, n in by["none", s]["others_by_age"])
    assert sum(r["rescued"] for r in by_age) == sum(by["none", s]["rescued"] for s in (0, 1))
    assert all(r["rescued"] == sum(c["rescued"] for c in r["by_filter_landmark_age"]) for r in by_age)
    # Dropping nothing is the modified PF; dropping all is modified-no-rescue, to the last digit.
    for drop, name in (("none", "modified"), ("all", "modified-no-rescue")):
        record, _ = run_episode(EpisodeSpec(scenario="Office", filter=name, seed_index=1, particles=50, max_steps=80))
        assert record["position_rmse_m"] == by[drop, 1]["position_rmse_m"]


def test_batch_threads_times_both_kinds_on_identical_scores(tmp_path: Path) -> None:
    out = _run("batch_threads.py", "--scenarios", "Corridor", "--max-steps", "8", "--particles", "20",
               "--jobs", "1", "--repeats", "1", "--json", str(tmp_path / "b.json"))
    result = json.loads((tmp_path / "b.json").read_text())
    assert result["episodes"] == 2 and result["jobs"] == 1
    assert len(result["capped_s"]) == len(result["default_s"]) == 1
    assert math.isclose(result["ratio"], result["default_s"][0] / result["capped_s"][0])
    assert set(result["ms_per_step"]) == {"capped", "default"}
    assert "scores identical" in out


def test_rescues_are_binned_by_the_age_of_their_detection_in_the_log() -> None:
    ra = _benchmark_module("rescued_associations")
    det_step = np.array([0, 0, 3, 3, 3, 7])
    age_s = np.array([np.nan, np.nan, 0.2, 3.0, 12.5, 9.9])  # exactly on an edge goes to the bin above
    # (step, detection in its frame, right, the filter landmark's age)
    rescues = [(3, 0, True, 0.2), (3, 1, False, 3.0), (3, 2, True, 0.5), (7, 0, True, 9.9), (0, 1, False, 12.0)]
    table = ra.rescues_by_age(rescues, det_step, age_s)
    # Rows: true landmark young, 3-10 s, over 10 s, no age; columns: the filter landmark's age.
    assert table == [
        [[1, 1], [0, 0], [0, 0]],
        [[0, 0], [1, 2], [0, 0]],
        [[1, 1], [0, 0], [0, 0]],
        [[0, 0], [0, 0], [0, 1]],
    ]
    # Bin -1 (no age) is the table's last row.
    assert ra.age_bins(np.array([0.0, 2.9, 3.0, 10.0, np.nan]), ra.AGE_EDGES_S).tolist() == [0, 0, 1, 2, -1]


def test_the_other_associations_are_the_logs_associations_less_the_rescues_by_age() -> None:
    ra = _benchmark_module("rescued_associations")
    det_step = np.array([0, 0, 3, 3, 3, 7, 7])
    # Outcomes: right, wrong, right, new copy, none live, right, ambiguous.
    outcome = np.array([0, 1, 0, 4, 2, 0, 5])
    age_s = np.array([np.nan, 12.0, 0.2, 3.0, 12.5, 9.9, 1.0])
    rescues = [(3, 0, True, 0.2), (7, 0, True, 9.9)]  # detections 2 and 5
    # Rows: young, 3-10 s, over 10 s, no age; [right, associations].
    assert ra.others_by_age(rescues, det_step, outcome, age_s) == [[0, 0], [0, 0], [0, 2], [1, 1]]
    assert ra.others_by_age([], det_step, outcome, age_s) == [[1, 1], [1, 1], [0, 2], [1, 1]]


def test_recorded_rescues_are_the_logs_associations_and_the_age_rule_drops_by_the_landmarks_creation() -> None:
    from scenarios.runner import EpisodeSpec, run_wrapped_episode
    from scenarios.scoring import detection_outcomes

    ra = _benchmark_module("rescued_associations")
    spec = EpisodeSpec(scenario="Office", filter="modified", seed_index=0, particles=50, max_steps=80)
    _, log, pf = run_wrapped_episode(spec, lambda filt, rng: ra.TruthSplitFilter(filt, rng, "none"))
    outcome, age_s = detection_outcomes(log)
    # The rescues and the other associations are every association of the log.
    others = ra.others_by_age(pf.rescues, log["det_step"], outcome, age_s)
    assert sum(n for _, n in others) + len(pf.rescues) == np.isin(outcome, (0, 1, 2)).sum()
    steps = np.array([u for u, *_ in pf.rescues])
    index = np.searchsorted(log["det_step"], steps) + np.array([k for _, k, _, _ in pf.rescues])
    assert steps.size and np.array_equal(log["det_step"][index], steps)
    assert np.all(outcome[index] < 3)  # each an association in the log: right, wrong or none live
    assert np.array_equal(outcome[index] == 0, [r for _, _, r, _ in pf.rescues])

    class Probe(ra.TruthSplitFilter):
        """Notes the id of the landmark each rescue went to and whether it was dropped."""

        def _rescued_to_drop(self, frame, rescued, cand):
            chosen = super()._rescued_to_drop(frame, rescued, cand)
            ids = self._state.ids[cand[frame.landmark[rescued]]]
            ages = self._landmark_age_s(frame, rescued, cand)
            self.probe.extend((self._step, int(i), bool(np.isin(k, chosen)), a) for k, i, a in zip(rescued, ids, ages))
            return chosen

    def probe(filt, rng):
        made = Probe(filt, rng, "over 3 s")
        made.probe = []
        return made

    _, log, pf = run_wrapped_episode(spec, probe)
    created = dict(zip(log["created_id"].tolist(), log["created_step"].tolist()))
    # Dropped exactly when the landmark was created 3 s (30 steps of 0.1 s) or more before.
    ages = np.array([step - created[lid] for step, lid, _, _ in pf.probe]) * float(log["dt_s"])
    np.testing.assert_allclose([a for *_, a in pf.probe], ages, rtol=0, atol=1e-12)  # the filter's own reckoning
    dropped = np.array([d for _, _, d, _ in pf.probe])
    assert dropped.any() and not dropped.all()
    np.testing.assert_array_equal(dropped, ages >= 3.0 - 1e-9)


def test_rescued_associations_takes_one_seed_and_names_bad_arguments() -> None:
    out = _run("rescued_associations.py", "--scenarios", "Corridor", "--seeds", "1", "--particles", "30",
               "--max-steps", "15", "--jobs", "1")
    assert "n/a (" in out  # one pair: no interval
    for args, message in ((["--scenarios", "Ofice"], "unknown scenario 'Ofice'"), (["--seeds", "0"], "--seeds: expected an integer >= 1"),
                          (["--filters", "nne"], "--filters: expected names of none, wrong, right, all")):
        assert message in _refused("rescued_associations.py", *args)
    # --filters picks the variants; the one dropping nothing runs always, first.
    out = _run("rescued_associations.py", "--scenarios", "Corridor", "--seeds", "1", "--particles", "30",
               "--max-steps", "15", "--jobs", "1", "--filters", "over 3 s,all")
    assert [line.split()[0] for line in out.splitlines()[1:4]] == ["none", "over", "all"]
    assert "the same episodes' other associations" in out


def test_pair_resolution_reads_each_pairs_outcome_from_a_scripted_log() -> None:
    from scenarios.episode_log import EpisodeLog

    from scenarios.scoring import pair_outcomes, pair_right_kept

    pr = _benchmark_module("pair_resolution")
    i64 = lambda *v: np.array(v, dtype=np.int64)  # noqa: E731
    log = EpisodeLog(arrays={
        "true_pose": np.zeros((10, 3)), "dt_s": np.asarray(0.1),
        # true ranges from the origin: 3 m (nearer the 2 m guess), 5.5 m (the 6 m one), 1 m
        "true_landmark_ids": i64(7, 8, 9), "true_landmark_positions": np.array([[3.0, 0.0], [5.5, 0.0], [0.0, 1.0]]),
        # new-landmark decisions: 7 and 8 at row 1, a spurious edge at 2, 9 at 3 and again at 4
        "det_step": i64(1, 1, 2, 3, 4), "det_true_id": i64(7, 8, -1, 9, 9), "det_association": i64(-1, -1, -1, -1, -1),
        "created_step": i64(1, 1, 1, 1, 2, 2, 3, 3, 4, 4), "created_id": i64(0, 1, 2, 3, 4, 5, 6, 7, 8, 9),
        # 7's far member goes (right kept); 8's far member, the right one, goes; 9's first pair
        # both at once; the last pair stays
        "deleted_step": i64(5, 6, 7, 7), "deleted_id": i64(1, 3, 6, 7),
    })  # fmt: skip
    out = pair_outcomes(log, (2.0, 6.0))
    assert [(p["outcome"], p["truth"]) for p in out] == [
        ("right kept", "near"), ("wrong kept", "far"), ("both", "near"), ("unresolved", "near")]
    np.testing.assert_allclose([p["true_range_m"] for p in out], [3.0, 5.5, 1.0, 1.0])
    assert [p["resolved_after_s"] for p in out][3] is None
    np.testing.assert_allclose([p["resolved_after_s"] for p in out][:3], [0.4, 0.5, 0.4])
    assert pair_right_kept(out) == 0.5
    log.arrays["pair_ranges_m"] = np.array([2.0, 6.0])  # as the runner logs them
    assert pair_outcomes(log) == out
    log.arrays["pair_ranges_m"] = np.array([0.5, 4.0])  # now 3 m is nearer the far guess; 1 m still near
    assert [p["truth"] for p in pair_outcomes(log)] == ["far", "far", "near", "near"]
    rows = pr.summarise([({"folder": "runs", "filter": "modified", "particles": 50, "overrides": ""}, out)])
    assert rows[0]["pairs"] == 4 and rows[0]["shares"]["unresolved"] == 0.25
    assert rows[0]["right_kept_of_resolved"]["all"]["mean"] == 0.5  # one of the two resolved pairs


def test_pair_resolution_runs_on_a_results_folder(tmp_path: Path) -> None:
    from scenarios.batch import BatchSpec, run_batch

    run_batch(BatchSpec(scenarios=("Corridor",), filters=("modified", "standard"), seeds=1, particles=30, max_steps=60),
              tmp_path / "runs", jobs=1, progress=False)
    out = _run("pair_resolution.py", str(tmp_path / "runs"), "--json", str(tmp_path / "p.json"))
    rows = json.loads((tmp_path / "p.json").read_text())["filters"]
    assert [r["filter"] for r in rows] == ["modified"]  # the standard PF makes no pairs
    assert rows[0]["pairs"] > 0 and math.isclose(sum(rows[0]["shares"].values()), 1.0)
    assert "right kept of resolved" in out
    assert "holds no episodes.jsonl" in _refused("pair_resolution.py", str(tmp_path))


def test_association_ages_bins_each_decision_by_its_age_edges_going_up() -> None:
    aa = _benchmark_module("association_ages")
    right = np.array([True, False, True, True, False])
    age_s = np.array([0.5, 1.0, 3.0, np.nan, 12.0])  # exactly on an edge goes to the bin above
    assert aa.shares_by_age(right, age_s, (0.0, 1.0, 3.0, 10.0)) == [
        (1, 1), (0, 1), (1, 1), (0, 1),  # 0-1, 1-3, 3-10, over 10 s
        (1, 2),  # young: under 3 s
        (3, 5),  # all, the unaged one included
    ]
    assert aa.bin_labels((0.0, 1.0, 3.0, 10.0)) == ["0-1 s", "1-3 s", "3-10 s", "over 10 s"]
    # Two episodes, two rows: the second row has no reference decision in episode 1.
    rows = aa.paired_rows([[(3, 4), (1, 2)], [(1, 1), (2, 2)]], [[(1, 4), (0, 0)], [(1, 2), (1, 2)]], ["a", "b"])
    assert rows[0]["pairs"] == 2 and rows[0]["variant_larger"] == 2 and rows[0]["variant_decisions"] == 5
    assert math.isclose(rows[0]["difference"], ((0.75 - 0.25) + (1.0 - 0.5)) / 2)
    assert rows[1]["pairs"] == 1 and math.isclose(rows[1]["difference"], 0.5) and rows[1]["ci95"] is None
    # Outcomes by age: counts per outcome in each bin, then shares paired between filters.
    size = len(aa.DETECTION_OUTCOMES)
    outcome = np.array([0, 1, 5, 4, 2])
    counts = aa.outcomes_by_age(outcome, age_s, (0.0, 1.0, 3.0, 10.0))
    assert [np.flatnonzero(c).tolist() for c in counts] == [[0], [1], [5], [2], [0, 1], [0, 1, 2, 4, 5]]
    assert all(c.shape == (size,) for c in counts) and counts[-1].sum() == 5
    # Variant: 3 right, 1 wrong, 1 ambiguous of 5; reference: 1 right, 1 ambiguous of 2.
    ours, theirs = [np.array([3, 1, 0, 0, 0, 1, 0])], [np.array([1, 0, 0, 0, 0, 1, 0])]
    assert size == 7
    rows = aa.paired_outcome_rows([ours], [theirs], ["a"])
    assert [r["outcome"] for r in rows] == list(aa.DETECTION_OUTCOMES)
    assert math.isclose(rows[0]["difference"], 0.6 - 0.5) and math.isclose(rows[5]["difference"], 0.2 - 0.5)
    assert [r["variant_larger"] for r in rows] == [1, 1, 0, 0, 0, 0, 0]
    assert rows[0]["variant_detections"] == 5 and rows[0]["pairs"] == 1  # every detection, undecided too
    # Heading against share: rank correlation of the two paired differences, per row.
    errors = np.array([2.0, 4.0, 1.0, 3.0, 6.0])
    assert aa.sums_by_age(errors, age_s, (0.0, 1.0, 3.0, 10.0)) == [
        (2.0, 1), (4.0, 1), (1.0, 1), (6.0, 1), (6.0, 2), (16.0, 5)]
    x_v = [[(3.0, 1)], [(5.0, 1)], [(4.0, 2)], [(1.0, 1)]]  # heading differences 2, 4, 1, 0 ...
    x_r = [[(1.0, 1)], [(1.0, 1)], [(2.0, 2)], [(1.0, 1)]]
    y_v = [[(1, 2)], [(0, 2)], [(3, 4)], [(2, 2)]]  # ... share differences -0.25, -1, 0, +0.25
    y_r = [[(3, 4)], [(1, 1)], [(3, 4)], [(3, 4)]]
    (c,) = aa.paired_correlations(x_v, x_r, y_v, y_r, ["a"])
    assert c["pairs"] == 4 and math.isclose(c["rho"], -1.0) and c["p_holm"] == c["p"]
    # Holm over the rows that have a p: two rows of the same p each get twice it; a third
    # row, its heading difference constant (0), has neither.
    three_rows = [e * 3 for e in x_v], [e * 3 for e in x_r], [e * 3 for e in y_v], [e * 3 for e in y_r]
    x_v3 = [row[:2] + [(1.0, 1)] for row in three_rows[0]]
    a, b, none = aa.paired_correlations(x_v3, *three_rows[1:], ["a", "b", "c"])
    assert none["rho"] is None and none["p_holm"] is None
    assert a["p"] == c["p"] and math.isclose(a["p_holm"], min(1.0, 2 * c["p"])) and b["p_holm"] == a["p_holm"]
    # Those p are 0 (rho -1 exactly), which any factor keeps 0: two rows of p 0.104 and
    # 0.037 (rho 0.8 and 0.9 over five pairs), the smaller doubled, the larger its own.
    x_v5, zeros = [[(float(k), 1)] * 2 for k in range(1, 6)], [[(0.0, 1)] * 2] * 5
    y_v5 = [[(float(ya), 1), (float(yb), 1)] for ya, yb in zip((1, 3, 2, 5, 4), (1, 2, 3, 5, 4))]
    a5, b5 = aa.paired_correlations(x_v5, zeros, y_v5, zeros, ["a", "b"])
    assert (round(a5["rho"], 6), round(b5["rho"], 6)) == (0.8, 0.9)
    assert math.isclose(b5["p_holm"], 2 * b5["p"]) and a5["p_holm"] == a5["p"] > b5["p_holm"]
    # Too few pairs, or a constant difference: no correlation.
    assert aa.paired_correlations(x_v[:2], x_r[:2], y_v[:2], y_r[:2], ["a"])[0]["rho"] is None
    assert aa.paired_correlations(x_r, x_r, y_v, y_r, ["a"])[0]["rho"] is None


def test_heading_errors_are_wrapped_and_read_at_each_detections_row() -> None:
    aa = _benchmark_module("association_ages")
    log = {"est_pose": np.array([[0.0, 0.0, np.radians(179.0)], [0.0, 0.0, 0.1]]),
           "true_pose": np.array([[0.0, 0.0, np.radians(-179.0)], [0.0, 0.0, 0.3]]), "det_step": np.array([0, 0, 1])}
    assert np.allclose(aa.heading_errors_deg(log), [2.0, 2.0, np.degrees(0.2)])


def test_association_ages_runs_on_a_results_folder_and_agrees_with_the_records(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    from scenarios.batch import BatchSpec, run_batch
    from scenarios.result_store import load_jsonl

    run_batch(BatchSpec(scenarios=("Corridor",), filters=("modified", "modified-no-diversified"), seeds=1, particles=30,
                        max_steps=80), tmp_path / "runs", jobs=1, progress=False)
    out = _run("association_ages.py", str(tmp_path / "runs"), "--outcomes", "--heading", "--json",
               str(tmp_path / "a.json"))
    data = json.loads((tmp_path / "a.json").read_text())
    assert data["episodes"] == 1 and "young (< 3 s)" in out and "associated wrong" in out
    assert "heading error at the decisions" in out
    # Per filter, the shares of the decisions' outcomes give the share of right decisions.
    aa_decisions = ("associated right", "associated wrong", "associated, none live", "new right", "new copy")
    shares = {(r["age"], r["outcome"]): r for r in data["outcome_rows"]}
    for side in ("variant_mean", "reference_mean"):
        right, decided = (sum(shares["all", o][side] for o in names) for names in (
            ("associated right", "new right"), aa_decisions))
        assert math.isclose(right / decided, {r["age"]: r for r in data["rows"]}["all"][side])
    by_age = {r["age"]: r for r in data["rows"]}
    records = {r["filter"]: r for r in load_jsonl(tmp_path / "runs" / "episodes.jsonl")}
    # The heading error over all decisions, recomputed from each log by its own route.
    from scenarios.episode_log import EpisodeLog
    from scenarios.scoring import detection_outcomes

    heading = {r["age"]: r for r in data["heading_rows"]}["all"]
    for side, name in (("variant_mean", "modified"), ("reference_mean", "modified-no-diversified")):
        log = EpisodeLog.load(tmp_path / "runs" / records[name]["log"])
        rows = log["det_step"][detection_outcomes(log)[0] < 5]  # the decisions' steps
        est, true = log["est_pose"][rows, 2], log["true_pose"][rows, 2]
        error = np.degrees(np.abs(np.angle(np.exp(1j * (est - true)))))
        assert rows.size and math.isclose(heading[side], error.mean())
    assert heading["variant_decisions"] == by_age["all"]["variant_decisions"]
    for row, field in (("young (< 3 s)", "association_accuracy_young"), ("all", "association_accuracy")):
        assert math.isclose(by_age[row]["variant_mean"], records["modified"][field])
        assert math.isclose(by_age[row]["reference_mean"], records["modified-no-diversified"][field])
    for args, message in (
        (["--reference", "standard"], "no episode that both modified and standard ran"),
        (["--edges", "1,3"], "--edges must start at 0 and rise"),
        (["--edges", "0,x"], "--edges must be comma-separated numbers"),
        (["--variant", "modified-no-diversified"], "name the same filter"),
    ):
        assert message in _refused("association_ages.py", str(tmp_path / "runs"), *args)
    # One episode has no rho; given one (a p of 0.01 that Holm makes 0.06), each heading row
    # prints and writes the p and the adjusted p, not the p twice.
    aa = _benchmark_module("association_ages")
    real = aa.paired_correlations

    def with_p(*args):
        return [{**c, "rho": 0.5, "p": 0.01, "p_holm": 0.06} for c in real(*args)]

    monkeypatch.setattr(aa, "paired_correlations", with_p)
    capsys.readouterr()
    aa.main([str(tmp_path / "runs"), "--heading", "--json", str(tmp_path / "p.json")])
    assert "+0.50 (0.01, 0.06)" in capsys.readouterr().out
    written = json.loads((tmp_path / "p.json").read_text())["heading_rows"]
    assert {(r["share_difference_p"], r["share_difference_p_holm"]) for r in written} == {(0.01, 0.06)}
    # A log without an array the reading needs is named with the array.
    log_path = tmp_path / "runs" / records["modified"]["log"]
    log = EpisodeLog.load(log_path)
    EpisodeLog({k: v for k, v in log.arrays.items() if k != "det_association"}, log.meta).save(log_path)
    assert f"episode log {log_path}: episode log has no array 'det_association'" in _refused(
        "association_ages.py", str(tmp_path / "runs"))


def test_frontend_blur_reports_every_setting_both_front_ends_and_the_staircase(tmp_path: Path) -> None:
    out = _run("frontend_blur.py", "--edges", "3", "--json", str(tmp_path / "b.json"))
    data = json.loads((tmp_path / "b.json").read_text())
    rows = data["rows"]
    assert [(r["noise_std"], r["blur_px"]) for r in rows] == [(n, b) for n in (2.0, 16.0)
                                                             for b in (0.0, 2.0, 4.0, 8.0, 12.0, 16.0, 24.0, 33.0)]
    sharp = [r for r in rows if r["blur_px"] == 0.0]
    for suffix in ("", "_merge_ramps"):
        assert all(r["detections_per_edge_mean" + suffix] == 1.0 and r["missed" + suffix] == 0.0 for r in sharp)
        assert all(r["column_rms_px" + suffix] < r["reported_sigma_px"] for r in sharp)
    # The limit and the option against it: 16 px of blur at noise 2.
    blurred = next(r for r in rows if (r["noise_std"], r["blur_px"]) == (2.0, 16.0))
    assert blurred["detections_per_edge_mean"] > 2.0 and blurred["detections_per_edge_mean_merge_ramps"] == 1.0
    stairs = {r["front_end"]: r["kept_apart_of_10"] for r in data["staircase"]}
    assert set(stairs) == {"default", "merge_ramps", "merge_ramps floor 0.6"}
    assert stairs["default"][1:] == [10, 10, 10, 10]  # 3-6 px apart
    assert {r["scenario"] for r in data["shipped_blur"]} == {"Office", "Office-images-x4", "Office-images-x8"}
    assert "blur length of the shipped scenarios" in out


def test_pair_convergence_pairs_both_readings_and_agrees_with_the_records(tmp_path: Path) -> None:
    from scenarios.batch import BatchSpec, run_batch
    from scenarios.result_store import load_jsonl

    runs = tmp_path / "runs"
    run_batch(BatchSpec(scenarios=("Corridor",), filters=("modified", "modified-no-pair"), seeds=1, particles=30,
                        max_steps=80), runs, jobs=1, progress=False)
    out = _run("pair_convergence.py", str(runs), "--json", str(tmp_path / "c.json"))
    rows = {(r["age_s"], r["reading"]): r for r in json.loads((tmp_path / "c.json").read_text())["rows"]}
    assert set(rows) == {(a, k) for a in (1.0, 3.0) for k in ("every member", "best of pair")}
    assert "best of pair" in out
    records = {r["filter"]: r for r in load_jsonl(runs / "episodes.jsonl")}
    for age in (1.0, 3.0):
        field = f"landmark_error_{age:g}s_m"
        every, best = rows[(age, "every member")], rows[(age, "best of pair")]
        assert every["pairs"] == 1 and math.isclose(every["variant_mean"], records["modified"][field])
        assert math.isclose(every["reference_mean"], records["modified-no-pair"][field])
        # Without pairs each landmark is its own best; with them the better member can only help.
        assert math.isclose(best["reference_mean"], every["reference_mean"])
        assert best["variant_mean"] <= every["variant_mean"] + 1e-12
    for args, message in (
        (["--reference", "standard"], "--reference 'standard' is not a filter of"),
        (["--variant", "modified-no-pair"], "name the same filter"),
    ):
        assert message in _refused("pair_convergence.py", str(runs), *args)
    assert "episodes.jsonl not found" in _refused("pair_convergence.py", str(tmp_path))


def test_spurious_detections_pools_and_averages_the_shares() -> None:
    sd = _benchmark_module("spurious_detections")
    record = {"folder": "runs", "filter": "modified", "particles": 30}
    episodes = [(record, {"detections": 10, "spurious": 5, "quality": np.array([0.5, 0.9])}),
                (record, {"detections": 30, "spurious": 3, "quality": np.array([0.8])}),
                ({**record, "filter": "standard"}, {"detections": 4, "spurious": 0, "quality": None})]
    rows = {r["filter"]: r for r in sd.summarise(episodes)}
    mod = rows["modified"]
    assert (mod["episodes"], mod["detections"], mod["spurious"]) == (2, 40, 8)
    assert math.isclose(mod["pooled_share"], 0.2) and math.isclose(mod["mean_share"], 0.3)
    assert math.isclose(mod["median_quality_associated"], 0.8)
    assert rows["standard"]["mean_share"] == 0.0 and rows["standard"]["median_quality_associated"] is None


def test_spurious_detections_finds_none_in_the_oracles_detections(tmp_path: Path) -> None:
    from scenarios.batch import BatchSpec, run_batch

    for source in ("frontend", "oracle"):
        run_batch(BatchSpec(scenarios=("Office",), filters=("standard",), seeds=1, particles=20, max_steps=60,
                            source=source), tmp_path / source, jobs=1, progress=False)
    _run("spurious_detections.py", str(tmp_path / "frontend"), str(tmp_path / "oracle"), "--json", str(tmp_path / "s.json"))
    rows = {r["source"]: r for r in json.loads((tmp_path / "s.json").read_text())["groups"]}
    assert rows["oracle"]["detections"] > 0 and rows["oracle"]["spurious"] == 0
    # The front-end's false edges (5 of 869 detections in these 60 steps).
    assert 0 < rows["frontend"]["spurious"] < 0.05 * rows["frontend"]["detections"]
    assert "holds no episodes.jsonl" in _refused("spurious_detections.py", str(tmp_path))
    log = next((tmp_path / "oracle" / "logs").iterdir())
    log.write_bytes(log.read_bytes()[:100])  # a log cut short
    assert f"episode log {log} is not a readable .npz" in _refused("spurious_detections.py", str(tmp_path / "oracle"))


def test_map_deletions_counts_landmarks_deleted_in_the_update_that_associated_them(tmp_path: Path) -> None:
    from filter.map_management import ruin_probability
    from scenarios.episode_log import EpisodeLog

    md = _benchmark_module("map_deletions")
    # Rows 3 and 5: landmark 7 is associated at row 3 (Q 0.4) and deleted there; landmark 8 is
    # deleted at row 5, associated only at row 4; landmark 9 is deleted unseen.
    log = EpisodeLog(arrays={
        "det_step": np.array([3, 3, 4, 5]), "det_association": np.array([7, -1, 8, -2]),  # < 0: not associated
        "det_quality": np.array([0.4, np.nan, 0.9, np.nan]),
        "deleted_step": np.array([3, 5, 5]), "deleted_id": np.array([7, 8, 9]),
    }, meta={})
    counts = md.episode_deletions(log)
    assert counts == {"deletions": 3, "hit_quality": [0.4]}
    record = {"folder": "runs", "filter": "modified", "particles": 30}
    rows = md.summarise([(record, counts), (record, {"deletions": 1, "hit_quality": [0.9]})], ceiling=0.5)
    assert (rows[0]["deletions"], rows[0]["deleted_when_associated"], rows[0]["below_ceiling"]) == (4, 2, 1)
    # With the defaults (p = 0.9 Q, threshold 0.9, K = 10) capital 1 is ruined below Q = 0.556.
    ceiling = md.ruin_ceiling_quality()
    assert 0.55 < ceiling < 0.56
    assert ruin_probability(1, 10, 0.9 * (ceiling - 1e-6)) > 0.9 >= ruin_probability(1, 10, 0.9 * (ceiling + 1e-6))
    assert math.isclose(rows[0]["pooled_share"], 0.5) and math.isclose(rows[0]["mean_share"], (1 / 3 + 1) / 2)
    assert math.isclose(rows[0]["median_quality"], 0.65)
    # On a results folder, and a folder that is none.
    (tmp_path / "logs").mkdir()
    (tmp_path / "logs" / "e.npz").write_bytes(log.to_bytes())
    (tmp_path / "episodes.jsonl").write_text(json.dumps({**record, "scenario": "Office", "seed": 0, "status": "ok",
                                                         "log": "logs/e.npz"}) + "\n")
    out = _run("map_deletions.py", str(tmp_path), "--json", str(tmp_path / "d.json"))
    assert json.loads((tmp_path / "d.json").read_text())["groups"][0]["deleted_when_associated"] == 1
    assert "just associated" in out
    assert "holds no episodes.jsonl" in _refused("map_deletions.py", str(tmp_path / "logs"))


def test_the_documented_phase_table_has_the_rows_filter_speed_prints() -> None:
    """benchmarks/README.md's ``--phases`` table names its rows as the script prints them,
    in its order (it had merged two, left one out and reordered them)."""
    labels = [label for label, _, _ in _benchmark_module("filter_speed").PHASES] + ["other", "total"]
    readme = (ROOT / "benchmarks" / "README.md").read_text(encoding="utf-8")
    table = readme[readme.index("| phase | 500, 20 |"):].split("\n\n")[0].splitlines()[2:]
    assert [row.split("|")[1].split(" (")[0].strip() for row in table] == labels


def test_landmark_sightings_counts_what_the_env_reports_along_the_route(tmp_path: Path) -> None:
    """The counts equal an independent drive of the route: the env's visible landmarks
    depend on the true pose alone, which the route controller sets whatever the noise."""
    from envs import BearingSlamEnv
    from envs.camera import CameraModel
    from scenarios.route import RouteController

    rows = _benchmark_module("landmark_sightings").main(["--scenarios", "Office", "--max-steps", "40", "--first-steps", "10",
                                             "--range-steps", "30", "--json", str(tmp_path / "s.json")])
    assert json.loads((tmp_path / "s.json").read_text())["rows"] == rows
    (row,) = rows
    env = BearingSlamEnv("Office")
    controller = RouteController(env.scenario)
    _, info = env.reset(seed=123)
    frames = [info]
    for _ in range(40):
        info = env.step(controller.action(info["pose"]))[4]
        frames.append(info)
    assert row["frames"] == 41 and row["sightings"] == sum(f["visible_ids"].size for f in frames)
    assert row["edgeless"] == sum(int(np.sum(f["visible_contrast"] == 0)) for f in frames)
    assert row["sightings_first"] == sum(f["visible_ids"].size for f in frames[:11])
    camera: CameraModel = env.camera
    refused = [int(np.sum(~camera.sees(f["visible_bearings_rad"], f["visible_ranges_m"] ** 2))) for f in frames[:31]]
    assert row["refused_by_sees"] == sum(refused)
    assert row["oracle_detections"] == row["sightings"]  # the oracle detects every visible landmark
    env.close()


def test_new_landmark_blocks_counts_the_rule_on_the_episodes_the_override_runs(tmp_path: Path) -> None:
    from filter.interface import NEW_LANDMARK
    from scenarios.runner import EpisodeSpec, run_episode

    _run("new_landmark_blocks.py", "--scenarios", "Loop", "--filters", "modified", "--seeds", "2", "--particles", "50",
         "--max-steps", "300", "--jobs", "1", "--json", str(tmp_path / "b.json"))
    result = json.loads((tmp_path / "b.json").read_text())
    by = {e["seed"]: e for e in result["episodes"]}
    assert set(by) == {0, 1} and all(e["status"] == "ok" for e in by.values())
    assert by[1]["blocked"] > 0  # the rule fired (10 times when written)
    (row,) = result["summary"]
    assert row["blocked"] == sum(e["blocked"] for e in by.values())
    assert row["blocked_share"] == row["blocked"] / (row["blocked"] + sum(e["new_landmark_decisions"] for e in by.values()))
    # Counting changes nothing: the episode is the --set new_landmark_test=all one.
    spec = EpisodeSpec(scenario="Loop", filter="modified", seed_index=1, particles=50, max_steps=300,
                       overrides=(("new_landmark_test", "all"),))
    record, log = run_episode(spec)
    assert record["position_rmse_m"] == by[1]["position_rmse_m"]
    assert int((log["det_association"] == NEW_LANDMARK).sum()) == by[1]["new_landmark_decisions"]
    assert "unknown scenario 'Lop'" in _refused("new_landmark_blocks.py", "--scenarios", "Lop")
    assert "--filters: expected names of standard, modified, got 'fastslam2'" in _refused(
        "new_landmark_blocks.py", "--filters", "fastslam2")


def test_duplicate_origins_classifies_every_second_copy_without_changing_the_episode(tmp_path: Path) -> None:
    from scenarios.runner import EpisodeSpec, run_episode

    out = _run("duplicate_origins.py", "--scenarios", "Office", "--seeds", "1", "--particles", "50",
               "--max-steps", "200", "--jobs", "1", "--json", str(tmp_path / "d.json"))
    result = json.loads((tmp_path / "d.json").read_text())
    by = {e["filter"]: e for e in result["episodes"]}
    assert set(by) == {"standard", "modified"} and all(e["status"] == "ok" for e in by.values())
    for name, e in by.items():
        # The counts add up, and the second copies are the scorer's wrong new-landmark decisions.
        assert e["first_copy_births"] + e["spurious_births"] + e["second_copy_births"] == e["new_landmark_decisions"]
        assert sum(e[f"class_{c}"] for c in "abcd") == e["second_copy_births"] > 0
        assert e["second_copy_births"] == e["scorer_wrong_new_decisions"]
        assert e["class_d"] == 0 and e["eta_check"] < 1e-9  # the filter's own eta, recomputed
        births = [b for b in result["births"] if b["filter"] == name]
        assert len(births) == e["second_copy_births"]
        assert all(b["eta"] > 10.8 for b in births if b["class"] in "bc")
        (row,) = [r for r in result["summary"]["classification"] if r["filter"] == name and r["scenario"] == "all"]
        assert math.isclose(sum(row[f"share_{c}"] for c in "abcd"), 1.0)
        dups = [d for d in result["duplicates"] if d["filter"] == name]
        assert len(dups) == e["duplicate_landmarks"]
        # Counting changes no draw: the plain episode to the last digit.
        record, _ = run_episode(EpisodeSpec(scenario="Office", filter=name, seed_index=0, particles=50, max_steps=200))
        assert record["position_rmse_m"] == e["position_rmse_m"]
        assert record["duplicate_landmarks"] == e["duplicate_landmarks"]
    assert by["standard"]["deletions"] == 0  # the standard preset deletes nothing
    assert "second copies" in out and "final duplicates" in out
    assert "unknown scenario 'Lop'" in _refused("duplicate_origins.py", "--scenarios", "Lop")
    assert "--filters: expected names of standard, modified, got 'fastslam2'" in _refused(
        "duplicate_origins.py", "--filters", "fastslam2")
    assert "argument --particles: expected an integer >= 10, got 5" in _refused("duplicate_origins.py", "--particles", "5")


def test_random_map_rows_average_the_map_sizes_and_take_medians_of_the_distances() -> None:
    rm = _benchmark_module("random_map")
    record = {"scenario": "Office", "filter": "standard", "particles": 30}
    scores = {"map_precision": 0.5, "map_recall": 0.5, "landmark_rmse_m": 0.2}
    readings = [{"own": scores, "random": scores, "landmarks": n, "spacing_m": d, "off_walls_m": d}
                for n, d in ((10, 0.1), (20, 0.2), (60, 0.9))]
    (row,) = rm.summarise([(record, r) for r in readings])
    assert row["episodes"] == 3 and row["map_landmarks"] == 30.0  # the mean, not the median (20)
    assert row["spacing_m"] == row["off_walls_m"] == 0.2


def test_a_pair_whose_cut_map_matches_nothing_has_no_equal_size_rmse() -> None:
    # The variant's map: the one true landmark and 20 far points, cut to the reference's
    # size (1): its 3 cuts here all miss, so no RMSE at equal size, and the pair drops
    # out of that score alone (its raw RMSE, 0 against 0.1, stands).
    from scenarios.episode_log import EpisodeLog
    from scenarios.scoring import map_scores

    rm = _benchmark_module("random_map")
    truth = {"true_landmark_ids": np.array([0]), "true_landmark_positions": np.zeros((1, 2)), "seen_true_ids": np.array([0])}

    def reading(points):
        log = EpisodeLog(arrays={**truth, "map_means": np.array(points, dtype=np.float64)}, meta={})
        return {"own": map_scores(log), "landmarks": len(points), "map_log": log}

    def record(name):
        return {"scenario": "Office", "seed": 0, "seed_index": 0, "filter": name}

    variant = reading([[0.0, 0.0]] + [[100.0, 100.0 + k] for k in range(20)])
    (pair,) = rm.paired_rows([(record("a"), variant), (record("b"), reading([[0.1, 0.0]]))], "a", "b", 3, 0)
    rows = {r["score"]: r for r in pair["rows"]}
    assert rows["landmark_rmse_m"]["pairs"] == 1 and math.isclose(rows["landmark_rmse_m"]["difference"], -0.1)
    assert rows["landmark_rmse_m"]["equal_size_pairs"] == 0 and rows["landmark_rmse_m"]["equal_size_difference"] is None
    assert rows["map_recall"]["equal_size_pairs"] == 1 and rows["map_recall"]["equal_size_difference"] == -1.0


def test_random_maps_lie_on_the_walls_spread_by_length_and_score_as_the_records_do(tmp_path: Path) -> None:
    from scenarios.wall_geometry import point_segment_distance

    rm = _benchmark_module("random_map")
    walls = np.array([[0.0, 0.0, 3.0, 0.0], [0.0, 1.0, 0.0, 2.0]])  # 3 m along x, 1 m up the y axis
    points = rm.points_on_walls(walls, 40_000, np.random.default_rng(0))
    assert np.all(point_segment_distance(points, walls).min(axis=1) < 1e-12)
    assert abs(np.mean(points[:, 1] == 0.0) - 0.75) < 0.01  # by length, 3 : 1
    # Many points at once, as random_map measures its landmarks' distance to the walls.
    assert point_segment_distance(np.array([[1.0, 0.5], [-2.0, 1.5]]), walls).min(axis=1) == pytest.approx([0.5, 2.0])
    from scenarios.batch import BatchSpec, run_batch
    from scenarios.episode_log import EpisodeLog
    from scenarios.result_store import load_jsonl
    from scenarios.scoring import map_scores

    run_batch(BatchSpec(scenarios=("Corridor",), filters=("modified", "standard"), seeds=1, particles=30,
                        max_steps=80), tmp_path / "runs", jobs=1, progress=False)
    _run("random_map.py", str(tmp_path / "runs"), "--maps", "3", "--pair", "modified,standard",
         "--json", str(tmp_path / "m.json"))
    data = json.loads((tmp_path / "m.json").read_text())
    rows = {row["filter"]: row for row in data["groups"]}
    records = {r["filter"]: r for r in load_jsonl(tmp_path / "runs" / "episodes.jsonl")}
    assert rows["modified"]["scenario"] == "Corridor" and rows["modified"]["episodes"] == 1
    for name in ("map_precision", "map_recall", "landmark_rmse_m"):
        assert rows["modified"][name]["filter"] == records["modified"][name]
        assert rows["modified"][name]["random"] is not None
    # The modified PF's row again by hand: --maps random maps from the episode's generator,
    # the paired difference filter minus random, whether the filter's is better, and the
    # median over its landmarks of the distance to the nearest wall.
    log = EpisodeLog.load(tmp_path / "runs" / records["modified"]["log"])
    means, walls_m = log["map_means"].reshape(-1, 2), log["walls"].reshape(-1, 4)
    rng = rm.episode_rng(0, log.meta, 0)
    random = rm.mean_scores([rm.with_map(log, rm.points_on_walls(walls_m, means.shape[0], rng)) for _ in range(3)])
    for name, larger_better in rm.SCORES:
        cell = rows["modified"][name]
        assert math.isclose(cell["random"], random[name])
        assert math.isclose(cell["difference"], records["modified"][name] - random[name])
        better = records["modified"][name] > random[name] if larger_better else records["modified"][name] < random[name]
        assert cell["filter_better"] == int(better) and cell["pairs"] == 1
    to_walls = [min(point_segment_distance(p, walls_m)) for p in means]
    assert math.isclose(rows["modified"]["off_walls_m"], float(np.median(to_walls)))
    # Each seed index (and scenario) draws its own random maps.
    draws = {(sc, i): rm.episode_rng(0, {"scenario": sc, "seed_index": i}, 0).random()
             for sc in ("Corridor", "Office") for i in (0, 1)}
    assert len(set(draws.values())) == 4
    # The pair: the raw difference is the records'; at equal size the larger map is cut to
    # the smaller's, whose own scores stand.
    (pair,) = data["pairs"]
    assert (pair["variant"], pair["reference"], pair["episodes"], pair["particles"]) == ("modified", "standard", 1, 30)
    logs = {f: EpisodeLog.load(tmp_path / "runs" / records[f]["log"]) for f in records}
    for row in pair["rows"]:
        name = row["score"]
        assert row["pairs"] == 1 and math.isclose(row["difference"], records["modified"][name] - records["standard"][name])
        # The smaller map's own score against the mean of the larger one's cuts, as drawn.
        sizes = {f: logs[f]["map_means"].reshape(-1, 2).shape[0] for f in logs}
        small, large = sorted(logs, key=lambda f: sizes[f])
        cut = rm.cut_to(rm.with_map(logs[large], logs[large]["map_means"]), sizes[small], 3,
                        rm.episode_rng(0, records["modified"], 1))
        own = map_scores(logs[small])
        assert sizes[small] < sizes[large] and None not in (own[name], cut[name])
        expected = (own[name] - cut[name]) * (1 if small == "modified" else -1)
        assert math.isclose(row["equal_size_difference"], expected)
    # The random maps depend on the seed alone: the same JSON again, another with --seed 1.
    _run("random_map.py", str(tmp_path / "runs"), "--maps", "3", "--json", str(tmp_path / "again.json"))
    _run("random_map.py", str(tmp_path / "runs"), "--maps", "3", "--seed", "1", "--json", str(tmp_path / "other.json"))
    again, other = (json.loads((tmp_path / f).read_text())["groups"] for f in ("again.json", "other.json"))
    assert again == data["groups"] and other != data["groups"]
    # An episode's random maps are its own: the same in a folder without the other filter.
    import shutil

    shutil.copytree(tmp_path / "runs", tmp_path / "alone")
    (tmp_path / "alone" / "episodes.jsonl").write_text(json.dumps(records["modified"]) + "\n")
    _run("random_map.py", str(tmp_path / "alone"), "--maps", "3", "--json", str(tmp_path / "alone.json"))
    (alone,) = json.loads((tmp_path / "alone.json").read_text())["groups"]
    assert {k: alone[k] for k in ("map_precision", "map_recall", "landmark_rmse_m", "off_walls_m")} == {
        k: rows["modified"][k] for k in ("map_precision", "map_recall", "landmark_rmse_m", "off_walls_m")}
    assert 0.0 <= rows["modified"]["off_walls_m"] < 5.0
    # A perfect map scores 1, 1, 0; an empty one recall 0 beside its random maps' 0.
    log = logs["modified"]
    true_seen = log["true_landmark_positions"][np.isin(log["true_landmark_ids"], log["seen_true_ids"])]
    perfect = map_scores(rm.with_map(log, true_seen))
    assert perfect["map_precision"] == perfect["map_recall"] == 1.0 and perfect["landmark_rmse_m"] == 0.0
    # Cut at random to k landmarks, a perfect map keeps precision 1 and recalls k of its n.
    k = true_seen.shape[0] // 2
    cut = rm.cut_to(rm.with_map(log, true_seen), k, 5, np.random.default_rng(0))
    assert cut["map_precision"] == 1.0 and cut["map_recall"] == pytest.approx(k / true_seen.shape[0])
    assert rm.cut_to(rm.with_map(log, true_seen), true_seen.shape[0], 5, np.random.default_rng(0)) == perfect
    empty = rm.episode_reading(EpisodeLog(dict(log.arrays, map_means=np.zeros((0, 2))), log.meta), 3, 0)
    assert empty["own"]["map_recall"] == empty["random"]["map_recall"] == 0.0 and empty["landmarks"] == 0
    assert rm.nearest_neighbour_spacing_m(log) > 0.0
    assert "argument --maps: expected an integer >= 1, got 0" in _refused(
        "random_map.py", str(tmp_path / "runs"), "--maps", "0")
    (tmp_path / "empty").mkdir()
    assert "holds no episodes.jsonl" in _refused("random_map.py", str(tmp_path / "empty"))
    for pair in ("modified", "modified,modified", "modified,"):
        assert "--pair must name two different filters" in _refused("random_map.py", str(tmp_path / "runs"), "--pair", pair)
    assert "no episode that both modified and fastslam2 ran" in _refused(
        "random_map.py", str(tmp_path / "runs"), "--pair", "modified,fastslam2")
