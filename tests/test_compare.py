"""``bearing-slam compare``: the smoother on an episode log (with its scenario's odometry
noise), the aggregation, a resumed compare, and a tiny run."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from envs.camera import CameraModel, wrap_angle
from scenarios.compare import (
    METHODS,
    accuracy_rows,
    accuracy_table,
    cost_rows,
    cost_table,
    main_compare,
    smooth_log,
    smoother_config_for,
)
from scenarios.episode_log import EpisodeLog
from scenarios.schema import builtin_scenario
from tests.optional_extras import gtsam_installed, needs_gtsam


DT_S = 0.1
SIGMA_RAD = 0.005


def synthetic_log(seed: int, start: np.ndarray, steps: int = 250) -> EpisodeLog:
    """A runner-style episode log (world frame, robot starting at ``start``) of a robot
    driving a 2.5 m circle inside a ring of 16 landmarks, one spurious detection a frame."""
    rng = np.random.default_rng(seed)
    cam = CameraModel()
    c, s = np.cos(start[2]), np.sin(start[2])
    rot = np.array([[c, -s], [s, c]])
    ang = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
    local_lm = np.stack([4.0 * np.cos(ang), 4.0 * np.sin(ang) + 2.5], axis=1)
    world_lm = local_lm @ rot.T + start[:2]
    pose = np.zeros(3)
    local_poses, odometry = [pose.copy()], []
    det_step, det_true, det_bearing = [], [], []
    v, om = 0.5, 0.2
    for t in range(1, steps + 1):
        h = pose[2] + om * DT_S
        pose = np.array([pose[0] + v * DT_S * np.cos(h), pose[1] + v * DT_S * np.sin(h), h])
        local_poses.append(pose.copy())
        odometry.append([v + rng.normal() * (0.05 * v + 0.005), om + rng.normal() * (0.05 * om + 0.005)])
        d = local_lm - pose[:2]
        b = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - pose[2])
        seen = np.flatnonzero(cam.in_view(b))
        det_step += [t] * (seen.size + 1)
        det_true += [*seen.tolist(), -1]
        det_bearing += [*wrap_angle(b[seen] + rng.normal(size=seen.size) * SIGMA_RAD).tolist(), rng.uniform(-0.5, 0.5)]
    local_poses = np.array(local_poses)
    true_pose = np.concatenate(
        [local_poses[:, :2] @ rot.T + start[:2], wrap_angle(local_poses[:, 2:] + start[2])], axis=1
    )
    arrays = {
        "true_pose": true_pose,
        "start_pose": start,
        "dt_s": np.asarray(DT_S),
        "odometry": np.array(odometry),
        "det_step": np.array(det_step),
        "det_true_id": np.array(det_true),
        "det_bearing_rad": np.array(det_bearing),
        "det_sigma_rad": np.full(len(det_bearing), SIGMA_RAD),
        "true_landmark_ids": np.arange(16),
        "true_landmark_positions": world_lm,
        "seen_true_ids": np.unique([t for t in det_true if t >= 0]),
    }
    return EpisodeLog(arrays=arrays, meta={"scenario": "Ring", "seed": seed, "root_seed": 0})


def test_the_accuracy_table_gives_a_diverged_nees_an_exponent() -> None:
    # A collapsed PF's NEES (1e5-1e8, set by scoring.COV_FLOOR) printed as 405529.72
    # (431531.07) at two decimals: digits of noise, where the report and RESULTS.md give 4.06e+05.
    row = {"scenario": "A", "method": "modified", "episodes": 2, "ok": 2, "position_rmse_m": 0.04,
           "landmark_rmse_m": 0.49, "map_precision": 0.61, "map_recall": 0.72, "nees_mean": 405529.724,
           "position_rmse_m_ratio_to_smoother": 3.1, "landmark_rmse_m_ratio_to_smoother": 2.82,
           "map_precision_ratio_to_smoother": 0.61, "map_recall_ratio_to_smoother": 1.43,
           "nees_mean_ratio_to_smoother": 431531.07}
    line = accuracy_table([row]).splitlines()[-1]
    assert "| 0.040 (3.10) " in line and "| 4.06e+05 (4.32e+05) |" in line
    row.update(nees_mean=3.0, nees_mean_ratio_to_smoother=2.0)
    assert accuracy_table([row]).splitlines()[-1].endswith("| 3.00 (2.00)       |")  # padded to its header


@needs_gtsam
def test_smoother_on_a_log_is_scored_in_the_world_frame() -> None:
    from filter.smoother import SmootherConfig, dead_reckon

    start = np.array([3.0, -2.0, 1.2])
    log = synthetic_log(4, start)
    record, result = smooth_log(log, SmootherConfig(speed_noise_mps=0.005, turn_noise_radps=0.005))
    assert record["converged"] and record["method"] == "smoother"
    dr = dead_reckon(log["odometry"], DT_S)
    dr_err = np.linalg.norm(dr[1:, :2] - (log["true_pose"][1:, :2] - start[:2]) @ np.array(
        [[np.cos(start[2]), -np.sin(start[2])], [np.sin(start[2]), np.cos(start[2])]]), axis=1)
    # Measured: 0.016 m against dead reckoning 0.087 m; landmark RMSE 0.19 m, all mapped.
    assert record["position_rmse_m"] < 0.5 * float(np.sqrt(np.mean(dr_err**2)))
    assert record["map_recall"] == 1.0 and record["map_precision"] == 1.0
    assert record["landmark_rmse_m"] < 0.4
    assert 0.2 < record["nees_mean"] < 10.0
    assert record["bearings_used"] == int(np.count_nonzero(log["det_true_id"] >= 0))  # spurious left out
    assert record["dead_reckoning_position_rmse_m"] == pytest.approx(float(np.sqrt(np.mean(dr_err**2))))


def test_a_log_without_bearings_is_refused() -> None:
    from filter.smoother import SmootherConfig

    log = synthetic_log(0, np.zeros(3), steps=20)
    arrays = {k: v for k, v in log.arrays.items() if k != "det_bearing_rad"}
    with pytest.raises(ValueError, match="det_bearing_rad"):
        smooth_log(EpisodeLog(arrays=arrays, meta=log.meta), SmootherConfig())


def test_ratios_pair_seeds_and_skip_unconverged_smoothers() -> None:
    def rec(method: str, seed: int, rmse: float, status: str = "ok") -> dict:
        return {"scenario": "A", "filter": method, "seed": seed, "status": status, "position_rmse_m": rmse,
                "landmark_rmse_m": 2 * rmse, "map_precision": 1.0, "map_recall": 0.5, "nees_mean": 3.0,
                "nees_in_bounds": 0.9, "association_accuracy": 0.8, "filter_ms_per_step": rmse}

    records = [rec(m, s, r) for m, base in zip(METHODS, (1.0, 2.0, 3.0)) for s, r in ((0, base), (1, base + 1))]
    smoother = [
        {"scenario": "A", "seed": 0, "converged": True, "position_rmse_m": 0.5, "landmark_rmse_m": 1.0,
         "map_precision": 1.0, "map_recall": 0.5, "nees_mean": 1.5, "solve_ms_per_step": 0.2},
        {"scenario": "A", "seed": 1, "converged": False, "position_rmse_m": None, "solve_ms_per_step": 0.3},
    ]  # fmt: skip
    rows = {r["method"]: r for r in accuracy_rows(records, smoother)}
    assert rows["standard"]["position_rmse_m"] == pytest.approx(1.5)  # both seeds
    assert rows["standard"]["position_rmse_m_ratio_to_smoother"] == pytest.approx(2.0)  # seed 0 only
    assert rows["fastslam2"]["nees_mean_ratio_to_smoother"] == pytest.approx(2.0)
    assert rows["smoother"]["ok"] == 1 and rows["smoother"]["episodes"] == 2
    assert rows["smoother"]["position_rmse_m_ratio_to_smoother"] == pytest.approx(1.0)
    assert "dead-reckoning" in rows and rows["dead-reckoning"]["position_rmse_m"] is None
    cost = cost_rows([dict(r, particles=100) for r in records if r["seed"] == 0], smoother, records, 100)
    by = {(c["method"], c["N"]): c for c in cost}
    assert by[("modified", 100)]["ratio_to_standard"] == pytest.approx(2.0)
    assert by[("smoother", None)]["ratio_to_standard"] == pytest.approx(0.25 / 1.5)
    assert "smoother" in accuracy_table(list(rows.values())) and "x standard" in cost_table(cost)
    assert cost_table(cost).endswith("\n\nsmoother: batch solve time / steps; ratio to the standard PF at N = 100 "
                                     "in the accuracy episodes.")


@needs_gtsam
def test_tiny_compare_run_writes_both_tables(tmp_path, capsys) -> None:
    out = tmp_path / "cmp"
    argv = ["--out", str(out), "--scenarios", "Corridor", "--seeds", "2", "--particles", "20",
            "--measurements", "oracle", "--max-steps", "40", "--jobs", "1", "--no-progress",
            "--cost-particles", "10,20", "--cost-steps", "5", "--cost-scenario", "Corridor",
            "--filters", "modified-no-crossover,modified"]  # fmt: skip  (an extra filter; modified is one of the three)
    assert main_compare(argv) == 0
    printed = capsys.readouterr().out
    assert "## Accuracy" in printed and "## Cost" in printed
    assert (out / "compare.md").read_text().startswith(
        "# Standard PF, modified PF, FastSLAM 2.0, modified-no-crossover and the GTSAM smoother")
    # Two sentences, two paragraphs: on adjacent lines Markdown ran them into one
    # ("... 0 of 2 Smoother landmarks left out ...").
    assert "Smoother not converged (no numbers): 0 of 2.\n\nSmoother landmarks left out" in (out / "compare.md").read_text()
    data = json.loads((out / "compare.json").read_text())
    assert data["settings"]["filters"] == [*METHODS, "modified-no-crossover"]
    methods = [r["method"] for r in data["accuracy"]]
    assert methods == [*METHODS, "modified-no-crossover", "smoother", "dead-reckoning"]
    for row in data["accuracy"]:
        assert {"scenario", "method", "position_rmse_m", "landmark_rmse_m", "map_precision", "map_recall",
                "nees_mean", "position_rmse_m_ratio_to_smoother"} <= set(row)
        assert row["ok"] == 2
    dr = next(r for r in data["accuracy"] if r["method"] == "dead-reckoning")
    assert dr["position_rmse_m"] > 0 and dr["landmark_rmse_m"] is None
    assert {(c["method"], c["N"]) for c in data["cost"]} >= {(m, n) for m in (*METHODS, "modified-no-crossover")
                                                            for n in (10, 20)}
    for c in data["cost"]:
        assert c["ms_per_step"] > 0
        if c["method"] == "standard":
            assert c["ratio_to_standard"] == pytest.approx(1.0)
    assert len(data["smoother"]) == 2 and all("converged" in s for s in data["smoother"])
    # A rerun resumes: no episode is redone and the tables come out the same.
    assert main_compare(argv) == 0
    assert json.loads((out / "compare.json").read_text())["accuracy"] == data["accuracy"]
    # A smoother row torn by a kill mid-write is cut off and redone.
    rows_file = out / "smoother.jsonl"
    rows_file.write_bytes(rows_file.read_bytes()[:-20])
    assert main_compare(argv) == 0
    assert json.loads((out / "compare.json").read_text())["accuracy"] == data["accuracy"]
    # Other episodes in the same folder (another step cap) are smoothed anew, not matched
    # to the rows of the first episodes by scenario and seed.
    shorter = list(argv)
    shorter[shorter.index("--max-steps") + 1] = "30"
    assert main_compare(shorter) == 0
    again = json.loads((out / "compare.json").read_text())["smoother"]
    assert [r["max_steps"] for r in again] == [30, 30]
    assert all(a["steps"] < b["steps"] for a, b in zip(again, data["smoother"]))


def _rot(phi: float) -> np.ndarray:
    return np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])


def test_smoother_scores_are_those_of_its_trajectory_over_the_steps(monkeypatch) -> None:
    """``smooth`` replaced by a scripted answer in the smoother's frame (the start pose's):
    every score is recomputed by hand in that frame, where the rigid transform cancels."""
    import filter.smoother as smoother_module
    from filter.smoother import SmootherConfig, SmootherResult

    start = np.array([1.0, 2.0, np.pi / 2])
    # At step 3 the world headings (start + pi/2 +- 0.04) lie either side of the +-pi cut.
    est_f = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.1], [2.0, 0.0, 0.2], [3.0, 0.5, np.pi / 2 + 0.04]])
    true_f = np.array([[0.0, 0.0, 0.0], [1.0, 0.1, 0.1], [2.0, 0.0, 0.3], [3.0, 0.3, np.pi / 2 - 0.04]])
    cov_f = np.tile(np.diag([0.04, 0.01, 0.01]), (4, 1, 1))  # anisotropic: its rotation matters
    landmark_f = np.array([[2.0, 1.0]])
    true_world = np.concatenate([true_f[:, :2] @ _rot(start[2]).T + start[:2],
                                 wrap_angle(true_f[:, 2:] + start[2])], axis=1)
    answer = SmootherResult(
        converged=True, message="", trajectory=est_f, pose_covs=cov_f, landmark_ids=np.array([0]),
        landmark_positions=landmark_f, landmark_covs=None, excluded_ids=np.zeros(0, dtype=np.int64),
        dead_reckoning=est_f, initial_error=1.0, final_error=0.5, iterations=3, n_bearings=2, solve_time_s=0.03,
    )
    monkeypatch.setattr(smoother_module, "smooth", lambda *args, **kwargs: answer)
    log = EpisodeLog(arrays={
        "true_pose": true_world, "start_pose": start, "dt_s": np.asarray(DT_S),
        "odometry": np.full((3, 2), 0.1), "det_step": np.array([1, 2]), "det_true_id": np.array([0, 0]),
        "det_bearing_rad": np.array([0.3, 0.4]), "det_sigma_rad": np.full(2, SIGMA_RAD),
        "true_landmark_ids": np.array([0]),
        "true_landmark_positions": (landmark_f + [0.0, 0.3]) @ _rot(start[2]).T + start[:2],
        "seen_true_ids": np.array([0]),
    }, meta={"scenario": "S", "seed": 0, "root_seed": 0})
    record, _ = smooth_log(log, SmootherConfig())
    # Steps 1..3 only (row 0 is the start, error 0 by construction).
    err = np.array([0.1, 0.0, 0.2])
    head = np.array([0.0, -0.1, 0.08])  # est - true, wrapped (not 0.08 - 2 pi)
    assert record["steps"] == 3
    assert record["position_rmse_m"] == pytest.approx(np.sqrt(np.mean(err**2)))
    assert record["final_position_error_m"] == pytest.approx(0.2)
    assert record["heading_rmse_rad"] == pytest.approx(np.sqrt(np.mean(head**2)))
    # NEES of e = true - est = [0, (0.1, 0, -0.2), -head]: the y error meets P_yy = 0.01 in
    # the smoother's frame (P_xx = 0.04 would take it, had the covariance not been rotated).
    nees = np.array([0.1, 0.0, -0.2]) ** 2 / 0.01 + head**2 / 0.01
    assert record["nees_mean"] == pytest.approx(nees.mean(), rel=1e-6)
    assert record["landmark_rmse_m"] == pytest.approx(0.3) and record["map_recall"] == 1.0
    assert record["solve_ms_per_step"] == pytest.approx(1e3 * 0.03 / 3)


def test_ratios_use_only_seeds_where_both_have_a_value_and_the_smoother_converged() -> None:
    rows = [
        {"scenario": "A", "filter": "standard", "seed": 0, "status": "ok", "position_rmse_m": 1.0, "landmark_rmse_m": None},
        {"scenario": "A", "filter": "standard", "seed": 1, "status": "ok", "position_rmse_m": 3.0, "landmark_rmse_m": 4.0},
        {"scenario": "A", "filter": "standard", "seed": 2, "status": "ok", "position_rmse_m": 9.0, "landmark_rmse_m": 9.0},
    ]
    smoother = [
        {"scenario": "A", "seed": 0, "converged": True, "position_rmse_m": 0.5, "landmark_rmse_m": 1.0,
         "dead_reckoning_position_rmse_m": 2.0},
        {"scenario": "A", "seed": 1, "converged": True, "position_rmse_m": 1.5, "landmark_rmse_m": 2.0,
         "dead_reckoning_position_rmse_m": 4.0},
        # Not converged: its numbers (had it any) are no floor.
        {"scenario": "A", "seed": 2, "converged": False, "position_rmse_m": 0.1, "landmark_rmse_m": 0.1,
         "dead_reckoning_position_rmse_m": 8.0},
        {"scenario": "A", "seed": 3, "converged": False, "message": "RuntimeError: x", "excluded_landmarks": None},
    ]
    by = {r["method"]: r for r in accuracy_rows(rows, smoother)}
    std = by["standard"]
    assert std["position_rmse_m_ratio_to_smoother"] == pytest.approx(2.0 / 1.0)  # seeds 0, 1
    assert std["landmark_rmse_m_ratio_to_smoother"] == pytest.approx(4.0 / 2.0)  # seed 1 only
    dr = by["dead-reckoning"]
    assert dr["position_rmse_m"] == pytest.approx(14.0 / 3) and (dr["ok"], dr["episodes"]) == (3, 4)
    assert dr["position_rmse_m_ratio_to_smoother"] == pytest.approx(3.0 / 1.0)  # (2 + 4) / (0.5 + 1.5)


def test_ratios_pair_each_record_with_the_smoother_row_of_its_own_episode() -> None:
    # The same scenario and seed under two root seeds are two episodes.
    base = {"scenario": "A", "filter": "standard", "seed": 0, "status": "ok", "source": "frontend", "max_steps": None}
    rows = [{**base, "root_seed": 0, "position_rmse_m": 1.0}, {**base, "root_seed": 1, "position_rmse_m": 3.0}]
    smoother = [
        {"scenario": "A", "seed": 0, "root_seed": 0, "source": "frontend", "max_steps": None, "converged": True,
         "position_rmse_m": 0.5, "dead_reckoning_position_rmse_m": 2.0},
        {"scenario": "A", "seed": 0, "root_seed": 1, "source": "frontend", "max_steps": None, "converged": False,
         "position_rmse_m": None, "dead_reckoning_position_rmse_m": 6.0},
    ]
    by = {r["method"]: r for r in accuracy_rows(rows, smoother)}
    # Only root seed 0 has a converged smoother: 1.0 / 0.5, not (1 + 3) / 2 / 0.5.
    assert by["standard"]["position_rmse_m_ratio_to_smoother"] == pytest.approx(2.0)
    assert by["dead-reckoning"]["position_rmse_m_ratio_to_smoother"] == pytest.approx(4.0)


def test_cost_ratio_is_none_without_a_standard_run_at_that_n() -> None:
    cost = [{"filter": "modified", "particles": 50, "status": "ok", "filter_ms_per_step": 2.0},
            {"filter": "standard", "particles": 100, "status": "ok", "filter_ms_per_step": 1.0},
            {"filter": "modified", "particles": 100, "status": "ok", "filter_ms_per_step": 3.0},
            {"filter": "fastslam2", "particles": 100, "status": "failed", "filter_ms_per_step": 0.1}]
    by = {(r["method"], r["N"]): r for r in cost_rows(cost, [], [], 100)}
    assert by[("modified", 50)]["ms_per_step"] == 2.0 and by[("modified", 50)]["ratio_to_standard"] is None
    assert by[("modified", 100)]["ratio_to_standard"] == pytest.approx(3.0)
    assert by[("fastslam2", 100)]["ms_per_step"] is None  # a failed run has no cost
    assert ("smoother", None) not in by  # no smoother record: no smoother row


def test_compare_checks_its_extra_filters_before_any_episode(tmp_path) -> None:
    # Refused before compare looks for the gtsam extra, which it checks last.
    from scenarios.cli import UsageError
    from scenarios.compare import compare_arguments

    base = ["--out", str(tmp_path / "cmp"), "--scenarios", "Corridor"]
    with pytest.raises(UsageError, match=r"^unknown filter 'modifed' \(did you mean 'modified'\?\)"):
        compare_arguments([*base, "--filters", "modifed"])
    with pytest.raises(UsageError, match=r"--cost-particles 5: filter .standard.: FilterConfig.n_particles must be >= 10"):
        compare_arguments([*base, "--filters", "modified-no-crossover", "--cost-particles", "5"])


@needs_gtsam
def test_compare_takes_an_extra_filter_after_the_presets(tmp_path) -> None:
    from scenarios.compare import compare_arguments

    base = ["--out", str(tmp_path / "cmp"), "--scenarios", "Corridor"]
    assert compare_arguments([*base, "--filters", "modified-no-crossover"]).methods == (
        *METHODS, "modified-no-crossover")


def test_compare_builds_its_factories_once_at_every_particle_count_before_any_episode(tmp_path, monkeypatch) -> None:
    # The check above that names --cost-particles is the standard filter's, which compare
    # checked before --filters existed; a factory's own refusals are check_factories'.
    from scenarios.cli import UsageError
    from scenarios.compare import compare_arguments

    (tmp_path / "bs_cmp_factories.py").write_text(
        "from filter.particle_filter import ParticleFilter\n"
        "from scenarios.runner import filter_config\n"
        "def at_most_300(spec, scenario, camera, rng):\n"
        "    if spec.particles > 300:\n"
        "        raise ValueError('too many particles')\n"
        "    return ParticleFilter(filter_config('modified', spec.particles, (), scenario), camera, rng)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    base = ["--out", str(tmp_path / "cmp"), "--scenarios", "Corridor", "--filters", "bs_cmp_factories:at_most_300"]
    with pytest.raises(UsageError, match=r"^filter 'bs_cmp_factories:at_most_300', built once for Office: "
                                         r"ValueError: too many particles"):
        compare_arguments(base)  # the default --cost-particles 100,500,1000
    assert not (tmp_path / "cmp").exists()
    # Within the counts it is accepted, or, without the extra, refused for that alone.
    if gtsam_installed():
        assert compare_arguments([*base, "--cost-particles", "100,300"]).methods[-1] == "bs_cmp_factories:at_most_300"
    monkeypatch.setitem(sys.modules, "gtsam", None)  # import gtsam raises ImportError
    with pytest.raises(UsageError, match=r"^compare needs the optional gtsam extra"):
        compare_arguments([*base, "--cost-particles", "100,300"])


def test_a_ratio_to_the_smoother_leaves_out_episodes_where_the_smoother_has_no_value() -> None:
    # Each ratio is the ratio of the means over the episodes where *both* have a value: a
    # converged smoother that matched no landmark (landmark_rmse_m null) pairs with nothing.
    # Here seed 1 alone: 2.0 / 1.0, not mean(3, 2) / 1.0.
    rows = [{"scenario": "A", "filter": "standard", "seed": s, "status": "ok", "position_rmse_m": 1.0,
             "landmark_rmse_m": v} for s, v in ((0, 3.0), (1, 2.0))]
    smoother = [{"scenario": "A", "seed": s, "converged": True, "position_rmse_m": 0.5, "landmark_rmse_m": v,
                 "dead_reckoning_position_rmse_m": 2.0} for s, v in ((0, None), (1, 1.0))]
    by = {r["method"]: r for r in accuracy_rows(rows, smoother)}
    assert by["standard"]["landmark_rmse_m_ratio_to_smoother"] == pytest.approx(2.0)
    assert by["standard"]["position_rmse_m_ratio_to_smoother"] == pytest.approx(2.0)


def test_a_resumed_compare_reuses_the_smoother_rows_it_wrote(tmp_path: Path) -> None:
    # smoother.jsonl is resumable: an episode it already holds is not smoothed again (its
    # log is not even read) nor appended a second time.
    from scenarios.compare import SMOOTHER_JSONL, _smoother_records
    from scenarios.result_store import append_jsonl

    episode = {"scenario": "Office", "seed": 0, "root_seed": 0, "source": "frontend", "max_steps": 5}
    stored = {**episode, "method": "smoother", "converged": True, "position_rmse_m": 0.25}
    append_jsonl(tmp_path / SMOOTHER_JSONL, stored)
    records = [{**episode, "filter": f, "status": "ok", "log": "logs/gone.npz"} for f in ("standard", "modified")]
    assert _smoother_records(records, tmp_path) == [stored]
    assert len((tmp_path / SMOOTHER_JSONL).read_text().splitlines()) == 1


def test_the_smoother_gets_each_odometry_noise_of_its_scenario_in_its_own_field() -> None:
    # smoother_config_for: the smoother is given the scenario's odometry noise "as the
    # filters get it": speed_prop -> speed_noise_frac, speed_mps -> speed_noise_mps,
    # turn_prop -> turn_noise_frac, turn_radps -> turn_noise_radps. Office has the same
    # noise on speed and turn (0.05 and 0.005 each), so four distinct values are set here.
    office = builtin_scenario("Office")
    noise = office.noise.model_copy(update={"speed_prop": 0.03, "speed_mps": 0.004, "turn_prop": 0.07, "turn_radps": 0.011})
    config = smoother_config_for(office.model_copy(update={"noise": noise}))
    assert (config.speed_noise_frac, config.speed_noise_mps, config.turn_noise_frac, config.turn_noise_radps) == (
        0.03, 0.004, 0.07, 0.011)
