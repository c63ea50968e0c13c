"""How recorded reference beliefs are compared (one rule for every reference test).

Integer and boolean arrays (ancestors, selections, counts) must be equal; floating-point arrays
equal to ``rtol = 1e-9`` (plus ``atol = 1e-12`` for zeros), NaN where the reference has NaN.

Not bit for bit across machines: numpy's transcendental ufuncs (``sin``, ``cos``, ``exp``,
``log``) take CPU-specific SIMD paths (AVX-512 on some x86 CPUs, others elsewhere) that differ
in the last ulp, and a reference is recorded on one CPU. Measured between an Intel Xeon and an
AMD EPYC: at most 2.7e-14 relative after 300 steps, with every resampling decision the same. A
real change of a filter moves the beliefs by far more than 1e-9 or flips an ancestor. On one
machine, one seed still gives one result bit for bit (tested elsewhere, e.g. the vector env's
and the study's tests).
"""

from __future__ import annotations

import numpy as np

RTOL = 1e-9
ATOL = 1e-12


def assert_reproduces(got: np.ndarray, want: np.ndarray, what: str) -> None:
    """``AssertionError`` naming ``what`` unless ``got`` reproduces ``want`` (module docstring)."""
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape, f"{what}: shape {got.shape}, recorded {want.shape}"
    if np.issubdtype(want.dtype, np.floating):
        np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL, equal_nan=True, err_msg=what)
    else:
        assert np.array_equal(got, want), f"{what} differs"
