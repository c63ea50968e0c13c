"""Input checks shared by the filters: each raises ``ValueError`` or ``TypeError`` naming the
problem."""

from __future__ import annotations

import numbers

import numpy as np
from numpy.typing import ArrayLike, NDArray

from filters.kernels import first_bad_observation

FloatArray = NDArray[np.float64]


#: dtype kinds accepted as real numbers: float, signed and unsigned int (not bool, complex,
#: strings, objects, dates).
REAL_KINDS = "fiu"


def as_real_array(name: str, value: ArrayLike) -> FloatArray:
    """``value`` as a float64 array; ``TypeError`` naming ``name`` unless its dtype is a real
    number (float or integer): booleans, complex numbers (whose imaginary part a cast would
    drop silently), strings (which numpy would parse) and objects are rejected."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be numeric, got {type(value).__name__}: {exc}") from None
    if raw.dtype.kind not in REAL_KINDS:
        raise TypeError(
            f"{name} must be numeric (a float or integer array), got dtype {raw.dtype} "
            f"({type(value).__name__})"
        )
    arr: FloatArray = raw.astype(np.float64, copy=False)
    return arr


def check_positive_int(name: str, value: object) -> int:
    """``value`` as an ``int`` > 0 (booleans and non-integers rejected)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__} {value!r}")
    if int(value) <= 0:
        raise ValueError(f"{name} must be positive, got {value}")
    return int(value)


def check_pose(name: str, value: ArrayLike) -> FloatArray:
    """A finite ``(3,)`` pose ``(x [m], y [m], theta [rad])`` (copied)."""
    arr = as_real_array(name, value)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,) (x, y, theta), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr}")
    return arr.copy()


def check_control(value: ArrayLike) -> FloatArray:
    """A finite ``(2,)`` control."""
    arr = as_real_array("control", value)
    if arr.shape != (2,):
        raise ValueError(f"control must have shape (2,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"control must be finite, got {arr}")
    return arr


def check_dt(value: object) -> float:
    """A finite step length > 0 [s]."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"dt must be a real number of seconds, got {type(value).__name__}")
    dt = float(value)
    if not np.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt must be a positive finite number of seconds, got {dt}")
    return dt


#: Smallest range an observation may have [m]: a micrometre, far below any range sensor's
#: resolution. The EKF's Jacobians scale with ``1 / range`` (``1 / range**2`` for the bearing),
#: so a range like 1e-300 would overflow or divide by zero; such a row is a ``ValueError``.
MIN_RANGE: float = 1e-6

#: Largest ``|x|`` or ``|y|`` of a particle's position [m] (a million km). float64 resolves
#: positions to ``|x| * 2.2e-16``; beyond about ``MIN_RANGE / 4.4e-16 = 2.3e9`` m a landmark at
#: :data:`MIN_RANGE` can no longer be told from the pose (zero distance, a division by zero in
#: the EKF). A particle driven beyond it (a huge control) counts as diverged.
MAX_COORDINATE: float = 1e9


def check_observations(value: ArrayLike, n_landmarks: int) -> FloatArray:
    """``(k, 3)`` finite rows ``(id, range [m], bearing [rad])``; ids integral in
    ``[0, n_landmarks)``, ranges >= :data:`MIN_RANGE`. An empty input gives a ``(0, 3)`` array.
    ``ValueError`` naming the first bad row."""
    arr = as_real_array("observations", value)
    if arr.size == 0:
        return np.zeros((0, 3))
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(
            f"observations must have shape (k, 3) rows (landmark_id, range, bearing), "
            f"got {arr.shape}"
        )
    arr = np.ascontiguousarray(arr)
    row, reason = first_bad_observation(arr, n_landmarks)
    if reason == 1:
        raise ValueError(f"observations row {row} is not finite: {arr[row]}")
    if reason == 2:
        raise ValueError(f"observations row {row}: landmark id {arr[row, 0]} is not an integer")
    if reason == 3:
        raise ValueError(
            f"observations row {row}: landmark id {int(arr[row, 0])} out of range "
            f"[0, {n_landmarks})"
        )
    if reason == 4:
        raise ValueError(f"observations row {row}: range must be > 0, got {arr[row, 1]}")
    short = np.flatnonzero(arr[:, 1] < MIN_RANGE)
    if short.size:
        row = int(short[0])
        raise ValueError(
            f"observations row {row}: range {arr[row, 1]} m is below the minimum "
            f"{MIN_RANGE} m (a landmark cannot be measured that close)"
        )
    return arr


def check_cov(
    name: str, value: ArrayLike, *, dim: int = 2, strictly_positive: bool = False
) -> FloatArray:
    """A finite symmetric positive semi-definite (or definite) ``(dim, dim)`` covariance."""
    arr = as_real_array(name, value)
    if arr.shape != (dim, dim):
        raise ValueError(f"{name} must have shape ({dim}, {dim}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    if not np.allclose(arr, arr.T, rtol=1e-9, atol=1e-12):
        raise ValueError(f"{name} must be symmetric, got {arr.tolist()}")
    eig = np.linalg.eigvalsh(arr)
    if strictly_positive and eig.min() <= 0:
        raise ValueError(f"{name} must be positive definite, eigenvalues {eig.tolist()}")
    if eig.min() < -1e-12 * max(1.0, float(abs(eig).max())):
        raise ValueError(f"{name} must be positive semi-definite, eigenvalues {eig.tolist()}")
    return arr.copy()
