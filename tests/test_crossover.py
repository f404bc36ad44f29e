"""BLX-α crossover (§4.1): geometry of the children, fraction moved, unbiased means, and the
standard preset's crossover when switched on."""

from __future__ import annotations

import numpy as np
import pytest

from filter.config import FilterConfig
from filter.crossover import blx_children, crossover_landmarks, crossover_pairs
from tests.filter_sim import SIGMA, detections_at, filter_with_landmarks, textures


def test_children_lie_on_the_parent_segment_extended_by_alpha_d():
    rng = np.random.default_rng(0)
    alpha = 0.5
    x_i = rng.normal(size=(2000, 2))
    x_j = rng.normal(size=(2000, 2))
    r = rng.random((2000, 1))
    c_i, c_j = blx_children(x_i, x_j, alpha, r)
    d = x_j - x_i
    for child in (c_i, c_j):
        rel = child - x_i
        # Collinear with the parents ...
        cross = rel[:, 0] * d[:, 1] - rel[:, 1] * d[:, 0]
        np.testing.assert_allclose(cross, 0.0, atol=1e-9)
        # ... and within [x_i - alpha d, x_j + alpha d].
        t = np.einsum("kd,kd->k", rel, d) / np.einsum("kd,kd->k", d, d)
        assert np.all(t >= -alpha - 1e-12) and np.all(t <= 1 + alpha + 1e-12)
    # Both extremes are reached: children fill beyond the parents, not only between them.
    t_i = np.einsum("kd,kd->k", c_i - x_i, d) / np.einsum("kd,kd->k", d, d)
    assert t_i.min() < -0.45 and t_i.max() > 1.45
    np.testing.assert_allclose(c_i + c_j, x_i + x_j, atol=1e-12)


def test_alpha_zero_keeps_children_between_parents():
    rng = np.random.default_rng(1)
    x_i, x_j = rng.normal(size=(500, 2)), rng.normal(size=(500, 2))
    c_i, _ = blx_children(x_i, x_j, 0.0, rng.random((500, 1)))
    t = np.einsum("kd,kd->k", c_i - x_i, x_j - x_i) / np.einsum("kd,kd->k", x_j - x_i, x_j - x_i)
    assert t.min() >= -1e-12 and t.max() <= 1 + 1e-12


def _slot_major(landmarks: np.ndarray) -> np.ndarray:
    """(N, C, 2) float -> (C, N) complex, the filter's storage."""
    return np.ascontiguousarray((landmarks[..., 0] + 1j * landmarks[..., 1]).T)


def test_about_p_c_of_the_particles_move_in_every_landmark():
    n, c = 4000, 6
    rng = np.random.default_rng(2)
    z = _slot_major(rng.normal(size=(n, c, 2)))
    before = z.copy()
    slots = np.array([0, 2, 3, 5])
    index, changed = crossover_landmarks(z, slots, 0.5, 0.1, rng)
    assert index.shape == changed.shape == (4, 2 * crossover_pairs(n, 0.1)) and changed.all()
    np.testing.assert_array_equal(index // n, np.broadcast_to(slots[:, None], index.shape))
    moved = z != before  # (C, N)
    np.testing.assert_array_equal(np.flatnonzero(moved.reshape(-1)), np.unique(index))
    # Binomial-ish fraction of 4000 particles: sd ~0.005; 0.02 is 4 sd.
    np.testing.assert_allclose(moved[slots].mean(axis=1), 0.1, atol=0.02)
    np.testing.assert_array_equal(moved[[1, 4]], False)  # inactive slots untouched
    # Pairs are drawn per landmark: the moved particles differ between landmarks.
    assert not np.array_equal(moved[0], moved[2])


def test_landmark_particle_means_are_unbiased_over_many_draws():
    n = 200
    shifts = []
    for seed in range(300):
        rng = np.random.default_rng(seed)
        z = _slot_major(rng.normal(size=(n, 3, 2)) * np.array([1.0, 3.0]))
        mean0 = z.mean(axis=1)
        crossover_landmarks(z, np.arange(3), 0.5, 0.1, rng)
        shifts.append(z.mean(axis=1) - mean0)
    shifts = np.array(shifts)
    for part in (shifts.real, shifts.imag):
        se = part.std(axis=0) / np.sqrt(len(part))
        # The mean shift over 300 draws is within 4 standard errors of 0 (and tiny in absolute).
        assert np.all(np.abs(part.mean(axis=0)) <= 4 * se + 1e-12)
        assert np.abs(part.mean(axis=0)).max() < 0.01


def test_children_of_a_pair_fill_the_extended_segment():
    n = 2000
    rng = np.random.default_rng(3)
    z = _slot_major(rng.normal(size=(n, 1, 2)))
    before = z.copy()
    index, _ = crossover_landmarks(z, np.array([0]), 0.5, 0.1, rng)
    p = index.shape[1] // 2
    i, j = index[0, :p], index[0, p:]
    once = np.bincount(index[0], minlength=n)  # pairs whose members were drawn only once
    keep = (once[i] == 1) & (once[j] == 1)
    x_i, x_j = before.reshape(-1)[i[keep]], before.reshape(-1)[j[keep]]
    c_i = z.reshape(-1)[i[keep]]
    assert keep.sum() > 0.8 * p
    t = (c_i - x_i) / (x_j - x_i)
    np.testing.assert_allclose(t.imag, 0.0, atol=1e-9)  # on the parents' line
    assert t.real.min() >= -0.5 - 1e-9 and t.real.max() <= 1.5 + 1e-9


def test_identical_parents_are_reported_unchanged():
    z = np.ones((2, 50), dtype=np.complex128)
    _, changed = crossover_landmarks(z, np.array([0, 1]), 0.5, 0.1, np.random.default_rng(0))
    assert not changed.any() and np.all(z == 1.0)


def test_a_single_particle_is_left_alone():
    z = np.full((2, 1), 1.0 + 2.0j)
    index, changed = crossover_landmarks(z, np.array([0, 1]), 0.5, 0.1, np.random.default_rng(0))
    assert index.shape == changed.shape == (2, 0) and np.all(z == 1.0 + 2.0j)


@pytest.mark.parametrize(
    "landmarks",
    [np.ones((50, 2, 2)), np.ones((2, 50)), np.ones((2, 50, 1), np.complex128), np.ones((50, 2), np.complex128).T],
    ids=["particle-major-float", "float", "3-d", "not-c-contiguous"],
)
def test_crossover_rejects_each_of_the_wrong_storages(landmarks):
    # The particle-major (N, M, 2) float layout, then each of the three requirements on its
    # own: complex128, (R, N), C-contiguous.
    with pytest.raises(ValueError, match=r"needs a C-contiguous \(R, N\) complex128"):
        crossover_landmarks(landmarks, np.array([0]), 0.5, 0.1, np.random.default_rng(0))


def test_two_particles_make_one_pair_and_both_move():
    # N = 2, p_c = 0.5: P = round(-2 ln(0.5) / 2) = 1 pair per landmark, necessarily the two
    # particles; both become children on their segment extended by alpha d, the sum kept.
    assert crossover_pairs(2, 0.5) == 1
    rng = np.random.default_rng(7)
    z = _slot_major(rng.normal(size=(2, 3, 2)))
    before = z.copy()
    index, changed = crossover_landmarks(z, np.arange(3), 0.5, 0.5, rng)
    assert index.shape == changed.shape == (3, 2) and changed.all()
    np.testing.assert_array_equal(np.sort(index % 2, axis=1), [[0, 1]] * 3)
    assert np.all(z != before)
    np.testing.assert_allclose(z.sum(axis=1), before.sum(axis=1), atol=1e-12)
    t = (z[:, 0] - before[:, 0]) / (before[:, 1] - before[:, 0])
    np.testing.assert_allclose(t.imag, 0.0, atol=1e-9)
    assert np.all((t.real >= -0.5 - 1e-9) & (t.real <= 1.5 + 1e-9))


def test_pairs_per_landmark_give_the_expected_moved_fraction():
    # A pair moves two distinct particles, so a particle escapes P pairs with probability
    # ((N - 2) / N)^P; the pair count makes the moved fraction p_c (to rounding of P).
    for n in (400, 5000):
        for p_c in (0.05, 0.1, 0.3, 0.6):
            moved = 1.0 - ((n - 2) / n) ** crossover_pairs(n, p_c)
            assert abs(moved - p_c) < 0.002, (n, p_c, moved)
    # The counts FilterConfig documents for p_c = 0.1.
    assert (crossover_pairs(50, 0.1), crossover_pairs(400, 0.1)) == (3, 21)
    # p_c = 0 crosses nothing; any p_c > 0 crosses at least one pair, however small N p_c.
    assert crossover_pairs(1000, 0.0) == 0 and crossover_pairs(10, 0.01) == 1
    assert crossover_pairs(10, 1e-9) == crossover_pairs(10, 5e-324) == 1
    z = _slot_major(np.random.default_rng(4).normal(size=(50, 2, 2)))
    before = z.copy()
    index, changed = crossover_landmarks(z, np.array([0, 1]), 0.5, 0.0, np.random.default_rng(0))
    assert index.shape == changed.shape == (2, 0)
    np.testing.assert_array_equal(z, before)


def test_partners_are_two_distinct_particles_drawn_uniformly():
    n, slots = 5, 400
    z = _slot_major(np.random.default_rng(5).normal(size=(n, slots, 2)))
    index, _ = crossover_landmarks(z, np.arange(slots), 0.5, 0.9, np.random.default_rng(6))
    p = index.shape[1] // 2
    i, j = (index[:, :p] % n).ravel(), (index[:, p:] % n).ravel()
    assert np.all(i != j)
    # Every ordered pair (i, j), i != j, has probability 1 / 20; 2400 pairs: sd ~0.0044.
    freq = np.bincount(n * i + j, minlength=n * n).reshape(n, n) / i.size
    off = ~np.eye(n, dtype=bool)
    np.testing.assert_allclose(freq[off], 1.0 / (n * (n - 1)), atol=0.02)


def test_crossover_switched_on_in_the_standard_preset_is_the_papers_blx_alpha() -> None:
    """``FilterConfig.standard(crossover=True)`` (``--filter standard --set
    crossover=true``) crosses over as §4.1 says, with α = 0.5 and p_c = 0.1, as the
    modified preset does."""
    std, mod = FilterConfig.standard(crossover=True), FilterConfig.modified()
    assert (std.crossover_alpha, std.crossover_prob) == (mod.crossover_alpha, mod.crossover_prob) == (0.5, 0.1)
    # And it does cross over: after an update that resamples, some landmark particles hold
    # values no particle held before (BLX-α children), none without crossover.
    n = 200
    tmpl = textures(1)
    spread = np.random.default_rng(3).normal(0.0, 2 * SIGMA, n)
    for crossover in (True, False):
        pf = filter_with_landmarks(FilterConfig.standard(n_particles=n, crossover=crossover), [spread], tmpl)
        before = set(pf._state.lm[pf._state.active_slots()[0]].tolist())
        assert pf.update(detections_at(np.array([0.0]), SIGMA, tmpl)).ancestors is not None
        new = [v for v in pf._state.lm[pf._state.active_slots()[0]].tolist() if v not in before]
        assert (len(new) > 0) == crossover
