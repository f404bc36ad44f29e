"""Filter-side rules other tests leave open (mutation review, round 2): the association
sub-sample never exceeds N, and known association refuses ids below -1."""

from __future__ import annotations

import numpy as np
import pytest

from filter.association import stratified_subsample
from filter.config import FilterConfig
from filter.interface import check_true_ids


@pytest.mark.parametrize("n, minimum, want", [(50, 80, 50), (10, 10, 10), (200, 30, 30), (5000, 10, 500)])
def test_the_association_sub_sample_is_capped_at_n(n: int, minimum: int, want: int) -> None:
    # max(subsample_min, round(0.1 N)) capped at N (FilterConfig docstring): 80 wanted of
    # 50 particles gives all 50; beyond N the strata would be empty and repeat particles.
    cfg = FilterConfig.modified(n_particles=n, subsample_min=minimum)
    assert cfg.subsample_size == want
    sub = stratified_subsample(n, cfg.subsample_size, np.random.default_rng(0))
    assert np.unique(sub).size == want and sub.min() >= 0 and sub.max() < n


@pytest.mark.parametrize("bad", [-2, -3])
def test_known_association_refuses_true_ids_below_minus_one(bad: int) -> None:
    # -1 is the only "none"; -2 is UpdateResult's AMBIGUOUS code, not an env id.
    assert check_true_ids(np.array([0, -1]), 2).tolist() == [0, -1]
    with pytest.raises(ValueError, match=rf"env landmark ids >= 0, or -1 for none; got {bad}"):
        check_true_ids(np.array([0, bad]), 2)
