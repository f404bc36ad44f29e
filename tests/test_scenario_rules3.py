"""Runner and report rules other tests leave open (mutation review, round 3): the
oracle's noise std is the front-end's at the image centre, and the by-seed paired table
counts seeds in its brackets."""

from __future__ import annotations

import numpy as np
import pytest

from envs.camera import CameraModel
from filter.vision import FrontEndConfig
from scenarios.report import _paired_table
from scenarios.results import SCORE_FIELDS
from scenarios.runner import EpisodeSpec, _make_source
from scenarios.sources import OracleSource


@pytest.mark.parametrize("source", ["oracle", "oracle:correlation=0.5"])
def test_the_oracle_noise_is_the_front_end_column_sigma_at_the_image_centre(source: str) -> None:
    # EpisodeSpec: "the oracle's bearing noise std is the front-end's column sigma
    # (FrontEndConfig.column_sigma_px, 0.5 px) at the image centre", column_sigma /
    # focal_px = 1.80e-3 rad with the default camera (at the border it would be 0.75 of
    # that, 1.35e-3).
    camera = CameraModel()
    oracle = _make_source(EpisodeSpec("Office", source=source), camera, np.random.default_rng(0))
    assert isinstance(oracle, OracleSource)
    assert oracle.bearing_sigma_rad == pytest.approx(FrontEndConfig().column_sigma_px / camera.focal_px, rel=1e-12)


def _record(scenario: str, filt: str, seed: int, value: float, root_seed: int = 0) -> dict:
    row = {"scenario": scenario, "filter": filt, "seed": seed, "status": "ok", "error": "", "steps": 30,
           "particles": 16, "log": None, "root_seed": root_seed}
    row.update({f: 0.5 for f in SCORE_FIELDS})
    row.update(position_rmse_m=value, collapse_step=None)
    return row


def test_the_by_seed_paired_table_counts_seeds_whose_mean_difference_is_positive() -> None:
    # write_report's text: "in brackets the seeds whose mean difference is positive" --
    # positive seeds over seeds, not over pairs. Seed 0 in worlds A and B (+0.5, +1.0),
    # seed 1 in A only (-1.0), root seed 7's seed 0 in C (+2.0): 2 of 3 seeds, from 4
    # pairs (3 of them positive).
    rows = [_record(s, f, seed, value) for s, f, seed, value in (
        ("A", "ref", 0, 1.0), ("A", "var", 0, 1.5), ("A", "ref", 1, 2.0), ("A", "var", 1, 1.0),
        ("B", "ref", 0, 3.0), ("B", "var", 0, 4.0),
    )]  # fmt: skip
    rows += [_record("C", f, 0, value, root_seed=7) for f, value in (("ref", 1.0), ("var", 3.0))]
    by_seed = _paired_table(rows, "ref", ("position_rmse_m",), by_seed=True)
    by_pair = _paired_table(rows, "ref", ("position_rmse_m",))
    assert by_seed[2].startswith("| var | ") and by_seed[2].endswith(" (2/3) |")
    assert by_pair[2].startswith("| var | ") and by_pair[2].endswith(" (3/4) |")
