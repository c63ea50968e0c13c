"""Importance weights in the log domain: normalisation and effective sample size.

A particle filter multiplies likelihoods over many observations, so raw weights under- or
overflow quickly; they are kept as log-weights and normalised with the log-sum-exp trick::

    m = max_i logw_i
    log Z = m + log sum_i exp(logw_i - m)
    logw_i <- logw_i - log Z,   w_i = exp(logw_i)

Subtracting the maximum makes the largest term ``exp(0) = 1``, so the sum is in ``[1, N]`` and
neither overflows nor underflows to zero.

Degenerate inputs are handled explicitly, never by letting NaN through:

* ``NaN`` entries are treated as impossible particles (log-weight ``-inf``).
* ``+inf`` entries (an infinitely likely particle, e.g. from a singular covariance) share the
  whole mass equally; all other particles get weight 0 — the limit of log-sum-exp.
* If every entry is ``-inf``/``NaN`` (total underflow: every particle impossible), the weights
  are reset to uniform ``1/N`` and the returned flag ``ok`` is ``False``.

The effective sample size ``ESS = (sum w)^2 / sum w^2`` (``= 1 / sum w^2`` for normalised
weights) ranges from 1 (one particle carries all the weight) to ``N`` (uniform weights).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

_TINY = float(np.finfo(np.float64).tiny)


class NormalizedWeights(NamedTuple):
    """Result of :func:`normalize_log_weights`; unpacks as ``logw, w, ok``.

    Attributes:
        log_weights: ``(N,)`` normalised log-weights (``logsumexp == 0``; ``-inf`` allowed,
            never NaN).
        weights: ``(N,)`` normalised weights ``exp(log_weights)``, non-negative, summing to 1.
        ok: ``False`` when the input carried no mass at all (every entry ``-inf`` or NaN) and the
            weights were reset to uniform; ``True`` otherwise.
    """

    log_weights: FloatArray
    weights: FloatArray
    ok: bool


def _as_1d(name: str, value: ArrayLike) -> FloatArray:
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a real numeric array: {exc}") from None
    if raw.dtype.kind not in "fiu":  # bool, complex (a cast drops the imaginary part), str...
        raise TypeError(
            f"{name} must be a real numeric array (float or integer), got dtype {raw.dtype}"
        )
    arr: FloatArray = raw.astype(np.float64, copy=False)
    if arr.ndim != 1 or arr.shape[0] == 0:
        raise ValueError(f"{name} must have shape (N,) with N >= 1, got {arr.shape}")
    return arr


def log_sum_exp(logw: ArrayLike) -> float:
    """``log(sum(exp(logw)))`` of a ``(N,)`` array, stable; ``-inf`` when every entry is ``-inf``.

    NaN entries propagate (use :func:`normalize_log_weights` for the NaN-safe normalisation).
    """
    arr = _as_1d("logw", logw)
    m = float(np.max(arr))
    if not np.isfinite(m):
        return m  # -inf (all impossible), +inf, or NaN
    with np.errstate(over="ignore"):
        shifted = arr - m
    return m + float(np.log(np.sum(np.exp(shifted))))


def normalize_log_weights(logw: ArrayLike) -> NormalizedWeights:
    """Normalise ``(N,)`` log-weights with log-sum-exp; returns ``(log_weights, weights, ok)``.

    NaN counts as ``-inf``; ``+inf`` entries share the mass equally; when no entry is finite or
    ``+inf`` the weights become uniform and ``ok`` is ``False`` (see the module docstring). The
    input is not modified. Raises ``ValueError`` for a shape other than ``(N,)``, ``N >= 1``.
    """
    arr = _as_1d("logw", logw)
    n = arr.shape[0]
    lw = np.where(np.isnan(arr), -np.inf, arr)
    m = float(np.max(lw))
    if m == -np.inf:
        uniform = np.full(n, 1.0 / n)
        return NormalizedWeights(np.full(n, -np.log(n)), uniform, False)
    if m == np.inf:
        top = lw == np.inf
        k = int(np.count_nonzero(top))
        w = np.where(top, 1.0 / k, 0.0)
        return NormalizedWeights(np.where(top, -np.log(k), -np.inf), w, True)
    with np.errstate(over="ignore"):  # -1e308 - 1e308 is -inf: weight 0, as it should be
        shifted = lw - m
    lse = float(np.log(np.sum(np.exp(shifted))))
    out = shifted - lse
    w = np.exp(out)
    # exp/log rounding leaves sum(w) = 1 +- N ulp; one division makes it 1 to the last bits.
    w /= w.sum()
    return NormalizedWeights(out, w, True)


def ess(weights: ArrayLike) -> float:
    """Effective sample size ``(sum w)^2 / sum w^2`` of ``(N,)`` non-negative weights.

    Equals ``1 / sum(w**2)`` for normalised weights; in ``[1, N]``; ``0.0`` when all weights are
    zero. Raises ``ValueError`` for a wrong shape, non-finite or negative weights.
    """
    w = _as_1d("weights", weights)
    if not np.all(np.isfinite(w)):
        raise ValueError("weights must be finite")
    if np.any(w < 0):
        raise ValueError(f"weights must be non-negative, min {float(w.min())}")
    with np.errstate(over="ignore", under="ignore"):
        s2 = float(np.dot(w, w))
        if _TINY <= s2 < np.inf:  # (subnormal squares have lost their precision)
            s = float(w.sum())
            out = s * s / s2
            if out < np.inf:
                return out
    # the squares under- or overflowed (weights below ~1e-162 or above ~1e154): rescale
    top = float(w.max())
    if top == 0.0:
        return 0.0
    scaled = w / top
    return float(scaled.sum()) ** 2 / float(np.dot(scaled, scaled))


def log_ess(logw: ArrayLike) -> float:
    """``log`` of the effective sample size of (unnormalised) ``(N,)`` log-weights.

    ``log ESS = 2 logsumexp(logw) - logsumexp(2 logw)``; stable where the weights themselves
    would underflow. NaN counts as ``-inf``; ``-inf`` when every entry is ``-inf``.
    """
    arr = _as_1d("logw", logw)
    lw = np.where(np.isnan(arr), -np.inf, arr)
    m = float(np.max(lw))
    if m == -np.inf:
        return -np.inf
    if m == np.inf:
        return float(np.log(np.count_nonzero(lw == np.inf)))
    with np.errstate(over="ignore"):
        shifted = lw - m  # <= 0, so 2 * shifted cannot overflow (m cancels out of the ratio)
    return 2.0 * log_sum_exp(shifted) - log_sum_exp(2.0 * shifted)
