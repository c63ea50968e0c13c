"""Paired statistics over seeds: treatment (e.g. GRR) against baseline (RSR) on the same runs.

Run ``i`` of both resamplers replays the same Trace, so per-run metrics come in pairs
``(x_i, y_i)`` (treatment, baseline). For a per-run metric, :func:`paired_mean_difference` gives

* ``diff`` = ``mean(x) - mean(y)`` (= the mean of the paired differences) and its bootstrap 95%
  percentile interval, resampling the *pairs* with a seeded ``numpy.random.Generator``;
* ``rel`` = ``mean(x) / mean(y) - 1`` — the paper's "change" column — and its bootstrap interval;
* ``p`` — the Wilcoxon signed-rank test of the paired differences
  (:func:`scipy.stats.wilcoxon`, two-sided, ``zero_method="pratt"``: zero differences stay in
  the ranking and are then dropped); ``p = 1`` when every difference is zero.

For a spread across runs (Table III's "error std"), :func:`paired_std_difference` bootstraps
``std(x) - std(y)`` over pairs the same way and tests it with a paired sign-flip permutation test
(swapping each pair's labels at random; ``p = (1 + #{|stat*| >= |stat|}) / (1 + B)``).

Pairs where either value is NaN are dropped; ``n`` counts the pairs used.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats

FloatArray = NDArray[np.float64]

#: Bootstrap resamples and permutation draws (fixed; the seed makes them reproducible).
N_BOOT: int = 10_000
CONFIDENCE: float = 0.95


@dataclass(frozen=True)
class PairedResult:
    """A paired comparison of one metric (treatment − baseline)."""

    n: int
    treatment: float
    baseline: float
    diff: float
    diff_low: float
    diff_high: float
    rel: float
    rel_low: float
    rel_high: float
    p: float
    test: str

    def as_dict(self) -> dict[str, Any]:
        """Plain dict of the fields."""
        return asdict(self)


def _pairs(x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
    a = np.asarray(x, dtype=np.float64).ravel()
    b = np.asarray(y, dtype=np.float64).ravel()
    if a.shape != b.shape:
        raise ValueError(f"paired samples must have equal length, got {a.size} and {b.size}")
    ok = np.isfinite(a) & np.isfinite(b)
    return a[ok], b[ok]


def _ratio(num: FloatArray | float, den: FloatArray | float) -> FloatArray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray(np.asarray(num) / np.asarray(den) - 1.0, dtype=np.float64)


def _percentile_ci(samples: FloatArray, confidence: float) -> tuple[float, float]:
    s = samples[np.isfinite(samples)]
    if s.size == 0:
        return float("nan"), float("nan")
    a = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(s, [a, 1.0 - a])
    return float(lo), float(hi)


def wilcoxon_p(x: ArrayLike, y: ArrayLike) -> float:
    """Two-sided Wilcoxon signed-rank p-value of the paired differences ``x - y``.

    ``1.0`` when every difference is zero; NaN with no pairs.
    """
    a, b = _pairs(x, y)
    d = a - b
    if d.size == 0:
        return float("nan")
    if not np.any(d != 0):
        return 1.0
    res = stats.wilcoxon(d, zero_method="pratt", alternative="two-sided")
    return float(res.pvalue)


def paired_mean_difference(
    x: ArrayLike,
    y: ArrayLike,
    *,
    seed: int = 0,
    n_boot: int = N_BOOT,
    confidence: float = CONFIDENCE,
) -> PairedResult:
    """Mean difference, relative change, bootstrap CIs and Wilcoxon p of paired ``x``, ``y``."""
    a, b = _pairs(x, y)
    n = int(a.size)
    if n == 0:
        nan = float("nan")
        return PairedResult(0, nan, nan, nan, nan, nan, nan, nan, nan, nan, "wilcoxon")
    ma, mb = float(a.mean()), float(b.mean())
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(n_boot, n))
    ba, bb = a[idx].mean(axis=1), b[idx].mean(axis=1)
    d_lo, d_hi = _percentile_ci(ba - bb, confidence)
    r_lo, r_hi = _percentile_ci(_ratio(ba, bb), confidence)
    return PairedResult(
        n=n,
        treatment=ma,
        baseline=mb,
        diff=ma - mb,
        diff_low=d_lo,
        diff_high=d_hi,
        rel=float(_ratio(ma, mb)),
        rel_low=r_lo,
        rel_high=r_hi,
        p=wilcoxon_p(a, b),
        test="wilcoxon",
    )


def _sample_std(v: FloatArray, axis: int = -1) -> FloatArray:
    return np.asarray(np.std(v, axis=axis, ddof=1), dtype=np.float64)


def paired_spread_difference(
    x: ArrayLike,
    y: ArrayLike,
    statistic: Callable[[FloatArray, int], FloatArray] = _sample_std,
    *,
    seed: int = 0,
    n_boot: int = N_BOOT,
    confidence: float = CONFIDENCE,
) -> PairedResult:
    """Difference of a spread ``statistic(x) - statistic(y)`` over paired runs.

    Bootstrap CI over pairs; p from a paired sign-flip permutation test (see module docstring).
    ``statistic(values, axis)`` defaults to the sample std (``ddof=1``); needs ``n >= 2``.
    """
    a, b = _pairs(x, y)
    n = int(a.size)
    if n < 2:
        nan = float("nan")
        return PairedResult(n, nan, nan, nan, nan, nan, nan, nan, nan, nan, "sign-flip")
    sa, sb = float(statistic(a, -1)), float(statistic(b, -1))
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(n_boot, n))
    ba, bb = statistic(a[idx], 1), statistic(b[idx], 1)
    d_lo, d_hi = _percentile_ci(ba - bb, confidence)
    r_lo, r_hi = _percentile_ci(_ratio(ba, bb), confidence)
    swap = rng.random((n_boot, n)) < 0.5
    pa = np.where(swap, b, a)
    pb = np.where(swap, a, b)
    perm = statistic(pa, 1) - statistic(pb, 1)
    obs = sa - sb
    p = (1.0 + float(np.count_nonzero(np.abs(perm) >= abs(obs) - 1e-15))) / (1.0 + n_boot)
    if obs == 0.0:
        p = 1.0
    return PairedResult(
        n=n,
        treatment=sa,
        baseline=sb,
        diff=obs,
        diff_low=d_lo,
        diff_high=d_hi,
        rel=float(_ratio(sa, sb)),
        rel_low=r_lo,
        rel_high=r_hi,
        p=min(1.0, p),
        test="sign-flip",
    )


paired_std_difference = paired_spread_difference
