"""KD grouping of particles by position — the neighbourhoods of geometric relation resampling.

The paper's Table I (BUILDKDTREE) splits a point set at the median x-coordinate at even depth
and at the median y-coordinate at odd depth; the points on the line go to the left/lower
child. Here the tree is built level by level over all cells at once, never one node at a time:

* at depth ``l`` the key is ``x`` (``l`` even) or ``y`` (``l`` odd);
* within each cell, particles are ordered by ``(key, particle index)`` — one ``np.lexsort`` of
  ``(key, cell)`` for the whole level, lexsort being stable — and the first ``ceil(n/2)`` go to
  the left/lower child, the rest to the right/upper child. Ties in the key (including identical
  poses) are thus broken by index, and sibling cells differ in size by at most one;
* cell ``c`` at depth ``l`` has children ``2c`` (left/lower) and ``2c + 1`` (right/upper), so the
  ids at depth ``d`` are ``0 .. 2**d - 1`` in left-to-right tree order.

A cell with one point is a leaf (Table I, line 1): its point stays in the left descendant and
the right descendants are empty. The split line of a cell with ``n >= 2`` points lies at the
median of its keys (``np.median``: the middle key for odd ``n``, the mean of the two middle
keys for even ``n``), so the left child holds the points left of or on the line, as in the
paper.

Depth from a group fraction: a group at depth ``d`` holds about ``N / 2**d`` particles.
:func:`depth_for_fraction` picks ``d`` with ``N / 2**d`` closest to ``fraction * N`` in log
terms, i.e. ``d = round(log2(1 / fraction))`` (ties to the shallower depth), capped at
``floor(log2 N)`` so that no cell is empty. The paper's 20 % gives ``d = 2`` (groups of 12–13
of 50 particles).
"""

from __future__ import annotations

import functools
import math
import numbers
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

MAX_DEPTH = 30
"""Largest depth :func:`kd_cells` accepts (cell ids are ``< 2**depth``)."""

MAX_RENDER_DEPTH = 16
"""Largest depth :func:`kd_partition` accepts (it returns ``2**depth`` rectangles)."""


def _check_depth(depth: object, limit: int) -> int:
    if isinstance(depth, bool) or not isinstance(depth, numbers.Integral):
        raise TypeError(f"depth must be an integer, got {type(depth).__name__} {depth!r}")
    if not 0 <= int(depth) <= limit:
        raise ValueError(f"depth must be in [0, {limit}], got {depth}")
    return int(depth)


def _check_xy(points: ArrayLike) -> FloatArray:
    try:
        p = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"points must be a real numeric array: {exc}") from None
    if p.ndim != 2 or p.shape[0] == 0 or p.shape[1] not in (2, 3):
        raise ValueError(
            f"points must have shape (N, 2) positions or (N, 3) poses, N >= 1, got {p.shape}"
        )
    xy = p[:, :2]
    if not np.all(np.isfinite(xy)):
        row = int(np.flatnonzero(~np.all(np.isfinite(xy), axis=1))[0])
        raise ValueError(f"points must be finite; points[{row}] = {p[row].tolist()}")
    return xy


def depth_for_fraction(n_particles: int, group_fraction: float) -> int:
    """KD depth whose cells hold about ``group_fraction`` of ``n_particles`` (module docstring).

    ``d = round(log2(1 / group_fraction))``, ties to the shallower depth, capped at
    ``floor(log2 n_particles)``. ``group_fraction`` in ``(0, 1]``; ``n_particles >= 1``.
    """
    if isinstance(n_particles, bool) or not isinstance(n_particles, numbers.Integral):
        raise TypeError(f"n_particles must be an integer, got {type(n_particles).__name__}")
    if n_particles < 1:
        raise ValueError(f"n_particles must be >= 1, got {n_particles}")
    f = float(group_fraction)
    if not (math.isfinite(f) and 0.0 < f <= 1.0):
        raise ValueError(f"group_fraction must be in (0, 1], got {group_fraction!r}")
    d = math.ceil(-math.log2(f) - 0.5)
    return int(max(0, min(d, int(n_particles).bit_length() - 1)))


def _split_level(
    key: FloatArray, cell: IntArray
) -> tuple[IntArray, IntArray, IntArray, IntArray, FloatArray]:
    """One level: children of every cell. Returns ``(new_cell, order, sizes, starts, sorted_key)``.

    ``order`` sorts particles by ``(cell, key, index)``; ``sizes``/``starts`` are per cell id.
    """
    n = key.shape[0]
    order = np.lexsort((key, cell))
    sorted_cell = cell[order]
    sizes = np.bincount(sorted_cell)
    starts = np.cumsum(sizes) - sizes
    rank = np.arange(n) - starts[sorted_cell]
    right = rank >= ((sizes + 1) // 2)[sorted_cell]
    new_cell = np.empty(n, dtype=np.intp)
    new_cell[order] = 2 * sorted_cell + right
    return new_cell, order, sizes, starts, key[order]


def kd_cells(points: ArrayLike, depth: int) -> IntArray:
    """``(N,)`` id of the depth-``depth`` KD cell of each particle, in ``[0, 2**depth)``.

    ``points``: ``(N, 2)`` positions or ``(N, 3)`` poses (only ``x, y`` [m] are used). Splits
    at the median, ``x`` at even depth and ``y`` at odd depth, ties by particle index, the left
    child of an ``n``-point cell holding ``ceil(n/2)`` (module docstring).
    """
    xy = _check_xy(points)
    d = _check_depth(depth, MAX_DEPTH)
    return _kd_cells(xy, d)


def _kd_cells(xy: FloatArray, depth: int) -> IntArray:
    return _kd_groups(xy, depth)[0]


@functools.lru_cache(maxsize=1024)
def _sizes(n: int, level: int) -> IntArray:
    """``(2**level,)`` cell sizes after ``level`` splits of ``n`` points (data independent)."""
    if level == 0:
        out = np.array([n], dtype=np.intp)
    else:
        parent = _sizes(n, level - 1)
        out = np.empty(2 * parent.shape[0], dtype=np.intp)
        out[0::2] = (parent + 1) // 2
        out[1::2] = parent // 2
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=1024)
def _sorted_cells(n: int, level: int) -> IntArray:
    """Cell ids at ``level`` along the order that sorts particles by cell (data independent)."""
    sizes = _sizes(n, level)
    out = np.repeat(np.arange(sizes.shape[0], dtype=np.intp), sizes)
    out.setflags(write=False)
    return out


def _leaf_level(n: int, depth: int) -> int:
    """Levels actually split: beyond ``2**level >= n`` every cell holds at most one point."""
    return min(depth, max(0, (n - 1).bit_length()))


@functools.lru_cache(maxsize=256)
def group_layout(n: int, depth: int) -> tuple[IntArray, IntArray, IntArray]:
    """``(ids, starts, sizes)`` of the non-empty depth-``depth`` cells of ``n`` particles.

    The sizes depend only on ``n`` and ``depth`` (median splits, left child ``ceil(n/2)``);
    ``starts`` index the cell blocks along the order :func:`kd_groups` returns. Read-only.
    """
    level = _leaf_level(n, depth)
    sizes = _sizes(n, level)
    ids = np.flatnonzero(sizes > 0).astype(np.intp) << (depth - level)
    nonempty = sizes[sizes > 0]
    starts = (np.cumsum(nonempty) - nonempty).astype(np.intp)
    for arr in (ids, starts, nonempty):
        arr.setflags(write=False)
    return ids, starts, nonempty


def kd_groups(points: ArrayLike, depth: int) -> tuple[IntArray, IntArray]:
    """``(cells, order)``: :func:`kd_cells` and an ``(N,)`` permutation sorting them by cell.

    Within a cell ``order`` follows the last split's key, then particle index; the cell blocks
    along ``order`` are given by :func:`group_layout`.
    """
    return _kd_groups(_check_xy(points), _check_depth(depth, MAX_DEPTH))


def _kd_groups(xy: FloatArray, depth: int) -> tuple[IntArray, IntArray]:
    n = xy.shape[0]
    cell = np.zeros(n, dtype=np.intp)
    order = np.arange(n, dtype=np.intp)
    levels = _leaf_level(n, depth)
    for level in range(levels):
        key = xy[:, level % 2]
        # sort by (cell, key, index): lexsort and the stable argsort keep index order on ties
        order = np.lexsort((key, cell)) if level else np.argsort(key, kind="stable")
        # along that order the cell blocks are contiguous with known sizes, so the first
        # ceil(n_c / 2) of each block go left: the new ids along `order` are data independent
        cell = np.empty(n, dtype=np.intp)
        cell[order] = _sorted_cells(n, level + 1)
    if levels < depth:
        cell <<= depth - levels  # leaves: each point stays in its left-most descendant
    return cell, order


@dataclass(frozen=True)
class KdPartition:
    """The KD cells at one depth with their geometry, for grouping and for drawing (Fig. 2).

    Attributes:
        cells: ``(N,)`` cell id of each particle (as :func:`kd_cells`).
        depth: the depth ``d``.
        sizes: ``(2**d,)`` particles per cell.
        rects: ``(2**d, 4)`` cell rectangles ``(xmin, xmax, ymin, ymax)`` [m] within the bounds;
            NaN rows for empty cells.
        segments: ``(S, 2, 2)`` split lines ``((x0, y0), (x1, y1))`` [m], parents before children
            (level by level, cells in id order within a level).
        segment_depth: ``(S,)`` depth of the node each segment splits (``0`` = root, an ``x``
            split; odd depths split ``y``).
        bounds: ``(xmin, xmax, ymin, ymax)`` [m] of the root cell.
    """

    cells: IntArray
    depth: int
    sizes: IntArray
    rects: FloatArray
    segments: FloatArray
    segment_depth: IntArray
    bounds: tuple[float, float, float, float]


def _default_bounds(xy: FloatArray) -> tuple[float, float, float, float]:
    lo = xy.min(axis=0)
    hi = xy.max(axis=0)
    pad = np.maximum(0.05 * (hi - lo), 0.5)
    return (
        float(lo[0] - pad[0]),
        float(hi[0] + pad[0]),
        float(lo[1] - pad[1]),
        float(hi[1] + pad[1]),
    )


def kd_partition(
    points: ArrayLike,
    depth: int,
    bounds: tuple[float, float, float, float] | None = None,
) -> KdPartition:
    """Cells, rectangles and split segments of the KD tree to ``depth`` (drawing, Fig. 2/5).

    ``points``: ``(N, 2)`` or ``(N, 3)``; ``bounds``: ``(xmin, xmax, ymin, ymax)`` [m] of the
    root cell, containing every point (default: the points' bounding box padded by 5 % of its
    span, at least 0.5 m). ``depth <= MAX_RENDER_DEPTH``.
    """
    xy = _check_xy(points)
    d = _check_depth(depth, MAX_RENDER_DEPTH)
    if bounds is None:
        b = _default_bounds(xy)
    else:
        try:
            bx = tuple(float(v) for v in bounds)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"bounds must be (xmin, xmax, ymin, ymax): {exc}") from None
        if len(bx) != 4 or not all(math.isfinite(v) for v in bx):
            raise ValueError(
                f"bounds must be 4 finite numbers (xmin, xmax, ymin, ymax), got {bounds}"
            )
        b = (bx[0], bx[1], bx[2], bx[3])
        if not (b[0] < b[1] and b[2] < b[3]):
            raise ValueError(f"bounds must have xmin < xmax and ymin < ymax, got {b}")
        inside = (xy[:, 0] >= b[0]) & (xy[:, 0] <= b[1]) & (xy[:, 1] >= b[2]) & (xy[:, 1] <= b[3])
        if not np.all(inside):
            row = int(np.flatnonzero(~inside)[0])
            raise ValueError(f"bounds {b} do not contain point {row} {xy[row].tolist()}")

    n = xy.shape[0]
    cell = np.zeros(n, dtype=np.intp)
    rects = np.array([b], dtype=np.float64)  # (1, 4) at depth 0
    segments: list[FloatArray] = []
    seg_depth: list[IntArray] = []
    for level in range(d):
        axis = level % 2
        n_cells = 2**level
        new_cell, _, sizes, starts, skey = _split_level(xy[:, axis], cell)
        sizes = np.pad(sizes, (0, n_cells - sizes.shape[0]))
        starts = np.pad(starts, (0, n_cells - starts.shape[0]))
        split = sizes >= 2
        ids = np.flatnonzero(split)
        lo = skey[starts[ids] + (sizes[ids] - 1) // 2]
        hi = skey[starts[ids] + sizes[ids] // 2]
        value = 0.5 * (lo + hi)
        children = np.full((2 * n_cells, 4), np.nan)
        # a leaf (one point) keeps its rectangle in the left child; an empty cell stays NaN
        leaf = sizes == 1
        children[2 * np.flatnonzero(leaf)] = rects[leaf]
        left = rects[ids].copy()
        right = rects[ids].copy()
        left[:, 2 * axis + 1] = value  # xmax (axis 0) or ymax (axis 1)
        right[:, 2 * axis] = value  # xmin or ymin
        children[2 * ids] = left
        children[2 * ids + 1] = right
        seg = np.empty((ids.shape[0], 2, 2))
        if axis == 0:  # vertical line x = value from ymin to ymax
            seg[:, 0, 0] = seg[:, 1, 0] = value
            seg[:, 0, 1] = rects[ids, 2]
            seg[:, 1, 1] = rects[ids, 3]
        else:  # horizontal line y = value from xmin to xmax
            seg[:, 0, 1] = seg[:, 1, 1] = value
            seg[:, 0, 0] = rects[ids, 0]
            seg[:, 1, 0] = rects[ids, 1]
        segments.append(seg)
        seg_depth.append(np.full(ids.shape[0], level, dtype=np.intp))
        rects = children
        cell = new_cell
    sizes_d = np.bincount(cell, minlength=2**d).astype(np.intp)
    return KdPartition(
        cells=cell,
        depth=d,
        sizes=sizes_d,
        rects=rects,
        segments=np.concatenate(segments) if segments else np.zeros((0, 2, 2)),
        segment_depth=np.concatenate(seg_depth) if seg_depth else np.zeros(0, dtype=np.intp),
        bounds=b,
    )
