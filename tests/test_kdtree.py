"""KD grouping: median splits alternating x/y (paper Table I), balanced siblings, ties, geometry."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from filters.kdtree import (
    depth_for_fraction,
    group_layout,
    kd_cells,
    kd_groups,
    kd_partition,
)


def _reference_cells(xy: np.ndarray, depth: int) -> np.ndarray:
    """Table I, recursively, one node at a time: sort the node's points by (key, index), the
    first ceil(n/2) (left of or on the median line) go to the left child."""
    cells = np.zeros(xy.shape[0], dtype=int)

    def build(members: list[int], level: int, cell: int) -> None:
        if level == depth:
            cells[members] = cell
            return
        key = level % 2
        ordered = sorted(members, key=lambda i: (xy[i, key], i))
        half = (len(ordered) + 1) // 2
        build(ordered[:half], level + 1, 2 * cell)
        build(ordered[half:], level + 1, 2 * cell + 1)

    build(list(range(xy.shape[0])), 0, 0)
    return cells


@st.composite
def clouds(draw: st.DrawFn) -> np.ndarray:
    """(N, 2) points: continuous, on a coarse grid (many ties), or with identical poses."""
    n = draw(st.integers(1, 70))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    kind = draw(st.sampled_from(["normal", "grid", "identical", "line"]))
    if kind == "normal":
        return rng.normal(0.0, 3.0, (n, 2))
    if kind == "grid":
        return rng.integers(0, 3, (n, 2)).astype(float)
    if kind == "identical":
        return np.tile(rng.normal(size=2), (n, 1))
    return np.column_stack([np.full(n, 1.5), rng.normal(size=n)])


@settings(max_examples=300, deadline=None)
@given(clouds(), st.integers(0, 8))
def test_cells_equal_the_recursive_table_i_reference(xy: np.ndarray, depth: int) -> None:
    np.testing.assert_array_equal(kd_cells(xy, depth), _reference_cells(xy, depth))


@settings(max_examples=200, deadline=None)
@given(clouds(), st.integers(1, 7))
def test_siblings_differ_by_at_most_one_left_first(xy: np.ndarray, depth: int) -> None:
    sizes = np.bincount(kd_cells(xy, depth), minlength=2**depth)
    left, right = sizes[0::2], sizes[1::2]
    assert np.all((left - right >= 0) & (left - right <= 1))
    assert sizes.sum() == xy.shape[0]
    ids, _, group_sizes = group_layout(xy.shape[0], depth)
    np.testing.assert_array_equal(group_sizes, sizes[ids])
    assert np.all(sizes[np.setdiff1d(np.arange(2**depth), ids)] == 0)


@settings(max_examples=200, deadline=None)
@given(clouds())
def test_median_split_x_then_y(xy: np.ndarray) -> None:
    """Depth 1 splits x at the median; depth 2 splits each half in y at its median."""
    c1 = kd_cells(xy, 1)
    if np.any(c1 == 1):
        assert xy[c1 == 0, 0].max() <= xy[c1 == 1, 0].min()
        assert xy[c1 == 0, 0].max() <= np.median(xy[:, 0]) <= xy[c1 == 1, 0].min()
    c2 = kd_cells(xy, 2)
    np.testing.assert_array_equal(c2 // 2, c1)
    for parent in (0, 1):
        lower, upper = c2 == 2 * parent, c2 == 2 * parent + 1
        if np.any(upper):
            assert xy[lower, 1].max() <= xy[upper, 1].min()


def test_paper_example_fifty_particles_depth_two() -> None:
    rng = np.random.default_rng(0)
    xy = rng.normal(size=(50, 2))
    cells = kd_cells(xy, 2)
    assert sorted(np.bincount(cells).tolist()) == [12, 12, 13, 13]
    assert np.bincount(cells).tolist() == [13, 12, 13, 12]  # left/lower child gets ceil(n/2)


def test_identical_poses_split_by_index() -> None:
    xy = np.ones((7, 2))
    np.testing.assert_array_equal(kd_cells(xy, 1), [0, 0, 0, 0, 1, 1, 1])
    np.testing.assert_array_equal(kd_cells(xy, 2), [0, 0, 1, 1, 2, 2, 3])


def test_ties_on_the_median_go_by_index() -> None:
    # x: three points on the median line x = 1; the lower indices go left
    xy = np.array([[1.0, 0.0], [0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
    np.testing.assert_array_equal(kd_cells(xy, 1), [0, 0, 0, 1, 1, 1])


def test_deep_trees_give_singletons_and_stay_in_range() -> None:
    xy = np.random.default_rng(3).normal(size=(13, 2))
    for depth in (4, 5, 12, 30):
        cells = kd_cells(xy, depth)
        assert np.unique(cells).shape == (13,)
        assert cells.max() < 2**depth and cells.min() >= 0
        np.testing.assert_array_equal(cells >> (depth - 4), kd_cells(xy, 4))


def test_poses_and_positions_give_the_same_cells() -> None:
    poses = np.random.default_rng(4).normal(size=(20, 3))
    np.testing.assert_array_equal(kd_cells(poses, 3), kd_cells(poses[:, :2], 3))


@settings(max_examples=100, deadline=None)
@given(clouds(), st.integers(0, 6))
def test_groups_order_sorts_by_cell(xy: np.ndarray, depth: int) -> None:
    cells, order = kd_groups(xy, depth)
    assert np.all(np.diff(cells[order]) >= 0)
    np.testing.assert_array_equal(np.sort(order), np.arange(xy.shape[0]))


@pytest.mark.parametrize(
    ("n", "fraction", "depth"),
    [
        (50, 0.2, 2),
        (50, 1.0, 0),
        (50, 0.5, 1),
        (50, 0.25, 2),
        (50, 0.1, 3),
        (100, 0.2, 2),
        (50, 2**-1.5, 1),
        (3, 0.01, 1),
        (1, 0.2, 0),
        (1000, 0.01, 7),
    ],
)
def test_depth_for_fraction(n: int, fraction: float, depth: int) -> None:
    """d = round(log2(1 / fraction)), ties to the shallower depth, at most floor(log2 N)."""
    assert depth_for_fraction(n, fraction) == depth


@pytest.mark.parametrize("fraction", [0.0, -0.1, 1.5, float("nan"), float("inf")])
def test_depth_for_fraction_rejects_bad_fractions(fraction: float) -> None:
    with pytest.raises(ValueError, match="group_fraction"):
        depth_for_fraction(50, fraction)


def test_depth_for_fraction_rejects_bad_counts() -> None:
    with pytest.raises(ValueError, match="n_particles"):
        depth_for_fraction(0, 0.2)
    with pytest.raises(TypeError, match="n_particles"):
        depth_for_fraction(2.5, 0.2)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# geometry for drawing


@settings(max_examples=100, deadline=None)
@given(clouds(), st.integers(0, 5))
def test_partition_rectangles_hold_their_points_and_tile_the_bounds(
    xy: np.ndarray, depth: int
) -> None:
    part = kd_partition(xy, depth)
    np.testing.assert_array_equal(part.cells, kd_cells(xy, depth))
    np.testing.assert_array_equal(part.sizes, np.bincount(part.cells, minlength=2**depth))
    rect = part.rects[part.cells]
    assert np.all((rect[:, 0] <= xy[:, 0]) & (xy[:, 0] <= rect[:, 1]))
    assert np.all((rect[:, 2] <= xy[:, 1]) & (xy[:, 1] <= rect[:, 3]))
    nonempty = part.sizes > 0
    assert np.all(np.isnan(part.rects[~nonempty]))
    area = (part.rects[:, 1] - part.rects[:, 0]) * (part.rects[:, 3] - part.rects[:, 2])
    b = part.bounds
    assert np.sum(area[nonempty]) == pytest.approx((b[1] - b[0]) * (b[3] - b[2]))


def test_partition_segments_follow_the_medians() -> None:
    xy = np.array([[0.0, 0.0], [1.0, 3.0], [2.0, 1.0], [3.0, 2.0]])
    part = kd_partition(xy, 2, bounds=(-1.0, 4.0, -1.0, 4.0))
    np.testing.assert_array_equal(part.segment_depth, [0, 1, 1])
    # root: vertical line at median x = 1.5 across the bounds
    np.testing.assert_allclose(part.segments[0], [[1.5, -1.0], [1.5, 4.0]])
    # left half {(0,0), (1,3)}: y median 1.5 from x=-1 to 1.5; right {(2,1), (3,2)}: y = 1.5
    np.testing.assert_allclose(part.segments[1], [[-1.0, 1.5], [1.5, 1.5]])
    np.testing.assert_allclose(part.segments[2], [[1.5, 1.5], [4.0, 1.5]])
    np.testing.assert_allclose(part.rects[0], [-1.0, 1.5, -1.0, 1.5])
    np.testing.assert_allclose(part.rects[3], [1.5, 4.0, 1.5, 4.0])


def test_partition_of_an_odd_cell_puts_the_line_through_the_median_point() -> None:
    xy = np.array([[0.0, 0.0], [5.0, 0.0], [1.0, 0.0]])
    part = kd_partition(xy, 1)
    assert part.segments[0, 0, 0] == 1.0  # median x: the middle point, on the line, goes left
    np.testing.assert_array_equal(part.cells, [0, 1, 0])


def test_partition_errors() -> None:
    xy = np.zeros((4, 2))
    with pytest.raises(ValueError, match="do not contain"):
        kd_partition(np.array([[5.0, 5.0]]), 1, bounds=(0.0, 1.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="xmin < xmax"):
        kd_partition(xy, 1, bounds=(1.0, 0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="depth"):
        kd_partition(xy, 17)


@pytest.mark.parametrize(
    ("points", "depth", "exc", "match"),
    [
        (np.zeros((4, 4)), 1, ValueError, r"\(N, 2\)"),
        (np.zeros((0, 2)), 1, ValueError, r"N >= 1"),
        (np.array([[0.0, np.nan]]), 1, ValueError, "finite"),
        (np.zeros((4, 2)), -1, ValueError, "depth"),
        (np.zeros((4, 2)), 31, ValueError, "depth"),
        (np.zeros((4, 2)), 1.5, TypeError, "depth"),
        (np.zeros((4, 2)), True, TypeError, "depth"),
    ],
)
def test_bad_input(points: np.ndarray, depth: object, exc: type[Exception], match: str) -> None:
    with pytest.raises(exc, match=match):
        kd_cells(points, depth)  # type: ignore[arg-type]
