"""Regression: today's filters against the beliefs recorded before issue 16.

The references (``tests/data/fastslam_reference.npz``, :mod:`tests.fastslam_references`) were
recorded from the per-step FastSLAM 2.0. With an observation every step, both proposals must
reproduce them; on the sparse trace, the per-step proposal must.

"Reproduce" is :func:`tests.reproduce.assert_reproduces` (to 1e-9: the references were recorded
on another CPU).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from tests import fastslam_references as refs
from tests.reproduce import assert_reproduces

_TRACES = refs.traces()
_REF = np.load(refs.PATH)


def _check(case: tuple[str, str, str, dict[str, Any]], **extra: Any) -> None:
    tr, f, r, params = case
    got = refs.record(_TRACES[tr], f, r, **params, **extra)
    k = refs.key(tr, f, r, params)
    for name, arr in got.items():
        want = _REF[f"{k}/{name}"]
        assert_reproduces(arr, want, f"{k}/{name}")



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
