"""report.md from a tiny synthetic results folder: CI numbers, failures, plots, bad input."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from scenarios import plots
from scenarios.episode_log import EpisodeLog
from scenarios.report import (
    SCORE_FIELDS,
    find_episode_log,
    load_episodes,
    mean_ci,
    summarise,
    world_episode,
    write_report,
)

SCENARIO_TOML = """
name = "Box"
dt_s = 0.1
max_episode_steps = 100
walls = [[0.0, 0.0, 6.0, 0.0], [6.0, 0.0, 6.0, 4.0], [6.0, 4.0, 0.0, 4.0], [0.0, 4.0, 0.0, 0.0]]
[robot]
start_xy_m = [1.0, 1.0]
start_heading_deg = 90.0
[route]
waypoints = [[1.0, 3.0], [5.0, 3.0]]
"""

# Hand-computed: values (1, 2, 4): mean 7/3, s = sqrt(7/3), t_{0.975, 2} = 4.302652729749464.
POS_RMSE = {0: 1.0, 1: 2.0, 2: 4.0}
T_975_DF2 = 4.302652729749464
HALF_3 = T_975_DF2 * math.sqrt(7.0 / 3.0) / math.sqrt(3.0)


def _rot(phi: float) -> np.ndarray:
    return np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])


def _log(seed: int, start_world: np.ndarray, scenario: str, filt: str) -> EpisodeLog:
    """A log in the runner's layout: truth in both frames, estimates in the filter frame."""
    rng = np.random.default_rng(seed)
    t_rows = 31
    true_f = np.zeros((t_rows, 3))
    true_f[:, 0] = np.linspace(0.0, 2.0, t_rows)  # straight ahead in the filter frame
    est_f = true_f + np.array([0.0, 0.1, 0.02])
    r = _rot(start_world[2])
    true_w = np.column_stack([true_f[:, :2] @ r.T + start_world[:2], true_f[:, 2] + start_world[2]])
    lm_world = np.array([[0.0, 4.0], [6.0, 4.0], [2.0, 4.0]])
    lm_f = (lm_world - start_world[:2]) @ r  # world -> filter: R^T (p - t)
    n = 16
    arrays = {
        "true_pose_world": true_w,
        "true_pose": true_f,
        "est_pose": est_f,
        "est_pose_cov": np.tile(np.eye(3) * 0.01, (t_rows, 1, 1)),
        "diag_ess_ratio": np.linspace(1.0, 0.5, t_rows),
        "diag_landmark_diversity": np.concatenate([[np.nan], np.linspace(1.0, 0.2, t_rows - 1)]),
        "true_landmark_ids": np.arange(3),
        "true_landmarks": lm_f,
        "true_landmarks_world": lm_world,
        "map_ids": np.array([0, 1]),
        "map_means": lm_f[:2] + 0.05,
        "map_covs": np.stack([np.diag([0.04, 0.01])] * 2),
        "snap_pose": est_f[-1] + rng.normal(0.0, 0.05, (n, 3)),
        "snap_landmarks": lm_f[None, :2] + rng.normal(0.0, 0.05, (n, 2, 2)),
        "snap_landmark_ids": np.array([0, 1]),
        "snap_weights": np.full(n, 1.0 / n),
    }
    return EpisodeLog(arrays=arrays, meta={"scenario": scenario, "filter": filt, "seed": seed})


def _record(scenario: str, filt: str, seed: int, value: float, log: str | None) -> dict:
    row = {"scenario": scenario, "filter": filt, "seed": seed, "status": "ok", "error": "",
           "steps": 30, "particles": 16, "log": log}
    row.update({f: 0.5 for f in SCORE_FIELDS})
    row.update(position_rmse_m=value, collapse_step=None)
    return row


@pytest.fixture
def results(tmp_path: Path) -> Path:
    scenario = tmp_path / "Box.toml"
    scenario.write_text(SCENARIO_TOML)
    out = tmp_path / "results"
    (out / "logs").mkdir(parents=True)
    start = np.array([1.0, 1.0, np.pi / 2])
    rows = []
    for seed, value in POS_RMSE.items():
        name = f"box-standard-{seed}.npz"
        (out / "logs" / name).write_bytes(_log(seed, start, str(scenario), "standard").to_bytes())
        rows.append(_record(str(scenario), "standard", seed, value, name))
    lone = _record(str(scenario), "modified", 0, 0.25, "box-modified-0.npz")
    lone["collapse_step"] = 12
    (out / "logs" / "box-modified-0.npz").write_bytes(_log(0, start, str(scenario), "modified").to_bytes())
    rows.append(lone)
    rows.append({"scenario": str(scenario), "filter": "modified", "seed": 1, "status": "failed",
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
    groups = {(g.scenario.rsplit("/", 1)[-1], g.filter): g for g in summarise(load_episodes(results))}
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
    compared = ("position_rmse_m", "landmark_rmse_m", "association_accuracy", "ess_ratio_mean",
                "landmark_diversity_final")
    pngs = sorted((results / "plots").glob("*.png"))
    names = {p.name for p in pngs}
    assert {f"compare_{f}.png" for f in compared} <= names
    assert sum(n.startswith("map_") for n in names) == 2  # one per scenario x filter
    assert sum(n.startswith("series_") for n in names) == 1  # one per scenario
    for png in pngs:
        assert f"]({(png.relative_to(results)).as_posix()})" in text
        w, h = _png_size(png)
        kind = png.name.split("_", 1)[0]
        size_in = {"compare": plots.COMPARISON_SIZE_IN, "map": plots.MAP_SIZE_IN,
                   "series": plots.SERIES_SIZE_IN}[kind]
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


def test_world_episode_undoes_the_start_pose(results: Path) -> None:
    row = load_episodes(results)[0]
    path = find_episode_log(results, row)
    assert path is not None
    ep = world_episode(EpisodeLog.load(path), str(path))
    # The filter frame's +x is the world's +y from (1, 1): estimates offset by +0.1 in
    # filter y land at world x - 0.1.
    np.testing.assert_allclose(ep.est_pose[0], [0.9, 1.0, np.pi / 2 + 0.02], atol=1e-12)
    np.testing.assert_allclose(ep.map_means, [[0.0 - 0.05, 4.0 + 0.05], [6.0 - 0.05, 4.0 + 0.05]],
                               atol=1e-12)
    # A covariance elongated along filter x is elongated along world y.
    np.testing.assert_allclose(ep.map_covs[0], np.diag([0.01, 0.04]), atol=1e-12)
    np.testing.assert_allclose(ep.position_error_m, 0.1, atol=1e-12)


def test_missing_log_and_unknown_scenario_are_noted(results: Path) -> None:
    rows = [json.loads(line) for line in (results / "episodes.jsonl").read_text().splitlines()]
    rows[0]["log"] = "gone.npz"
    for row in rows:
        row["scenario"] = "NoSuchScenario"
    (results / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    text = write_report(results).read_text()
    assert "no episode log for NoSuchScenario / standard / seed 0 (log field 'gone.npz')" in text
    assert "walls of scenario 'NoSuchScenario' not drawn" in text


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
    ],
)
def test_malformed_rows_name_file_and_line(tmp_path: Path, line: str, message: str) -> None:
    good = _record("A", "f", 9, 1.0, None)
    (tmp_path / "episodes.jsonl").write_text(json.dumps(good) + "\n" + line + "\n")
    with pytest.raises(ValueError, match=message):
        load_episodes(tmp_path)


def test_bad_score_value_and_duplicates(tmp_path: Path) -> None:
    bad = _record("A", "f", 0, 1.0, None)
    bad["landmark_rmse_m"] = "0.3"
    (tmp_path / "episodes.jsonl").write_text(json.dumps(bad) + "\n")
    with pytest.raises(ValueError, match=r"episodes.jsonl:1: field 'landmark_rmse_m' must be a number"):
        load_episodes(tmp_path)
    row = _record("A", "f", 0, 1.0, None)
    (tmp_path / "episodes.jsonl").write_text((json.dumps(row) + "\n") * 2)
    with pytest.raises(ValueError, match=r"episodes.jsonl:2: .*already recorded on line 1"):
        load_episodes(tmp_path)
    (tmp_path / "episodes.jsonl").write_text("\n\n")
    with pytest.raises(ValueError, match="holds no episode records"):
        load_episodes(tmp_path)


def test_broken_log_names_the_file(results: Path) -> None:
    (results / "logs" / "box-standard-1.npz").write_bytes(b"not an npz")
    with pytest.raises(ValueError, match="box-standard-1.npz"):
        write_report(results)
