"""Method-fidelity audit 31: rules where the code's behaviour differs from the method as
``paper-notes.md`` states it and the difference was not among the documented departures
(README, The filters; ``filter/config.py``). Each test pins the behaviour the docs now
state, so a change to either shows here."""

from __future__ import annotations

import numpy as np

from filter.config import FilterConfig
from filter.interface import AMBIGUOUS, NEW_LANDMARK
from tests.filter_sim import CAMERA, detections_at, filter_with_landmarks, textures

SIGMA = 0.003


def test_the_new_landmark_test_skips_landmarks_no_subsample_particle_sees() -> None:
    """Notes §4: "eta > gamma2 for every landmark: a new landmark". The code takes that
    over the candidate landmarks only, those at least one sub-sample particle sees (in
    the field of view, within ``max_range_m``). A landmark whose every particle sits on
    the detection's bearing (eta = 0) but 12 m away, beyond the camera's 10 m, does not
    stop the detection from starting a new pair."""
    n = 200
    pf = filter_with_landmarks(FilterConfig.modified(n_particles=n), [np.zeros(n)], textures(1))
    st = pf._state
    st.lm[st.active_slots()[0]] = np.full(n, 12.0 + 0.0j)
    assert 12.0 > CAMERA.max_range_m
    res = pf.update(detections_at(np.array([0.0]), SIGMA, textures(1)))
    assert res.associations[0] == NEW_LANDMARK and res.created_ids.size == 2
    # Inside the range the same landmark is associated (eta 0 < gamma1).
    pf = filter_with_landmarks(FilterConfig.modified(n_particles=n), [np.zeros(n)], textures(1))
    assert pf.update(detections_at(np.array([0.0]), SIGMA, textures(1))).associations[0] == 0


def test_a_landmark_takes_one_detection_per_frame_and_the_other_is_unused() -> None:
    """§5.1 tests each measurement on its own; the code assigns greedily one to one (by
    ascending eta). Two detections inside gamma1 of the one landmark: the closer is
    associated, the other is neither associated nor new, but ambiguous and unused."""
    n = 200
    pf = filter_with_landmarks(FilterConfig.standard(n_particles=n), [np.zeros(n)])
    res = pf.update(detections_at(np.array([0.0, 0.5 * SIGMA]), SIGMA, np.repeat(textures(1), 2, axis=0)))
    assert res.associations.tolist() == [0, AMBIGUOUS] and res.created_ids.size == 0


def test_the_sequential_update_associates_the_frame_once_before_resampling() -> None:
    """§4.2's sequential update resamples after each measurement, but the frame is
    associated once, on the particles before the first resampling. Particle headings
    spread over +-0.1 rad; landmark A (world angle 0.2) and B (-0.2) 5 m away. Detection
    1 on A fits heading 0.05, detection 2 on B heading -0.05. Before any resampling B's
    predicted bearing spreads over 0.2 rad, so detection 2 is inside gamma1 of it; after
    resampling on detection 1 (heading ~0.05) it would be ~33 sigma off, beyond gamma2.
    Sequential and batch associate alike: detection 2 goes to B in both (and is
    weighed: batch settles between the two headings, ~0; sequential keeps what detection
    1 left, ~0.04, as detection 2 then fits no particle better than another)."""
    n = 400
    for batch in (False, True):
        cfg = FilterConfig.standard(n_particles=n, batch_update=batch)
        pf = filter_with_landmarks(cfg, [np.full(n, 0.2), np.full(n, -0.2)])
        pf._state.pose[:, 2] = np.linspace(-0.1, 0.1, n)
        res = pf.update(detections_at(np.array([0.2 - 0.05, -0.2 + 0.05]), SIGMA, np.repeat(textures(1), 2, axis=0)))
        assert res.associations.tolist() == [0, 1], batch
        heading = pf.estimate().pose_mean[2]
        assert abs(heading) < 0.01 if batch else 0.03 < heading < 0.06
    # What a re-association after the first resampling would have seen: B ~0.1 rad off
    # the detection with the heading pinned near 0.05 by detection 1 alone.
    one = filter_with_landmarks(FilterConfig.standard(n_particles=n), [np.full(n, 0.2), np.full(n, -0.2)])
    one._state.pose[:, 2] = np.linspace(-0.1, 0.1, n)
    one.update(detections_at(np.array([0.2 - 0.05]), SIGMA, textures(1)))
    predicted_b = -0.2 - one.estimate().pose_mean[2]
    assert ((-0.2 + 0.05) - predicted_b) ** 2 / SIGMA**2 > FilterConfig().gate_new
