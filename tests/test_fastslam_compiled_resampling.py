"""The single filter's compiled RSR / GRR path (issue 15: grouping and selection inside
compiled code, the GRR report built lazily) equals the resampler objects' own path bit for
bit: same ancestors, same GRR selection, same beliefs, including GRR's capped path."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

import filters
from filters.grr import GrrResampler
from filters.resampling import RsrResampler


@dataclass(frozen=True)
class _ObjectGrr(GrrResampler):
    """A GRR the filter does not recognise as its compiled scheme (another type): it goes
    through :meth:`GrrResampler.resample_unchecked`."""


class _ObjectRsr(RsrResampler):
    """RSR through the resampler object."""


def _run(resampler: object, steps: int = 80) -> list[filters.Belief]:
    rng = np.random.default_rng(11)
    flt = filters.make("fastslam2", resampler=resampler, n_particles=40, n_landmarks=30, seed=3)
    flt.reset(np.zeros(3))
    out = []
    for _ in range(steps):
        ids = rng.choice(30, 5, replace=False)
        z = np.column_stack([ids, rng.uniform(1, 6, 5), rng.uniform(-1.5, 1.5, 5)])
        flt.step([0.6, rng.normal(0, 0.2)], z, 0.1)
        out.append(flt.belief())
    return out


@pytest.mark.parametrize(
    "params",
    [{}, {"evenness": 0.9, "group_fraction": 0.1},
     {"extra_copies": 3, "weight_floor": 0.0, "evenness": 1.0}],  # the last one is capped
    ids=["default", "loose", "capped"],
)
def test_compiled_grr_equals_the_resampler_object(params: dict[str, float]) -> None:
    fast = _run(GrrResampler(**params))
    slow = _run(_ObjectGrr(**params))
    n_sel = 0
    for a, b in zip(fast, slow, strict=True):
        assert np.array_equal(a.ancestors, b.ancestors)
        assert np.array_equal(a.pose_mean, b.pose_mean)
        assert (a.grr is None) == (b.grr is None)
        if a.grr is not None and b.grr is not None:
            assert np.array_equal(a.grr.selected, b.grr.selected)
            assert np.array_equal(a.grr.cells, b.grr.cells)
            assert np.array_equal(a.grr.qualifying_cells, b.grr.qualifying_cells)
            assert (a.grr.depth, a.grr.reserved) == (b.grr.depth, b.grr.reserved)
            n_sel += a.grr.n_selected
    assert n_sel > 0  # GRR did select particles, so the comparison covers the bonus slots


def test_compiled_rsr_equals_the_resampler_object() -> None:
    for a, b in zip(_run(RsrResampler()), _run(_ObjectRsr()), strict=True):
        assert np.array_equal(a.ancestors, b.ancestors)
        assert np.array_equal(a.weights, b.weights)
        assert a.grr is None and b.grr is None


def test_a_belief_keeps_its_grr_report_after_later_steps() -> None:
    """The report is built from reused buffers: a belief taken earlier must not change."""
    rng = np.random.default_rng(2)
    flt = filters.make("fastslam2", resampler="grr", n_particles=40, n_landmarks=10, seed=1)
    flt.reset(np.zeros(3))
    z = np.array([[1, 2.0, 0.2], [4, 3.0, -0.4]])
    flt.step([0.5, 0.0], z, 0.1)
    b = flt.belief()
    assert b.grr is not None
    kept = (b.grr.selected.copy(), b.grr.cells.copy())
    for _ in range(10):
        flt.step([0.5, rng.normal(0, 0.3)], z, 0.1)
        flt.belief()
    assert np.array_equal(b.grr.selected, kept[0]) and np.array_equal(b.grr.cells, kept[1])
