"""Known data association (``association="known"``): the true ids decide, a baseline."""

from __future__ import annotations

import numpy as np
import pytest

from filter.config import FilterConfig
from filter.interface import AMBIGUOUS, NEW_LANDMARK, check_true_ids
from filter.particle_filter import ParticleFilter
from tests.filter_sim import CAMERA, circle_run, detections_at, ring_landmarks, textures


@pytest.mark.parametrize("seed", [0, 2])
@pytest.mark.parametrize("preset", [FilterConfig.standard, FilterConfig.modified])
def test_every_detection_goes_to_a_landmark_of_its_true_id(preset, seed):
    landmarks = ring_landmarks()
    pf = ParticleFilter(preset(n_particles=200, association="known"), CAMERA, np.random.default_rng(seed))
    origin: dict[int, int] = {}  # filter landmark id -> true landmark it was created from
    detections = associated = created = unused = 0
    seen: set[int] = set()
    for f in circle_run(landmarks, 120, seed=seed):
        pf.predict(f.odometry, f.dt_s)
        result = pf.update(f.detections, true_ids=f.visible)
        new = np.flatnonzero(result.associations == NEW_LANDMARK)
        for k, ids in zip(new, np.split(np.asarray(result.created_ids), new.size) if new.size else []):
            origin.update(dict.fromkeys(ids.tolist(), int(f.visible[k])))
        hit = result.associations >= 0
        assert all(origin[a] == t for a, t in zip(result.associations[hit], f.visible[hit]))
        assert np.all(hit | (result.associations == NEW_LANDMARK) | (result.associations == AMBIGUOUS))
        detections += len(f.detections)
        associated += hit.sum()
        created += new.size
        unused += np.count_nonzero(result.associations == AMBIGUOUS)
        seen.update(f.visible.tolist())
    # One detection makes each true landmark's landmark (or near/far pair); every later
    # one is associated with it, but for one whose landmark the sub-sample does not
    # predict visible (at the field of view's edge), which is left unused. Measured over
    # seeds 0-5, either preset: 0 or 1 unused of 199 detections.
    assert created == len(seen) >= 5
    assert associated + unused == detections - created and unused <= 3


def test_spurious_detections_are_not_used_and_do_not_make_landmarks():
    pf = ParticleFilter(FilterConfig.modified(n_particles=100, association="known"), CAMERA, np.random.default_rng(0))
    tmpl = textures(2)
    first = pf.update(detections_at(np.array([0.1, -0.2]), 0.005, tmpl), true_ids=np.array([4, -1]))
    assert first.associations[1] == AMBIGUOUS and first.created_ids.size == 2  # one near/far pair, for id 4
    again = pf.update(detections_at(np.array([0.1, 0.3]), 0.005, tmpl), true_ids=np.array([4, -1]))
    assert again.associations[0] in first.created_ids and again.associations[1] == AMBIGUOUS
    assert again.created_ids.size == 0


def test_known_association_needs_integer_true_ids_of_each_detection():
    pf = ParticleFilter(FilterConfig.modified(n_particles=50, association="known"), CAMERA, np.random.default_rng(0))
    det = detections_at(np.array([0.1, -0.2]), 0.005, textures(2))
    with pytest.raises(ValueError, match="needs update"):
        pf.update(det)
    with pytest.raises(ValueError, match=r"\(2,\) integers"):
        pf.update(det, true_ids=np.array([1]))
    with pytest.raises(ValueError, match=r"\(2,\) integers"):
        pf.update(det, true_ids=np.array([1.0, 2.0]))
    # Other association modes ignore true_ids.
    other = ParticleFilter(FilterConfig.modified(n_particles=50), CAMERA, np.random.default_rng(0))
    assert other.update(det, true_ids=np.array([1.0])).created_ids.size == 4


@pytest.mark.parametrize(
    ("gates", "outcome"), [("none", "associated"), ("accept", AMBIGUOUS), ("hysteresis", NEW_LANDMARK)]
)
def test_known_gates_decide_a_detection_far_from_its_landmark(gates, outcome):
    cfg = FilterConfig.modified(n_particles=100, association="known", known_gates=gates)
    pf = ParticleFilter(cfg, CAMERA, np.random.default_rng(0))
    tmpl = textures(2)
    first = pf.update(detections_at(np.array([0.1]), 0.005, tmpl[:1]), true_ids=np.array([4]))
    # Id 4 seen again 0.3 rad (60 sigma) from where its landmark was made, and a spurious edge.
    again = pf.update(detections_at(np.array([0.4, -0.3]), 0.005, tmpl), true_ids=np.array([4, -1]))
    if outcome == "associated":
        assert again.associations[0] in first.created_ids
    else:
        assert again.associations[0] == outcome
    assert again.associations[1] == AMBIGUOUS
    assert again.created_ids.size == (2 if outcome == NEW_LANDMARK else 0)  # a near/far pair, for id 4


def test_fastslam2_known_association_follows_the_true_ids():
    from filter.fastslam2 import FastSlam2, FastSlam2Config

    cfg = FastSlam2Config(n_particles=50, association="known", template_width_px=9)
    fs = FastSlam2(cfg, CAMERA, np.random.default_rng(1))
    with pytest.raises(ValueError, match="needs update"):
        fs.update(detections_at(np.array([0.1]), 0.005, textures(1)))
    origin: dict[int, int] = {}
    associated = real = 0
    for f in circle_run(ring_landmarks(), 80, seed=4):
        fs.predict(f.odometry, f.dt_s)
        ids = f.visible.copy()
        ids[:1] = -1  # the first detection of each frame counts as spurious
        result = fs.update(f.detections, true_ids=ids)
        new = np.flatnonzero(result.associations == NEW_LANDMARK)
        origin.update(zip(np.asarray(result.created_ids).tolist(), ids[new].tolist()))
        hit = result.associations >= 0
        associated += hit.sum()
        real += np.count_nonzero(ids >= 0) - new.size
        assert all(origin[a] == t for a, t in zip(result.associations[hit], ids[hit]))
        assert np.all(ids[new] >= 0) and np.all(result.associations[ids < 0] == AMBIGUOUS)
    assert associated >= 0.8 * real > 30  # the rest: landmarks predicted out of view


def test_check_true_ids_accepts_any_integer_ids_and_an_empty_frame():
    from filter.interface import check_true_ids

    for ids in (np.array([3, -1], np.int32), np.array([3, 7], np.uint8)):
        out = check_true_ids(ids, 2)
        assert out.dtype == np.int64 and out.tolist() == ids.astype(np.int64).tolist()
    assert check_true_ids(np.array([]), 0).dtype == np.int64  # a frame without detections
    with pytest.raises(ValueError, match=r"\(2,\) integers"):
        check_true_ids(np.array([[1, 2]]), 2)
    with pytest.raises(ValueError, match="ids >= 0, or -1 for none; got -5"):
        check_true_ids(np.array([-5, 1]), 2)
    # Beyond int64 the cast made 2**64 - 1 the "none" id -1.
    with pytest.raises(ValueError, match="ids within int64, got 18446744073709551615"):
        check_true_ids(np.array([3, 2**64 - 1], np.uint64), 2)
    assert check_true_ids(np.array([3, 2**63 - 1], np.uint64), 2).tolist() == [3, 2**63 - 1]


@pytest.mark.parametrize("bad", [-2, -3])
def test_known_association_refuses_true_ids_below_minus_one(bad: int) -> None:
    # -1 is the only "none"; -2 is UpdateResult's AMBIGUOUS code, not an env id.
    assert check_true_ids(np.array([0, -1]), 2).tolist() == [0, -1]
    with pytest.raises(ValueError, match=rf"env landmark ids >= 0, or -1 for none; got {bad}"):
        check_true_ids(np.array([0, bad]), 2)
