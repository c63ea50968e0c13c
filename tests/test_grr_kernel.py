"""The compiled GRR grouping equals the numpy KD grouping of :mod:`filters.kdtree`."""

from __future__ import annotations

import numpy as np
import pytest

from filters.grr import GrrResampler, _group_kernel
from filters.kdtree import _leaf_level, kd_cells


@pytest.mark.parametrize("n", [1, 2, 3, 7, 50, 64, 101, 1000])
@pytest.mark.parametrize("depth", [0, 1, 2, 3, 5, 11])
@pytest.mark.parametrize("ties", [False, True])
def test_compiled_cells_equal_numpy_kd_cells(n: int, depth: int, ties: bool) -> None:
    rng = np.random.default_rng(n * 100 + depth)
    xy = rng.normal(size=(n, 2))
    if ties:  # heavy ties and identical points
        xy = np.round(xy, 0)
    w = np.full(n, 1.0 / n)
    levels = _leaf_level(n, depth)
    poses = np.column_stack([xy, np.zeros(n)])
    cells, selected, qualifying = _group_kernel(poses, w, levels, depth - levels, 0.0, 1.0, 1)
    np.testing.assert_array_equal(cells, kd_cells(xy, depth))
    # equal weights above a zero floor: every non-empty cell qualifies, every particle selected
    assert selected.all()
    np.testing.assert_array_equal(qualifying, np.unique(cells))


def test_selection_against_one_group_at_a_time_definition() -> None:
    """Over many random clouds and weights, a particle is selected iff its KD cell (numpy
    kd_cells) has >= 2 members, all above the mean weight, with (max-min)/max < evenness."""
    rng = np.random.default_rng(5)
    grr = GrrResampler(evenness=0.3)
    hits = 0
    for _ in range(300):
        n = int(rng.integers(8, 80))
        poses = rng.normal(size=(n, 3))
        w = rng.uniform(0.6, 1.4, n) ** rng.uniform(0.2, 3.0)
        w /= w.sum()
        sel = grr.select(w, poses)
        cells = kd_cells(poses[:, :2], grr.depth_for(n))
        want = np.zeros(n, dtype=bool)
        for c in np.unique(cells):
            m = cells == c
            g = w[m]
            if m.sum() >= 2 and g.min() > 1.0 / n and (g.max() - g.min()) / g.max() < 0.3:
                want |= m
        np.testing.assert_array_equal(sel.selected, want)
        np.testing.assert_array_equal(sel.cells, cells)
        hits += int(want.any())
    assert hits >= 10  # the check exercised selections (14 of 300 clouds at this seed)


def test_uniform_weights_never_count_as_above_the_mean() -> None:
    """Uniform weights as the filter produces them (normalised log-weights, exp(-log N)) can be
    an ulp above 1/N; GRR must still select nothing, for every N up to 600."""
    from filters.weights import normalize_log_weights

    grr = GrrResampler()
    rng = np.random.default_rng(0)
    for n in range(2, 601):
        _, w, _ = normalize_log_weights(np.full(n, -np.log(n)))
        for weights in (w, np.exp(np.full(n, -np.log(n)))):
            sel = grr.select(weights / weights.sum(), rng.normal(size=(n, 3)))
            assert sel.n_selected == 0, n
