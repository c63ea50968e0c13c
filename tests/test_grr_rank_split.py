"""GRR's KD split of a small block by counting ranks (round 19, issue 12) puts the same
members on each side as Hoare's selection, for keys with ties, and defers to it for NaN."""

from __future__ import annotations

import numpy as np
import pytest

from filters import grr


def _split(fn, keys: np.ndarray, s: int, m: int) -> tuple[set[int], set[int], np.ndarray]:
    order = np.random.default_rng(m).permutation(keys.size).astype(np.int64)
    left = (m + 1) // 2
    if fn is grr._select_left:
        fn(order, s, m, left, keys)
    else:
        assert fn(order, s, m, left, keys, np.empty((3, m)))
    return set(order[s : s + left].tolist()), set(order[s + left : s + m].tolist()), order


@pytest.mark.parametrize("m", [2, 3, 7, 16, 17, 50, 64])
@pytest.mark.parametrize("ties", [False, True])
def test_rank_split_has_hoares_members(m: int, ties: bool) -> None:
    rng = np.random.default_rng(100 * m + ties)
    keys = rng.normal(size=m + 5)
    if ties:  # many equal keys: the particle index breaks them
        keys = np.round(keys * 2) / 2
    s = 3  # a block inside the order array, as for a child cell
    lo_a, hi_a, order_a = _split(grr._select_left, keys, s, m)
    lo_b, hi_b, order_b = _split(grr._select_left_by_rank, keys, s, m)
    assert lo_a == lo_b and hi_a == hi_b
    # outside the block nothing moved
    assert np.array_equal(order_a[:s], order_b[:s]) and np.array_equal(order_a[s + m:],
                                                                        order_b[s + m:])
    # the left side holds the smallest by (key, index)
    ranked = sorted(set(order_b[s : s + m].tolist()), key=lambda i: (keys[i], i))
    assert lo_b == set(ranked[: (m + 1) // 2])


def test_nan_key_defers_to_hoare() -> None:
    keys = np.array([0.3, np.nan, 0.1, 0.2])
    order = np.arange(4, dtype=np.int64)
    assert not grr._select_left_by_rank(order, 0, 4, 2, keys, np.empty((3, 4)))
    assert np.array_equal(order, np.arange(4))
