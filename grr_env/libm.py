"""Array versions of C-library math functions, for numpy paths that must equal compiled kernels.

numpy's float64 loops for some transcendental functions are its own SIMD implementations on
CPUs that have the instructions (on AVX512_SKX, for example, ``arctan2``, ``exp`` and ``log`` come
from SVML), and they can differ from the C library's ``atan2``, ``exp``, ``log`` in the last bit
(measured on an Intel Xeon VM with numpy 2.4: ``arctan2`` differs on 7.7% of random arguments).
numba's compiled kernels call the C library's. A numpy path that is specified to give the same
bits as a kernel (the single env against :mod:`grr_env.vector_kernels`) uses these instead: each
is a numba ufunc calling the C library's function, so both paths round alike on every CPU.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray


@numba.vectorize(["float64(float64, float64)"], cache=True, nopython=True)
def _atan2(y: float, x: float) -> float:  # pragma: no cover - compiled
    return math.atan2(y, x)


@numba.vectorize(["float64(float64)"], cache=True, nopython=True)
def _log(x: float) -> float:  # pragma: no cover - compiled
    # the C library's log: like numpy, -inf at 0 and NaN below (math.log would raise)
    if x > 0.0 or x != x:
        return math.log(x)
    return -math.inf if x == 0.0 else math.nan


def log(x: ArrayLike) -> NDArray[np.float64]:
    """Element-wise natural ``log(x)`` of a float64 array, by the C library; like
    ``numpy.log``, ``-inf`` at 0 and NaN for negative arguments (without numpy's warnings)."""
    return np.asarray(_log(np.asarray(x, dtype=np.float64)), dtype=np.float64)


def atan2(y: ArrayLike, x: ArrayLike) -> NDArray[np.float64]:
    """Element-wise ``atan2(y, x)`` [rad] of broadcast float64 arrays, by the C library (the
    function numba's kernels call); the same shape as ``numpy.arctan2(y, x)``."""
    return np.asarray(_atan2(np.asarray(y, dtype=np.float64), np.asarray(x, dtype=np.float64)),
                      dtype=np.float64)


__all__ = ["atan2", "log"]
