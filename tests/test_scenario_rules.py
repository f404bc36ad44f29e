"""Rules of the scenarios package that other tests leave open (mutation review, round 2):
the ablation's "pairs backing" share and p-value of a zero-variance test, the
front-end source's gate check, atomic writes on failure, and episodes.csv after a retry
or a kill. Scripted records and stores: no episode runs."""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np
import pytest

from envs.camera import CameraModel
from scenarios.ablation import TESTS, paired
from scenarios.batch import BatchSpec, run_batch, spec_meta
from scenarios.episode_log import atomic_write_bytes
from scenarios.result_store import EPISODES_CSV, EPISODES_JSONL, ResultStore, append_jsonl
from scenarios.sources import FrontEndSource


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


@pytest.mark.parametrize("gate", [0.0, -1.0, float("nan"), float("inf")])
def test_the_front_end_source_refuses_a_gate_that_is_not_finite_and_positive(gate: float) -> None:
    # gate_px <= 0 would label every detection spurious without a word.
    with pytest.raises(ValueError, match="gate_px must be finite and > 0"):
        FrontEndSource(CameraModel(), gate_px=gate)


def test_a_failed_atomic_write_leaves_the_old_file_and_no_temporary_file(tmp_path: Path,
                                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "episodes.csv"
    atomic_write_bytes(target, b"old")

    def full_disk(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", full_disk)
    with pytest.raises(OSError, match="No space left"):
        atomic_write_bytes(target, b"new")
    assert [p.name for p in tmp_path.iterdir()] == ["episodes.csv"]
    assert target.read_bytes() == b"old"


SPEC = BatchSpec(scenarios=("Office",), filters=("standard",), seeds=1, particles=20, max_steps=5)


def _csv_rows(folder: Path) -> list[dict]:
    with open(folder / EPISODES_CSV, newline="") as fh:
        return list(csv.DictReader(fh))


def test_episodes_csv_holds_one_row_per_episode_its_latest_record(tmp_path: Path) -> None:
    # A failed episode, then its rerun (--retry-failed): the JSONL keeps both, the CSV
    # only the rerun's record.
    (spec,) = SPEC.episodes()
    store = ResultStore(tmp_path)
    store.append({**spec_meta(spec), "status": "failed", "error": "boom"})
    store.append({**spec_meta(spec), "status": "ok", "error": ""})
    assert len((tmp_path / EPISODES_JSONL).read_text().splitlines()) == 2
    rows = _csv_rows(tmp_path)
    assert [(r["scenario"], r["filter"], r["status"]) for r in rows] == [("Office", "standard", "ok")]


def _must_not_run(spec):
    raise AssertionError(f"episode {spec} was recorded already and must not run")


def test_a_resume_with_nothing_to_run_rewrites_a_stale_csv(tmp_path: Path) -> None:
    # A kill between a record's append and the CSV rewrite leaves the CSV without it;
    # the next run of the batch, with nothing left to run, brings the CSV up to date.
    (spec,) = SPEC.episodes()
    append_jsonl(tmp_path / EPISODES_JSONL, {**spec_meta(spec), "status": "ok", "error": ""})
    (tmp_path / EPISODES_CSV).write_text("stale\n")
    records = run_batch(SPEC, tmp_path, jobs=1, progress=False, job=_must_not_run)
    assert [r["status"] for r in records] == ["ok"]
    assert [(r["scenario"], r["status"]) for r in _csv_rows(tmp_path)] == [("Office", "ok")]
