"""Resamplers: unbiased offspring counts, edge cases of the cumulative sum, log weights."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from filter.resampling import RESAMPLERS, effective_sample_size, get_resampler, normalise_log_weights, shift_log_weights

SCHEMES = sorted(RESAMPLERS)


class _FixedDraws:
    """A stand-in Generator whose uniforms are all one value (here: just below 1)."""

    def __init__(self, value: float) -> None:
        self.value = value

    def random(self, size=None):
        return self.value if size is None else np.full(size, self.value)


@pytest.mark.parametrize("name", SCHEMES)
def test_mean_offspring_counts_match_n_times_w(name):
    n, repeats = 8, 4000
    w = np.random.default_rng(0).dirichlet(np.ones(n))
    counts = np.zeros(n)
    for seed in range(repeats):
        idx = get_resampler(name)(w, np.random.default_rng(seed))
        assert idx.shape == (n,) and np.all(np.diff(idx) >= 0)
        counts += np.bincount(idx, minlength=n)
    mean = counts / repeats
    # Multinomial counts have the largest variance of the four: n w (1 - w) per draw set.
    # 5 standard errors of that mean bounds every scheme (false alarm ~1e-6 per particle).
    tol = 5.0 * np.sqrt(n * w * (1 - w) / repeats) + 1e-9
    assert np.all(np.abs(mean - n * w) <= tol), (name, mean, n * w)


@pytest.mark.parametrize("name", ["systematic", "stratified", "residual"])
def test_low_variance_schemes_keep_at_least_floor_of_n_w(name):
    n = 50
    w = np.random.default_rng(1).dirichlet(np.ones(n))
    for seed in range(50):
        counts = np.bincount(get_resampler(name)(w, np.random.default_rng(seed)), minlength=n)
        if name == "systematic":
            assert np.all(np.abs(counts - n * w) < 1.0 + 1e-9)
        elif name == "residual":
            assert np.all(counts >= np.floor(n * w))
        else:
            assert counts.sum() == n


@pytest.mark.parametrize("name", SCHEMES)
def test_single_dominant_weight_takes_everything(name):
    n = 100
    w = np.zeros(n)
    w[37] = 1.0
    idx = get_resampler(name)(w, np.random.default_rng(2))
    assert np.all(idx == 37)


@pytest.mark.parametrize("name", SCHEMES)
def test_draw_just_below_one_with_round_off_cumsum(name):
    # sum(0.1 * 10) is 0.9999999999999999 in floating point; the last particle has weight 0.
    w = np.array([0.1] * 10 + [0.0])
    assert np.cumsum(w)[-1] < 1.0
    idx = get_resampler(name)(w, _FixedDraws(float(np.nextafter(1.0, 0.0))))
    assert idx.shape == (11,)
    assert np.all((idx >= 0) & (idx <= 9)), idx  # never past the end, never the zero weight


def test_all_minus_inf_log_weights_reset_to_uniform():
    w, underflow = normalise_log_weights(np.full(5, -np.inf))
    assert underflow and np.allclose(w, 0.2)
    w, underflow = normalise_log_weights(np.array([np.nan, -np.inf, np.nan]))
    assert underflow and np.allclose(w, 1 / 3)
    for name in SCHEMES:
        idx = get_resampler(name)(w, np.random.default_rng(0))
        assert idx.shape == (3,) and np.all((idx >= 0) & (idx < 3))


def test_log_sum_exp_handles_huge_magnitudes_and_nan_entries():
    w, underflow = normalise_log_weights(np.array([-1e6, -1e6 + np.log(3.0), np.nan]))
    assert not underflow
    np.testing.assert_allclose(w, [0.25, 0.75, 0.0])
    assert effective_sample_size(np.full(4, 0.25)) == pytest.approx(4.0)


def test_unknown_scheme_names_the_known_ones():
    with pytest.raises(ValueError, match="systematic"):
        get_resampler("bogus")


def test_shift_log_weights_keeps_ratios_far_below_underflow():
    shifted = shift_log_weights(np.array([10.0, -4990.0, np.nan, np.inf]))
    np.testing.assert_array_equal(shifted, [0.0, -5000.0, -np.inf, -np.inf])
    assert np.all(normalise_log_weights(shifted)[0] == normalise_log_weights(np.array([10.0, -4990.0, np.nan, np.inf]))[0])
    np.testing.assert_array_equal(shift_log_weights(np.full(3, -np.inf)), np.zeros(3))


@pytest.mark.parametrize("name", SCHEMES)
def test_a_draw_of_exactly_zero_never_picks_a_leading_zero_weight(name):
    # Generator.random() can return 0.0: with the first weight 0, u = 0 must go to the
    # first particle of positive weight (searchsorted side="right"), not to particle 0.
    w = np.array([0.0, 0.3, 0.7])
    idx = get_resampler(name)(w, _FixedDraws(0.0))
    assert idx.shape == (3,) and np.all(idx >= 1), idx


def test_stratified_draws_each_stratum_independently_and_systematic_does_not():
    """w = [1/6, 2/3, 1/6], N = 3: the strata [0, 1/3) and [2/3, 1) each straddle a
    boundary of the cumulative sum at their middle. Systematic's shared offset takes
    particle 0 exactly when it does not take particle 2 (offspring {0,1,1} or {1,1,2},
    1/2 each); stratified's independent offsets also give {0,1,2} and {1,1,1}, all four
    with probability 1/4."""
    w = np.array([1.0, 4.0, 1.0]) / 6.0
    repeats = 400
    for name, outcomes in (("stratified", 4), ("systematic", 2)):
        seen: dict[tuple[int, ...], int] = {}
        for seed in range(repeats):
            key = tuple(get_resampler(name)(w, np.random.default_rng(seed)).tolist())
            seen[key] = seen.get(key, 0) + 1
        assert len(seen) == outcomes, (name, seen)
        # Each outcome's frequency within 3.5 standard errors of 1 / outcomes.
        p = 1.0 / outcomes
        tol = 3.5 * np.sqrt(p * (1 - p) / repeats)
        assert all(abs(c / repeats - p) <= tol for c in seen.values()), (name, seen)


def test_an_empty_or_single_population_normalises_without_dividing_by_zero():
    # No finite entry: the weights reset to uniform over however many particles there are,
    # none (an empty array, not a ZeroDivisionError) or one (weight 1).
    w, underflow = normalise_log_weights(np.zeros(0))
    assert underflow and w.shape == (0,)
    assert shift_log_weights(np.zeros(0)).shape == (0,)
    w, underflow = normalise_log_weights(np.array([np.nan]))
    assert underflow and w.tolist() == [1.0]


def test_residual_with_only_whole_copies_draws_no_remainder():
    # N w = [1, 0, 2, 1]: the floors are all N copies. Nothing is left to draw, so the
    # remainders (all 0) are never normalised (0 / 0 would warn) and the rng is untouched.
    w = np.array([0.25, 0.0, 0.5, 0.25])
    rng = np.random.default_rng(3)
    state = rng.bit_generator.state
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        idx = get_resampler("residual")(w, rng)
    assert idx.tolist() == [0, 2, 2, 3]
    assert rng.bit_generator.state == state


@pytest.mark.parametrize("name", SCHEMES)
@pytest.mark.parametrize(
    "weights, message",
    [
        (np.array([np.nan, 0.5, 0.5]), r"must be >= 0 and not NaN, got nan"),
        (np.array([-0.5, 1.0, 0.5]), r"must be >= 0 and not NaN, got -0.5"),
        (np.zeros(0), r"non-empty \(N,\) array, got shape \(0,\)"),
        (np.full((2, 2), 0.25), r"non-empty \(N,\) array, got shape \(2, 2\)"),
        (np.zeros(4), r"must sum to 1 .*got sum 0.0"),
        (np.array([1.0, 3.0]), r"must sum to 1 .*got sum 4.0"),
        (np.array([np.inf, 1.0]), r"must sum to 1 .*got sum inf"),
        (np.array([True, False]), r"must be real numbers, got dtype bool"),
        (np.array(["0.5", "0.5"]), r"must be real numbers"),
    ],
)
def test_a_public_scheme_refuses_weights_it_would_draw_nonsense_from(name, weights, message):
    # Before: NaN or negative weights drew silently (systematic gave [0, 0, 0] for NaN),
    # empty ones failed with an IndexError inside _cumulative, residual drew from
    # unnormalised weights a wrong answer and from NaN ones "Maximum allowed dimension".
    with pytest.raises(ValueError, match=rf"^{name}: weights .*{message}"):
        RESAMPLERS[name](weights, np.random.default_rng(0))


@pytest.mark.parametrize("name", SCHEMES)
def test_a_public_scheme_takes_any_real_sequence_and_the_filters_draw_the_same_unchecked(name):
    from filter.resampling import trusted_resampler

    assert RESAMPLERS[name]([0.5, 0.5], np.random.default_rng(0)).shape == (2,)
    assert RESAMPLERS[name](np.array([0, 1]), np.random.default_rng(0)).tolist() == [1, 1]
    w = np.random.default_rng(4).dirichlet(np.ones(200))
    checked = RESAMPLERS[name](w, np.random.default_rng(5))
    np.testing.assert_array_equal(trusted_resampler(name)(w, np.random.default_rng(5)), checked)
    assert trusted_resampler(name) is not RESAMPLERS[name]  # the filters skip the O(N) check
    with pytest.raises(ValueError, match="unknown resampling scheme"):
        trusted_resampler("nope")


def test_every_public_scheme_has_its_unchecked_twin():
    # trusted_resampler looks a checked name up in _UNCHECKED: one added to RESAMPLERS alone
    # would be a KeyError inside the filter's constructor.
    from filter.resampling import _UNCHECKED

    assert set(_UNCHECKED) == set(RESAMPLERS)
