"""Geometric relation resampling: group selection per the paper's conditions, slot accounting."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import filters.resampling as rs
from filters.belief import GrrSelection
from filters.grr import GrrResampler
from filters.kdtree import kd_cells
from filters.registry import get_resampler, resample
from filters.resampling import copy_counts

N = 50
# cluster sizes matching the KD cells of 50 particles at depth 2: cells 0..3 hold 13, 12, 13, 12
# (lower-left, upper-left, lower-right, upper-right: x is split first, then y)
_CENTRES = np.array([[-10.0, -10.0], [-10.0, 10.0], [10.0, -10.0], [10.0, 10.0]])
_SIZES = (13, 12, 13, 12)


def _four_clusters(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``(N, 3)`` poses in four tight clusters and the cluster label of each particle."""
    rng = np.random.default_rng(seed)
    label = np.repeat(np.arange(4), _SIZES)
    perm = rng.permutation(N)  # particle order must not matter
    label = label[perm]
    xy = _CENTRES[label] + rng.normal(0.0, 0.5, (N, 2))
    poses = np.column_stack([xy, rng.uniform(-np.pi, np.pi, N)])
    return poses, label


def _normalise(raw: np.ndarray) -> np.ndarray:
    return raw / raw.sum()


def _reference_selection(
    w: np.ndarray,
    poses: np.ndarray,
    depth: int,
    evenness: float = 0.3,
    weight_floor: float = 1.0,
    min_group_size: int = 2,
) -> np.ndarray:
    """The paper's conditions, one group at a time: every member above weight_floor x the mean
    weight, (max - min) / max < evenness, at least min_group_size members."""
    cells = kd_cells(poses, depth)
    selected = np.zeros(w.shape[0], dtype=bool)
    mean = w.mean()
    for c in np.unique(cells):
        members = cells == c
        g = w[members]
        if (
            g.size >= min_group_size
            and np.all(g > weight_floor * mean)
            and (g.max() - g.min()) / g.max() < evenness
        ):
            selected[members] = True
    return selected


def test_clusters_are_the_depth_two_cells() -> None:
    poses, label = _four_clusters()
    np.testing.assert_array_equal(kd_cells(poses, 2), label)


def test_selects_exactly_the_high_even_group() -> None:
    poses, label = _four_clusters()
    rng = np.random.default_rng(1)
    raw = np.where(label == 0, rng.uniform(1.8, 2.0, N), rng.uniform(0.5, 1.0, N))
    w = _normalise(raw)
    sel = GrrResampler().select(w, poses)
    np.testing.assert_array_equal(sel.selected, label == 0)
    np.testing.assert_array_equal(sel.qualifying_cells, [0])
    assert sel.depth == 2 and sel.reserved == 13 and sel.n_selected == 13
    np.testing.assert_array_equal(sel.cells, label)


def test_two_groups_can_qualify() -> None:
    poses, label = _four_clusters()
    rng = np.random.default_rng(2)
    high = (label == 1) | (label == 2)
    w = _normalise(np.where(high, rng.uniform(1.8, 2.0, N), rng.uniform(0.2, 0.4, N)))
    sel = GrrResampler().select(w, poses)
    np.testing.assert_array_equal(sel.qualifying_cells, [1, 2])
    np.testing.assert_array_equal(sel.selected, high)


def test_no_group_with_a_below_mean_member() -> None:
    """Group 0 is even ((max-min)/max = 0.25 < 0.3) but one member is below the mean weight;
    group 3 (high, even) shows the selection works elsewhere in the same cloud."""
    poses, label = _four_clusters()
    raw = np.where(label == 0, 1.6, 1.0)
    raw[label == 3] = 1.5
    low_member = np.flatnonzero(label == 0)[4]
    raw[low_member] = 1.2
    w = _normalise(raw)
    g = w[label == 0]
    assert (g.max() - g.min()) / g.max() == pytest.approx(0.25)
    assert w[low_member] < 1.0 / N < np.delete(g, 4).min()
    sel = GrrResampler().select(w, poses)
    assert sel.qualifying_cells.tolist() == [3]
    np.testing.assert_array_equal(sel.selected, label == 3)
    raw[low_member] = 1.5  # now above the mean, still even: group 0 qualifies too
    assert GrrResampler().select(_normalise(raw), poses).qualifying_cells.tolist() == [0, 3]


@pytest.mark.parametrize(
    ("spread", "qualifies"), [(0.25, True), (0.29, True), (0.31, False), (0.35, False)]
)
def test_evenness_condition(spread: float, qualifies: bool) -> None:
    """Group 0 well above the mean with (max - min) / max = spread; evenness 0.3."""
    poses, label = _four_clusters()
    raw = np.full(N, 0.5)
    members = np.flatnonzero(label == 0)
    raw[members] = np.linspace(3.0 * (1 - spread), 3.0, members.size)
    w = _normalise(raw)
    assert np.all(w[members] > 1.0 / N)
    sel = GrrResampler().select(w, poses)
    assert sel.selected[members].all() == qualifies
    assert sel.selected.sum() == (13 if qualifies else 0)
    # a looser evenness admits it
    assert GrrResampler(evenness=0.4).select(w, poses).selected[members].all()


def test_uniform_weights_select_nothing_and_equal_rsr() -> None:
    """No particle exceeds the mean of uniform weights, so GRR is RSR bit for bit."""
    poses, _ = _four_clusters()
    w = np.full(N, 1.0 / N)
    res = GrrResampler().resample(w, np.random.default_rng(9), poses)
    assert res.grr is not None and res.grr.n_selected == 0 and res.grr.reserved == 0
    np.testing.assert_array_equal(res.indices, rs.rsr(w, np.random.default_rng(9)))


def test_weight_floor_parameter() -> None:
    poses, label = _four_clusters()
    raw = np.where(label == 0, 1.5, 1.0)
    w = _normalise(raw)  # group 0 at 1.5 / 1.13 = 1.33 x the mean
    assert GrrResampler().select(w, poses).selected[label == 0].all()
    assert not GrrResampler(weight_floor=1.5).select(w, poses).selected.any()


@st.composite
def clustered_problems(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    """Random cloud of a few clusters; per-cluster weight level and relative spread vary so that
    some groups pass and some fail each condition."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = draw(st.integers(2, 120))
    k = draw(st.integers(1, 6))
    centres = rng.uniform(-20, 20, (k, 2))
    label = rng.integers(0, k, n)
    xy = centres[label] + rng.normal(0.0, rng.uniform(0.1, 5.0), (n, 2))
    level = rng.uniform(0.2, 3.0, k)[label]
    spread = rng.uniform(0.0, 0.6, k)[label]
    raw = level * (1.0 - spread * rng.random(n))
    poses = np.column_stack([xy, rng.uniform(-np.pi, np.pi, n)])
    return _normalise(raw), poses


@settings(max_examples=250, deadline=None)
@given(
    clustered_problems(),
    st.sampled_from([None, 0, 1, 2, 3, 5]),
    st.sampled_from([0.1, 0.3, 0.6]),
    st.sampled_from([0.0, 1.0, 1.3]),
    st.integers(1, 4),
)
def test_selection_equals_the_papers_conditions(
    problem: tuple[np.ndarray, np.ndarray],
    depth: int | None,
    evenness: float,
    weight_floor: float,
    min_group_size: int,
) -> None:
    w, poses = problem
    grr = GrrResampler(
        depth=depth, evenness=evenness, weight_floor=weight_floor, min_group_size=min_group_size
    )
    d = grr.depth_for(w.shape[0])
    sel = grr.select(w, poses)
    expected = _reference_selection(w, poses, d, evenness, weight_floor, min_group_size)
    np.testing.assert_array_equal(sel.selected, expected)
    np.testing.assert_array_equal(sel.qualifying_cells, np.unique(sel.cells[expected]))


@settings(max_examples=250, deadline=None)
@given(clustered_problems(), st.integers(0, 3), st.integers(0, 2**32 - 1))
def test_keeps_n_and_adds_the_reserved_copies_to_rsr(
    problem: tuple[np.ndarray, np.ndarray], extra: int, seed: int
) -> None:
    """N stays N; counts = extra_copies per selected particle + RSR with M = N - reserved."""
    w, poses = problem
    n = w.shape[0]
    grr = GrrResampler(extra_copies=extra)
    res = grr.resample(w, np.random.default_rng(seed), poses)
    assert res.indices.shape == (n,) and res.indices.dtype == np.intp
    assert np.all((res.indices >= 0) & (res.indices < n)) and np.all(np.diff(res.indices) >= 0)
    sel = res.grr
    assert isinstance(sel, GrrSelection)
    if extra * sel.n_selected <= n:
        assert sel.reserved == extra * sel.n_selected
        rsr_part = copy_counts(rs.rsr(w, np.random.default_rng(seed), n_out=n - sel.reserved), n)
        np.testing.assert_array_equal(copy_counts(res.indices, n), rsr_part + extra * sel.selected)


def test_reserved_slots_are_capped_at_n_by_weight() -> None:
    """3 extra copies for all 50 particles (every group qualifies with floor 0, evenness 1):
    the 16 heaviest get 3 slots, the 17th gets 2, RSR draws none."""
    poses, _ = _four_clusters()
    rng = np.random.default_rng(4)
    w = _normalise(rng.uniform(1.0, 1.5, N))
    grr = GrrResampler(extra_copies=3, weight_floor=0.0, evenness=1.0)
    res = grr.resample(w, np.random.default_rng(0), poses)
    assert res.grr is not None and res.grr.reserved == N and res.grr.n_selected == N
    by_weight = np.argsort(-w, kind="stable")
    expected = np.zeros(N, dtype=int)
    expected[by_weight[:16]] = 3
    expected[by_weight[16]] = 2
    np.testing.assert_array_equal(copy_counts(res.indices, N), expected)


def test_extra_copies_zero_is_rsr() -> None:
    poses, label = _four_clusters()
    w = _normalise(np.where(label == 0, 2.0, 0.5))
    res = GrrResampler(extra_copies=0).resample(w, np.random.default_rng(3), poses)
    assert res.grr is not None and res.grr.n_selected == 13 and res.grr.reserved == 0
    np.testing.assert_array_equal(res.indices, rs.rsr(w, np.random.default_rng(3)))


def test_min_group_size_and_singleton_cells() -> None:
    """At depth 6 (64 cells > 50 particles) every cell is a singleton: never a group by default,
    but with min_group_size=1 every above-mean particle is its own (even) group."""
    poses, label = _four_clusters()
    w = _normalise(np.where(label == 0, 2.0, 0.5))
    assert not GrrResampler(depth=6).select(w, poses).selected.any()
    sel = GrrResampler(depth=6, min_group_size=1).select(w, poses)
    np.testing.assert_array_equal(sel.selected, w > 1.0 / N)


def test_depth_override_and_default_depth() -> None:
    poses, label = _four_clusters()
    w = _normalise(np.where(label < 2, 2.0, 0.5))  # the whole left half is high and even
    assert GrrResampler().depth_for(N) == 2
    sel = GrrResampler(depth=1).select(w, poses)
    assert sel.depth == 1 and sel.qualifying_cells.tolist() == [0]
    np.testing.assert_array_equal(sel.selected, label < 2)
    assert GrrResampler(group_fraction=0.5).depth_for(N) == 1


def test_result_through_the_registry_and_determinism() -> None:
    poses, label = _four_clusters()
    w = _normalise(np.where(label == 3, 2.0, 0.5))
    a = get_resampler("grr").resample(w, np.random.default_rng(8), poses)
    b = get_resampler("grr", evenness=0.3).resample(w, np.random.default_rng(8), poses)
    np.testing.assert_array_equal(a.indices, b.indices)
    assert a.grr is not None and b.grr is not None
    np.testing.assert_array_equal(a.grr.selected, b.grr.selected)
    np.testing.assert_array_equal(resample("grr", w, np.random.default_rng(8), poses), a.indices)
    assert get_resampler("grr").needs_poses and get_resampler("grr").name == "grr"


def test_consumes_one_uniform_like_rsr() -> None:
    poses, label = _four_clusters()
    w = _normalise(np.where(label == 0, 2.0, 0.5))
    rng, ref = np.random.default_rng(5), np.random.default_rng(5)
    GrrResampler().resample(w, rng, poses)
    ref.random()
    assert rng.random() == ref.random()


# ---------------------------------------------------------------------------------------------
# bad input


@pytest.mark.parametrize(
    ("params", "exc", "match"),
    [
        ({"group_fraction": 0.0}, ValueError, "group_fraction"),
        ({"group_fraction": 1.5}, ValueError, "group_fraction"),
        ({"group_fraction": float("nan")}, ValueError, "group_fraction"),
        ({"depth": -1}, ValueError, "depth"),
        ({"depth": 31}, ValueError, "depth"),
        ({"depth": 2.0}, TypeError, "depth"),
        ({"depth": True}, TypeError, "depth"),
        ({"evenness": 0.0}, ValueError, "evenness"),
        ({"evenness": 1.2}, ValueError, "evenness"),
        ({"weight_floor": -0.1}, ValueError, "weight_floor"),
        ({"weight_floor": float("inf")}, ValueError, "weight_floor"),
        ({"extra_copies": -1}, ValueError, "extra_copies"),
        ({"extra_copies": 1.5}, TypeError, "extra_copies"),
        ({"min_group_size": 0}, ValueError, "min_group_size"),
        ({"evenness": "0.3"}, TypeError, "evenness"),
    ],
)
def test_bad_parameters(params: dict[str, object], exc: type[Exception], match: str) -> None:
    with pytest.raises(exc, match=match):
        GrrResampler(**params)  # type: ignore[arg-type]
    with pytest.raises(exc, match=match):
        get_resampler("grr", **params)


def test_unknown_parameter_names_the_accepted_ones() -> None:
    with pytest.raises(ValueError, match=r"evnness.*accepted: group_fraction, depth, evenness"):
        get_resampler("grr", evnness=0.3)


@pytest.mark.parametrize(
    ("poses", "match"),
    [
        (None, r"needs the particle poses"),
        (np.zeros((N, 2)), r"shape \(N, 3\) = \(50, 3\)"),
        (np.zeros((N - 1, 3)), r"shape \(N, 3\)"),
        (np.full((N, 3), np.nan), "finite"),
    ],
)
def test_poses_are_required_and_checked(poses: np.ndarray | None, match: str) -> None:
    w = np.full(N, 1.0 / N)
    with pytest.raises(ValueError, match=match):
        GrrResampler().resample(w, np.random.default_rng(0), poses)


def test_bad_weights_and_rng() -> None:
    poses, _ = _four_clusters()
    with pytest.raises(ValueError, match="sum to 1"):
        GrrResampler().resample(np.ones(N), np.random.default_rng(0), poses)
    with pytest.raises(TypeError, match="Generator"):
        GrrResampler().resample(np.full(N, 1 / N), 0, poses)  # type: ignore[arg-type]
