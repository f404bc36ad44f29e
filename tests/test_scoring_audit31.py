"""Audit 31: the scoring definitions' edge cases, as the docs now state them."""

from __future__ import annotations

import numpy as np

from filter.interface import NEW_LANDMARK
from scenarios.scoring import REVISIT_GAP_S, revisit_outcomes, score_from_log
from tests.test_scoring import _log, _two_detections


def test_the_revisit_gap_is_rounded_to_whole_steps_as_the_docs_say() -> None:
    # dt 0.7 s: 3 s / 0.7 s = 4.29 steps rounds to 4 = 2.8 s, a little under 3 s.
    assert REVISIT_GAP_S == 3.0
    assert revisit_outcomes(_two_detections(1, 5, dt_s=0.7))["recognised"] == 1.0  # 4 steps, 2.8 s
    assert revisit_outcomes(_two_detections(1, 4, dt_s=0.7)) is None  # 3 steps, 2.1 s


def test_association_accuracy_counts_the_reset_frames_decisions() -> None:
    # True 10 makes pair (0, 1) at row 0 (right: nothing was live); row 2 associates a
    # detection of 10 with 0 (right) and one of 11 with 1 (wrong): 2 of 3, not 1 of 2.
    log = _log(det_step=np.array([0, 2, 2]), det_true_id=np.array([10, 10, 11]),
               det_association=np.array([NEW_LANDMARK, 0, 1]), created_step=np.array([0, 0]),
               created_id=np.array([0, 1]))
    assert score_from_log(log)["association_accuracy"] == 2 / 3
