"""report.md from tiny synthetic results folders: CI numbers (``scenarios.intervals``),
paired tables, failures, plots, bad input, and several folders pooled
(``scenarios.results``)."""

from __future__ import annotations

import io
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_hex
from matplotlib.patches import Patch

from scenarios import plots
from scenarios.episode_log import EpisodeLog
from scenarios.intervals import Interval, mean_ci, paired_difference
from scenarios.report import _paired_table, format_interval, format_number, summarise, plotted_episode, write_report
from scenarios.results import find_episode_log, label_variants, load_episodes, pooled_episodes
from tests.results_folders import results_folder, scored_record

# Hand-computed: values (1, 2, 4): mean 7/3, s = sqrt(7/3), t_{0.975, 2} = 4.302652729749464.
POS_RMSE = {0: 1.0, 1: 2.0, 2: 4.0}
T_975_DF2 = 4.302652729749464
HALF_3 = T_975_DF2 * math.sqrt(7.0 / 3.0) / math.sqrt(3.0)


def _log(seed: int, scenario: str, filt: str) -> EpisodeLog:
    """A small log in the runner's layout (``scenarios.episode_log``), world frame."""
    rng = np.random.default_rng(seed)
    t_rows = 31
    true = np.zeros((t_rows, 3))
    true[:, 0] = 1.0
    true[:, 1] = np.linspace(1.0, 3.0, t_rows)
    true[:, 2] = np.pi / 2
    est = true + np.array([0.1, 0.0, 0.02])
    landmarks = np.array([[0.0, 4.0], [6.0, 4.0], [2.0, 4.0]])
    n = 16
    arrays = {
        "true_pose": true,
        "est_pose": est,
        "est_pose_cov": np.tile(np.eye(3) * 0.01, (t_rows, 1, 1)),
        "diag_ess_ratio": np.linspace(1.0, 0.5, t_rows),
        "diag_landmark_diversity": np.concatenate([[np.nan], np.linspace(1.0, 0.2, t_rows - 1)]),
        "start_pose": true[0],
        "dt_s": np.asarray(0.1),
        "walls": np.array([[0.0, 0.0, 6.0, 0.0], [6.0, 0.0, 6.0, 4.0], [6.0, 4.0, 0.0, 4.0],
                           [0.0, 4.0, 0.0, 0.0]]),
        "true_landmark_ids": np.arange(3),
        "true_landmark_positions": landmarks,
        "map_ids": np.array([0, 1]),
        "map_means": landmarks[:2] + 0.05,
        "map_covs": np.stack([np.diag([0.01, 0.04])] * 2),
        "particle_pose": est[-1] + rng.normal(0.0, 0.05, (n, 3)),
        "particle_landmarks": landmarks[None, :2] + rng.normal(0.0, 0.05, (n, 2, 2)),
        "particle_weights": np.full(n, 1.0 / n),
    }
    return EpisodeLog(arrays=arrays, meta={"scenario": scenario, "filter": filt, "seed": seed})


@pytest.fixture
def results(tmp_path: Path) -> Path:
    scenario = str(tmp_path / "Box.toml")  # a scenario file: plots are named by its stem
    out = tmp_path / "results"
    (out / "logs").mkdir(parents=True)
    rows = []
    for seed, value in POS_RMSE.items():
        name = f"logs/box-standard-{seed}.npz"
        (out / name).write_bytes(_log(seed, scenario, "standard").to_bytes())
        rows.append(scored_record(scenario, "standard", seed, value, name))
    lone = scored_record(scenario, "modified", 0, 0.25, "logs/box-modified-0.npz")
    lone["collapse_step"] = 12
    (out / "logs" / "box-modified-0.npz").write_bytes(_log(0, scenario, "modified").to_bytes())
    rows.append(lone)
    rows.append({"scenario": scenario, "filter": "modified", "seed": 1, "status": "failed",
                 "error": "RuntimeError: weights | all NaN", "steps": None, "particles": 16})
    with (out / "episodes.jsonl").open("w") as fh:
        for row in rows:
            fh.write(json.dumps(row) + "\n")
    return out


def test_mean_ci_matches_hand_computation() -> None:
    ci = mean_ci([1.0, 2.0, 4.0])
    assert ci.n == 3
    assert ci.mean == pytest.approx(7.0 / 3.0)
    assert ci.ci_half_width == pytest.approx(HALF_3, rel=1e-12)
    # Two values: t_{0.975, 1} = 12.706204736174698, s = |a - b| / sqrt(2).
    ci2 = mean_ci([3.0, 5.0])
    assert ci2.ci_half_width == pytest.approx(12.706204736174698 * math.sqrt(2.0) / math.sqrt(2.0))


def test_mean_ci_single_value_and_nulls() -> None:
    one = mean_ci([None, 2.5, float("nan")])
    assert (one.n, one.mean, one.ci_half_width) == (1, 2.5, None)
    none = mean_ci([None, float("nan")])
    assert (none.n, none.mean, none.ci_half_width) == (0, None, None)
    with pytest.raises(ValueError, match="confidence"):
        mean_ci([1.0, 2.0], confidence=1.0)


def test_summary_groups_ok_and_failed(results: Path) -> None:
    groups = {(Path(g.scenario).name, g.filter): g for g in summarise(load_episodes(results))}
    std = groups[("Box.toml", "standard")]
    assert std.seeds_ok == (0, 1, 2) and std.n_failed == 0
    assert std.scores["position_rmse_m"].ci_half_width == pytest.approx(HALF_3)
    mod = groups[("Box.toml", "modified")]
    assert mod.seeds_ok == (0,) and mod.n_failed == 1 and mod.n_collapsed == 1
    assert mod.scores["position_rmse_m"].ci_half_width is None


def test_report_tables_plots_and_determinism(results: Path) -> None:
    report = write_report(results)
    assert report == results / "report.md"
    text = report.read_text()
    # Hand-computed CI in the accuracy table, n = 1 flagged, units in headers.
    assert f"2.333 ± {HALF_3:.3f}" in text
    assert "0.250 (n=1, CI undefined)" in text
    assert "position RMSE [m]" in text and "filter [ms/step]" in text
    # The failed episode is listed with its error, the pipe escaped for Markdown.
    assert "RuntimeError: weights \\| all NaN" in text
    assert "| 1/1 |" in text  # the lone modified episode collapsed
    compared = ("position_rmse_m", "landmark_rmse_m", "map_precision", "association_accuracy",
                "ess_ratio_mean", "landmark_diversity_final")
    pngs = sorted((results / "plots").glob("*.png"))
    names = {p.name for p in pngs}
    assert {f"compare_{f}.png" for f in compared} <= names
    assert sum(n.startswith("map_") for n in names) == 2  # one per scenario x filter
    assert sum(n.startswith("series_") for n in names) == 1  # one per scenario
    for png in pngs:
        assert f"]({(png.relative_to(results)).as_posix()})" in text
        w, h = _png_size(png)
        kind = png.name.split("_", 1)[0]
        if kind == "map":  # height from the world's aspect (tested in test_plots)
            assert w == round(plots.MAP_WIDTH_IN * plots.DPI)
            assert plots.MAP_HEIGHT_BOUNDS_IN[0] * plots.DPI <= h <= plots.MAP_HEIGHT_BOUNDS_IN[1] * plots.DPI
            continue
        size_in = {"compare": plots.COMPARISON_SIZE_IN, "series": plots.SERIES_SIZE_IN}[kind]
        assert (w, h) == (round(size_in[0] * plots.DPI), round(size_in[1] * plots.DPI))
    first = {p.name: p.read_bytes() for p in pngs}
    write_report(results)
    assert report.read_text() == text
    assert {p.name: p.read_bytes() for p in sorted((results / "plots").glob("*.png"))} == first


def _png_size(path: Path) -> tuple[int, int]:
    """Width and height from a PNG's IHDR chunk, after checking the signature."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    assert data[12:16] == b"IHDR"
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def test_plotted_episode_reads_and_checks_the_log(results: Path) -> None:
    row = load_episodes(results)[0]
    path = find_episode_log(results, row)
    assert path is not None and path.name == "box-standard-0.npz"
    ep = plotted_episode(EpisodeLog.load(path), str(path))
    np.testing.assert_allclose(ep.position_error_m, 0.1, atol=1e-12)
    np.testing.assert_allclose(ep.heading_error_rad, 0.02, atol=1e-12)
    assert ep.dt_s == 0.1 and ep.walls.shape == (4, 4)
    log = EpisodeLog.load(path)
    del log.arrays["walls"]
    with pytest.raises(ValueError, match=r"episode log X lacks 'walls'"):
        plotted_episode(log, "X")
    log = EpisodeLog.load(path)
    log.arrays["diag_ess_ratio"] = log.arrays["diag_ess_ratio"][:-1]
    with pytest.raises(ValueError, match=r"episode log X: .*same T >= 1 rows, got 31, 31, 30, 31"):
        plotted_episode(log, "X")
    log = EpisodeLog.load(path)
    log.arrays["map_covs"] = np.zeros((2, 2))
    with pytest.raises(ValueError, match=r"'map_covs' has shape \(2, 2\), expected \(\*, 2, 2\)"):
        plotted_episode(log, "X")


def test_a_damaged_log_is_warned_of_and_the_other_episodes_are_reported(results: Path, capsys) -> None:
    """One unreadable log leaves its episode out of the plots (and of the scores it alone
    could give), with a warning on stderr and a note naming it: the report is written."""
    path = find_episode_log(results, load_episodes(results)[0])
    good = path.read_bytes()
    log = EpisodeLog.from_bytes(good)
    # Not an archive (not a pickle either, whatever np.load guesses), one cut short, bad meta, a bad array.
    damaged = [(b"hello", " is not a readable .npz: not a zip archive"),
               (good[:1000], " is not a readable .npz: File is not a zip file")]
    for meta_json, message in (("{bad", ": meta_json is not valid JSON"),
                               ("[1, 2]", ": meta_json must be a JSON object")):
        buf = io.BytesIO()
        np.savez(buf, **{**log.arrays, "meta_json": np.asarray(meta_json)})
        damaged.append((buf.getvalue(), message))
    bad_dt = EpisodeLog.from_bytes(good)
    bad_dt.arrays["dt_s"] = np.asarray("abc")
    damaged.append((bad_dt.to_bytes(), " cannot be read (ValueError: could not"))
    for data, message in damaged:
        path.write_bytes(data)
        text = write_report(results).read_text()
        err = capsys.readouterr().err
        warning = (rf"^warning: episode log \S*box-standard-0\.npz{re.escape(message)}.*\(\S*Box.toml / standard / "
                   r"seed 0\): left out of the plots; running the batch again .* reruns that episode$")
        assert re.search(warning, err, re.M), err
        assert f"- Note: episode log {path}{message}" in text
        assert len(list((results / "plots").glob("map_*.png"))) == 2  # seed 1 drew standard's map
    # A record without a score, whose log cannot be scored again: that score is n/a, named with the line.
    log.arrays["true_pose"] = log.arrays["true_pose"][:3]
    path.write_bytes(log.to_bytes())
    rows = [json.loads(line) for line in (results / "episodes.jsonl").read_text().splitlines()]
    del rows[0]["position_rmse_m"]
    (results / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert load_episodes(results)[0]["position_rmse_m"] is None
    assert "episodes.jsonl:1: ok episode lacks score field 'position_rmse_m', and its log" in capsys.readouterr().err
    summary = next(s for s in summarise(load_episodes(results)) if s.filter == "standard")
    assert summary.scores["position_rmse_m"].n == 2


def test_missing_log_is_noted(results: Path, capsys) -> None:
    rows = [json.loads(line) for line in (results / "episodes.jsonl").read_text().splitlines()]
    rows[0]["log"] = "gone.npz"
    (results / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    text = write_report(results).read_text()
    assert f"no episode log for {rows[0]['scenario']} / standard / seed 0 (log field 'gone.npz')" in text
    assert f"warning: no episode log for {rows[0]['scenario']} / standard / seed 0" in capsys.readouterr().err
    assert len(list((results / "plots").glob("map_*.png"))) == 2  # seed 1 drew the map


def test_missing_folder_or_file(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="does not exist"):
        write_report(tmp_path / "nowhere")
    with pytest.raises(FileNotFoundError, match="episodes.jsonl"):
        write_report(tmp_path)


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("{not json", r"episodes.jsonl:2: not valid JSON"),
        ("[1, 2]", r"episodes.jsonl:2: expected a JSON object"),
        ('{"scenario": "A", "filter": "f", "seed": 0}', r"episodes.jsonl:2: missing field 'status'"),
        ('{"scenario": "A", "filter": "f", "seed": "0", "status": "ok"}', r"field 'seed' must be an integer"),
        ('{"scenario": "A", "filter": "f", "seed": 0, "status": "done"}', r"field 'status' must be"),
        ('{"scenario": "A", "filter": "f", "seed": 0, "status": "ok", "steps": 1, "particles": 4}',
         r"episodes.jsonl:2: ok episode lacks score field 'position_rmse_m'"),
        # The settings that key an episode: a wrong type would make a group of its own.
        ('{"scenario": "A", "filter": "f", "seed": 0, "status": "failed", "particles": 1.5}',
         r"episodes.jsonl:2: field 'particles' must be an integer >= 1, got 1.5"),
        ('{"scenario": "A", "filter": "f", "seed": 0, "status": "failed", "particles": null}',
         r"field 'particles' must be an integer >= 1, got None"),
        ('{"scenario": "A", "filter": "f", "seed": 0, "status": "failed", "max_steps": [1]}',
         r"field 'max_steps' must be an integer or null >= 1, got \[1\]"),
        ('{"scenario": "A", "filter": "f", "seed": 0, "status": "failed", "max_steps": "abc"}', r"'max_steps'"),
        ('{"scenario": "A", "filter": "f", "seed": 0, "status": "failed", "root_seed": -1}', r"'root_seed'"),
        ('{"scenario": "A", "filter": "f", "seed": 0, "status": "failed", "overrides": 5}',
         r"field 'overrides' must be a string, got 5"),
        ('{"scenario": "A", "filter": "f", "seed": 0, "status": "failed", "source": 7}', r"field 'source' must be"),
    ],
)
def test_malformed_rows_name_file_and_line(tmp_path: Path, line: str, message: str) -> None:
    good = scored_record("A", "f", 9, 1.0, None)
    (tmp_path / "episodes.jsonl").write_text(json.dumps(good) + "\n" + line + "\n")
    with pytest.raises(ValueError, match=message):
        load_episodes(tmp_path)


def test_bad_score_value_and_duplicates(tmp_path: Path) -> None:
    bad = scored_record("A", "f", 0, 1.0, None)
    bad["landmark_rmse_m"] = "0.3"
    (tmp_path / "episodes.jsonl").write_text(json.dumps(bad) + "\n")
    with pytest.raises(ValueError, match=r"episodes.jsonl:1: field 'landmark_rmse_m' must be a number"):
        load_episodes(tmp_path)
    (tmp_path / "episodes.jsonl").write_text("\n\n")
    with pytest.raises(ValueError, match="holds no episode records"):
        load_episodes(tmp_path)
    (tmp_path / "episodes.jsonl").write_bytes(b"\xff\xfe{}\n")
    with pytest.raises(ValueError, match=r"episodes.jsonl is not UTF-8 text"):
        load_episodes(tmp_path)


def test_rerun_supersedes_and_settings_split_groups(tmp_path: Path) -> None:
    failed = {"scenario": "A", "filter": "f", "seed": 0, "status": "failed", "error": "x",
              "steps": 0, "particles": 8}
    rerun = scored_record("A", "f", 0, 1.0, None) | {"particles": 8}
    other = scored_record("A", "f", 1, 3.0, None) | {"particles": 8}
    bigger = scored_record("A", "f", 0, 2.0, None) | {"particles": 64}
    (tmp_path / "episodes.jsonl").write_text(
        "".join(json.dumps(r) + "\n" for r in (failed, other, rerun, bigger)))
    rows = load_episodes(tmp_path)
    assert [(r["seed"], r["status"], r["particles"]) for r in rows] == [(1, "ok", 8), (0, "ok", 8), (0, "ok", 64)]
    groups = summarise(label_variants(rows))
    assert [(g.filter, g.seeds_ok, g.n_failed) for g in groups] == [
        ("f [particles=64]", (0,), 0), ("f [particles=8]", (0, 1), 0)]


def test_report_of_a_real_batch(tmp_path: Path) -> None:
    """The runner's real output (one scenario, two filters, one short episode each)."""
    from scenarios.batch import BatchSpec, run_batch

    out = tmp_path / "batch"
    records = run_batch(BatchSpec(scenarios=("Corridor",), filters=("standard", "modified"), seeds=1,
                                  particles=30, source="oracle", max_steps=10), out, jobs=1, progress=False)
    assert [r["status"] for r in records] == ["ok", "ok"]
    text = write_report(out).read_text()
    assert "| Corridor | modified | 1 |" in text and "| Corridor | standard | 1 |" in text
    assert "(n=1, CI undefined)" in text and "Note:" not in text  # every log found and plotted
    names = {p.name for p in (out / "plots").glob("*.png")}
    assert {"map_Corridor_standard.png", "map_Corridor_modified.png", "series_Corridor.png"} <= names


def test_all_failed_folder_gets_tables_and_no_plots(tmp_path: Path) -> None:
    row = {"scenario": "A", "filter": "f", "seed": 0, "status": "failed", "error": "ValueError: x",
           "steps": 0, "particles": 8}
    (tmp_path / "episodes.jsonl").write_text(json.dumps(row) + "\n")
    text = write_report(tmp_path).read_text()
    assert "1 episode (0 ok, 1 failed)" in text
    assert "| A | f | 0 | ValueError: x |" in text
    assert "| A | f | 0 | n/a |" in text  # accuracy row: n = 0, no mean
    assert not list(tmp_path.glob("plots/*.png"))
    assert "## Plots\n\nNone: no episode ended ok.\n" in text  # not an empty heading
    assert text.endswith("\n") and not text.endswith("\n\n\n")  # a text file's last line ends


def test_torn_last_line_is_ignored_and_noted(results: Path) -> None:
    with (results / "episodes.jsonl").open("a") as fh:
        fh.write('{"scenario": "Box", "filter": "standard", "se')  # kill -9 mid-write
    assert len(load_episodes(results)) == 5
    assert "unfinished last line of episodes.jsonl" in write_report(results).read_text()


def test_a_report_leaves_a_torn_last_line_in_place_and_notes_it(results: Path) -> None:
    # A folder a batch wrote has a batches.jsonl, which the report's Batches section reads
    # with episodes.jsonl: that read cut the torn line off both files (a report changed
    # the folder, and could cut the line a running batch was writing), and so the note
    # of the unfinished line was never written.
    from scenarios.provenance import BATCHES_JSONL

    (results / BATCHES_JSONL).write_text(json.dumps({"first_record": 0, "command": "bearing-slam run"}) + "\n"
                                         + '{"first_record": 6, "comm')  # kill -9 mid-write, both files
    with (results / "episodes.jsonl").open("a") as fh:
        fh.write('{"scenario": "Box", "filter": "standard", "se')
    before = {name: (results / name).read_bytes() for name in ("episodes.jsonl", BATCHES_JSONL)}
    text = write_report(results).read_text()
    assert "unfinished last line of episodes.jsonl" in text
    assert {name: (results / name).read_bytes() for name in before} == before


def test_paired_difference_pairs_by_episode() -> None:
    rows = [scored_record(s, f, seed, value, None) for s, f, seed, value in (
        ("A", "ref", 0, 1.0), ("A", "var", 0, 1.5), ("A", "ref", 1, 2.0), ("A", "var", 1, 1.0),
        ("B", "ref", 0, 3.0), ("B", "var", 0, 4.0), ("B", "ref", 2, 9.0),  # seed 2 has no partner
    )]
    rows.append({**scored_record("B", "var", 2, 0.0, None), "status": "failed"})
    d = paired_difference(rows, "ref", "var", "position_rmse_m")
    assert (d.n_pairs, d.n_larger, d.n_smaller) == (3, 2, 1)
    assert d.reference_mean == pytest.approx(2.0) and d.variant_mean == pytest.approx(6.5 / 3)
    assert d.difference.mean == pytest.approx(0.5 / 3)
    assert d.difference.ci_half_width == pytest.approx(mean_ci([0.5, -1.0, 1.0]).ci_half_width)
    assert paired_difference(rows, "ref", "nobody", "position_rmse_m").n_pairs == 0
    # Another root seed or step cap is another episode: no pair; another source is not.
    other = [{**r, "root_seed": 1} if r["filter"] == "var" else r for r in rows]
    assert paired_difference(other, "ref", "var", "position_rmse_m").n_pairs == 0
    other = [{**r, "max_steps": 40} if r["filter"] == "var" else r for r in rows]
    assert paired_difference(other, "ref", "var", "position_rmse_m").n_pairs == 0
    other = [{**r, "source": "oracle"} if r["filter"] == "var" else r for r in rows]
    assert paired_difference(other, "ref", "var", "position_rmse_m").n_pairs == 3


def test_paired_difference_by_seed_averages_each_seeds_worlds_first() -> None:
    # Seed 0 in worlds A and B (differences +0.5, +1.0), seed 1 in A only (-1.0); another
    # root seed's seed 0 is another seed (+2.0).
    rows = [scored_record(s, f, seed, value, None) for s, f, seed, value in (
        ("A", "ref", 0, 1.0), ("A", "var", 0, 1.5), ("A", "ref", 1, 2.0), ("A", "var", 1, 1.0),
        ("B", "ref", 0, 3.0), ("B", "var", 0, 4.0),
    )]
    rows += [{**scored_record("C", f, 0, value, None), "root_seed": 7} for f, value in (("ref", 1.0), ("var", 3.0))]
    d = paired_difference(rows, "ref", "var", "position_rmse_m", by_seed=True)
    per_seed = [0.75, -1.0, 2.0]
    assert d.n_pairs == 4 and d.difference.n == 3
    assert (d.n_larger, d.n_smaller) == (2, 1)
    assert d.difference.mean == pytest.approx(np.mean(per_seed))
    assert d.difference.ci_half_width == pytest.approx(mean_ci(per_seed).ci_half_width)
    # The pair means are the episodes' either way.
    plain = paired_difference(rows, "ref", "var", "position_rmse_m")
    assert (d.reference_mean, d.variant_mean) == (plain.reference_mean, plain.variant_mean)
    assert plain.difference.n == 4


def test_report_by_seed_says_so_and_counts_seeds(results: Path) -> None:
    text = write_report(results, reference="modified", by_seed=True).read_text()
    assert "over the seeds of each seed's mean difference" in text
    row = next(line for line in text.splitlines() if line.startswith("| standard | "))
    assert f"{POS_RMSE[0] - 0.25:+.3f}" in row and "(1/1)" in row


def test_report_pairs_every_filter_against_the_reference(results: Path) -> None:
    text = write_report(results).read_text()
    # Default reference: the first name alphabetically; modified seed 0 (0.25) vs standard seed 0.
    assert "## Paired differences against modified" in text
    row = next(line for line in text.splitlines() if line.startswith("| standard | "))
    assert f"{POS_RMSE[0] - 0.25:+.3f}" in row and "(1/1)" in row
    assert "## Paired differences against standard" in write_report(results, reference="standard").read_text()
    with pytest.raises(ValueError, match="'kalman' is not a filter of .*'modified', 'standard'"):
        write_report(results, reference="kalman")
    # Several references, one table each in the order given (the same one given twice: once).
    text = write_report(results, reference=["standard", "modified", "standard"]).read_text()
    headings = [line for line in text.splitlines() if line.startswith("## Paired differences against")]
    assert headings == ["## Paired differences against standard", "## Paired differences against modified"]
    with pytest.raises(ValueError, match="'kalman' is not a filter"):
        write_report(results, reference=["standard", "kalman"])


def test_report_with_another_folder_pairs_across_them_and_plots_their_logs(results: Path, tmp_path: Path) -> None:
    # The same standard episodes at another particle count, run into another folder.
    other = tmp_path / "other"
    (other / "logs").mkdir(parents=True)
    rows = []
    for seed in POS_RMSE:
        name = f"logs/box-standard-{seed}.npz"
        (other / name).write_bytes((results / name).read_bytes())
        rows.append({**scored_record(next(iter(load_episodes(results)))["scenario"], "standard", seed, 1.0, name),
                     "particles": 64})
    (other / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    text = write_report(results, reference="standard [particles=16]", also=[other]).read_text()
    assert f"from `episodes.jsonl` and from `{other / 'episodes.jsonl'}`." in text
    row = next(line for line in text.splitlines() if line.startswith("| standard [particles=64] | "))
    assert f"{np.mean([1.0 - v for v in POS_RMSE.values()]):+.3f}" in row and f"/{len(POS_RMSE)})" in row
    assert "no episode log" not in text  # the other folder's logs are found from its records
    assert (results / "plots").is_dir() and not (other / "plots").exists() and not (other / "report.md").exists()
    # The same episode in both folders is refused, naming them.
    with pytest.raises(ValueError, match=r"seed 0 is in both .*results and .*results"):
        write_report(results, also=[results])


def test_plots_of_an_earlier_report_that_this_one_does_not_draw_are_removed(results: Path, tmp_path: Path) -> None:
    # After `report runs/a`, `report runs/a --with runs/b` names the maps by the groups'
    # settings (map_Box_standard_particles_16.png): the first report's map_Box_standard.png
    # stayed in plots/, linked from no report, beside the maps that replaced it.
    write_report(results)
    first = {p.name for p in (results / "plots").glob("*.png")}
    (results / "plots" / "my_figure.png").write_bytes(b"mine")  # not the report's: kept
    other = tmp_path / "other"
    (other / "logs").mkdir(parents=True)
    name = "logs/box-standard-0.npz"
    (other / name).write_bytes((results / name).read_bytes())
    row = {**scored_record(next(iter(load_episodes(results)))["scenario"], "standard", 0, 1.0, name), "particles": 64}
    (other / "episodes.jsonl").write_text(json.dumps(row) + "\n")
    text = write_report(results, reference="standard [particles=16]", also=[other]).read_text()
    drawn = {p.name for p in (results / "plots").glob("*.png")} - {"my_figure.png"}
    assert drawn == set(re.findall(r"\]\(plots/([^)]+\.png)\)", text))
    assert "map_Box_standard.png" in first - drawn and (results / "plots" / "my_figure.png").read_bytes() == b"mine"
    write_report(results)  # and back: the settings-named maps go
    assert {p.name for p in (results / "plots").glob("*.png")} == first | {"my_figure.png"}


def test_report_with_another_folder_refuses_a_scenario_file_that_is_another_world_there(
        results: Path, tmp_path: Path) -> None:
    # The same path, edited between the two batches: each folder's scenario_files.json
    # keeps the digest of the file its episodes ran.
    from scenarios.result_store import SCENARIO_FILES_JSON
    scenario = next(iter(load_episodes(results)))["scenario"]
    other = tmp_path / "other"
    other.mkdir()
    rows = [{**scored_record(scenario, "modified", seed, 1.0, None), "particles": 64} for seed in POS_RMSE]
    (other / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    (results / SCENARIO_FILES_JSON).write_text(json.dumps({scenario: "a" * 16}))
    (other / SCENARIO_FILES_JSON).write_text(json.dumps({scenario: "a" * 16}))
    assert "modified [particles=64]" in write_report(results, reference="standard [particles=16]", also=[other]).read_text()
    (other / SCENARIO_FILES_JSON).write_text(json.dumps({scenario: "b" * 16}))
    with pytest.raises(ValueError, match=rf"scenario file {re.escape(scenario)} is another world in "
                                         rf"{re.escape(str(other))} than in {re.escape(str(results))}"):
        write_report(results, reference="standard [particles=16]", also=[other])


@pytest.mark.parametrize("first, second", [
    ("toml/box.toml", "/elsewhere/toml/box.toml"),  # one file given by two paths (two working folders)
    ("Office", "scenarios/builtin/Office.toml"),  # a built-in by name and by its file
])
def test_one_world_under_two_names_in_two_folders_is_one_scenario(tmp_path: Path, first: str, second: str) -> None:
    """Pooled by name, the two folders' episodes of one world were two scenarios: their
    pairs were counted twice (intervals too narrow), and one episode in both folders was
    not found. Found by digest, they are one scenario under the first folder's name."""
    from scenarios.result_store import SCENARIO_FILES_JSON
    from scenarios.results import pooled_episodes
    from scenarios.schema import BUILTIN_DIR, scenario_file_digest

    digest = scenario_file_digest(BUILTIN_DIR / "Office.toml") if first == "Office" else "a" * 16
    a, b = tmp_path / "a", tmp_path / "b"
    for folder, name, filt in ((a, first, "standard"), (b, second, "modified")):
        folder.mkdir()
        rows = [scored_record(name, filt, seed, 1.0, None) for seed in range(3)]
        (folder / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
        if name.endswith(".toml"):
            (folder / SCENARIO_FILES_JSON).write_text(json.dumps({name: digest}))
    pooled = pooled_episodes([a, b])
    assert [r["scenario"] for r in pooled] == [first] * 6
    assert paired_difference(pooled, "standard", "modified", "position_rmse_m").n_pairs == 3
    # Now one episode of both folders is the same one, and refused.
    (b / "episodes.jsonl").write_text(json.dumps(scored_record(second, "standard", 0, 1.0, None)) + "\n")
    with pytest.raises(ValueError, match=rf"{re.escape(first)} / standard / seed 0 is in both "):
        pooled_episodes([a, b])
    # Another world under the second name stays a scenario of its own.
    if second.endswith(".toml"):
        (b / SCENARIO_FILES_JSON).write_text(json.dumps({second: "c" * 16}))
        assert {r["scenario"] for r in pooled_episodes([a, b])} == {first, second}


def test_paired_difference_counts_ties_as_neither_and_drops_non_finite_values() -> None:
    rows = [scored_record("A", f, seed, value, None) for f, seed, value in (
        ("ref", 0, 1.0), ("var", 0, 1.0),  # a tie: neither larger nor smaller
        ("ref", 1, 2.0), ("var", 1, 3.0),
        ("ref", 2, 2.0), ("var", 2, 1.0),
        ("ref", 3, 2.0), ("var", 3, float("nan")),  # not finite: no pair
        ("ref", 4, float("inf")), ("var", 4, 1.0),
    )]
    d = paired_difference(rows, "ref", "var", "position_rmse_m")
    assert (d.n_pairs, d.n_larger, d.n_smaller) == (3, 1, 1)
    assert d.difference.n == 3 and d.difference.mean == pytest.approx(0.0)


def test_mean_ci_drops_empty_csv_cells() -> None:
    # An empty CSV cell ("") is a null score, as in collapse_step.
    ci = mean_ci(["", 1.0, 3.0])
    assert (ci.n, ci.mean) == (2, pytest.approx(2.0))
    assert ci.ci_half_width == pytest.approx(12.706204736174698 * math.sqrt(2.0) / math.sqrt(2.0))


def test_cells_name_their_own_n_only_when_it_differs_and_large_numbers_take_an_exponent() -> None:
    both = Interval(3, 2.0, 0.5)
    assert format_interval(both, 2, 3) == "2.00 ± 0.50"
    assert format_interval(both, 2, 4) == "2.00 ± 0.50 (n=3)"
    assert format_interval(Interval(1, 2.0, None), 1, 4) == "2.0 (n=1, CI undefined)"
    assert format_interval(Interval(0, None, None), 1, 4) == "n/a"
    assert format_number(99999.0, 2) == "99999.00"  # below 1e5: fixed decimals
    assert format_number(123456.0, 2) == "1.23e+05"
    assert format_number(-2.0e6, 1) == "-2e+06"


def test_an_empty_collapse_step_is_no_collapse() -> None:
    rows = [scored_record("A", "f", 0, 1.0, None), scored_record("A", "f", 1, 1.0, None), scored_record("A", "f", 2, 1.0, None)]
    rows[0]["collapse_step"], rows[1]["collapse_step"] = "", 7
    (group,) = summarise(rows)
    assert group.n_collapsed == 1
    assert group.scores["collapse_step"].n == 1 and group.scores["collapse_step"].mean == 7.0


def test_another_root_seed_is_another_episode_not_a_rerun(tmp_path: Path) -> None:
    first = scored_record("A", "f", 0, 1.0, None) | {"root_seed": 0}
    second = scored_record("A", "f", 0, 2.0, None) | {"root_seed": 1}
    (tmp_path / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in (first, second)))
    rows = load_episodes(tmp_path)
    assert [(r["root_seed"], r["position_rmse_m"]) for r in rows] == [(0, 1.0), (1, 2.0)]
    assert [r["filter"] for r in label_variants(rows)] == ["f [root_seed=0]", "f [root_seed=1]"]


def test_an_unset_setting_reads_none_in_group_labels_and_video_names(tmp_path: Path) -> None:
    """No step cap is ``max_steps=none`` (``--reference "f [max_steps=none]"`` picks it),
    in the report's groups and in a video's caption and file name, not Python's ``None``."""
    from scenarios.video import _label_stem, _variant_labels

    capped = scored_record("A", "f", 0, 1.0, None) | {"max_steps": 10}
    whole = scored_record("A", "f", 0, 2.0, None) | {"max_steps": None}
    (tmp_path / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in (capped, whole)))
    rows = load_episodes(tmp_path)
    assert [r["filter"] for r in label_variants(rows)] == ["f [max_steps=10]", "f [max_steps=none]"]
    assert [_label_stem(label) for label in _variant_labels(rows, rows[1])] == ["max_steps_none"] * 2
    assert "| f [max_steps=none] |" in write_report(tmp_path, reference="f [max_steps=none]").read_text()


def test_plotted_episode_wraps_the_heading_error_and_scales_the_ancestry_depth(results: Path) -> None:
    log = EpisodeLog.load(results / "logs" / "box-standard-0.npz")
    log.arrays["true_pose"][:, 2] = np.pi - 0.01
    log.arrays["est_pose"][:, 2] = -np.pi + 0.02  # 0.03 rad apart across the cut
    log.arrays["ancestry_depth"] = np.arange(1, 32)
    ep = plotted_episode(log, "X")
    np.testing.assert_allclose(ep.heading_error_rad, 0.03, atol=1e-9)
    # Never resampled: no common ancestor since the start, t steps back at row t (dt_s = 0.1 s).
    np.testing.assert_allclose(ep.ancestry_depth_s, np.arange(31) * 0.1)
    log.arrays["ancestry_depth"] = np.arange(1, 31)
    with pytest.raises(ValueError, match="ancestry_depth has 30 rows, true_pose 31"):
        plotted_episode(log, "X")


def test_the_paired_table_leaves_out_the_reference_itself(results: Path) -> None:
    text = write_report(results).read_text()
    section = text.split("## Paired differences against modified", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| ") and not line.startswith("| filter ")]
    assert [row.split(" | ")[0] for row in rows] == ["| standard"]


def test_the_paired_table_shows_the_scores_asked_for(results: Path) -> None:
    text = write_report(results, paired_fields=["landmark_rmse_m", "position_rmse_m"]).read_text()
    section = text.split("## Paired differences against modified", 1)[1].split("\n## ", 1)[0]
    header = next(line for line in section.splitlines() if line.startswith("| filter "))
    assert header == "| filter | landmark RMSE, matched within 1 m [m] | position RMSE [m] |"
    row = next(line for line in section.splitlines() if line.startswith("| standard | "))
    assert row.split(" | ")[2].startswith(f"{POS_RMSE[0] - 0.25:+.3f}")
    for bad, message in ((["position_rmse_m", "bogus"], "unknown score 'bogus'"), ([], "at least one score")):
        with pytest.raises(ValueError, match=message):
            write_report(results, paired_fields=bad)


def test_the_maps_say_what_their_ellipses_are(results: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    labels = {}
    draw = plots.plot_trajectory_map

    def keep(path, **kwargs):
        labels[kwargs["title"].split(" / ")[1]] = kwargs["ellipse_label"]
        return draw(path, **kwargs)

    monkeypatch.setattr(plots, "plot_trajectory_map", keep)
    write_report(results)
    assert labels == {"standard": plots.ellipse_label("standard"), "modified": plots.ellipse_label("modified")}
    assert "particles' landmarks" in labels["standard"]


def test_the_landmark_rmse_is_read_with_the_map_precision(results: Path) -> None:
    from scenarios.report import ACCURACY, COMPARED

    # The RMSE covers only the landmarks matched within 1 m, so a map of duplicates scores
    # well: the header says so, and the precision chart stands next to the RMSE chart.
    fields = [m.field for m in COMPARED]
    assert fields[fields.index("landmark_rmse_m") + 1] == "map_precision"
    for metrics in (ACCURACY, COMPARED):
        (rmse,) = [m for m in metrics if m.field == "landmark_rmse_m"]
        assert rmse.header == "landmark RMSE, matched within 1 m [m]"
    text = write_report(results).read_text()
    assert "| landmark RMSE, matched within 1 m [m] |" in text
    assert "(plots/compare_map_precision.png)" in text


def test_comparison_bars_carry_each_episode_and_the_score_domain(results: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    calls = {}
    draw = plots.plot_comparison

    def keep(path, values, **kwargs):
        calls[Path(path).stem] = (values, kwargs)
        return draw(path, values, **kwargs)

    monkeypatch.setattr(plots, "plot_comparison", keep)
    write_report(results)
    values, kwargs = calls["compare_position_rmse_m"]
    (std,) = [v for (s, f), v in values.items() if f == "standard"]
    assert std.values == tuple(POS_RMSE.values()) and std.n == 3
    assert kwargs["domain"] == (0.0, None)
    assert calls["compare_map_precision"][1]["domain"] == (0.0, 1.0)


def test_a_filter_keeps_its_colour_in_every_chart_when_another_filter_has_no_data(
        results: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # fastslam2's every episode failed: it has a (n/a) bar in the comparisons but no curve, and
    # the time series gave its colour to the next filter (modified: blue there, orange in the bars).
    with (results / "episodes.jsonl").open("a") as fh:
        fh.write(json.dumps({"scenario": load_episodes(results)[0]["scenario"], "filter": "fastslam2", "seed": 0,
                             "status": "failed", "error": "RuntimeError: boom", "steps": None,
                             "particles": 16}) + "\n")
    figures = {}
    save = plots._save

    def keep(fig, path):
        figures[Path(path).stem] = fig
        return save(fig, path)

    monkeypatch.setattr(plots, "_save", keep)
    write_report(results)
    (series,) = [fig for stem, fig in figures.items() if stem.startswith("series_")]
    legend = series.legends[0]
    lines = {t.get_text().split(" (")[0]: to_hex(h.get_color())
             for t, h in zip(legend.get_texts(), legend.legend_handles)}
    assert set(lines) == {"modified", "standard"}
    for stem in ("compare_position_rmse_m", "compare_map_precision"):
        legend = figures[stem].axes[0].get_legend()
        bars = {t.get_text(): to_hex(h.get_facecolor()) for t, h in zip(legend.get_texts(), legend.legend_handles)
                if isinstance(h, Patch)}
        assert {name: bars[name] for name in lines} == lines, stem
        assert bars["fastslam2"] not in lines.values()


def test_one_setting_recorded_under_two_spellings_is_one_group(tmp_path: Path) -> None:
    """Overrides and sources are read as the batch keys them: ``crossover_prob=0.10``
    and ``0.1``, ``merge_ramps=True`` and ``true`` are one setting; another value is not."""
    rows = [
        scored_record("A", "modified", 0, 1.0, None) | {"overrides": "crossover_prob=0.10", "source": "frontend:merge_ramps=True"},
        scored_record("A", "modified", 1, 2.0, None) | {"overrides": "crossover_prob=0.1", "source": "frontend:merge_ramps=true"},
        scored_record("A", "modified", 2, 3.0, None) | {"overrides": "crossover_prob=0.2", "source": "frontend:merge_ramps=true"},
    ]
    (tmp_path / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    loaded = load_episodes(tmp_path)
    assert [(r["overrides"], r["source"]) for r in loaded] == [
        ("crossover_prob=0.1", "frontend:merge_ramps=true")] * 2 + [("crossover_prob=0.2", "frontend:merge_ramps=true")]
    groups = summarise(label_variants(loaded))
    assert [(g.filter, g.seeds_ok) for g in groups] == [
        ("modified [overrides=crossover_prob=0.1]", (0, 1)), ("modified [overrides=crossover_prob=0.2]", (2,))]


def test_pooling_renames_only_to_a_scenario_an_earlier_folder_holds_episodes_of(tmp_path: Path) -> None:
    """A digest kept of a file with no episode (its batch killed before the first record)
    must not rename the episodes of another name of that world; and one folder holding a
    world under two names (written before the resume refused that) keeps both, as its own
    report did, rather than refusing its episodes as found "in both" itself."""
    from scenarios.result_store import SCENARIO_FILES_JSON
    from scenarios.results import pooled_episodes
    from scenarios.schema import BUILTIN_DIR, scenario_file_digest

    a = tmp_path / "a"
    a.mkdir()
    (a / "episodes.jsonl").write_text("".join(json.dumps(scored_record("b.toml", f, 0, 1.0, None)) + "\n"
                                              for f in ("standard", "modified")))
    (a / SCENARIO_FILES_JSON).write_text(json.dumps({"a.toml": "x" * 16, "b.toml": "x" * 16}))
    assert {r["scenario"] for r in pooled_episodes([a])} == {"b.toml"}
    later = tmp_path / "later"  # the world under a third name: named as a's episodes name it, b.toml
    later.mkdir()
    (later / "episodes.jsonl").write_text(json.dumps(scored_record("c.toml", "fastslam2", 0, 1.0, None)) + "\n")
    (later / SCENARIO_FILES_JSON).write_text(json.dumps({"c.toml": "x" * 16}))
    assert [r["scenario"] for r in pooled_episodes([a, later])] == ["b.toml"] * 3
    old = tmp_path / "old"
    old.mkdir()
    names = ("Office", "scenarios/builtin/Office.toml")
    (old / "episodes.jsonl").write_text("".join(json.dumps(scored_record(n, "standard", 0, 1.0, None)) + "\n"
                                                for n in names))
    (old / SCENARIO_FILES_JSON).write_text(json.dumps({names[1]: scenario_file_digest(BUILTIN_DIR / "Office.toml")}))
    assert [r["scenario"] for r in pooled_episodes([old])] == list(names)


def test_report_command_takes_reference_more_than_once(results: Path, capsys) -> None:
    # write_report takes several; the command's --reference must hand it every one given
    # (argparse would otherwise keep the last).
    from scenarios.cli import main

    assert main(["report", str(results), "--reference", "standard", "--reference", "modified"]) == 0
    text = (results / "report.md").read_text()
    assert [line for line in text.splitlines() if line.startswith("## Paired differences against")] == [
        "## Paired differences against standard", "## Paired differences against modified"]


def test_one_world_in_three_folders_is_named_as_the_first_folder_names_it(tmp_path: Path) -> None:
    """The second folder's name of a world must not become the name the third folder's
    episodes of it are renamed to: all three are the first folder's scenario."""
    names = ("toml/a.toml", "/elsewhere/toml/a.toml", "/third/toml/a.toml")
    folders = [results_folder(tmp_path / f"f{k}", [scored_record(name, filt, 0, 1.0, None)], {name: "d" * 16})
               for k, (name, filt) in enumerate(zip(names, ("standard", "modified", "fastslam2")))]
    assert [r["scenario"] for r in pooled_episodes(folders)] == [names[0]] * 3


def test_a_later_folders_log_is_found_from_the_first_folder(tmp_path: Path) -> None:
    """A record of a folder after the first names its log by absolute path, so a log that
    only that folder holds is found (the plots read logs from the first folder)."""
    first = results_folder(tmp_path / "first", [scored_record("A", "standard", 0, 1.0, None)])
    other = results_folder(tmp_path / "other", [scored_record("A", "modified", 0, 1.0, "logs/only-here.npz"),
                                               scored_record("A", "modified", 1, 1.0, "bare.npz")])
    (other / "logs").mkdir()
    for name in ("only-here.npz", "bare.npz"):
        (other / "logs" / name).write_bytes(b"x")
    rows = {r["seed"]: r for r in pooled_episodes([first, other]) if r["filter"] == "modified"}
    assert Path(rows[0]["log"]).is_absolute()
    assert find_episode_log(first, rows[0]) == (other / "logs" / "only-here.npz").resolve()
    # A bare file name inside the other folder's logs/ is found there too.
    assert find_episode_log(first, rows[1]) == (other / "logs" / "bare.npz").resolve()


def test_an_empty_collapse_step_in_a_record_is_read_as_no_collapse(tmp_path: Path) -> None:
    """``collapse_step`` may be recorded empty (as the CSV spells "no collapse"): the
    record loads, and the report counts it as no collapse."""
    rows = [scored_record("A", "f", seed, 1.0, None) for seed in range(3)]
    rows[0]["collapse_step"], rows[1]["collapse_step"] = "", 7
    folder = results_folder(tmp_path / "r", rows)
    (group,) = summarise(load_episodes(folder))
    assert group.n_collapsed == 1 and group.scores["collapse_step"].n == 1


def test_mean_ci_leaves_out_infinite_values() -> None:
    """"Null, NaN and inf values are left out": an inf score (a diverged episode's
    RMSE, say) would make the mean and the interval inf."""
    from scenarios.intervals import finite_values

    ci = mean_ci([1.0, float("inf"), 3.0, float("-inf"), None])
    assert ci.n == 2 and ci.mean == pytest.approx(2.0)
    assert ci.ci_half_width == pytest.approx(mean_ci([1.0, 3.0]).ci_half_width)
    np.testing.assert_array_equal(finite_values(["", "inf", 2, "nan"]), [2.0])


def test_the_by_seed_paired_table_counts_seeds_whose_mean_difference_is_positive() -> None:
    # write_report's text: "in brackets the seeds whose mean difference is positive" --
    # positive seeds over seeds, not over pairs. Seed 0 in worlds A and B (+0.5, +1.0),
    # seed 1 in A only (-1.0), root seed 7's seed 0 in C (+2.0): 2 of 3 seeds, from 4
    # pairs (3 of them positive).
    rows = [scored_record(s, f, seed, value, root_seed=0) for s, f, seed, value in (
        ("A", "ref", 0, 1.0), ("A", "var", 0, 1.5), ("A", "ref", 1, 2.0), ("A", "var", 1, 1.0),
        ("B", "ref", 0, 3.0), ("B", "var", 0, 4.0),
    )]  # fmt: skip
    rows += [scored_record("C", f, 0, value, root_seed=7) for f, value in (("ref", 1.0), ("var", 3.0))]
    by_seed = _paired_table(rows, "ref", ("position_rmse_m",), by_seed=True)
    by_pair = _paired_table(rows, "ref", ("position_rmse_m",))
    assert by_seed[2].startswith("| var | ") and by_seed[2].endswith(" (2/3) |")
    assert by_pair[2].startswith("| var | ") and by_pair[2].endswith(" (3/4) |")


def test_the_paired_table_gives_a_diverged_nees_an_exponent_as_the_score_tables_do() -> None:
    # --paired nees_mean printed /tmp/ref_run's modified minus standard as
    # "+27036799.51 ± 23265347.60 (6/6)" (ten digits, eight of them noise) where the
    # Accuracy table shows the NEES means as 2.38e+07.
    rows = [scored_record("A", f, seed, 1.0, nees_mean=nees) for f, seed, nees in (
        ("ref", 0, 3.0e6), ("var", 0, 2.9e7), ("ref", 1, 1.0e6), ("var", 1, 3.4e7), ("ref", 2, 2.0), ("var", 2, 2.5e7),
    )]  # fmt: skip
    table = _paired_table(rows, "ref", ("nees_mean", "position_rmse_m"))
    assert table[2] == "| var | +2.8e+07 ± 1.08e+07 (3/3) | +0.000 ± 0.000 (0/3) |"
    assert format_number(2.8e7, 2, signed=True) == "+2.8e+07" and format_number(-0.5, 2, signed=True) == "-0.50"
    assert format_number(0.5, 3, signed=True) == "+0.500"


def test_a_nonzero_half_width_never_prints_as_zero() -> None:
    """The paired table showed association accuracy, modified-no-crossover minus modified
    over /tmp/c5_36's 108 pairs (-0.0058, half-width 0.0029), as "-0.01 ± 0.00": no
    uncertainty, and no way to see that the interval excludes 0. A half-width that would
    round to zero at the column's decimals gets those of its first significant digit,
    the mean too; one that is exactly 0 (every value equal) still prints as 0."""
    assert format_interval(Interval(108, -0.0058, 0.0029), 2, 108) == "-0.006 ± 0.003"
    assert format_interval(Interval(108, 0.0084, 0.00047), 3, 108) == "0.0084 ± 0.0005"
    assert format_interval(Interval(36, 1.0, 0.0), 2, 36) == "1.00 ± 0.00"
    assert format_interval(Interval(3, 2.0, 0.5), 2, 3) == "2.00 ± 0.50"  # wide enough: unchanged
    assert format_interval(Interval(3, 0.95, 0.004), 2, 3) == "0.950 ± 0.004"  # was "0.95 ± 0.00"
    rows = [scored_record("A", f, seed, 0.5, association_accuracy=value)
            for seed, (ref, var) in enumerate(((0.90, 0.894), (0.91, 0.905), (0.92, 0.913), (0.93, 0.925)))
            for f, value in (("ref", ref), ("var", var))]
    (row,) = _paired_table(rows, "ref", ("association_accuracy",))[2:]
    d = paired_difference(rows, "ref", "var", "association_accuracy")
    assert d.difference.ci_half_width < 0.005  # would print as "± 0.00" at the column's 2 decimals
    assert row == f"| var | {d.difference.mean:+.3f} ± {d.difference.ci_half_width:.3f} (0/4) |"
