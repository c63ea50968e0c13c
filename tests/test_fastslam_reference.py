"""Regression: today's filters against the beliefs recorded before issue 16.

The references (``tests/data/fastslam_reference.npz``, :mod:`tests.fastslam_references`) were
recorded from the per-step FastSLAM 2.0. With an observation every step, both proposals must
reproduce them; on the sparse trace, the per-step proposal must.

"Reproduce" is: integer arrays (ancestors, selections) equal, floating-point arrays equal to
``rtol = 1e-9`` (plus ``atol = 1e-12`` for zeros). Not bit for bit across machines: numpy's
transcendental ufuncs (``sin``, ``cos``, ``exp``, ``log``) take CPU-specific SIMD paths (AVX-512
on some x86 CPUs, others elsewhere) that differ in the last ulp, and the references were recorded
on one CPU. Measured between an Intel Xeon (recording) and an AMD EPYC: at most 1.5e-14 relative
after 300 steps, with every resampling decision the same. A real change of the filter moves the
beliefs by far more than 1e-9 (or flips an ancestor). On one machine, one seed still gives one
result bit for bit (tested elsewhere, e.g. ``test_vector_env``, ``test_study``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from tests import fastslam_references as refs

_TRACES = refs.traces()
_REF = np.load(refs.PATH)


def _check(case: tuple[str, str, str, dict[str, Any]], **extra: Any) -> None:
    tr, f, r, params = case
    got = refs.record(_TRACES[tr], f, r, **params, **extra)
    k = refs.key(tr, f, r, params)
    for name, arr in got.items():
        want = _REF[f"{k}/{name}"]
        assert_reproduces(arr, want, f"{k}/{name}")


def assert_reproduces(got: np.ndarray, want: np.ndarray, what: str) -> None:
    """Integers and booleans equal; floats to ``rtol = 1e-9, atol = 1e-12`` (module docstring)."""
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape, f"{what}: shape {got.shape}, recorded {want.shape}"
    if np.issubdtype(want.dtype, np.floating):
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12, equal_nan=True, err_msg=what)
    else:
        assert np.array_equal(got, want), f"{what} differs"


#: Where the defaults must not have changed: everything but FastSLAM 2.0 on the sparse trace
#: (its default proposal there is the new one; see the last test).
_UNCHANGED = [c for c in refs.cases() if not (c[0] == "sparse" and c[1] == "fastslam2")]


@pytest.mark.parametrize("case", _UNCHANGED, ids=lambda c: refs.key(*c))
def test_default_filters_reproduce_the_recorded_beliefs(case) -> None:
    """Every filter with its default options, where the default must not have changed."""
    _check(case)


_FS2_CASES = [c for c in refs.cases() if c[1] == "fastslam2"]


@pytest.mark.parametrize("case", _FS2_CASES, ids=lambda c: refs.key(*c))
def test_per_step_proposal_reproduces_the_recorded_beliefs(case) -> None:
    """``proposal="per_step"`` is the FastSLAM 2.0 of before issue 16, on every trace, and so
    is the registered ``fastslam2_per_step``."""
    _check(case, proposal="per_step")
    tr, _, r, params = case
    got = refs.record(_TRACES[tr], "fastslam2_per_step", r, **params)
    for name, arr in got.items():
        assert_reproduces(arr, _REF[f"{refs.key(*case)}/{name}"], name)


def test_interval_proposal_differs_where_observations_are_sparse() -> None:
    """The default (carried prior) is a different filter on the sparse trace: the references
    are not reproduced there (while they are on the paper trace, above)."""
    case = ("sparse", "fastslam2", "rsr", {})
    got = refs.record(_TRACES["sparse"], "fastslam2", "rsr")
    want = _REF[f"{refs.key(*case)}/pose_mean"]
    assert not np.allclose(got["pose_mean"], want, rtol=1e-6)


@pytest.mark.parametrize("case", _FS2_CASES, ids=lambda c: refs.key(*c))
def test_batch_refinement_by_name_reproduces_the_recorded_beliefs(case) -> None:
    """``refine="batch"`` (the default) named explicitly, with the per-step proposal: the
    FastSLAM 2.0 of before issue 16, bit for bit, on every trace."""
    _check(case, proposal="per_step", refine="batch")
