"""Particle arrays and landmark bookkeeping (filter.state): slots, growth, resampling and
the distinct-value counts, on small states built by hand."""

from __future__ import annotations

import numpy as np
import pytest

from filter.state import RELABEL_EVERY, ParticleState


def _exact_distinct(st: ParticleState, slots: np.ndarray) -> list[int]:
    return [np.unique(st.lm[c]).size for c in slots]


def test_slots_fill_from_the_lowest_free_index_and_keep_the_id_order():
    st = ParticleState(5, 4, None)
    assert st.capacity == 4 and st.active_end() == 0 and st.active_slots().size == 0
    np.testing.assert_array_equal(st.allocate(3), [0, 1, 2])  # allocating marks nothing active
    st.activate(np.array([0, 2]), np.array([7, 3]))
    np.testing.assert_array_equal(st.active_slots(), [2, 0])  # ascending landmark id
    assert st.active_end() == 3
    np.testing.assert_array_equal(st.slots_of(np.array([3, 7])), [2, 0])
    np.testing.assert_array_equal(st.distinct[[0, 2]], [5, 5])  # every particle's value counts as distinct
    with pytest.raises(ValueError):  # read-only
        st.active_slots()[0] = 1
    np.testing.assert_array_equal(st.allocate(2), [1, 3])
    assert st.capacity == 4  # exactly enough free slots: no growth
    st.deactivate(np.array([2]))
    assert st.ids[2] == -1 and not st.active[2]
    np.testing.assert_array_equal(st.active_slots(), [0])
    assert st.active_end() == 1  # one past the highest active slot
    st.deactivate(np.array([0]))
    assert st.active_end() == 0 and st.active_slots().size == 0
    st.activate(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))  # nothing to activate
    assert st.active_end() == 0 and not st.active.any()


def test_capacity_doubles_as_often_as_needed_and_keeps_every_slot():
    n = 4
    st = ParticleState(n, 2, (2, 3))
    st.activate(np.array([0, 1]), np.array([10, 11]))
    values = np.array([[1 + 2j, 3 + 4j, 5 + 6j, 7 + 8j], [-1j, -2j, -3j, -4j]])
    st.lm[:] = values
    st.partner[:2], st.capital[:2], st.confirmed[:2] = [11, 10], [3, -1], [True, False]
    st.quality[:2], st.created_step[:2], st.true_id[:2] = [0.5, 0.25], [4, 9], [2, 2]
    st.templates[:2] = np.arange(12, dtype=np.float32).reshape(2, 2, 3)
    np.testing.assert_array_equal(st.allocate(5), [2, 3, 4, 5, 6])  # 7 slots: 2 -> 4 -> 8
    assert st.capacity == 8 and st.lm.shape == (8, n) and st.templates.shape == (8, 2, 3)
    np.testing.assert_array_equal(st.lm[:2], values)
    np.testing.assert_array_equal(st.templates[:2], np.arange(12).reshape(2, 2, 3))
    np.testing.assert_array_equal(st.true_id, [2, 2, -1, -1, -1, -1, -1, -1])
    np.testing.assert_array_equal(st.ids, [10, 11, -1, -1, -1, -1, -1, -1])  # free slots: id -1
    book = st.book()
    np.testing.assert_array_equal(book.ids, [10, 11])
    np.testing.assert_array_equal(book.partner_ids, [11, 10])
    np.testing.assert_array_equal(book.capital, [3, -1])
    np.testing.assert_array_equal(book.confirmed, [True, False])
    np.testing.assert_array_equal(book.quality, [0.5, 0.25])
    np.testing.assert_array_equal(book.created_step, [4, 9])
    np.testing.assert_array_equal(st.active_slots(), [0, 1])  # still in order before any activation
    assert st.active_end() == 2
    np.testing.assert_array_equal(st.distinct[2:], 0)
    st.activate(np.array([6]), np.array([12]))  # a slot beyond the old capacity
    np.testing.assert_array_equal(st.active_slots(), [0, 1, 6])
    assert st.active_end() == 7
    # A new slot has no partner, no true id and Q 1 until its first pairing.
    assert (st.book().partner_ids[2], st.true_id[6], st.book().quality[2]) == (-1, -1, 1.0)


def test_book_is_in_id_order_and_a_copy():
    st = ParticleState(3, 4, None)
    st.activate(np.array([0, 1, 3]), np.array([8, 2, 5]))
    st.capital[[0, 1, 3]] = [1, 2, 3]
    book = st.book()
    np.testing.assert_array_equal(book.ids, [2, 5, 8])
    np.testing.assert_array_equal(book.capital, [2, 3, 1])
    book.capital[:] = 0
    np.testing.assert_array_equal(st.capital[[0, 1, 3]], [1, 2, 3])


def test_resample_copies_the_ancestors_and_drops_the_rows_past_the_active_prefix():
    n = 4
    st = ParticleState(n, 4, None)
    st.activate(np.array([0, 1]), np.array([0, 1]))
    st.pose = np.arange(12.0).reshape(n, 3)
    st.lm[:2] = [[1, 2, 3, 4], [5j, 6j, 7j, 8j]]
    st.log_weights = np.array([0.0, -1.0, -2.0, -3.0])
    before_pose, before_lm = st.pose.copy(), st.lm[:2].copy()
    ancestors = np.array([3, 3, 0, 1])
    st.resample(ancestors)
    np.testing.assert_array_equal(st.pose, before_pose[ancestors])
    assert st.lm.shape == (2, n)  # rows [0, hi) only
    np.testing.assert_array_equal(st.lm, before_lm[:, ancestors])
    np.testing.assert_array_equal(st.log_weights, np.zeros(n))
    # The (N, R, 2) view: particle n's landmark c as [x, y], the same memory as lm.
    assert st.landmarks.shape == (n, 2, 2)
    np.testing.assert_array_equal(st.landmarks[0], [[4.0, 0.0], [0.0, 8.0]])
    st.lm[1, 2] = 9 + 1j
    np.testing.assert_array_equal(st.landmarks[2, 1], [9.0, 1.0])
    st.count_distinct()
    np.testing.assert_array_equal(st.distinct[:2], [3, 3])
    # Re-activating a slot inside the rows kept restores no row ...
    st.deactivate(np.array([1]))
    st.activate(np.array([1]), np.array([1]))
    assert st.lm.shape == (2, n) and st.keys.shape == (2, n)
    # ... activating one beyond them (with one inside) restores them (zeros), up to C; the
    # activated slots' particles count as distinct.
    st.deactivate(np.array([1]))
    st.activate(np.array([1, 3]), np.array([1, 5]))
    assert st.lm.shape == (4, n) and st.keys.shape[0] >= 4
    np.testing.assert_array_equal(st.lm[2:], 0)
    st.count_distinct()
    np.testing.assert_array_equal(st.distinct[[0, 1, 3]], [3, n, n])  # slot 1 was re-activated


@pytest.mark.parametrize("seed", [0, 1])
def test_distinct_counts_stay_exact_through_moves_resampling_and_relabelling(seed: int):
    # The crossover's protocol by hand: resample, change some landmark particles to new
    # values, mark_moved, count_distinct; over several relabelling cycles, against
    # np.unique on the values themselves. Some rounds move nothing (no band used).
    n, p = 12, 5
    rng = np.random.default_rng(seed)
    st = ParticleState(n, 4, None)
    slots = np.array([0, 1, 3])
    st.activate(slots, np.array([0, 1, 2]))
    st.lm[slots] = rng.normal(size=(3, n)) + 1j * rng.normal(size=(3, n))
    st.count_distinct()
    assert _exact_distinct(st, slots) == st.distinct[slots].tolist() == [n] * 3
    for round_ in range(4 * RELABEL_EVERY + 3):
        st.resample(rng.integers(0, n // 2, n))  # at most n/2 ancestors: many duplicates
        if round_ % 3 != 2:
            drawn = rng.integers(0, n, (slots.size, p))
            changed = rng.random((slots.size, p)) < 0.6
            for a, c in enumerate(slots):  # a particle drawn twice keeps one fate
                first = {}
                for q, m in enumerate(drawn[a]):
                    changed[a, q] = first.setdefault(m, changed[a, q])
                for m in {m for m, ch in first.items() if ch}:
                    st.lm[c, m] = rng.normal() + 1j * rng.normal()
            st.mark_moved(slots, n * slots[:, None] + drawn, changed)
        st.count_distinct()
        np.testing.assert_array_equal(st.distinct[slots], _exact_distinct(st, slots), err_msg=f"round {round_}")
    assert 1 < min(st.distinct[slots]) and max(st.distinct[slots]) < n


def test_without_diversity_tracking_nothing_is_counted():
    n = 6
    st = ParticleState(n, 2, None, track_diversity=False)
    st.activate(np.array([0]), np.array([0]))
    assert st.keys.shape == (0, n)
    st.resample(np.zeros(n, dtype=np.int64))
    st.mark_moved(np.array([0]), np.array([[0, 1]]), np.array([[True, True]]))
    st.count_distinct()  # nothing to count (``distinct`` is meaningless then)
    assert st.lm.shape == (1, n) and st.keys.shape == (0, n)
