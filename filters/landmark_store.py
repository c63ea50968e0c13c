"""Landmark estimates shared between particles: copy-on-write blocks (issue 15).

FastSLAM's particles share most of their maps: resampling duplicates particles, and a step
changes only the landmarks it observes. :class:`LandmarkStore` keeps every particle's map of
``F`` landmarks (means ``(2,)`` and covariances ``(2, 2)``) as a row of ``ceil(F / B)`` block
ids in a per-particle **block table** ``(K, N, F/B)`` pointing into one **pool** of blocks of
``B`` landmarks (``pool_mean (P, B, 2)``, ``pool_cov (P, B, 2, 2)``), for ``K`` filters
(envs) of ``N`` particles. A table entry ``-1`` is a block never written: all its landmarks
hold the reset value (zeros).

* **Resampling** copies table rows, not landmarks: particle ``p`` takes its ancestor's row
  (``F / B`` ints) — :func:`resample_rows`.
* **A write** (the map update of an observed landmark) goes to a block the particle owns, and a
  block shared with other particles is first copied (copy on write) — :func:`scatter`.
* **Ownership without reference counts.** Every particle carries a *lineage* id and every block
  the lineage that owns it. A particle may write a block in place iff the block's owner is its
  lineage; that lineage then holds the only reference. At resampling an ancestor with exactly
  one copy passes its lineage to it (its blocks stay writable); an ancestor copied several
  times gives every copy a fresh lineage, so the blocks they share are frozen (read only) for
  all of them. So resampling costs ``O(N)`` for the lineages plus the row copies, and never
  touches a block.
* **Garbage** (blocks no table references any more) is found by a mark-and-sweep over the
  tables (:func:`sweep`) only when the free list cannot serve a step; the pool then grows so
  that at least half of it is free, which keeps sweeps rare (amortised ``O(N * observed)`` per
  step), or, when most of it is garbage (after a burst of new landmarks, say), is compacted
  (:func:`compact`) to twice the live blocks.

Per step the filter gathers the observed landmarks of every particle into a small dense
working set (:func:`gather`, ``(N, u, 2)`` and ``(N, u, 2, 2)`` for the ``u`` distinct ids of
the scan), runs the per-filter kernels of :mod:`filters.kernels` on it unchanged, and writes
it back (:func:`scatter`): the arithmetic is the dense filter's, bit for bit, and nothing per
step is ``O(N * F)`` except the row copies of resampling, ``O(N * F / B)`` ints.

The block size ``B`` was chosen by measurement (``benchmarks/bench_scale.py --blocks``,
``docs/scale.md``): smaller blocks make a copy on write cheaper, the pool's bytes (sized in
blocks) smaller and the table rows longer. A filter uses :data:`DEFAULT_BLOCK`; a batch of
filters over small maps uses smaller blocks (:func:`batch_block`).
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
Int32Array = NDArray[np.int32]
Int64Array = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

_jit = numba.njit(cache=True, fastmath=False, nogil=True)

#: Landmarks per block of a filter's maps (``docs/scale.md``: the step time against ``B`` at
#: F = 50 ... 50,000).
DEFAULT_BLOCK = 16


def batch_block(n_landmarks: int) -> int:
    """The block size ``B`` of a :class:`filters.batch.FilterBatch` (``K`` filters in one store)
    whose filters did not set one: 4 for maps of up to 1,000 landmarks, else
    :data:`DEFAULT_BLOCK`.

    The pool is sized in blocks (the live ones plus a worst-case step's copies, for all ``K``
    filters), so smaller blocks keep a batch's store in cache. Measured
    (``benchmarks/bench_vector_env.py``, K = 32, N = 50, F = 50, about 2.4 landmarks observed
    per step): B = 4 against 16 is about 12% faster (20,400-20,800 against 18,200-18,300
    env-steps/s in two interleaved pairs) with 0.10 instead of 0.43 MB of state per env. A
    single filter keeps :data:`DEFAULT_BLOCK`: there B = 4 is 4-10% slower at F = 50 and
    about as fast at F = 500 (``bench_scale.py --blocks-by-size``, ``docs/scale.md``). Speed
    and memory only: results never depend on ``B``."""
    return 4 if int(n_landmarks) <= 1000 else DEFAULT_BLOCK


@_jit
def gather(
    table: Int32Array, pool_mean: FloatArray, pool_cov: FloatArray, ids: IntArray,
    block: int, wm: FloatArray, wc: FloatArray,
) -> None:
    """Working set of one filter: ``wm[p, j] = mean of landmark ids[j] in particle p``
    (``(N, u, 2)``) and ``wc (N, u, 2, 2)`` likewise, from ``table (N, F/B)``."""
    n = table.shape[0]
    for p in range(n):
        for j in range(ids.shape[0]):
            q = ids[j]
            b = table[p, q // block]
            if b < 0:
                wm[p, j, 0] = 0.0
                wm[p, j, 1] = 0.0
                for a in range(2):
                    for c in range(2):
                        wc[p, j, a, c] = 0.0
            else:
                s = q % block
                wm[p, j, 0] = pool_mean[b, s, 0]
                wm[p, j, 1] = pool_mean[b, s, 1]
                for a in range(2):
                    for c in range(2):
                        wc[p, j, a, c] = pool_cov[b, s, a, c]


@_jit
def _copy_block(pool_mean: FloatArray, pool_cov: FloatArray, src: int, dst: int) -> None:
    """Block ``dst`` of the pool becomes a copy of block ``src`` (``src < 0``: the reset
    value, zeros)."""
    size = pool_mean.shape[1]
    if src >= 0:
        for i in range(size):
            pool_mean[dst, i, 0] = pool_mean[src, i, 0]
            pool_mean[dst, i, 1] = pool_mean[src, i, 1]
            pool_cov[dst, i, 0, 0] = pool_cov[src, i, 0, 0]
            pool_cov[dst, i, 0, 1] = pool_cov[src, i, 0, 1]
            pool_cov[dst, i, 1, 0] = pool_cov[src, i, 1, 0]
            pool_cov[dst, i, 1, 1] = pool_cov[src, i, 1, 1]
    else:
        for i in range(size):
            pool_mean[dst, i, 0] = 0.0
            pool_mean[dst, i, 1] = 0.0
            pool_cov[dst, i, 0, 0] = 0.0
            pool_cov[dst, i, 0, 1] = 0.0
            pool_cov[dst, i, 1, 0] = 0.0
            pool_cov[dst, i, 1, 1] = 0.0


@numba.njit(cache=True, fastmath=False, nogil=True, inline="always")
def _writable(
    table: Int32Array, lineage: Int64Array, owner: Int64Array, pool_mean: FloatArray,
    pool_cov: FloatArray, free: Int32Array, n_free: Int64Array, p: int, col: int,
) -> int:
    """The block of column ``col`` of particle ``p``'s row, made writable (copied from the
    shared block, or zeroed, into a block from the free list when ``p`` does not own it).
    :func:`scatter`, the hot path, spells the four lines of bookkeeping out rather than call
    this: a numba call costs two atomic reference-count operations per array argument, even
    inlined, and seven per copied block had been about 5 of the 20.6% of the vector env's
    step that went to them (``docs/vector_env.md``, round 16)."""
    b = table[p, col]
    if b >= 0 and owner[b] == lineage[p]:
        return b
    n_free[0] -= 1
    nb = free[n_free[0]]
    _copy_block(pool_mean, pool_cov, b, nb)
    owner[nb] = lineage[p]
    table[p, col] = nb
    return nb


@_jit
def scatter(
    table: Int32Array, lineage: Int64Array, owner: Int64Array, pool_mean: FloatArray,
    pool_cov: FloatArray, free: Int32Array, n_free: Int64Array, ids: IntArray, block: int,
    wm: FloatArray, wc: FloatArray, skip: BoolArray,
) -> None:
    """Write the working set ``wm``/``wc`` (:func:`gather`) back into every particle's map
    but those with ``skip[p]``, copying shared blocks first (:func:`_writable`). The free
    list must hold at least ``N * len(ids)`` blocks (:meth:`LandmarkStore.reserve`)."""
    n = table.shape[0]
    for p in range(n):
        if skip[p]:
            continue
        lin = lineage[p]
        for j in range(ids.shape[0]):
            q = ids[j]
            col = q // block
            b = table[p, col]
            if b < 0 or owner[b] != lin:  # copy on write: _writable
                n_free[0] -= 1
                nb = free[n_free[0]]
                _copy_block(pool_mean, pool_cov, b, nb)
                owner[nb] = lin
                table[p, col] = nb
                b = nb
            s = q % block
            pool_mean[b, s, 0] = wm[p, j, 0]
            pool_mean[b, s, 1] = wm[p, j, 1]
            for a in range(2):
                for c in range(2):
                    pool_cov[b, s, a, c] = wc[p, j, a, c]


@_jit
def resample_rows(
    table: Int32Array, lineage: Int64Array, next_lineage: Int64Array, idx: IntArray,
    scratch: Int32Array, children: IntArray,
) -> None:
    """Particle ``p`` takes the map of particle ``idx[p]`` (``table (N, F/B)`` rows; rows
    with ``idx[p] == p`` are not copied) and the lineages follow (module docstring).
    ``scratch (N, F/B)`` and ``children (N,)`` are work buffers."""
    n = table.shape[0]
    cols = table.shape[1]
    children[:] = 0
    for p in range(n):
        children[idx[p]] += 1
    for p in range(n):
        s = idx[p]
        if s != p:
            for c in range(cols):
                scratch[p, c] = table[s, c]
    old = lineage.copy()
    for p in range(n):
        s = idx[p]
        if s != p:
            for c in range(cols):
                table[p, c] = scratch[p, c]
        if children[s] == 1:
            lineage[p] = old[s]
        else:
            lineage[p] = next_lineage[0]
            next_lineage[0] += 1


@_jit
def empty_maps(table: Int32Array, lineage: Int64Array, next_lineage: Int64Array) -> None:
    """Empty one filter's maps: every particle's block-table row ``-1`` (``table (N, F/B)``)
    and fresh lineages from ``next_lineage`` (so no particle owns any block of the pool)."""
    start = next_lineage[0]
    for p in range(table.shape[0]):
        table[p, :] = -1
        lineage[p] = start + p
    next_lineage[0] = start + table.shape[0]


@_jit
def copy_row(
    table: Int32Array, lineage: Int64Array, next_lineage: Int64Array, dst: int, src: int
) -> None:
    """Particle ``dst`` takes ``src``'s map (a diverged particle replaced by a healthy one);
    both get fresh lineages, so the blocks they now share are frozen."""
    for c in range(table.shape[1]):
        table[dst, c] = table[src, c]
    lineage[dst] = next_lineage[0]
    lineage[src] = next_lineage[0] + 1
    next_lineage[0] += 2


@_jit
def sweep(table: Int32Array, owner: Int64Array, free: Int32Array, n_free: Int64Array) -> int:
    """Mark every block a table ``(K, N, F/B)`` references and put every other block on the
    free list. Returns the number of live blocks."""
    n_blocks = owner.shape[0]
    marked = np.zeros(n_blocks, dtype=np.bool_)
    for k in range(table.shape[0]):
        for p in range(table.shape[1]):
            for c in range(table.shape[2]):
                b = table[k, p, c]
                if b >= 0:
                    marked[b] = True
    nf = 0
    live = 0
    for b in range(n_blocks - 1, -1, -1):
        if marked[b]:
            live += 1
        else:
            owner[b] = -1
            free[nf] = b
            nf += 1
    n_free[0] = nf
    return live


@_jit
def compact(
    table: Int32Array, owner: Int64Array, pool_mean: FloatArray, pool_cov: FloatArray,
    size: int,
) -> tuple[FloatArray, FloatArray, Int64Array, Int32Array, int]:
    """Move every referenced block to the front of a new pool of ``size`` blocks (>= the
    live count), renumbering the tables ``(K, N, F/B)`` in place. Returns ``(pool_mean,
    pool_cov, owner, free, n_free)`` of the new pool."""
    n_old = owner.shape[0]
    new_id = np.full(n_old, -1, dtype=np.int64)
    live = 0
    for k in range(table.shape[0]):
        for p in range(table.shape[1]):
            for c in range(table.shape[2]):
                b = table[k, p, c]
                if b >= 0:
                    if new_id[b] < 0:
                        new_id[b] = live
                        live += 1
                    table[k, p, c] = new_id[b]
    bs = pool_mean.shape[1]
    mean = np.zeros((size, bs, 2))
    cov = np.zeros((size, bs, 2, 2))
    own = np.full(size, -1, dtype=np.int64)
    for b in range(n_old):
        nb = new_id[b]
        if nb >= 0:
            mean[nb] = pool_mean[b]
            cov[nb] = pool_cov[b]
            own[nb] = owner[b]
    free = np.empty(size, dtype=np.int32)
    nf = 0
    for b in range(size - 1, live - 1, -1):
        free[nf] = b
        nf += 1
    return mean, cov, own, free, nf


@_jit
def materialise(
    table: Int32Array, pool_mean: FloatArray, pool_cov: FloatArray, block: int,
    out_mean: FloatArray, out_cov: FloatArray,
) -> None:
    """Dense ``out_mean (N, F, 2)``, ``out_cov (N, F, 2, 2)`` of one filter's maps."""
    f = out_mean.shape[1]
    for p in range(table.shape[0]):
        for q in range(f):
            b = table[p, q // block]
            if b < 0:
                out_mean[p, q] = 0.0
                out_cov[p, q] = 0.0
            else:
                s = q % block
                out_mean[p, q] = pool_mean[b, s]
                out_cov[p, q] = pool_cov[b, s]


@_jit
def landmark_moments(
    w: FloatArray, table: Int32Array, pool_mean: FloatArray, pool_cov: FloatArray,
    block: int, qs: IntArray, mu: FloatArray, cov: FloatArray,
) -> bool:
    """Belief moments of landmarks ``qs`` of one filter into ``mu (F, 2)``, ``cov (F, 2,
    2)``: :func:`filters.kernels.belief_moments`'s arithmetic (the weighted mean of the
    particles' means and the mixture covariance), read through ``table``. Returns whether all
    of them are finite."""
    n = table.shape[0]
    ok = True
    for j in range(qs.shape[0]):
        q = qs[j]
        col = q // block
        s = q % block
        m0 = 0.0
        m1 = 0.0
        for p in range(n):
            b = table[p, col]
            if b >= 0:
                m0 += w[p] * pool_mean[b, s, 0]
                m1 += w[p] * pool_mean[b, s, 1]
            else:
                m0 += w[p] * 0.0
                m1 += w[p] * 0.0
        c00 = 0.0
        c01 = 0.0
        c11 = 0.0
        for p in range(n):
            b = table[p, col]
            if b >= 0:
                x0 = pool_mean[b, s, 0]
                x1 = pool_mean[b, s, 1]
                a00 = pool_cov[b, s, 0, 0]
                a01 = pool_cov[b, s, 0, 1]
                a10 = pool_cov[b, s, 1, 0]
                a11 = pool_cov[b, s, 1, 1]
            else:
                x0 = x1 = a00 = a01 = a10 = a11 = 0.0
            e0 = x0 - m0
            e1 = x1 - m1
            c00 += w[p] * (a00 + e0 * e0)
            c01 += w[p] * (0.5 * (a01 + a10) + e0 * e1)
            c11 += w[p] * (a11 + e1 * e1)
        mu[q, 0] = m0
        mu[q, 1] = m1
        cov[q, 0, 0] = c00
        cov[q, 0, 1] = c01
        cov[q, 1, 0] = c01
        cov[q, 1, 1] = c11
        for v in (m0, m1, c00, c01, c11):
            ok = ok and np.isfinite(v)
    return ok


class LandmarkStore:
    """The maps of ``K`` filters × ``N`` particles × ``F`` landmarks in copy-on-write blocks
    (module docstring). The arrays are public for the compiled kernels; use the methods to
    reset, reserve, read and load maps.

    Args:
        n_envs: ``K`` filters (1 for a single filter).
        n_particles: ``N``.
        n_landmarks: ``F`` landmark slots per particle.
        block: ``B`` landmarks per block.
    """

    def __init__(
        self, n_envs: int, n_particles: int, n_landmarks: int, block: int = DEFAULT_BLOCK
    ) -> None:
        if block < 1:
            raise ValueError(f"block: expected an int >= 1, got {block!r}")
        self.n_envs = k = int(n_envs)
        self.n_particles = n = int(n_particles)
        self.n_landmarks = f = int(n_landmarks)
        self.block = b = int(block)
        self.n_cols = cols = -(-f // b)
        #: ``(K, N, F/B)`` block id of every particle's column (``-1``: never written, zeros)
        self.table = np.full((k, n, cols), -1, dtype=np.int32)
        #: ``(K, N)`` lineage of every particle (module docstring)
        self.lineage = np.arange(k * n, dtype=np.int64).reshape(k, n)
        self.next_lineage = np.array([k * n], dtype=np.int64)
        p0 = self._p_min = max(64, 4 * k * n)
        self.pool_mean = np.zeros((p0, b, 2))
        self.pool_cov = np.zeros((p0, b, 2, 2))
        self.owner = np.full(p0, -1, dtype=np.int64)
        self.free = np.arange(p0 - 1, -1, -1, dtype=np.int32)
        self.n_free = np.array([p0], dtype=np.int64)
        self._scratch = np.empty((n, cols), dtype=np.int32)
        self._children = np.empty(n, dtype=np.intp)
        #: mark-and-sweep passes and pool growths so far (diagnostics)
        self.sweeps = 0
        self.growths = 0
        self.compactions = 0
        #: the largest :meth:`memory_bytes` so far (the pool grows and compacts)
        self.peak_bytes = self.memory_bytes()

    @property
    def n_blocks(self) -> int:
        """Blocks in the pool ``P`` (live, frozen garbage and free)."""
        return int(self.owner.shape[0])

    def reset_env(self, k: int) -> None:
        """Empty env ``k``'s maps (every particle's row ``-1``, fresh lineages)."""
        empty_maps(self.table[k], self.lineage[k], self.next_lineage)

    def reserve(self, needed: int) -> None:
        """Make sure the free list holds ``needed`` blocks (the most a step may take:
        ``N`` × distinct observed blocks per env). When it does not: sweep the garbage;
        then, if less than half of the pool (or fewer than ``needed``) is free, grow it to
        twice the live blocks plus ``needed``, and if more than three quarters is garbage and
        that size is at most half the pool, compact it to that size (live blocks moved to the
        front, tables renumbered) — so the pool stays within a small factor of the live blocks
        and sweeps stay rare. (Compacting only when it at least halves the pool: a compaction
        moves every live block, and one that trims a few percent, as a pool whose live blocks
        drift down by a few percent invites at nearly every sweep, costs far more than it
        frees.)"""
        if self.n_free[0] >= needed:
            return
        live = int(sweep(self.table, self.owner, self.free, self.n_free))
        self.sweeps += 1
        p_old = self.n_blocks
        target = max(self._p_min, 2 * (live + needed))
        if 4 * live < p_old and 2 * target <= p_old:
            mean, cov, owner, free, nf = compact(
                self.table, self.owner, self.pool_mean, self.pool_cov, target
            )
            self.pool_mean, self.pool_cov, self.owner, self.free = mean, cov, owner, free
            self.n_free[0] = nf
            self.compactions += 1
            self.peak_bytes = max(self.peak_bytes, self.memory_bytes())
            return
        if self.n_free[0] >= max(needed, p_old // 2):
            return
        p_new = max(target, p_old + needed)
        b = self.block
        mean = np.zeros((p_new, b, 2))
        cov = np.zeros((p_new, b, 2, 2))
        mean[:p_old] = self.pool_mean
        cov[:p_old] = self.pool_cov
        owner = np.full(p_new, -1, dtype=np.int64)
        owner[:p_old] = self.owner
        free = np.empty(p_new, dtype=np.int32)
        nf = int(self.n_free[0])
        free[:nf] = self.free[:nf]
        free[nf : nf + p_new - p_old] = np.arange(p_new - 1, p_old - 1, -1, dtype=np.int32)
        self.n_free[0] = nf + p_new - p_old
        self.pool_mean, self.pool_cov, self.owner, self.free = mean, cov, owner, free
        self.growths += 1
        self.peak_bytes = max(self.peak_bytes, self.memory_bytes())

    def grow(self, n_landmarks: int) -> None:
        """Widen every map to ``n_landmarks`` slots (>= the current ``F``; for maps that grow,
        as with ML association): the tables gain ``-1`` columns (zeros), no block is touched.
        ``O(K N F/B)`` ints, so a caller doubling ``F`` pays amortised ``O(1)`` per slot."""
        f = int(n_landmarks)
        if f < self.n_landmarks:
            raise ValueError(
                f"n_landmarks: a store only grows, got {f} < {self.n_landmarks} slots"
            )
        cols = -(-f // self.block)
        if cols > self.n_cols:
            k, n = self.n_envs, self.n_particles
            table = np.full((k, n, cols), -1, dtype=np.int32)
            table[:, :, : self.n_cols] = self.table
            self.table = table
            self._scratch = np.empty((n, cols), dtype=np.int32)
            self.n_cols = cols
        self.n_landmarks = f
        self.peak_bytes = max(self.peak_bytes, self.memory_bytes())

    def copy_particle(self, k: int, dst: int, src: int) -> None:
        """Env ``k``'s particle ``dst`` takes particle ``src``'s map (:func:`copy_row`)."""
        copy_row(self.table[k], self.lineage[k], self.next_lineage, dst, src)

    def particle_map(self, k: int, p: int, m: int) -> tuple[FloatArray, FloatArray]:
        """``(means (m, 2), covs (m, 2, 2))``: landmarks ``0 .. m-1`` of env ``k``'s particle
        ``p`` (a new copy, ``O(m)``)."""
        if not 0 <= m <= self.n_landmarks:
            raise ValueError(f"m: expected 0 <= m <= {self.n_landmarks}, got {m}")
        mean = np.empty((1, m, 2))
        cov = np.empty((1, m, 2, 2))
        ids = np.arange(m, dtype=np.intp)
        gather(self.table[k, p : p + 1], self.pool_mean, self.pool_cov, ids, self.block, mean,
               cov)  # fmt: skip
        return mean[0], cov[0]

    def blocks_for(self, ids: IntArray) -> int:
        """At least the number of distinct blocks the landmark ``ids`` fall in (what one
        particle's write of them may take from the free list)."""
        m = ids.shape[0]
        if m <= 32:  # a bound is enough for a small scan (np.unique costs microseconds)
            return min(m, self.n_cols)
        return min(int(np.unique(ids // self.block).size), self.n_cols)

    def resample(self, k: int, idx: IntArray) -> None:
        """Env ``k``'s particle ``p`` takes the map of particle ``idx[p]`` (``(N,)``)."""
        resample_rows(
            self.table[k], self.lineage[k], self.next_lineage, idx, self._scratch,
            self._children,
        )

    def dense(self, k: int) -> tuple[FloatArray, FloatArray]:
        """``(means (N, F, 2), covs (N, F, 2, 2))`` of env ``k``: a new dense copy,
        ``O(N * F)`` (for inspection and tests; no step reads it)."""
        n, f = self.n_particles, self.n_landmarks
        mean = np.empty((n, f, 2))
        cov = np.empty((n, f, 2, 2))
        materialise(self.table[k], self.pool_mean, self.pool_cov, self.block, mean, cov)
        return mean, cov

    def load(self, k: int, mean: FloatArray, cov: FloatArray) -> None:
        """Replace env ``k``'s maps by dense ``mean (N, F, 2)`` and ``cov (N, F, 2, 2)``
        (every block written; for tests and state surgery, ``O(N * F)``)."""
        n, f = self.n_particles, self.n_landmarks
        mean = np.broadcast_to(np.asarray(mean, dtype=np.float64), (n, f, 2))
        cov = np.broadcast_to(np.asarray(cov, dtype=np.float64), (n, f, 2, 2))
        self.reset_env(k)
        self.reserve(n * self.n_cols)
        ids = np.arange(f, dtype=np.intp)
        scatter(
            self.table[k], self.lineage[k], self.owner, self.pool_mean, self.pool_cov,
            self.free, self.n_free, ids, self.block, np.ascontiguousarray(mean),
            np.ascontiguousarray(cov), np.zeros(n, dtype=np.bool_),
        )

    def memory_bytes(self) -> int:
        """Bytes held by the store's arrays (pool, tables, lineages, free list)."""
        return int(
            sum(
                a.nbytes
                for a in (
                    self.table, self.lineage, self.pool_mean, self.pool_cov, self.owner,
                    self.free, self._scratch, self._children,
                )
            )
        )

    def live_blocks(self) -> int:
        """Blocks some particle's table references (an ``O(K N F/B)`` count)."""
        return int(np.unique(self.table[self.table >= 0]).size)


__all__ = [
    "DEFAULT_BLOCK",
    "LandmarkStore",
    "batch_block",
    "compact",
    "copy_row",
    "gather",
    "landmark_moments",
    "materialise",
    "resample_rows",
    "scatter",
    "sweep",
]
