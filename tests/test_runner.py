"""The episode runner: specs, seeds, frames, and one real short episode."""

from __future__ import annotations

import numpy as np
import pytest

from scenarios.runner import (
    EpisodeSpec, parse_source, run_episode, to_world_covs, to_world_points, to_world_poses,
)
from scenarios.episode_log import EpisodeLog
from scenarios.scoring import score_from_log


def test_spec_canonicalises_overrides_and_rejects_bad_values() -> None:
    spec = EpisodeSpec("Office", overrides={"crossover": "false", "batch_update": " true "})
    assert spec.overrides == (("batch_update", "true"), ("crossover", "false"))
    assert spec.overrides_text == "batch_update=true;crossover=false"
    assert hash(spec) == hash(EpisodeSpec("Office", overrides=[("crossover", "false"), ("batch_update", "true")]))
    with pytest.raises(ValueError, match="unknown filter 'nope'"):
        EpisodeSpec("Office", filter="nope")
    with pytest.raises(ValueError, match="measurement source"):
        EpisodeSpec("Office", source="camera")
    with pytest.raises(ValueError, match="--particles"):
        EpisodeSpec("Office", overrides={"n_particles": "5"})
    with pytest.raises(ValueError, match="max_steps"):
        EpisodeSpec("Office", max_steps=0)
    with pytest.raises(TypeError, match="seed"):
        EpisodeSpec("Office", seed=1.5)  # type: ignore[arg-type]


def test_source_names_are_parsed_and_canonical() -> None:
    assert parse_source("frontend") == ("frontend", 0.0)
    assert parse_source("oracle:correlation=0.9") == ("oracle", 0.9)
    assert EpisodeSpec("Office", source="oracle:correlation=0.90").source == "oracle:correlation=0.9"
    # An uncorrelated oracle is the plain oracle (same resume key, same episodes).
    assert EpisodeSpec("Office", source="oracle:correlation=0").source == "oracle"
    for bad in ("oracle:correlation=1", "oracle:correlation=-0.1", "oracle:correlation=nan",
                "oracle:rho=0.5", "oracle:correlation", "frontend:correlation=0.5", "oracle:"):
        with pytest.raises(ValueError, match="measurement source"):
            EpisodeSpec("Office", source=bad)


def test_episode_seed_is_the_batch_roots_child() -> None:
    child = np.random.SeedSequence(42).spawn(4)[3]
    mine = EpisodeSpec("Office", seed=42, seed_index=3).seed_sequence()
    assert np.array_equal(mine.generate_state(4), child.generate_state(4))


def test_filter_frame_to_world_is_the_start_pose_rigid_transform() -> None:
    start = np.array([2.0, -1.0, np.pi / 2])
    # The filter's origin is the start pose; one metre ahead in the filter frame is +y.
    assert to_world_poses(np.zeros(3), start) == pytest.approx(start)
    assert to_world_points(np.array([[1.0, 0.0]]), start) == pytest.approx(np.array([[2.0, 0.0]]))
    assert to_world_poses(np.array([0.0, 0.0, np.pi]), start)[2] == pytest.approx(-np.pi / 2)
    cov = np.diag([4.0, 1.0])
    assert to_world_covs(cov, start) == pytest.approx(np.diag([1.0, 4.0]))
    cov3 = np.diag([4.0, 1.0, 0.1])
    assert to_world_covs(cov3, start) == pytest.approx(np.diag([1.0, 4.0, 0.1]))


def test_a_short_real_episode_is_scored_from_its_log() -> None:
    spec = EpisodeSpec("Corridor", "modified", particles=20, source="oracle", seed=5, max_steps=20)
    record, log = run_episode(spec)
    assert record == score_from_log(log)
    assert record["status"] == "ok" and record["steps"] == 20
    assert record["seed"] == 0 and record["root_seed"] == 5 and record["source"] == "oracle"
    t = 21
    assert log["true_pose"].shape == (t, 3) and log["est_pose_cov"].shape == (t, 3, 3)
    assert all(v.shape == (t,) for v in log.diagnostics().values())
    # Row 0: before any motion the estimate sits at the true start, in the world frame.
    assert log["est_pose"][0] == pytest.approx(log["start_pose"], abs=1e-6)
    assert log["true_pose"][0] == pytest.approx(log["start_pose"])
    assert log["particle_landmarks"].shape[1] == log["map_ids"].shape[0]
    assert set(log["det_true_id"].tolist()) <= set(log["true_landmark_ids"].tolist())  # oracle: no spurious
    depth = log["ancestry_depth"]
    assert depth.shape == (t,) and np.all((depth >= 1) & (depth <= np.arange(1, t + 1)))
    assert record["ancestry_depth_mean_s"] == pytest.approx(depth[1:].mean() * float(log["dt_s"]))
    # Every landmark created by step 10 and not deleted within 10 steps has its 1 s estimate.
    born = dict(zip(log["created_id"].tolist(), log["created_step"].tolist()))
    died = dict(zip(log["deleted_id"].tolist(), log["deleted_step"].tolist()))
    expected = sorted(i for i, b in born.items() if b + 10 <= 20 and died.get(i, 99) > b + 10)
    assert expected and sorted(log["aged_id"].tolist()) == expected
    assert np.all(log["aged_steps"] == 10) and log["aged_xy"].shape == (len(expected), 2)
    assert record["landmark_error_1s_m"] is not None and record["landmark_error_3s_m"] is None
    older = EpisodeLog(arrays={k: v for k, v in log.arrays.items() if k != "ancestry_depth"}, meta=log.meta)
    assert score_from_log(older)["ancestry_depth_mean_s"] is None  # a log from before it was recorded
    again, _ = run_episode(spec)
    costs = ("filter_ms_per_step", "frontend_ms_per_step", "env_ms_per_step")
    assert {k: v for k, v in again.items() if k not in costs} == {k: v for k, v in record.items() if k not in costs}


def test_known_association_gets_the_source_true_ids() -> None:
    # Front-end measurements (spurious edges included): every association is right.
    spec = EpisodeSpec("Office", "modified", particles=30, seed=1, max_steps=60, overrides={"association": "known"})
    record, log = run_episode(spec)
    assert record["status"] == "ok" and record["association_accuracy"] == 1.0
    used = log["det_association"] >= 0
    assert used.mean() > 0.5 and np.all(log["det_true_id"][used] >= 0)
