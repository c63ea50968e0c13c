"""Regression against the beliefs recorded before the shared landmark storage (issue 15).

The references (``tests/data/scale_reference.npz``, :mod:`tests.scale_references`) were
recorded from the filters with dense per-particle maps; the storage behind the maps must not
change any belief: FastSLAM 1.0/2.0 × every resampler × known and ML association. On the
machine that recorded them they are reproduced bit for bit; elsewhere to 1e-9
(:mod:`tests.reproduce`: numpy's SIMD ufuncs differ in the last ulp between CPUs).
"""

from __future__ import annotations

import numpy as np
import pytest

from tests import scale_references as refs
from tests.reproduce import assert_reproduces

_TRACES = refs.traces()
_REF = np.load(refs.PATH)


@pytest.mark.parametrize("case", refs.cases(), ids=lambda c: refs.key(*c))
def test_filters_reproduce_the_recorded_beliefs(case: tuple[str, str, str, str]) -> None:
    """Every step's pose mean and ESS, and every ``EVERY``-th step's covariance, weights,
    ancestors and map reproduce the recorded ones (:func:`tests.reproduce.assert_reproduces`)."""
    tr, f, r, a = case
    got = refs.record(_TRACES[tr], f, r, a)
    k = refs.key(*case)
    names = {n.split("/", 1)[1] for n in _REF.files if n.startswith(k + "/")}
    assert names == set(got), f"{k}: recorded {sorted(names)}, got {sorted(got)}"
    for name, arr in got.items():
        want = _REF[f"{k}/{name}"]
        assert_reproduces(arr, want, f"{k}/{name}")


def test_references_exercise_resampling_and_growing_maps() -> None:
    """The recorded runs resample (ancestors differ from the identity) and the ML maps grow,
    so the comparison above covers the copies of maps between particles."""
    for case in refs.cases():
        k = refs.key(*case)
        anc = _REF[f"{k}/ancestors"]
        assert (anc != np.arange(anc.shape[1])).any(), k
        assert np.isfinite(_REF[f"{k}/pose_mean"]).all(), k
        if case[3] == "ml":
            counts = _REF[f"{k}/landmark_counts"]
            assert counts[-1].max() > counts[1].max() > 0, k
