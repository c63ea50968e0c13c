"""The copy-on-write landmark store (issue 15): it must behave exactly like dense per-particle
maps ``(N, F, 2)`` / ``(N, F, 2, 2)`` under writes, resampling and row copies, share what is
not written, and keep its pool within a small factor of the live blocks."""

from __future__ import annotations

import numpy as np
import pytest

import filters
from filters import kernels
from filters.batch import FilterBatch
from filters.fastslam import FilterDivergedError
from filters.landmark_store import (
    DEFAULT_BLOCK,
    LandmarkStore,
    batch_block,
    copy_row,
    gather,
    scatter,
)
from filters.registry import get_resampler


def _write(st: LandmarkStore, ids: np.ndarray, wm: np.ndarray, wc: np.ndarray,
           skip: np.ndarray | None = None) -> None:
    n = st.n_particles
    st.reserve(n * ids.size)
    scatter(
        st.table[0], st.lineage[0], st.owner, st.pool_mean, st.pool_cov, st.free, st.n_free,
        ids, st.block, wm, wc, np.zeros(n, dtype=bool) if skip is None else skip,
    )


@pytest.mark.parametrize("block", [1, 3, 16])
def test_store_equals_a_dense_model_under_random_operations(block: int) -> None:
    """Random writes (some particles skipped), resamplings, row copies, sweeps and
    compactions: the materialised maps equal a dense model after every operation, and a
    gather reads back exactly the dense values."""
    rng = np.random.default_rng(7)
    n, f = 12, 37
    st = LandmarkStore(1, n, f, block)
    mean = np.zeros((n, f, 2))
    cov = np.zeros((n, f, 2, 2))
    for it in range(300):
        op = rng.integers(4)
        if op == 0:
            ids = rng.choice(f, int(rng.integers(1, 6)), replace=False).astype(np.intp)
            wm = rng.normal(size=(n, ids.size, 2))
            wc = rng.normal(size=(n, ids.size, 2, 2))
            skip = rng.random(n) < 0.2
            _write(st, ids, wm, wc, skip)
            keep = ~skip
            mean[np.ix_(keep, ids)] = wm[keep]
            cov[np.ix_(keep, ids)] = wc[keep]
        elif op == 1:
            idx = np.sort(rng.integers(0, n, n)).astype(np.intp)
            st.resample(0, idx)
            mean, cov = mean[idx], cov[idx]
        elif op == 2:
            dst, src = rng.choice(n, 2, replace=False)
            copy_row(st.table[0], st.lineage[0], st.next_lineage, int(dst), int(src))
            mean[dst], cov[dst] = mean[src], cov[src]
        else:
            # a step's need the free list cannot serve: a sweep (and a growth or compaction)
            st.reserve(min(int(st.n_free[0]) + 1, 5 * n))
        got_m, got_c = st.dense(0)
        assert np.array_equal(got_m, mean), it
        assert np.array_equal(got_c, cov), it
    ids = np.arange(f, dtype=np.intp)
    wm = np.empty((n, f, 2))
    wc = np.empty((n, f, 2, 2))
    gather(st.table[0], st.pool_mean, st.pool_cov, ids, st.block, wm, wc)
    assert np.array_equal(wm, mean) and np.array_equal(wc, cov)
    assert st.sweeps > 0


def test_a_write_to_a_shared_block_does_not_reach_the_other_particles() -> None:
    """After resampling every particle from particle 0 they share its blocks; a write by one
    copies only the block it writes."""
    n, f = 5, 64
    st = LandmarkStore(1, n, f, 16)
    st.load(0, np.arange(n * f * 2, dtype=float).reshape(n, f, 2), np.zeros((n, f, 2, 2)))
    st.resample(0, np.zeros(n, dtype=np.intp))
    assert (st.table[0] == st.table[0, 0]).all()
    before = st.dense(0)[0].copy()
    ids = np.array([17], dtype=np.intp)
    skip = np.ones(n, dtype=bool)
    skip[3] = False
    _write(st, ids, np.full((n, 1, 2), -1.0), np.zeros((n, 1, 2, 2)), skip)
    after = st.dense(0)[0]
    assert np.array_equal(after[3, 17], [-1.0, -1.0])
    others = np.arange(n) != 3
    assert np.array_equal(after[others], before[others])
    changed = st.table[0, 3] != st.table[0, 0]
    assert changed.tolist() == [False, True, False, False]  # only block 17 // 16 was copied
    assert st.live_blocks() == 4 + 1


def test_the_pool_stays_near_the_live_blocks() -> None:
    """A long run of writes and resamplings: garbage is reclaimed (sweeps, compactions) and
    the pool never exceeds a small multiple of what is live plus one step's need."""
    rng = np.random.default_rng(3)
    n, f = 40, 2000
    st = LandmarkStore(1, n, f, 16)
    worst = 0.0
    for _ in range(400):
        ids = rng.choice(f, 10, replace=False).astype(np.intp)
        _write(st, ids, rng.normal(size=(n, 10, 2)), rng.normal(size=(n, 10, 2, 2)))
        st.resample(0, np.sort(rng.integers(0, n, n)).astype(np.intp))
        worst = max(worst, st.n_blocks / (st.live_blocks() + n * 10))
    assert st.sweeps > 5
    assert worst <= 8.0, worst


def test_a_compaction_at_least_halves_the_pool() -> None:
    """Scans whose size drifts (3 to 18 landmarks): the live blocks drift too, and the store
    compacts — but only when that at least halves the pool (a compaction moves every live
    block; trimming a few percent at a time cost more than it freed), and the pool still
    stays within a small multiple of what is live plus one step's need."""
    rng = np.random.default_rng(3)
    n, f = 40, 2000
    st = LandmarkStore(1, n, f, 16)
    worst = 0.0
    shrink = []  # pool size after / before every compaction
    for t in range(400):
        m = int(10 + 8 * np.sin(t / 15))
        ids = rng.choice(f, m, replace=False).astype(np.intp)
        before, compactions = st.n_blocks, st.compactions
        _write(st, ids, rng.normal(size=(n, m, 2)), rng.normal(size=(n, m, 2, 2)))
        st.resample(0, np.sort(rng.integers(0, n, n)).astype(np.intp))
        if st.compactions > compactions:
            shrink.append(st.n_blocks / before)
        worst = max(worst, st.n_blocks / (st.live_blocks() + n * 18))
    assert len(shrink) >= 2
    assert max(shrink) <= 0.5, shrink
    assert worst <= 8.0, worst


def test_filter_maps_share_blocks_and_the_belief_equals_the_dense_moments() -> None:
    """FastSLAM 2.0 with a 3,000-landmark map, 10 observed per step: the particles share
    most blocks (live blocks far below N × F / B), and the belief's landmark moments equal
    the dense computation on the materialised maps bit for bit."""
    rng = np.random.default_rng(0)
    n, f = 30, 3000
    lms = rng.uniform(-5, 5, (f, 2))
    flt = filters.make("fastslam2", n_particles=n, n_landmarks=f, seed=4)
    flt.reset(np.zeros(3))
    def scan(ids: np.ndarray) -> np.ndarray:
        d = lms[ids]
        return np.column_stack([ids, np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 1], d[:, 0])])

    for t in range(120):  # explore: 25 new landmarks and 10 known ones per step
        new = np.arange(t * 25, (t + 1) * 25)
        old = rng.choice(t * 25, 10, replace=False) if t else new[:0]
        flt.step([0.0, 0.0], scan(np.concatenate([old, new])), 0.1)
    for _ in range(100):  # then 10 known landmarks per step
        flt.step([0.0, 0.0], scan(rng.choice(f, 10, replace=False)), 0.1)
    st = flt._store
    # no redundant copies: in every block column, as many distinct blocks as contents
    per_lm = np.concatenate([flt._lm_mean, flt._lm_cov.reshape(n, f, 4)], axis=2)  # (N, F, 6)
    for c in range(st.n_cols):
        contents = per_lm[:, c * st.block : (c + 1) * st.block]
        n_contents = len({contents[p].tobytes() for p in range(n)})
        assert len(set(st.table[0, :, c].tolist())) == n_contents, c
    assert st.live_blocks() < n * st.n_cols  # and particles do share blocks
    b = flt.belief()
    pm, pc, mu, cov = kernels.belief_moments(
        b.weights, flt._poses, flt._lm_mean, flt._lm_cov, flt._seen
    )
    assert np.array_equal(b.landmark_means, mu, equal_nan=True)
    assert np.array_equal(b.landmark_covs, cov, equal_nan=True)
    assert np.array_equal(b.pose_mean, pm) and np.array_equal(b.pose_cov, pc)


def test_the_step_checks_the_updated_landmarks_and_the_belief_the_whole_map() -> None:
    """A landmark's moments overflow (particles 1e200 m apart): a step that does not update
    it does not read it (nothing per step is O(N F)); the belief, which reads the whole map,
    raises; a step that updates it raises too."""
    flt = filters.make("fastslam2", n_particles=8, n_landmarks=20, seed=1)
    flt.reset(np.zeros(3))
    flt.step([0.0, 0.0], [[3, 2.0, 0.1], [5, 3.0, -0.2]], 0.1)
    m = flt._lm_mean
    m[::2, 5] = [1e200, 1e200]
    m[1::2, 5] = [-1e200, -1e200]
    flt._lm_mean = m
    flt.step([0.0, 0.0], [[3, 2.0, 0.1]], 0.1)
    with pytest.raises(FilterDivergedError, match="moments overflowed"):
        flt.belief()
    with pytest.raises(FilterDivergedError):
        flt.step([0.0, 0.0], [[5, 3.0, -0.2]], 0.1)


def test_bad_landmark_block_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="landmark_block"):
        filters.make("fastslam2", n_particles=4, landmark_block=0)
    with pytest.raises(ValueError, match="block"):
        LandmarkStore(1, 4, 10, 0)


@pytest.mark.parametrize(
    ("name", "scheme", "block"),
    [("fastslam1", "systematic", 1), ("fastslam1", "systematic", 7),
     ("fastslam1", "systematic", 64), ("fastslam2", "grr", 4), ("fastslam2", "rsr", 3)],
)
def test_results_do_not_depend_on_the_block_size(name: str, scheme: str, block: int) -> None:
    """The block size changes only speed and memory: every belief equals the default's."""
    rng = np.random.default_rng(5)
    a = filters.make(name, resampler=scheme, n_particles=15, n_landmarks=90, seed=2)
    b = filters.make(name, resampler=scheme, n_particles=15, n_landmarks=90, seed=2,
                     landmark_block=block)
    assert a.landmark_block != block
    for flt in (a, b):
        flt.reset(np.zeros(3))
    for _ in range(60):
        ids = rng.choice(90, 6, replace=False)
        z = np.column_stack([ids, rng.uniform(1, 5, 6), rng.uniform(-1, 1, 6)])
        u = [0.5, rng.normal(0, 0.1)]
        a.step(u, z, 0.1)
        b.step(u, z, 0.1)
        ba, bb = a.belief(), b.belief()
        assert np.array_equal(ba.pose_mean, bb.pose_mean)
        assert np.array_equal(ba.landmark_covs, bb.landmark_covs, equal_nan=True)
    assert np.array_equal(a._lm_mean, b._lm_mean)


def test_a_batch_of_small_maps_uses_small_blocks_unless_the_filter_chose_one() -> None:
    """A filter's default block is :data:`DEFAULT_BLOCK`; a :class:`FilterBatch` of filters
    that left it to the default uses :func:`batch_block` of the map size (small blocks for
    small maps, the default beyond); an explicit ``landmark_block`` is kept by both."""
    assert batch_block(50) < DEFAULT_BLOCK and batch_block(50_000) == DEFAULT_BLOCK
    for f in (50, 50_000):
        flt = filters.make("fastslam2", n_particles=4, n_landmarks=f)
        assert flt.landmark_block == DEFAULT_BLOCK
        assert FilterBatch(flt, 3, lambda: get_resampler("rsr")).store.block == batch_block(f)
    own = filters.make("fastslam2", n_particles=4, n_landmarks=50, landmark_block=7)
    assert FilterBatch(own, 2, lambda: get_resampler("rsr")).store.block == 7
