"""BLX-α crossover (§4.1): geometry of the children, fraction moved, unbiased means."""

from __future__ import annotations

import numpy as np

from filter.crossover import blx_children, crossover_landmarks, crossover_pairs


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


def test_about_p_c_of_the_particles_move_in_every_landmark():
    # The same particles move in every landmark: whole landmark parts are crossed.
    n, c = 4000, 6
    rng = np.random.default_rng(2)
    landmarks = rng.normal(size=(n, c, 2))
    before = landmarks.copy()
    slots = np.array([0, 2, 3, 5])
    moved, changed = crossover_landmarks(landmarks, slots, 0.5, 0.1, rng)
    assert moved.shape == (2 * crossover_pairs(n, 0.1),) and changed.shape == (moved.size, 4) and changed.all()
    frac = np.any(landmarks != before, axis=2).mean(axis=0)
    # Binomial-ish fraction of 4000 particles: sd ~0.005; 0.02 is 4 sd.
    np.testing.assert_allclose(frac[slots], 0.1, atol=0.02)
    np.testing.assert_array_equal(frac[[1, 4]], 0.0)  # inactive slots untouched
    moved_rows = np.any(landmarks != before, axis=(1, 2))
    np.testing.assert_array_equal(np.any(landmarks[:, slots] != before[:, slots], axis=2), moved_rows[:, None] & np.ones(4, bool))


def test_landmark_particle_means_are_unbiased_over_many_draws():
    n = 200
    shifts = []
    for seed in range(300):
        rng = np.random.default_rng(seed)
        landmarks = rng.normal(size=(n, 3, 2)) * np.array([1.0, 3.0])
        mean0 = landmarks.mean(axis=0)
        crossover_landmarks(landmarks, np.arange(3), 0.5, 0.1, rng)
        shifts.append(landmarks.mean(axis=0) - mean0)
    shifts = np.array(shifts)
    se = shifts.std(axis=0) / np.sqrt(len(shifts))
    # The mean shift over 300 draws is within 4 standard errors of 0 (and tiny in absolute).
    assert np.all(np.abs(shifts.mean(axis=0)) <= 4 * se + 1e-12)
    assert np.abs(shifts.mean(axis=0)).max() < 0.01


def test_identical_parents_are_reported_unchanged():
    landmarks = np.ones((50, 2, 2))
    _, changed = crossover_landmarks(landmarks, np.array([0, 1]), 0.5, 0.1, np.random.default_rng(0))
    assert not changed.any() and np.all(landmarks == 1.0)
