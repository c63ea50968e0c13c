"""Geometric relation resampling (GRR), section 3.2 of Kim, Kwak, Lee & Lee.

Idea: if a *group* of neighbouring particles all carry high and similar weights, the robot is
likely there, so those particles deserve credit beyond their weights. GRR is RSR with a
geometric bonus:

1. Group the particles by position with a KD tree over ``(x, y)`` (:mod:`filters.kdtree`:
   median splits, ``x`` at even depth, ``y`` at odd depth, ties by index).
2. The groups are the cells at depth ``d``: ``depth`` if given, else the depth whose cells hold
   about ``group_fraction`` of the particles (paper: 20 %, ``d = 2`` for 50 particles).
3. A group *qualifies* when it has at least ``min_group_size`` members, every member's weight
   exceeds ``weight_floor`` times the mean weight (``w > weight_floor / N``; paper: the mean),
   and its weights are even: ``(max - min) / max < evenness`` (paper: 30 %).
4. Every member of a qualifying group gets ``extra_copies`` reserved slots (the paper's
   "resampled additionally"); the remaining ``N - reserved`` slots are drawn by the *base*
   scheme over *all* particles' weights: RSR by default (the paper's;
   :func:`filters.resampling.rsr`, ``M = N - reserved``), or ``base`` = ``"residual"``,
   ``"systematic"``, ``"stratified"``, ``"multinomial"``
   (:data:`filters.resampling.SCHEME_COUNTS`). The particle count stays ``N``.
5. What was selected is reported as a :class:`filters.belief.GrrSelection`.

Choices the paper leaves open, made here:

* ``min_group_size = 2``: a single particle is not a group of "neighbouring particles"; cells
  smaller than this (possible at large depth) never qualify.
* The cap: since every selected particle has ``w > weight_floor / N``, fewer than
  ``N / weight_floor`` particles can be selected, so with the defaults ``reserved < N`` always.
  When ``extra_copies * n_selected`` would exceed ``N`` (``extra_copies >= 2`` or
  ``weight_floor < 1``), slots go to the selected particles in order of decreasing weight (ties
  by index), ``extra_copies`` each, until all ``N`` are reserved — the last may get fewer — and
  RSR draws none. ``GrrSelection.selected`` still marks every member of a qualifying group;
  ``GrrSelection.reserved`` is the number of slots actually reserved.
* Randomness: with the RSR base GRR draws exactly one uniform per resampling, like RSR; with
  any base, when no group qualifies its indices equal the base scheme's from the same
  generator state, bit for bit. The RSR base runs as one compiled pass (:func:`_grr_kernel`).
* GRR is deliberately *biased* (``E[copies]`` exceeds ``N w`` for selected particles); that is
  its point, not an accident.
"""

from __future__ import annotations

import functools
import math
import numbers
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from filters.belief import GrrSelection
from filters.kdtree import MAX_DEPTH, _leaf_level, depth_for_fraction
from filters.resampling import (
    CLASSIC_SCHEMES,
    SCHEME_COUNTS,
    ResampleResult,
    _counts_to_indices,
    _rsr_counts,
    check_poses,
    check_rng,
    check_weights,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]


_cached_depth = functools.lru_cache(maxsize=256)(depth_for_fraction)

#: "Exceeds the mean" means by more than a relative 1e-9: uniform weights computed in floating
#: point (``exp(-log N)``, ``1/N`` renormalised) can land an ulp above ``1/N``, and must not
#: make every particle "above the mean".
_ABOVE_MEAN = 1.0 + 1e-9


def _kernel_count(value: int, n: int) -> int:
    """``extra_copies`` / ``min_group_size`` as the compiled kernels take them for ``n``
    particles: values above ``n`` act as ``n + 1`` (a group never has more than ``n`` members,
    and ``extra_copies > n`` reserves every slot: the capped path), so the kernels' int64
    products (``extra_copies * selected``) cannot overflow."""
    return min(int(value), n + 1)


@numba.njit(cache=True, nogil=True, inline="always")
def _before(ka: float, a: int, kb: float, b: int) -> bool:
    """Particle ``a`` (key ``ka``) sorts before ``b`` (key ``kb``) by ``(key, particle
    index)``. Scalars, not the key array: an array argument costs two atomic reference-count
    operations per call, even inlined (``docs/vector_env.md``, round 16)."""
    return ka < kb or (ka == kb and a < b)


@numba.njit(cache=True, nogil=True)
def _select_left(order: NDArray[np.int64], s: int, m: int, left: int, key: FloatArray) -> None:
    """Rearrange ``order[s : s + m]`` in place so its first ``left`` entries are the ``left``
    smallest by ``(key, particle index)`` (Hoare's selection with a median-of-three pivot;
    every comparison is a strict total order, so the split is the one a full sort gives)."""
    lo = s
    hi = s + m - 1
    kth = s + left - 1
    while hi > lo:
        if hi - lo < 16:  # short range: insertion sort finishes it
            for i in range(lo + 1, hi + 1):
                cur = order[i]
                kc = key[cur]
                j = i - 1
                while j >= lo and _before(kc, cur, key[order[j]], order[j]):
                    order[j + 1] = order[j]
                    j -= 1
                order[j + 1] = cur
            return
        mid = (lo + hi) // 2
        a, b, c = order[lo], order[mid], order[hi]
        ka, kb, kc = key[a], key[b], key[c]
        if _before(ka, a, kb, b):
            if _before(kb, b, kc, c):
                piv = b
            elif _before(ka, a, kc, c):
                piv = c
            else:
                piv = a
        elif _before(ka, a, kc, c):
            piv = a
        elif _before(kb, b, kc, c):
            piv = c
        else:
            piv = b
        kp = key[piv]
        i = lo
        j = hi
        while i <= j:
            while _before(key[order[i]], order[i], kp, piv):
                i += 1
            while _before(kp, piv, key[order[j]], order[j]):
                j -= 1
            if i <= j:
                t = order[i]
                order[i] = order[j]
                order[j] = t
                i += 1
                j -= 1
        if kth <= j:
            hi = j
        elif kth >= i:
            lo = i
        else:
            return


#: Blocks of at most this many particles are split by :func:`_select_left_by_rank`.
_RANK_MAX = 64


@numba.njit(cache=True, nogil=True)
def _select_left_by_rank(
    order: NDArray[np.int64], s: int, m: int, left: int, key: FloatArray, scratch: FloatArray
) -> bool:
    """:func:`_select_left` for a small block (``m <= _RANK_MAX``), without branches that
    depend on the data: each member's rank by ``(key, particle index)`` is counted against
    every other member (``m^2`` comparisons in a loop that vectorises, against Hoare's
    mispredicted branches), then the ``left`` lowest ranks move to the front, each part in
    its old order. The same members as :func:`_select_left` on each side (the split of a
    strict total order is unique); the order within a side differs, which no caller reads.
    Returns False, leaving ``order`` as it was, for a NaN key (no total order: the caller
    falls back to :func:`_select_left`, whose split of NaN keys depends on the order it is
    given, which may differ from before round 19; the filters pass finite poses only);
    ``scratch (3, >= m)`` is a work buffer."""
    # rows of scratch: 0 the keys, 1 the particles, 2 the ranks (indexed directly: a row
    # view would cost atomic reference counts per call)
    for i in range(m):
        o = order[s + i]
        if math.isnan(key[o]):
            return False
        scratch[0, i] = key[o]
        scratch[1, i] = float(o)  # exact: particle indices are far below 2**53
    for i in range(m):
        ki = scratch[0, i]
        ii = scratch[1, i]
        c = 0  # an integer count: its sum vectorises (a float sum would not, unreordered)
        for j in range(m):
            c += 1 if (scratch[0, j] < ki) | ((scratch[0, j] == ki) & (scratch[1, j] < ii)) else 0
        scratch[2, i] = float(c)
    a = s
    b = s + left
    for i in range(m):
        if scratch[2, i] < left:
            order[a] = np.int64(scratch[1, i])
            a += 1
        else:
            order[b] = np.int64(scratch[1, i])
            b += 1
    return True


@numba.njit(cache=True, nogil=True)
def _kd_blocks(
    poses: FloatArray, levels: int
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """The KD split of :func:`filters.kdtree.kd_groups`, compiled: ``(order, starts, sizes)``.

    Splits at the median, ``x`` at even levels, ``y`` at odd, ties by particle index, left
    child ``ceil(n/2)``, for ``levels`` levels. Along ``order (N,)`` the ``2**levels`` cells
    are contiguous blocks ``order[starts[b] : starts[b] + sizes[b]]`` (some empty beyond the
    leaf level), in cell-id order; within a block the order is unspecified (each split is a
    selection of the ``ceil(m/2)`` smallest by ``(key, index)``, :func:`_select_left`, not a
    sort: the cells' members are what a sort would give).
    """
    n = poses.shape[0]
    x = poses[:, 0]
    y = poses[:, 1]
    order = np.arange(n)
    scratch = np.empty((3, min(n, _RANK_MAX)))
    n_cells = 1 << levels
    starts = np.zeros(n_cells, dtype=np.int64)
    sizes = np.zeros(n_cells, dtype=np.int64)
    sizes[0] = n
    nb = 1
    for level in range(levels):
        key = x if level % 2 == 0 else y
        # children of block b go to 2b, 2b + 1: walk backwards so no parent is overwritten
        for b in range(nb - 1, -1, -1):
            s = starts[b]
            m = sizes[b]
            left = (m + 1) // 2
            small = m <= _RANK_MAX
            if m > 1 and not (small and _select_left_by_rank(order, s, m, left, key, scratch)):
                _select_left(order, s, m, left, key)
            starts[2 * b] = s
            sizes[2 * b] = left
            starts[2 * b + 1] = s + left
            sizes[2 * b + 1] = m - left
        nb *= 2
    return order, starts, sizes


@numba.njit(cache=True, nogil=True, inline="always")
def _cell_tests(
    m: int, lo: float, hi: float, w_floor: float, evenness: float, min_size: int
) -> tuple[bool, bool, bool]:
    """GRR's three conditions on one non-empty cell of ``m`` members with weights in
    ``[lo, hi]``: ``(every weight > w_floor, hi - lo < evenness * hi, m >= min_size)``.
    The one definition of the conditions (the resampler and the diagnostics both use it)."""
    return lo > w_floor, hi - lo < evenness * hi, m >= min_size


@numba.njit(cache=True, nogil=True)
def _group_kernel(
    poses: FloatArray, w: FloatArray, levels: int, shift: int, w_floor: float,
    evenness: float, min_size: int,
) -> tuple[IntArray, NDArray[np.bool_], IntArray]:
    """KD grouping (:func:`_kd_blocks`) and the weight conditions in one compiled pass.

    Cell ids are the level-``levels`` blocks shifted left by ``shift`` (cells below the leaf
    level). Returns the cell of each particle ``(N,)``, the selected mask ``(N,)`` and the ids
    of the qualifying cells: size ``>= min_size``, every weight ``> w_floor``,
    ``max - min < evenness * max`` (:func:`_cell_tests`).
    """
    n = poses.shape[0]
    order, starts, sizes = _kd_blocks(poses, levels)
    nb = starts.shape[0]
    cells = np.empty(n, dtype=np.intp)
    selected = np.zeros(n, dtype=np.bool_)
    qual_ids = np.empty(nb, dtype=np.intp)
    n_qual = 0
    for b in range(nb):
        s = starts[b]
        m = sizes[b]
        lo = np.inf
        hi = -np.inf
        for i in range(s, s + m):
            p = order[i]
            cells[p] = b << shift
            lo = min(lo, w[p])
            hi = max(hi, w[p])
        if m == 0:
            continue
        above, even, large = _cell_tests(m, lo, hi, w_floor, evenness, min_size)
        if above and even and large:
            qual_ids[n_qual] = b << shift
            n_qual += 1
            for i in range(s, s + m):
                selected[order[i]] = True
    return cells, selected, qual_ids[:n_qual].copy()


@numba.njit(cache=True, nogil=True)
def _conditions_kernel(
    poses: FloatArray, w: FloatArray, levels: int, shift: int, w_floor: float,
    evenness: float, min_size: int,
) -> tuple[IntArray, IntArray, IntArray, NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_]]:
    """Per non-empty cell: ``(cell of each particle (N,), ids (G,), sizes (G,), above (G,),
    even (G,), large (G,))`` — the split of :func:`_kd_blocks`, the tests of
    :func:`_cell_tests`."""
    n = poses.shape[0]
    order, starts, sizes = _kd_blocks(poses, levels)
    nb = starts.shape[0]
    cells = np.empty(n, dtype=np.intp)
    ids = np.empty(nb, dtype=np.intp)
    g_size = np.empty(nb, dtype=np.intp)
    above = np.zeros(nb, dtype=np.bool_)
    even = np.zeros(nb, dtype=np.bool_)
    large = np.zeros(nb, dtype=np.bool_)
    g = 0
    for b in range(nb):
        s = starts[b]
        m = sizes[b]
        if m == 0:
            continue
        lo = np.inf
        hi = -np.inf
        for i in range(s, s + m):
            p = order[i]
            cells[p] = b << shift
            lo = min(lo, w[p])
            hi = max(hi, w[p])
        ids[g] = b << shift
        g_size[g] = m
        above[g], even[g], large[g] = _cell_tests(m, lo, hi, w_floor, evenness, min_size)
        g += 1
    return cells, ids[:g].copy(), g_size[:g].copy(), above[:g].copy(), even[:g].copy(), \
        large[:g].copy()


@numba.njit(cache=True, nogil=True)
def _grr_kernel(
    poses: FloatArray, w: FloatArray, levels: int, shift: int, w_floor: float,
    evenness: float, min_size: int, k_extra: int, v: float,
) -> tuple[IntArray, IntArray, NDArray[np.bool_], IntArray, int, bool]:
    """One compiled GRR resampling: grouping (:func:`_group_kernel`), ``k_extra`` reserved
    slots per selected particle and RSR (:func:`filters.resampling._rsr_counts`, offset ``v``)
    for the other ``N - reserved``. Returns ``(indices (N,), cells, selected, qualifying
    cells, reserved, capped)``; ``capped`` (``k_extra * selected > N``) leaves the indices
    empty for the caller's capped path."""
    n = w.shape[0]
    cells, selected, qualifying = _group_kernel(
        poses, w, levels, shift, w_floor, evenness, min_size
    )
    n_sel = 0
    for i in range(n):
        if selected[i]:
            n_sel += 1
    reserved = k_extra * n_sel
    if reserved > n:
        return np.empty(0, dtype=np.intp), cells, selected, qualifying, 0, True
    counts = _rsr_counts(w, n - reserved, v)
    idx = np.empty(n, dtype=np.intp)
    j = 0
    for i in range(n):
        c = counts[i] + (k_extra if selected[i] else 0)
        for _ in range(c):
            idx[j] = i
            j += 1
    return idx, cells, selected, qualifying, reserved, False


@dataclass(frozen=True)
class GroupConditions:
    """GRR's conditions, group by group, for one set of weights and poses.

    Attributes:
        cells: ``(N,)`` KD cell of each particle (as :attr:`GrrSelection.cells`).
        depth: the KD depth of the groups.
        ids: ``(G,)`` ids of the non-empty cells (the groups), ascending.
        sizes: ``(G,)`` members of each group.
        all_above_mean: ``(G,)`` every member's weight exceeds ``weight_floor`` x the mean.
        even: ``(G,)`` ``(max w - min w) / max w < evenness``.
        large_enough: ``(G,)`` at least ``min_group_size`` members.
    """

    cells: IntArray
    depth: int
    ids: IntArray
    sizes: IntArray
    all_above_mean: BoolArray
    even: BoolArray
    large_enough: BoolArray

    @property
    def qualifying(self) -> BoolArray:
        """``(G,)`` groups passing all three conditions (GRR selects their members)."""
        return np.asarray(self.all_above_mean & self.even & self.large_enough)

    @property
    def status(self) -> IntArray:
        """``(G,)`` the first condition each group fails, in :data:`GROUP_STATUS` order:
        0 too small, 1 a member not above the mean, 2 uneven, 3 qualifying."""
        out = np.full(self.ids.shape[0], 3, dtype=np.intp)
        out[~self.even] = 2
        out[~self.all_above_mean] = 1
        out[~self.large_enough] = 0
        return out


#: Names of :attr:`GroupConditions.status` codes 0..3.
GROUP_STATUS: tuple[str, ...] = ("too small", "member not above the mean", "uneven", "qualifying")


def _real_in(name: str, value: object, lo: float, hi: float, *, lo_open: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    v = float(value)
    ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi
    if not ok:
        interval = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
        raise ValueError(f"{name} must be in {interval}, got {value!r}")
    return v


def _int_at_least(name: str, value: object, lo: int, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__} {value!r}")
    v = int(value)
    if v < lo or (hi is not None and v > hi):
        rng_txt = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ValueError(f"{name} must be {rng_txt}, got {value!r}")
    return v


@dataclass(frozen=True)
class GrrResampler:
    """Geometric relation resampling (module docstring); the paper's values are the defaults.

    Args:
        group_fraction: share of the particles a group should hold, in ``(0, 1]`` (paper 0.2);
            sets the KD depth via :func:`filters.kdtree.depth_for_fraction`.
        depth: explicit KD depth in ``[0, 30]``, overriding ``group_fraction``.
        evenness: a group is even when ``(max w - min w) / max w < evenness``; in ``(0, 1]``
            (paper 0.3).
        weight_floor: every member needs ``w > weight_floor * mean(w) = weight_floor / N``;
            ``>= 0`` (paper 1.0, the mean weight).
        extra_copies: reserved slots per selected particle, ``>= 0`` (0 makes GRR equal RSR).
        min_group_size: fewest members a qualifying group has, ``>= 1`` (default 2).
        base: the scheme drawing the ``N - reserved`` other slots, one of
            :data:`filters.resampling.CLASSIC_SCHEMES` (default ``"rsr"``, the paper's).
    """

    group_fraction: float = 0.2
    depth: int | None = None
    evenness: float = 0.3
    weight_floor: float = 1.0
    extra_copies: int = 1
    min_group_size: int = 2
    base: str = "rsr"

    name = "grr"
    needs_poses = True

    def __post_init__(self) -> None:
        _real_in("group_fraction", self.group_fraction, 0.0, 1.0, lo_open=True)
        if self.depth is not None:
            _int_at_least("depth", self.depth, 0, MAX_DEPTH)
        _real_in("evenness", self.evenness, 0.0, 1.0, lo_open=True)
        _real_in("weight_floor", self.weight_floor, 0.0, math.inf, lo_open=False)
        _int_at_least("extra_copies", self.extra_copies, 0)
        _int_at_least("min_group_size", self.min_group_size, 1)
        if not isinstance(self.base, str):
            raise TypeError(f"base must be a scheme name (str), got {type(self.base).__name__}")
        if self.base not in CLASSIC_SCHEMES:
            raise ValueError(
                f"base: unknown scheme {self.base!r}; valid: {', '.join(CLASSIC_SCHEMES)}"
            )

    def depth_for(self, n_particles: int) -> int:
        """KD depth used for ``n_particles``: ``depth`` if set, else from ``group_fraction``."""
        if self.depth is not None:
            return int(self.depth)
        return _cached_depth(n_particles, float(self.group_fraction))

    def select(self, weights: FloatArray, poses: FloatArray) -> GrrSelection:
        """The groups GRR picks for ``weights (N,)`` and ``poses (N, 3)`` (no randomness)."""
        w = check_weights(weights)
        p = check_poses(poses, w.shape[0])
        return self._select(w, p)[0]

    def group_conditions(self, weights: FloatArray, poses: FloatArray) -> GroupConditions:
        """Which of GRR's conditions each KD group of ``weights (N,)``, ``poses (N, 3)`` passes
        (no randomness; the same grouping and tests as :meth:`select`)."""
        w = check_weights(weights)
        p = check_poses(poses, w.shape[0])
        return self.group_conditions_unchecked(w, p)

    def group_conditions_unchecked(self, w: FloatArray, poses: FloatArray) -> GroupConditions:
        """:meth:`group_conditions` for normalised float64 weights and finite poses."""
        n = w.shape[0]
        depth = self.depth_for(n)
        levels = _leaf_level(n, depth)
        cells, ids, sizes, above, even, large = _conditions_kernel(
            poses, w, levels, depth - levels, self.weight_floor / n * _ABOVE_MEAN,
            float(self.evenness), _kernel_count(self.min_group_size, n),
        )  # fmt: skip
        return GroupConditions(
            cells=cells, depth=depth, ids=ids, sizes=sizes, all_above_mean=above, even=even,
            large_enough=large,
        )  # fmt: skip

    def _select(self, w: FloatArray, poses: FloatArray) -> tuple[GrrSelection, IntArray | None]:
        """Selection and the reserved slots per particle ``(N,)`` (``None`` when none)."""
        n = w.shape[0]
        depth = self.depth_for(n)
        levels = _leaf_level(n, depth)
        cells, selected, qualifying = _group_kernel(
            poses, w, levels, depth - levels, self.weight_floor / n * _ABOVE_MEAN,
            float(self.evenness),
            _kernel_count(self.min_group_size, n),
        )
        extra: IntArray | None = None
        reserved = 0
        k = int(self.extra_copies)
        any_group = qualifying.shape[0] > 0
        if k and any_group:
            n_sel = int(np.count_nonzero(selected))
            if k * n_sel <= n:
                extra = selected * k
                reserved = k * n_sel
            else:  # cap: slots to the heaviest selected, extra_copies each, until N are used
                chosen = np.flatnonzero(selected)
                by_weight = chosen[np.lexsort((chosen, -w[chosen]))]
                extra = np.bincount(np.repeat(by_weight, min(k, n))[:n], minlength=n)
                reserved = n
        selection = GrrSelection(
            selected=selected,
            cells=cells,
            depth=depth,
            qualifying_cells=qualifying,
            reserved=reserved,
        )
        return selection, extra

    def resample(
        self, weights: FloatArray, rng: np.random.Generator, poses: FloatArray | None = None
    ) -> ResampleResult:
        """``(N,)`` ascending ancestor indices and the :class:`GrrSelection`; needs ``poses``."""
        w = check_weights(weights)
        check_rng(rng)
        return self.resample_unchecked(w, rng, check_poses(poses, w.shape[0]))

    def resample_unchecked(
        self, weights: FloatArray, rng: np.random.Generator, poses: FloatArray | None = None
    ) -> ResampleResult:
        """:meth:`resample` without input validation, for callers that guarantee normalised
        float64 weights ``(N,)`` and finite poses ``(N, 3)`` (the filters)."""
        assert poses is not None
        if self.base != "rsr":
            selection, extra = self._select(weights, poses)
            counts = SCHEME_COUNTS[self.base](weights, weights.shape[0] - selection.reserved, rng)
            if extra is not None:
                counts = counts + extra
            return ResampleResult(_counts_to_indices(counts), grr=selection)
        n = weights.shape[0]
        depth = self.depth_for(n)
        levels = _leaf_level(n, depth)
        v = 1.0 - rng.random()  # the one uniform RSR draws (same stream as ``rsr``)
        idx, cells, selected, qualifying, reserved, capped = _grr_kernel(
            poses, weights, levels, depth - levels, self.weight_floor / n * _ABOVE_MEAN,
            float(self.evenness), _kernel_count(self.min_group_size, n),
            _kernel_count(self.extra_copies, n), v,
        )
        if not capped:
            grr = GrrSelection(
                selected=selected, cells=cells, depth=depth, qualifying_cells=qualifying,
                reserved=reserved,
            )
            return ResampleResult(idx, grr=grr)
        selection, extra = self._select(weights, poses)
        counts = _rsr_counts(weights, n - selection.reserved, v)
        if extra is not None:
            counts += extra
        return ResampleResult(_counts_to_indices(counts), grr=selection)
