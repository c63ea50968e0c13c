r"""Resampling schemes for particle filters.

What resampling does
--------------------
After the weighting step a particle filter holds ``N`` particles with normalised weights
``w_1 .. w_N``. Resampling replaces this weighted set by ``N`` *unweighted* particles, each a
copy of an "ancestor" drawn according to the weights: heavy particles are copied several times,
light ones disappear. A scheme is fully described by the *copy counts* ``N_i`` (how many
children particle ``i`` gets, ``sum_i N_i = N``) and every scheme here returns the ancestor
indices ``np.repeat(arange(N), N_i)``, in ascending order.

A scheme is *unbiased* when ``E[N_i] = N w_i`` for every particle; then averages over the
resampled set are unbiased estimates of the weighted averages. Schemes differ in the variance
of the counts — the extra Monte Carlo noise resampling adds. All of them read the weights
through the cumulative sums ``C_i = w_1 + .. + w_i`` ("inverse CDF"): a point ``u`` in
``[0, 1)`` selects the particle ``i`` with ``C_{i-1} <= u < C_i``.

* ``multinomial`` — ``N`` independent uniforms ``u_k``: ``N_i ~ Multinomial(N, w)``,
  ``Var N_i = N w_i (1 - w_i)``. The textbook baseline; the noisiest.
* ``stratified`` (Kitagawa 1996) — one uniform in each stratum:
  ``u_k = (k + U_k) / N``, ``U_k ~ U[0, 1)`` i.i.d. Never noisier than multinomial.
* ``systematic`` (Kitagawa 1996; Carpenter, Clifford & Fearnhead 1999) — one shared offset:
  ``u_k = (k + U) / N``, a single ``U ~ U[0, 1)``. The points are exactly ``1/N`` apart, so
  particle ``i`` receives ``floor(N w_i)`` or ``ceil(N w_i)`` copies — the least count noise
  per particle of all schemes, at one random number per resampling.
* ``residual`` (Liu & Chen 1998) — ``floor(N w_i)`` deterministic copies, then the remaining
  ``R = N - sum_i floor(N w_i)`` slots by multinomial sampling from the *residual* weights
  ``N w_i - floor(N w_i)`` (normalised by ``R``). Unbiased; noisier than systematic.
  Note: filterpy's ``residual_resample`` computes the residual as ``w_i - floor(N w_i)``
  (subtracting the copies from the weights instead of from ``N w_i``); those values can be
  negative, so its remainder is not drawn from the residual distribution and the scheme is
  biased (``tests/test_resampling.py`` shows it). filterpy's schemes also draw from numpy's
  global random state, so they cannot be seeded per filter; none is used here.
* ``rsr`` — **residual systematic resampling** of Bolić, Djurić & Hong (2004). The paper GRR
  comes from calls it "residual stratified resampling" and cites Bolić et al.; the algorithm
  there, implemented here, is the *systematic* one: a single uniform
  ``ΔU ~ U[0, 1/N)`` and one pass over the particles::

      for m in 1..N:
          r_m = floor(N (w_m - ΔU)) + 1      # copies of particle m
          ΔU  = ΔU + r_m / N - w_m

  It needs no cumulative sum and no search, which suited Bolić's hardware.

RSR as a cumulative form (how ``rsr`` is vectorised)
----------------------------------------------------
Let ``R_m = r_1 + .. + r_m`` and ``C_m = w_1 + .. + w_m``. Unrolling the update,
``ΔU_{m-1} = ΔU_0 + R_{m-1} / N - C_{m-1}``, hence (``R_{m-1}`` being an integer)::

    r_m = floor(N w_m - N ΔU_0 - R_{m-1} + N C_{m-1}) + 1
        = floor(N C_m - V) + 1 - R_{m-1},            V = N ΔU_0 in [0, 1)
    =>  R_m = floor(N C_m - V) + 1 = #{k >= 0 : (k + V) / N <= C_m}.

So RSR is systematic resampling with offset ``V``: the counts are
``N_m = floor(N C_m - V) - floor(N C_{m-1} - V)``, which is ``floor(N w_m)`` or
``ceil(N w_m)`` (``floor(a) - floor(b)`` always lies in ``{floor(a-b), ceil(a-b)}``). The
module computes ``R_m`` from the cumulative weights in one compiled pass (numba, no Python
loop); the counts are the differences of ``R`` and the indices ``repeat(arange(N), counts)``.

*The edge ``ΔU = 0``.* With ``V = 0`` the recursion starts from ``R_0 = floor(0) + 1 = 1``: a
first particle of weight 0 gets a copy and the total becomes ``N + 1``. The offset here is
drawn as ``V = 1 - u`` with ``u = rng.random()`` in ``[0, 1)``, i.e. ``ΔU`` in ``(0, 1/N]``;
this differs from ``U[0, 1/N)`` only on a null set and makes ``R_0 = 0`` and ``R_N = N`` exact.

*Floating point.* ``C`` is divided by its last element so that ``C_N`` is exactly ``1``; the
running totals are clipped to ``[0, N]`` and the last one is set to ``N``, so the total is
always exactly ``N`` even where ``N - V`` rounds up. A particle of weight 0 never gets a copy
in any scheme (its ``C_m`` equals ``C_{m-1}`` bit for bit). The floor/ceil property holds
exactly in real arithmetic; in floating point a count can move by one only when ``N C_m - V``
falls within rounding distance (~1e-16 relative) of an integer, an event of probability
~1e-15 per resampling.

Output size
-----------
The functions take ``n_out`` (``M``, default ``N``): ``M`` draws from the same weights, counts
in ``{floor(M w), ceil(M w)}`` for ``rsr``/``systematic``. GRR uses ``rsr`` with
``M = N - reserved`` (see :mod:`filters.grr`).

Interface
---------
Every scheme keeps one contract (:class:`Resampler`)::

    result = scheme.resample(weights, rng, poses=None)   # -> ResampleResult
    result.indices   # (N,) intp ancestor indices in [0, N), ascending

``weights`` is ``(N,)`` float, non-negative, finite, summing to 1 within ``WEIGHT_SUM_TOL``
(they are renormalised by their sum); ``rng`` a ``numpy.random.Generator``, the only randomness
a scheme may use; ``poses`` ``(N, 3)`` particle poses, needed only by geometric schemes
(``grr``). Schemes are looked up by name in :mod:`filters.registry` (which sits above this
module: this module imports nothing from it): ``get_resampler(name, **params)``;
``resample(name, weights, rng, poses=None, **params)`` is the one-call form returning only the
indices (both also ``filters.get_resampler`` / ``filters.resample``).

References
----------
* M. Bolić, P. M. Djurić, S. Hong, "Resampling algorithms for particle filters: a computational
  complexity perspective", EURASIP J. Applied Signal Processing, 2004.
* R. Douc, O. Cappé, E. Moulines, "Comparison of resampling schemes for particle filtering",
  ISPA 2005.
* J. S. Liu, R. Chen, "Sequential Monte Carlo methods for dynamic systems", JASA 93, 1998.
* G. Kitagawa, "Monte Carlo filter and smoother for non-Gaussian nonlinear state space
  models", J. Comput. Graph. Stat. 5, 1996.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, cast, runtime_checkable

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from filters.belief import GrrSelection

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

WEIGHT_SUM_TOL = 1e-6
"""Accepted ``|sum(weights) - 1|``; the schemes renormalise by the sum."""

CLASSIC_SCHEMES: tuple[str, ...] = ("rsr", "systematic", "stratified", "multinomial", "residual")


@dataclass(frozen=True)
class ResampleResult:
    """Output of one resampling: ``indices (N,)`` and, for GRR, what it selected."""

    indices: IntArray
    grr: GrrSelection | None = None


@runtime_checkable
class Resampler(Protocol):
    """A resampling scheme: ``name``, ``needs_poses`` and ``resample(weights, rng, poses=None)``.

    ``name`` and ``needs_poses`` may be plain (class) attributes or read-only properties.
    """

    @property
    def name(self) -> str:
        """The scheme's registry name."""
        ...

    @property
    def needs_poses(self) -> bool:
        """Whether ``resample`` requires the ``(N, 3)`` particle poses."""
        ...

    def resample(
        self, weights: FloatArray, rng: np.random.Generator, poses: FloatArray | None = None
    ) -> ResampleResult:
        """Map normalised ``weights (N,)`` to ``N`` ancestor indices."""
        ...


ResamplerFactory = Callable[..., Resampler]


# ---------------------------------------------------------------------------------------------
# Validation


def _real_array(name: str, value: ArrayLike) -> FloatArray:
    """``value`` as float64; ``TypeError`` unless its dtype is float or integer (a bool,
    complex — whose imaginary part a cast drops —, string or object array is not weights)."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a real numeric array: {exc}") from None
    if raw.dtype.kind not in "fiu":
        raise TypeError(
            f"{name} must be a real numeric array (float or integer), got dtype {raw.dtype}"
        )
    out: FloatArray = raw.astype(np.float64, copy=False)
    return out


def check_weights(weights: ArrayLike) -> FloatArray:
    """Validated ``(N,)`` float64 weights, renormalised by their sum (never modify the result:
    it is the input itself when that is float64 and sums to exactly 1).

    Raises ``ValueError`` naming the problem: shape other than ``(N,)`` with ``N >= 1``,
    non-finite or negative entries, or a sum farther than :data:`WEIGHT_SUM_TOL` from 1;
    ``TypeError`` for non-numeric input.
    """
    w = _real_array("weights", weights)
    if w.ndim != 1 or w.shape[0] == 0:
        raise ValueError(f"weights must have shape (N,) with N >= 1, got {w.shape}")
    # fast path: entries in [0, 1 + tol] (NaN fails the comparisons; no overflow in the sum),
    # sum within tolerance
    if float(w.min()) >= 0.0 and float(w.max()) <= 1.0 + WEIGHT_SUM_TOL:
        total = float(w.sum())
        if abs(total - 1.0) <= WEIGHT_SUM_TOL:
            return w if total == 1.0 else w / total
    if not np.all(np.isfinite(w)):
        i = int(np.flatnonzero(~np.isfinite(w))[0])
        raise ValueError(f"weights must be finite; weights[{i}] = {w[i]}")
    if np.any(w < 0):
        i = int(np.argmin(w))
        raise ValueError(f"weights must be non-negative; weights[{i}] = {w[i]}")
    with np.errstate(over="ignore"):
        total = float(w.sum())
    raise ValueError(
        f"weights must sum to 1 (within {WEIGHT_SUM_TOL:g}), got sum {total!r}; "
        "normalise them first (e.g. filters.normalize_log_weights)"
    )


def check_rng(rng: object) -> np.random.Generator:
    """``rng`` itself if it is a ``numpy.random.Generator``, else ``TypeError``."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError(
            f"rng must be a numpy.random.Generator (np.random.default_rng(seed)), "
            f"got {type(rng).__name__}"
        )
    return rng


def check_n_out(n_out: object, default: int) -> int:
    """``n_out`` as an int ``>= 0`` (``None`` gives ``default``)."""
    if n_out is None:
        return default
    if isinstance(n_out, bool) or not isinstance(n_out, numbers.Integral):
        raise TypeError(f"n_out must be an integer, got {type(n_out).__name__} {n_out!r}")
    if int(n_out) < 0:
        raise ValueError(f"n_out must be >= 0, got {n_out}")
    return int(n_out)


def check_poses(poses: object, n: int) -> FloatArray:
    """Finite ``(n, 3)`` float64 particle poses ``(x [m], y [m], theta [rad])``."""
    if poses is None:
        raise ValueError(f"this resampler needs the particle poses, an (N, 3) array (N = {n})")
    p = _real_array("poses", cast(ArrayLike, poses))
    if p.shape != (n, 3):
        raise ValueError(f"poses must have shape (N, 3) = ({n}, 3) to match weights, got {p.shape}")
    if not np.all(np.isfinite(p)):
        row = int(np.flatnonzero(~np.all(np.isfinite(p), axis=1))[0])
        raise ValueError(f"poses must be finite; poses[{row}] = {p[row].tolist()}")
    return p


def check_indices(indices: ArrayLike, n: int, who: str) -> IntArray:
    """Validate a scheme's output: ``(n,)`` integers in ``[0, n)``, returned as intp."""
    arr = np.asarray(indices)
    if arr.shape != (n,):
        raise ValueError(f"resampler {who!r} returned shape {arr.shape}, expected ({n},)")
    if arr.dtype.kind not in "iu":
        raise ValueError(f"resampler {who!r} returned {arr.dtype} indices, expected integers")
    if n and (arr.min() < 0 or arr.max() >= n):
        raise ValueError(f"resampler {who!r} returned indices outside [0, {n})")
    return arr.astype(np.intp, copy=False)


# ---------------------------------------------------------------------------------------------
# Kernels (validated, normalised ``w``; no checks)


def _cdf(w: FloatArray) -> FloatArray:
    """Cumulative sums with the last element exactly 1 (division is monotone, so order holds)."""
    c = np.cumsum(w)
    c /= c[-1]
    return c


def _last_positive(w: FloatArray) -> int:
    return int(w.shape[0] - 1 - np.argmax(w[::-1] > 0))


def _inverse_cdf(w: FloatArray, u: FloatArray) -> IntArray:
    """Particle ``i`` with ``C_{i-1} <= u < C_i`` for each point ``u`` in ``[0, 1]``.

    ``side="right"`` skips zero-weight particles; a point that rounded to 1.0 maps to the last
    particle of positive weight.
    """
    idx = np.searchsorted(_cdf(w), u, side="right")
    np.minimum(idx, _last_positive(w), out=idx)
    return idx.astype(np.intp, copy=False)


def _counts_to_indices(counts: IntArray) -> IntArray:
    return np.repeat(np.arange(counts.shape[0], dtype=np.intp), counts)


@numba.njit(cache=True, nogil=True)
def _rsr_counts(w: FloatArray, n_out: int, v: float) -> IntArray:
    """RSR copy counts for offset ``v = n_out * ΔU`` in ``(0, 1]`` (cumulative form, compiled).

    ``R_m = min(floor(M C_m - v) + 1, M)`` with ``C`` the cumulative weights normalised so that
    ``C_N = 1`` exactly, ``R_N = M``; the counts are the differences of ``R``. (``R_m >= 0``
    since ``M C_m >= 0`` and ``v <= 1``.)
    """
    n = w.shape[0]
    c = np.empty(n)
    acc = 0.0
    for i in range(n):
        acc += w[i]
        c[i] = acc
    last = c[n - 1]
    counts = np.empty(n, dtype=np.intp)
    prev = 0
    for i in range(n):
        t = math.floor(c[i] / last * n_out - v) + 1
        if t > n_out or i == n - 1:
            t = n_out
        counts[i] = t - prev
        prev = t
    return counts


def _rsr_draw(w: FloatArray, n_out: int, rng: np.random.Generator) -> IntArray:
    """RSR counts; consumes exactly one uniform (also when ``n_out == 0``)."""
    v = 1.0 - rng.random()
    return _rsr_counts(w, n_out, v)


def _systematic_draw(w: FloatArray, n_out: int, rng: np.random.Generator) -> IntArray:
    u = rng.random()
    return _inverse_cdf(w, (np.arange(n_out) + u) / n_out) if n_out else _empty()


def _stratified_draw(w: FloatArray, n_out: int, rng: np.random.Generator) -> IntArray:
    u = rng.random(n_out)
    return _inverse_cdf(w, (np.arange(n_out) + u) / n_out) if n_out else _empty()


def _multinomial_draw(w: FloatArray, n_out: int, rng: np.random.Generator) -> IntArray:
    return _inverse_cdf(w, np.sort(rng.random(n_out)))


def _residual_draw(w: FloatArray, n_out: int, rng: np.random.Generator) -> IntArray:
    scaled = n_out * w
    base = np.floor(scaled)
    counts = base.astype(np.intp)
    # sum(base) <= sum(n_out w) = n_out up to rounding ~(N + 1) ulp, so rest >= 0 (N n_out << 2^52)
    rest = n_out - int(counts.sum())
    if rest > 0:
        residual = scaled - base
        extra = _inverse_cdf(residual, rng.random(rest))
        counts += np.bincount(extra, minlength=w.shape[0])
    return _counts_to_indices(counts)


def _empty() -> IntArray:
    return np.zeros(0, dtype=np.intp)


def _repeat_counts(draw: Callable[[FloatArray, int, np.random.Generator], IntArray]) -> Callable[
    [FloatArray, int, np.random.Generator], IntArray
]:
    def counts(w: FloatArray, n_out: int, rng: np.random.Generator) -> IntArray:
        return np.bincount(draw(w, n_out, rng), minlength=w.shape[0]).astype(np.intp)

    return counts


#: Copy counts ``(N,)`` summing to ``n_out`` of each classic scheme, ``fn(w, n_out, rng)`` on
#: validated normalised weights; consumes the generator exactly as the scheme's resampler does
#: for ``n_out`` draws, so ``np.repeat(arange(N), fn(w, N, rng))`` equals its indices bit for
#: bit. GRR draws its non-reserved slots with these (:class:`filters.grr.GrrResampler` ``base``).
SCHEME_COUNTS: dict[str, Callable[[FloatArray, int, np.random.Generator], IntArray]] = {
    "rsr": _rsr_draw,
    "systematic": _repeat_counts(_systematic_draw),
    "stratified": _repeat_counts(_stratified_draw),
    "multinomial": _repeat_counts(_multinomial_draw),
    "residual": _repeat_counts(_residual_draw),
}


# ---------------------------------------------------------------------------------------------
# Public functional forms


def rsr_counts(weights: ArrayLike, delta_u: float, n_out: int | None = None) -> IntArray:
    """Deterministic RSR copy counts ``(N,)`` for a given ``ΔU`` in ``(0, 1/M]``, ``M = n_out``.

    Counts are ``floor(M w)`` or ``ceil(M w)`` and sum to ``M`` (module docstring). ``ΔU = 0``
    (Bolić's closed end) is rejected: it would give ``M + 1`` copies in exact arithmetic.
    """
    w = check_weights(weights)
    m = check_n_out(n_out, w.shape[0])
    if isinstance(delta_u, bool) or not isinstance(delta_u, numbers.Real):
        raise TypeError(f"delta_u must be a real number, got {type(delta_u).__name__} {delta_u!r}")
    du = float(delta_u)
    upper = 1.0 / m if m else 1.0
    if not 0.0 < du <= upper:
        raise ValueError(f"delta_u must be in (0, 1/M] = (0, {upper:g}], got {delta_u!r}")
    return _rsr_counts(w, m, min(m * du, 1.0) if m else 1.0)


def copy_counts(indices: ArrayLike, n: int) -> IntArray:
    """How many copies of each of ``n`` particles the ancestor ``indices`` make, ``(n,)``.

    ``indices`` must be a 1-D integer array with values in ``[0, n)`` (``ValueError`` /
    ``TypeError`` otherwise: an index outside would lengthen the output, a float index would
    be truncated)."""
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or int(n) < 0:
        raise ValueError(f"n must be an integer >= 0, got {n!r}")
    raw = np.asarray(indices)
    if raw.ndim != 1:
        raise ValueError(f"indices must have shape (M,), got {raw.shape}")
    if raw.size and raw.dtype.kind not in "iu":
        raise TypeError(f"indices must be integers, got dtype {raw.dtype}")
    idx = raw.astype(np.intp, copy=False)
    if idx.size and (int(idx.min()) < 0 or int(idx.max()) >= int(n)):
        bad = int(np.flatnonzero((idx < 0) | (idx >= int(n)))[0])
        raise ValueError(f"indices must lie in [0, {int(n)}); indices[{bad}] = {int(idx[bad])}")
    return np.bincount(idx, minlength=int(n)).astype(np.intp)


def rsr(weights: ArrayLike, rng: np.random.Generator, n_out: int | None = None) -> IntArray:
    """Residual systematic resampling (Bolić): ``(M,)`` ascending indices, one uniform."""
    w = check_weights(weights)
    m = check_n_out(n_out, w.shape[0])
    return _counts_to_indices(_rsr_draw(w, m, check_rng(rng)))


def systematic(weights: ArrayLike, rng: np.random.Generator, n_out: int | None = None) -> IntArray:
    """Systematic resampling: points ``(k + U) / M``; ``(M,)`` ascending indices."""
    w = check_weights(weights)
    m = check_n_out(n_out, w.shape[0])
    return _systematic_draw(w, m, check_rng(rng))


def stratified(weights: ArrayLike, rng: np.random.Generator, n_out: int | None = None) -> IntArray:
    """Stratified resampling: points ``(k + U_k) / M``; ``(M,)`` ascending indices."""
    w = check_weights(weights)
    m = check_n_out(n_out, w.shape[0])
    return _stratified_draw(w, m, check_rng(rng))


def multinomial(weights: ArrayLike, rng: np.random.Generator, n_out: int | None = None) -> IntArray:
    """Multinomial resampling: ``M`` i.i.d. draws; ``(M,)`` ascending indices."""
    w = check_weights(weights)
    m = check_n_out(n_out, w.shape[0])
    return _multinomial_draw(w, m, check_rng(rng))


def residual(weights: ArrayLike, rng: np.random.Generator, n_out: int | None = None) -> IntArray:
    """Residual resampling (Liu & Chen): ``floor(M w)`` copies + multinomial on ``M w - floor``."""
    w = check_weights(weights)
    m = check_n_out(n_out, w.shape[0])
    return _residual_draw(w, m, check_rng(rng))


# ---------------------------------------------------------------------------------------------
# Resampler objects


class _ClassicResampler:
    """Base of the weight-only schemes (``needs_poses = False``; ``poses`` is ignored)."""

    name = "classic"
    needs_poses = False

    def _draw(self, w: FloatArray, n_out: int, rng: np.random.Generator) -> IntArray:
        raise NotImplementedError

    def resample(
        self, weights: FloatArray, rng: np.random.Generator, poses: FloatArray | None = None
    ) -> ResampleResult:
        """``(N,)`` ascending ancestor indices for normalised ``weights (N,)``."""
        w = check_weights(weights)
        return ResampleResult(self._draw(w, w.shape[0], check_rng(rng)))

    def resample_unchecked(
        self, weights: FloatArray, rng: np.random.Generator, poses: FloatArray | None = None
    ) -> ResampleResult:
        """:meth:`resample` without input validation, for callers that guarantee float64
        weights ``(N,)`` that are finite, non-negative and sum to 1 (the filters)."""
        return ResampleResult(self._draw(weights, weights.shape[0], rng))

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class RsrResampler(_ClassicResampler):
    """``rsr``: Bolić's residual *systematic* resampling (one uniform ``ΔU``); no parameters."""

    name = "rsr"

    def _draw(self, w: FloatArray, n_out: int, rng: np.random.Generator) -> IntArray:
        return _counts_to_indices(_rsr_draw(w, n_out, rng))


class SystematicResampler(_ClassicResampler):
    """``systematic``: one offset ``U``, points ``(k + U) / N``; no parameters."""

    name = "systematic"

    def _draw(self, w: FloatArray, n_out: int, rng: np.random.Generator) -> IntArray:
        return _systematic_draw(w, n_out, rng)


class StratifiedResampler(_ClassicResampler):
    """``stratified``: one uniform per stratum ``[k/N, (k+1)/N)``; no parameters."""

    name = "stratified"

    def _draw(self, w: FloatArray, n_out: int, rng: np.random.Generator) -> IntArray:
        return _stratified_draw(w, n_out, rng)


class MultinomialResampler(_ClassicResampler):
    """``multinomial``: ``N`` i.i.d. draws from the weights; no parameters."""

    name = "multinomial"

    def _draw(self, w: FloatArray, n_out: int, rng: np.random.Generator) -> IntArray:
        return _multinomial_draw(w, n_out, rng)


class ResidualResampler(_ClassicResampler):
    """``residual``: ``floor(N w)`` copies, multinomial on the residual ``N w - floor(N w)``."""

    name = "residual"

    def _draw(self, w: FloatArray, n_out: int, rng: np.random.Generator) -> IntArray:
        return _residual_draw(w, n_out, rng)
