"""Compiled FastSLAM kernels (numba): the hot path of :mod:`filters.fastslam`.

Each kernel runs over all particles × observations of one step in compiled loops — no Python
loop over particles and none of numpy's per-call overhead, which dominates for the tiny (2×2, 3×3)
matrices of FastSLAM. Randomness never enters a kernel: the standard-normal draws come from the
filter's ``numpy.random.Generator`` and are passed in, so results are reproducible bit for bit and
independent of the compiler.

Conventions: poses ``(N, 3)`` ``(x [m], y [m], theta [rad])``; landmark means ``(N, F, 2)`` and
covariances ``(N, F, 2, 2)``; observations ``ids (k,)`` with ``z (k, 2)`` ``(range [m], bearing
[rad])``; ``R`` the ``(2, 2)`` observation covariance; motion ``model`` 0 = bicycle
(``(V, G)``, wheelbase ``wb``), 1 = unicycle (``(v, omega)``), as in :mod:`filters.motion`.
The math is spelled out in the :mod:`filters.fastslam` module docstring.

Every per-particle formula is written once, on scalars (the ``_..._s`` helpers: a 3×3 matrix is
nine floats, a pose three), and the loops over particles call those: a particle's state stays in
registers and no array view is created per helper call, which had cost more than the arithmetic
(issue 12: the FastSLAM 2.0 proposal of N = 50 particles with two observations went from about
24 to 9 µs). The rewrite kept the order of every floating-point operation, so results equal the
earlier array-based kernels' bit for bit (compared on random inputs when it was made; the
recorded references of ``tests/data`` still reproduce). ``tests/test_kernels_scalar.py``
checks the kernels against a plain matrix formulation and the fused
:func:`fs2_propose_sample` against its parts.

The loops over particles read the arrays themselves (:func:`_priors`, :func:`_refine`) and
pass the per-particle helpers scalars and tuples only: every array argument of a numba call
costs two atomic reference-count operations, and per particle they had taken 8% of the
vector env's step at K = 32 (round 16, ``docs/vector_env.md``; the same bits as before, but
for the sign of a NaN that a NaN input produces).

Round 19: the hot loops over particles are vectorised by LLVM (8 particles per AVX-512
instruction). :func:`_priors`, :func:`_refine`, :func:`fuse` and the sampling of
:func:`fs2_propose_sample` run over blocks of :data:`_BLOCK` particles, the observations
outside and the particles inside. A vectorised loop reads and writes only fixed-width scratch
(rows of ``_BLOCK`` columns, padded to whole vectors by :func:`_pad_lanes`); separate simple
loops copy the ``(N, ...)`` arrays in and out (reading them inside the arithmetic loop made
LLVM fall back to gathers or scalar code: the priors ran 3x slower so). The priors and
proposals are ``(12, N)`` and ``(9, N)``, a row per quantity. What kept the loops scalar, and
what replaced it:

- the C library's ``atan2``, ``sin`` and ``cos``, opaque calls: :func:`filters.angles.atan2`
  and :func:`filters.angles.sincos`, arithmetic within 2 ulp of them (the change of
  bits; the recorded references of ``tests/data`` still reproduce to their 1e-9, every
  resampling decision the same);
- ``_wrap``'s float modulo: a floor, the same bits for the angles the kernels meet;
- logarithms: the Gaussians' terms are computed in the vectorised loop
  (:func:`_chol3_quad_s`) and their logarithms in a loop of their own; the map update
  multiplies its innovation determinants (:func:`_scaled_product`) and takes one logarithm
  per particle instead of one per observation;
- numba's ZeroDivisionError checks (``error_model="numpy"``: IEEE results, which the
  non-finite check then drops) and negative-index wraparound (unsigned particle indices);
- helpers LLVM would not inline (``inline="always"`` on those the loops call).

Every particle gets the scalar helpers' arithmetic in the same order, so a block equals one
particle at a time bit for bit (``tests/test_kernels_vectorised.py``; the map update's
log-likelihood to rounding, being one logarithm of a product).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from filters.angles import atan2, sincos

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
Tuple4 = tuple[float, float, float, float]
Tuple9 = tuple[float, float, float, float, float, float, float, float, float]

BICYCLE = 0
UNICYCLE = 1
_LOG_2PI = math.log(2.0 * math.pi)

_jit = numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")
#: Helpers called in the loops over particles that LLVM must vectorise: inlined by numba
#: (LLVM's own inliner leaves them out of line, being too large, and a call stops the loop).
_jit_inline = numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy",
                         inline="always")
#: Particles per block of the vectorised loops (their scratch has this fixed width, so LLVM
#: knows the distance between its rows).
_BLOCK = 64
#: Lanes the vectorised loops are padded to (a whole number of AVX-512 vectors of doubles),
#: so that no particle of a block is left to a scalar remainder loop.
_LANES = 8


@_jit
def _padded(nb: int) -> int:
    """``nb`` rounded up to a whole number of :data:`_LANES`."""
    return (nb + _LANES - 1) // _LANES * _LANES


@_jit_inline
def _pad_lanes(scratch: FloatArray, nb: int, nbp: int) -> None:
    """Columns ``nb .. nbp - 1`` of a block's scratch ``(rows, _BLOCK)`` become copies of
    column 0 (a real particle), so the padded lanes compute finite values that are never
    read back."""
    for i in range(scratch.shape[0]):
        for j in range(nb, nbp):
            scratch[i, j] = scratch[i, 0]


@_jit
def _wrap(a: float) -> float:
    x = a + math.pi
    if 0.0 < x < 2.0 * math.pi:
        # the common case, without the float modulo (which returns x itself here): same bits
        return x - math.pi
    # the rare case, branch-free so that loops calling this vectorise: the same bits as
    # Python's ``x % (2 pi)`` for -4 pi <= x < 6 pi, i.e. |a| < 5 pi (both round the same
    # exact value once there); np.floor, not math.floor (an int64 in numba, undefined for
    # huge x). Beyond about 1e15 rad the product 2 pi k has lost the angle: NaN, which the
    # filters report as a non-finite particle, rather than a finite value out of range.
    r = x - 2.0 * math.pi * float(np.floor(x / (2.0 * math.pi))) - math.pi
    return r if abs(r) <= 4.0 else math.nan


# ---------------------------------------------------------------------------------------------
# Scalar forms. Every per-particle formula below is written once, on scalars: a 3×3 matrix is
# nine (or, when symmetric, six) floats and a pose three, so the compiled loops keep a
# particle's state in registers and create no array views (an array view per helper call
# cost more than the arithmetic itself: issue 12). The array-argument helpers after them
# (``_inv3``, ``landmark_terms``, ``add_information``, ...) are thin wrappers kept for the
# ML-association kernels; they run the same scalar code, so every path does the same
# arithmetic, operation for operation.


@_jit
def _motion_angle(th: float, g: float, dt: float, model: int) -> float:
    """The angle whose cosine and sine move the pose: ``g + th`` (bicycle: steering plus
    heading) or ``th + g dt / 2`` (unicycle: the mid-step heading)."""
    return g + th if model == BICYCLE else th + 0.5 * g * dt


@_jit
def _predict_s(
    x: float, y: float, th: float, v: float, g: float, dt: float, wb: float, model: int,
    ca: float, sa: float, sg: float, cg: float,
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """Next pose and the control Jacobian ``Gu (3, 2)``, row by row:
    ``(x', y', th', gu00, gu01, gu10, gu11, gu20, gu21)``, given ``(ca, sa)``, the cosine and
    sine of :func:`_motion_angle`, and (bicycle) ``(sg, cg)`` those of the steering angle
    ``g`` (the same for every particle, so the caller computes them once)."""
    if model == BICYCLE:
        return (
            x + v * dt * ca, y + v * dt * sa, _wrap(th + v * dt * sg / wb),
            dt * ca, -v * dt * sa, dt * sa, v * dt * ca, dt * sg / wb, v * dt * cg / wb,
        )
    return (
        x + v * dt * ca, y + v * dt * sa, _wrap(th + g * dt),
        dt * ca, -0.5 * v * dt * dt * sa, dt * sa, 0.5 * v * dt * dt * ca, 0.0, dt,
    )


@_jit
def _gqg(
    acc: float, gi0: float, gi1: float, gj0: float, gj1: float, q: Tuple4
) -> float:
    """``acc + sum_ab Gu[i, a] Q[a, b] Gu[j, b]``, the terms added one by one (a, b in order;
    ``q = (Q00, Q01, Q10, Q11)``)."""
    acc += gi0 * q[0] * gj0
    acc += gi0 * q[1] * gj1
    acc += gi1 * q[2] * gj0
    acc += gi1 * q[3] * gj1
    return acc


@_jit_inline
def _prior_s(
    x: float, y: float, th: float, carry: bool, pv_prev: Tuple9, v: float, g: float,
    dt: float, wb: float, model: int, q: Tuple4, floor: Tuple9, sg: float, cg: float,
) -> tuple[float, float, float, float, float, float, float, float, float, float, float, float]:
    """One control step of a particle's Gaussian pose prior: ``(x', y', th', P00, P01, P02,
    P10, ..., P22)`` with ``(x', y', th') = f(pose, u)`` and ``P = [Gx pv_prev Gx^T] + Gu Q
    Gu^T + floor`` (Jacobians at the pose; the bracket, symmetrised, only if ``carry``).
    Matrices are row-major tuples (:func:`_priors` builds them): ``pv_prev`` the particle's
    carried covariance (not read unless ``carry``), ``q`` the control covariance ``Q``,
    ``floor`` the pose floor. With ``pv_prev = 0`` the result equals ``carry=False`` bit for
    bit (adding exact zeros). ``(sg, cg)``: ``sin g``, ``cos g`` of the control
    (:func:`_predict_s`). Tuples, not arrays: a numba array argument costs two atomic
    reference-count operations per call (``docs/vector_env.md``, round 16)."""
    sa, ca = sincos(_motion_angle(th, g, dt, model))
    xn, yn, tn, u00, u01, u10, u11, u20, u21 = _predict_s(
        x, y, th, v, g, dt, wb, model, ca, sa, sg, cg
    )
    c00 = c01 = c02 = c10 = c11 = c12 = c20 = c21 = c22 = 0.0
    if carry:
        # the pose Jacobian Gx: the identity but d x' / d th and d y' / d th
        g02, g12 = -v * dt * sa, v * dt * ca
        p00, p01, p02, p10, p11, p12, p20, p21, p22 = pv_prev
        # A = Gx P: rows 0, 1 of P gain g * row 2
        a00, a01, a02 = p00 + g02 * p20, p01 + g02 * p21, p02 + g02 * p22
        a10, a11, a12 = p10 + g12 * p20, p11 + g12 * p21, p12 + g12 * p22
        # C = A Gx^T: columns 0, 1 gain g * column 2
        c00, c01, c02 = a00 + g02 * a02, a01 + g12 * a02, a02
        c10, c11, c12 = a10 + g02 * a12, a11 + g12 * a12, a12
        c20, c21, c22 = p20 + g02 * p22, p21 + g12 * p22, p22
    b00, b01, b02, b10, b11, b12, b20, b21, b22 = floor
    if carry:
        b00 += 0.5 * (c00 + c00)
        b01 += 0.5 * (c01 + c10)
        b02 += 0.5 * (c02 + c20)
        b10 += 0.5 * (c10 + c01)
        b11 += 0.5 * (c11 + c11)
        b12 += 0.5 * (c12 + c21)
        b20 += 0.5 * (c20 + c02)
        b21 += 0.5 * (c21 + c12)
        b22 += 0.5 * (c22 + c22)
    return (
        xn, yn, tn,
        _gqg(b00, u00, u01, u00, u01, q), _gqg(b01, u00, u01, u10, u11, q),
        _gqg(b02, u00, u01, u20, u21, q),
        _gqg(b10, u10, u11, u00, u01, q), _gqg(b11, u10, u11, u10, u11, q),
        _gqg(b12, u10, u11, u20, u21, q),
        _gqg(b20, u20, u21, u00, u01, q), _gqg(b21, u20, u21, u10, u11, q),
        _gqg(b22, u20, u21, u20, u21, q),
    )  # fmt: skip


@_jit
def _inv3s(
    m00: float, m01: float, m02: float, m10: float, m11: float, m12: float, m20: float,
    m21: float, m22: float,
) -> tuple[float, float, float, float, float, float]:
    """Inverse of a 3×3 matrix (symmetrised first) by the adjugate: ``(i00, i01, i02, i11,
    i12, i22)`` of the symmetric result; all NaN if it is singular (a zero determinant, e.g.
    a pose prior whose ``Gu Q Gu^T`` dwarfs the floor), so that the particle is dropped as
    non-finite rather than the step failing."""
    a, b, c = m00, 0.5 * (m01 + m10), 0.5 * (m02 + m20)
    d, e, f = m11, 0.5 * (m12 + m21), m22
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    det = a * c00 + b * c01 + c * c02
    if det == 0.0:
        nan = math.nan
        return nan, nan, nan, nan, nan, nan
    return (
        c00 / det, c01 / det, c02 / det, (a * f - c * c) / det, (b * c - a * e) / det,
        (a * d - b * b) / det,
    )


@_jit_inline
def _chol3s(
    m00: float, m01: float, m02: float, m11: float, m12: float, m22: float
) -> tuple[float, float, float, float, float, float]:
    """Lower Cholesky factor ``(l00, l10, l20, l11, l21, l22)`` of a symmetric 3×3 matrix
    given by its upper triangle (NaN where not positive definite)."""
    l00 = math.sqrt(m00) if m00 > 0 else math.nan
    l10 = m01 / l00
    l20 = m02 / l00
    r = m11 - l10 * l10
    l11 = math.sqrt(r) if r > 0 else math.nan
    l21 = (m12 - l20 * l10) / l11
    r = m22 - l20 * l20 - l21 * l21
    l22 = math.sqrt(r) if r > 0 else math.nan
    return l00, l10, l20, l11, l21, l22


@_jit_inline
def _chol3_quad_s(
    l00: float, l10: float, l20: float, l11: float, l21: float, l22: float, d0: float,
    d1: float, d2: float,
) -> tuple[float, float]:
    """``(d^T (L L^T)^-1 d, l00 l11 l22)``: the two terms of ``log N(d; 0, L L^T)``
    before its logarithm (so that a loop calling this vectorises)."""
    y0 = d0 / l00
    y1 = (d1 - l10 * y0) / l11
    y2 = (d2 - l20 * y0 - l21 * y1) / l22
    return y0 * y0 + y1 * y1 + y2 * y2, l00 * l11 * l22


@_jit
def _gauss3_logpdf(quad: float, diag: float) -> float:
    """``log N(d; 0, L L^T)`` from :func:`_chol3_quad_s`'s terms."""
    return -0.5 * quad - math.log(diag) - 1.5 * _LOG_2PI


@_jit_inline
def _terms_s(
    mx: float, my: float, pa: float, pb: float, pc: float, x: float, y: float, th: float,
    z0: float, z1: float, r00: float, r01: float, r11: float,
) -> tuple[float, float, float, float, float, float, float, float, float, float, float, float,
           float]:
    """:func:`landmark_terms` on scalars: the landmark covariance ``(pa, pb, pc)`` (``pb`` the
    symmetrised off-diagonal) and ``R`` as ``(r00, r01, r11)`` likewise."""
    dx = mx - x
    dy = my - y
    d2 = dx * dx + dy * dy
    d = math.sqrt(d2)
    f00, f01, f10, f11 = dx / d, dy / d, -dy / d2, dx / d2
    v0 = z0 - d
    v1 = _wrap(z1 - _wrap(atan2(dy, dx) - th))
    m00 = pa * f00 + pb * f01
    m01 = pa * f10 + pb * f11
    m10 = pb * f00 + pc * f01
    m11 = pb * f10 + pc * f11
    s00 = f00 * m00 + f01 * m10 + r00
    s01 = f00 * m01 + f01 * m11 + r01
    s11 = f10 * m01 + f11 * m11 + r11
    return v0, v1, f00, f01, f10, f11, m00, m01, m10, m11, s00, s01, s11


@_jit
def _information_s(
    v0: float, v1: float, f00: float, f01: float, f10: float, f11: float, s00: float,
    s01: float, s11: float,
) -> tuple[float, float, float, float, float, float, float, float, float, float, float, float]:
    """One observation's ``Hv^T S^-1 Hv`` (row by row, 9 entries) and ``Hv^T S^-1 v`` (3):
    the terms :func:`add_information` adds, with ``Hv = [-Hf | (0, -1)^T]``."""
    det = s00 * s11 - s01 * s01
    g00, g01, g11 = s11 / det, -s01 / det, s00 / det
    h00, h01, h02 = -f00, -f01, 0.0
    h10, h11, h12 = -f10, -f11, -1.0
    w0 = g00 * v0 + g01 * v1
    w1 = g01 * v0 + g11 * v1
    a0, b0 = g00 * h00 + g01 * h10, g01 * h00 + g11 * h10
    a1, b1 = g00 * h01 + g01 * h11, g01 * h01 + g11 * h11
    a2, b2 = g00 * h02 + g01 * h12, g01 * h02 + g11 * h12
    return (
        a0 * h00 + b0 * h10, a0 * h01 + b0 * h11, a0 * h02 + b0 * h12,
        a1 * h00 + b1 * h10, a1 * h01 + b1 * h11, a1 * h02 + b1 * h12,
        a2 * h00 + b2 * h10, a2 * h01 + b2 * h11, a2 * h02 + b2 * h12,
        h00 * w0 + h10 * w1, h01 * w0 + h11 * w1, h02 * w0 + h12 * w1,
    )  # fmt: skip


@_jit
def _solve_s(
    n00: float, n01: float, n02: float, n10: float, n11: float, n12: float, n20: float,
    n21: float, n22: float, e0: float, e1: float, e2: float, x0: float, x1: float, x2: float,
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """``Pv = info^-1`` and ``xv = x_pred + Pv eta`` (heading wrapped): ``(p00, p01, p02,
    p11, p12, p22, xv0, xv1, xv2)``."""
    j00, j01, j02, j11, j12, j22 = _inv3s(n00, n01, n02, n10, n11, n12, n20, n21, n22)
    xv0 = x0 + j00 * e0 + j01 * e1 + j02 * e2
    xv1 = x1 + j01 * e0 + j11 * e1 + j12 * e2
    xv2 = _wrap(x2 + j02 * e0 + j12 * e1 + j22 * e2)
    return j00, j01, j02, j11, j12, j22, xv0, xv1, xv2


@_jit_inline
def _ekf_core_s(
    m0: float, m1: float, pa: float, pb: float, pc: float, v0: float, v1: float, m00: float,
    m01: float, m10: float, m11: float, s00: float, s01: float, s11: float,
) -> tuple[float, float, float, float, float, float, float]:
    """The EKF update of :func:`_ekf_s` without its logarithm (so that a loop calling it
    vectorises): ``(mean0, mean1, c00, c01, c11, maha, det)`` with ``maha = v^T S^-1 v`` and
    ``det = |S|`` (:func:`_ekf_loglik` turns the last two into ``log N(v; 0, S)``)."""
    det = s00 * s11 - s01 * s01
    i00, i01, i11 = s11 / det, -s01 / det, s00 / det
    k00 = m00 * i00 + m01 * i01
    k01 = m00 * i01 + m01 * i11
    k10 = m10 * i00 + m11 * i01
    k11 = m10 * i01 + m11 * i11
    mean0 = m0 + (k00 * v0 + k01 * v1)
    mean1 = m1 + (k10 * v0 + k11 * v1)
    n01 = pb - (k00 * m10 + k01 * m11)
    c00 = pa - (k00 * m00 + k01 * m01)
    c11 = pc - (k10 * m10 + k11 * m11)
    maha = i00 * v0 * v0 + 2.0 * i01 * v0 * v1 + i11 * v1 * v1
    return mean0, mean1, c00, n01, c11, maha, det


#: The scale step of :func:`_scaled_product`, 2^256 (exact in binary), and ln 2.
_SCALE = 2.0**256
_LN2 = math.log(2.0)


@_jit_inline
def _rescale_once(x: float, e: float) -> tuple[float, float]:
    """One exact power-of-two step of ``x`` toward ``[2^-256, 2^256]``: ``(x', e')`` with
    ``x' 2^e' = x 2^e`` (``x`` inside the range, zero, NaN or negative: unchanged)."""
    if x > _SCALE:
        return x * (1.0 / _SCALE), e + 256.0
    if 0.0 < x < 1.0 / _SCALE:
        return x * _SCALE, e - 256.0
    return x, e


@_jit_inline
def _scaled_product(prod: float, ex: float, det: float) -> tuple[float, float]:
    """``(prod', ex')`` with ``prod' 2^ex' = prod 2^ex det`` for a running product ``prod``
    within ``2^+-256``, which ``prod'`` stays within: ``det`` is brought into ``2^+-256``
    first (up to two exact power-of-two steps each way), so the product cannot overflow or
    underflow however many determinants it collects. A negative, NaN or infinite ``det``, or
    one beyond ``2^+-768`` (about ``10^+-231``), makes the product NaN (the particle is then
    reported as non-finite); zero makes it zero (``log`` = -inf, a log-likelihood of +inf,
    reported likewise)."""
    d, e = _rescale_once(det, 0.0)
    d, e = _rescale_once(d, e)
    in_range = (d == 0.0) | ((d >= 1.0 / _SCALE) & (d <= _SCALE))
    p = prod * d if in_range else math.nan  # NaN det: in_range is False
    p, e = _rescale_once(p, e)
    return p, ex + e


@_jit
def _ekf_loglik(maha: float, det: float) -> float:
    """``log N(v; 0, S)`` from ``maha = v^T S^-1 v`` and ``det = |S|`` (2-D)."""
    return -0.5 * maha - 0.5 * math.log(det) - _LOG_2PI


@_jit
def _ekf_s(
    m0: float, m1: float, pa: float, pb: float, pc: float, v0: float, v1: float, m00: float,
    m01: float, m10: float, m11: float, s00: float, s01: float, s11: float,
) -> tuple[float, float, float, float, float, float]:
    """:func:`ekf_apply` on scalars: ``(mean0, mean1, c00, c01, c11, log N(v; 0, S))`` after
    the update of the mean ``(m0, m1)`` and covariance ``(pa, pb, pc)``."""
    mean0, mean1, c00, n01, c11, maha, det = _ekf_core_s(
        m0, m1, pa, pb, pc, v0, v1, m00, m01, m10, m11, s00, s01, s11
    )
    return mean0, mean1, c00, n01, c11, _ekf_loglik(maha, det)


@_jit_inline
def _init_s(
    x: float, y: float, th: float, z0: float, z1: float, r00: float, r01: float, r11: float
) -> tuple[float, float, float, float, float]:
    """:func:`init_landmark` on scalars: ``(mean0, mean1, c00, c01, c11)``."""
    sa, ca = sincos(th + z1)
    g00, g01, g10, g11 = ca, -z0 * sa, sa, z0 * ca
    t00 = r00 * g00 + r01 * g01
    t01 = r00 * g10 + r01 * g11
    t10 = r01 * g00 + r11 * g01
    t11 = r01 * g10 + r11 * g11
    return (
        x + z0 * ca, y + z0 * sa, g00 * t00 + g01 * t10, g00 * t01 + g01 * t11,
        g10 * t01 + g11 * t11,
    )


# ---------------------------------------------------------------------------------------------
# Array-argument forms (the ML-association kernels and tests use them).


@_jit
def _store_sym(
    out: FloatArray, a00: float, a01: float, a02: float, a11: float, a12: float, a22: float
) -> None:
    """Write a symmetric 3×3 matrix given by its upper triangle into ``out (3, 3)``."""
    out[0, 0] = a00
    out[0, 1] = out[1, 0] = a01
    out[0, 2] = out[2, 0] = a02
    out[1, 1] = a11
    out[1, 2] = out[2, 1] = a12
    out[2, 2] = a22


@_jit
def _inv3(m: FloatArray, out: FloatArray) -> None:
    """:func:`_inv3s` of ``m (3, 3)`` into ``out (3, 3)`` (symmetric; all NaN if singular)."""
    _store_sym(out, *_inv3s(
        m[0, 0], m[0, 1], m[0, 2], m[1, 0], m[1, 1], m[1, 2], m[2, 0], m[2, 1], m[2, 2]
    ))  # fmt: skip


@_jit
def landmark_terms(
    mx: float, my: float, c: FloatArray, x: float, y: float, th: float, z0: float, z1: float,
    r: FloatArray,
) -> tuple[float, float, float, float, float, float, float, float, float, float, float, float,
           float]:
    """Innovation and gain terms of one observation ``(z0 [m], z1 [rad])`` of the landmark
    ``(mx, my)`` with covariance ``c (2, 2)`` from pose ``(x, y, th)``.

    Returns ``(v0, v1, f00, f01, f10, f11, m00, m01, m10, m11, s00, s01, s11)``: the innovation
    (bearing wrapped), ``Hf`` (d z / d landmark), ``M = P Hf^T`` and ``S = Hf P Hf^T + R``.
    The pose Jacobian is ``Hv = [-Hf | (0, -1)^T]``.
    """
    return _terms_s(
        mx, my, c[0, 0], 0.5 * (c[0, 1] + c[1, 0]), c[1, 1], x, y, th, z0, z1, r[0, 0],
        0.5 * (r[0, 1] + r[1, 0]), r[1, 1],
    )


@_jit
def add_information(
    info: FloatArray, eta: FloatArray, v0: float, v1: float, f00: float, f01: float,
    f10: float, f11: float, s00: float, s01: float, s11: float,
) -> None:
    """``info += Hv^T S^-1 Hv`` and ``eta += Hv^T S^-1 v`` (the FastSLAM 2.0 refinement)."""
    d = _information_s(v0, v1, f00, f01, f10, f11, s00, s01, s11)
    for i in range(3):
        for j in range(3):
            info[i, j] += d[3 * i + j]
        eta[i] += d[9 + i]


@_jit
def ekf_apply(
    mean: FloatArray, c: FloatArray, v0: float, v1: float, m00: float, m01: float, m10: float,
    m11: float, s00: float, s01: float, s11: float,
) -> float:
    """EKF update in place of ``mean (2,)`` and ``c (2, 2)`` (``K = M S^-1``, ``mu += K v``,
    ``P -= K M^T``); returns ``log N(v; 0, S)``."""
    mean[0], mean[1], c00, c01, c11, ll = _ekf_s(
        mean[0], mean[1], c[0, 0], 0.5 * (c[0, 1] + c[1, 0]), c[1, 1], v0, v1, m00, m01, m10,
        m11, s00, s01, s11,
    )
    c[0, 0] = c00
    c[0, 1] = c01
    c[1, 0] = c01
    c[1, 1] = c11
    return ll


@_jit
def init_landmark(
    mean: FloatArray, c: FloatArray, x: float, y: float, th: float, z0: float, z1: float,
    r: FloatArray,
) -> None:
    """First sighting: ``mean = pose + z0 (cos, sin)(th + z1)``, ``c = Gz R Gz^T``."""
    mean[0], mean[1], c00, c01, c11 = _init_s(
        x, y, th, z0, z1, r[0, 0], 0.5 * (r[0, 1] + r[1, 0]), r[1, 1]
    )
    c[0, 0] = c00
    c[0, 1] = c01
    c[1, 0] = c01
    c[1, 1] = c11


@_jit
def solve_proposal(
    info: FloatArray, eta: FloatArray, x_pred: FloatArray, pv: FloatArray, xv: FloatArray
) -> None:
    """``Pv = info^-1`` and ``xv = x_pred + Pv eta`` (heading wrapped), into ``pv``, ``xv``
    (``xv`` may be ``x_pred``)."""
    j00, j01, j02, j11, j12, j22, x0, x1, x2 = _solve_s(
        info[0, 0], info[0, 1], info[0, 2], info[1, 0], info[1, 1], info[1, 2], info[2, 0],
        info[2, 1], info[2, 2], eta[0], eta[1], eta[2], x_pred[0], x_pred[1], x_pred[2],
    )
    _store_sym(pv, j00, j01, j02, j11, j12, j22)
    xv[0] = x0
    xv[1] = x1
    xv[2] = x2


# ---------------------------------------------------------------------------------------------
# The FastSLAM 2.0 proposal and the map update over all particles.


@_jit
def _priors(
    poses: FloatArray, carry: bool, pv_prev: FloatArray, u: FloatArray, dt: float, wb: float,
    model: int, q: FloatArray, floor: FloatArray,
) -> FloatArray:
    """:func:`_prior_s` of every particle: ``(12, N)``, rows ``(x', y', th', P00, ..., P22)``
    over the particles (a row per quantity: the vectorised loops reading it load whole
    vectors), from ``poses (N, 3)``, with ``pv_prev (N, 3, 3)`` the carried covariances if
    ``carry`` (not read otherwise).

    In blocks of :data:`_BLOCK` particles: the inputs are copied into fixed-width scratch,
    the priors computed there (a loop LLVM vectorises: reading the ``(N, 3)`` and
    ``(N, 3, 3)`` arrays inside it instead had made it 3× slower) and copied out."""
    n = poses.shape[0]
    out = np.empty((12, n))
    qt = (q[0, 0], q[0, 1], q[1, 0], q[1, 1])
    ft = (floor[0, 0], floor[0, 1], floor[0, 2], floor[1, 0], floor[1, 1], floor[1, 2],
          floor[2, 0], floor[2, 1], floor[2, 2])  # fmt: skip
    zero = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    sg, cg = math.sin(u[1]), math.cos(u[1])
    u0, u1 = u[0], u[1]
    scratch = np.empty((24, _BLOCK))  # one allocation, three parts
    ps, pb, sc = scratch[0:3], scratch[3:12], scratch[12:24]
    for b0 in range(0, n, _BLOCK):
        nb = min(_BLOCK, n - b0)
        _load_cols(ps, poses, b0, nb)
        if carry:  # two loops, so that neither reads the other case's values
            for j in range(nb):
                pu = np.uintp(b0 + j)
                for i in range(3):
                    for c in range(3):
                        pb[3 * i + c, j] = pv_prev[pu, i, c]
            for j in range(nb):
                pvp = (pb[0, j], pb[1, j], pb[2, j], pb[3, j], pb[4, j], pb[5, j], pb[6, j],
                       pb[7, j], pb[8, j])  # fmt: skip
                _store12(sc, j, _prior_s(ps[0, j], ps[1, j], ps[2, j], True, pvp, u0, u1, dt,
                                         wb, model, qt, ft, sg, cg))  # fmt: skip
        else:
            for j in range(nb):
                _store12(sc, j, _prior_s(ps[0, j], ps[1, j], ps[2, j], False, zero, u0, u1, dt,
                                         wb, model, qt, ft, sg, cg))  # fmt: skip
        _store_rows(out, sc, b0, nb)
    return out


@_jit_inline
def _store12(
    out: FloatArray, p: int | np.integer[Any],
    s: tuple[float, float, float, float, float, float, float, float, float, float, float,
             float],
) -> None:
    """Column ``p`` of ``out (12, N)`` becomes ``s`` (spelt out: a tuple indexed by a loop
    variable would keep the loop scalar)."""
    out[0, p], out[1, p], out[2, p], out[3, p] = s[0], s[1], s[2], s[3]
    out[4, p], out[5, p], out[6, p], out[7, p] = s[4], s[5], s[6], s[7]
    out[8, p], out[9, p], out[10, p], out[11, p] = s[8], s[9], s[10], s[11]


@_jit_inline
def _load_cols(dst: FloatArray, src: FloatArray, b0: int, nb: int) -> None:
    """``dst[c, j] = src[b0 + j, c]``: columns of an ``(N, C)`` array into a block's
    fixed-width scratch ``(C, _BLOCK)``."""
    for j in range(nb):
        pu = np.uintp(b0 + j)
        for c in range(dst.shape[0]):
            dst[c, j] = src[pu, c]


@_jit_inline
def _load_rows(dst: FloatArray, src: FloatArray, b0: int, nb: int) -> None:
    """``dst[i, j] = src[i, b0 + j]``: a block of an ``(R, N)`` array into scratch."""
    for i in range(dst.shape[0]):
        for j in range(nb):
            dst[i, j] = src[i, np.uintp(b0 + j)]


@_jit_inline
def _load_landmark(
    lm: FloatArray, lm_mean: FloatArray, lm_cov: FloatArray, lid: int, b0: int, nb: int,
    nbp: int,
) -> None:
    """Rows 0-4 of a block's scratch ``lm`` become landmark ``lid``'s moments in particles
    ``b0 .. b0 + nb - 1``: the mean, then the covariance ``(c00, symmetrised c01, c11)``;
    the padded lanes up to ``nbp`` copy lane 0 (:func:`_pad_lanes`)."""
    for j in range(nb):
        p = np.uintp(b0 + j)  # unsigned: no negative-index wrap (the loop vectorises)
        lm[0, j] = lm_mean[p, lid, 0]
        lm[1, j] = lm_mean[p, lid, 1]
        lm[2, j] = lm_cov[p, lid, 0, 0]
        lm[3, j] = 0.5 * (lm_cov[p, lid, 0, 1] + lm_cov[p, lid, 1, 0])
        lm[4, j] = lm_cov[p, lid, 1, 1]
    for i in range(5):
        for j in range(nb, nbp):
            lm[i, j] = lm[i, 0]


@_jit_inline
def _store_rows(dst: FloatArray, src: FloatArray, b0: int, nb: int) -> None:
    """``dst[i, b0 + j] = src[i, j]``: a block's scratch into an ``(R, N)`` array."""
    for i in range(src.shape[0]):
        for j in range(nb):
            dst[i, np.uintp(b0 + j)] = src[i, j]


@_jit
def _refine(
    prior: FloatArray, lm_mean: FloatArray, lm_cov: FloatArray, ids: IntArray, z: FloatArray,
    r: FloatArray, sequential: bool,
) -> FloatArray:
    """Every particle's FastSLAM 2.0 proposal ``(9, N)``, rows ``(p00, p01, p02, p11, p12,
    p22, xv0, xv1, xv2)`` over the particles, from its prior ``N(x, P)`` (``prior (12, N)``
    of :func:`_priors`) and the observations ``ids``/``z`` of its mapped landmarks
    ``lm_mean (N, F, 2)``, ``lm_cov (N, F, 2, 2)`` (at least one).

    ``sequential=False`` (``refine="batch"``): information form, every Jacobian and innovation
    at the prior mean. ``sequential=True`` (``refine="sequential"``, Bailey's
    ``sample_proposal``): one observation at a time, each linearised at the mean the previous
    ones refined, ``Pv <- (Pv^-1 + Hv^T Sf^-1 Hv)^-1``, ``xv <- xv + Pv Hv^T Sf^-1 v``
    (heading wrapped after each). For one observation the two are the same arithmetic.

    Vectorised across particles (round 19): blocks of :data:`_BLOCK` particles, the
    observations in the outer loop and the particles in the inner one, each particle's state
    (mean, information matrix and vector, covariance) in the rows of a fixed-width scratch
    ``st (21, _BLOCK)``. Every particle's arithmetic is the scalar helpers', in the same order
    as one particle at a time."""
    n = prior.shape[1]
    k = ids.shape[0]
    r00, r01, r11 = r[0, 0], 0.5 * (r[0, 1] + r[1, 0]), r[1, 1]
    out = np.empty((9, n))
    scratch = np.empty((47, _BLOCK))  # one allocation, four parts
    st, lm, pr, res = scratch[0:21], scratch[21:26], scratch[26:38], scratch[38:47]
    for b0 in range(0, n, _BLOCK):
        nb = min(_BLOCK, n - b0)
        nbp = _padded(nb)
        _load_rows(pr, prior, b0, nb)
        for j in range(nb):
            n00, n01, n02 = pr[3, j], pr[4, j], pr[5, j]
            n10, n11, n12 = pr[6, j], pr[7, j], pr[8, j]
            n20, n21, n22 = pr[9, j], pr[10, j], pr[11, j]
            i00, i01, i02, i11, i12, i22 = _inv3s(n00, n01, n02, n10, n11, n12, n20, n21, n22)
            st[0, j], st[1, j], st[2, j] = pr[0, j], pr[1, j], pr[2, j]
            st[3, j], st[4, j], st[5, j] = i00, i01, i02
            st[6, j], st[7, j], st[8, j] = i01, i11, i12
            st[9, j], st[10, j], st[11, j] = i02, i12, i22
            st[12, j] = 0.0
            st[13, j] = 0.0
            st[14, j] = 0.0
            st[15, j], st[16, j], st[17, j] = n00, n01, n02
            st[18, j], st[19, j], st[20, j] = n11, n12, n22
        _pad_lanes(st, nb, nbp)
        for o in range(k):
            lid = ids[o]
            z0, z1 = z[o, 0], z[o, 1]
            _load_landmark(lm, lm_mean, lm_cov, lid, b0, nb, nbp)
            for j in range(nbp):
                v0, v1, f00, f01, f10, f11, _, _, _, _, s00, s01, s11 = _terms_s(
                    lm[0, j], lm[1, j], lm[2, j], lm[3, j], lm[4, j], st[0, j], st[1, j],
                    st[2, j], z0, z1, r00, r01, r11,
                )
                d = _information_s(v0, v1, f00, f01, f10, f11, s00, s01, s11)
                st[3, j], st[4, j], st[5, j] = st[3, j] + d[0], st[4, j] + d[1], st[5, j] + d[2]
                st[6, j], st[7, j], st[8, j] = st[6, j] + d[3], st[7, j] + d[4], st[8, j] + d[5]
                st[9, j], st[10, j], st[11, j] = (
                    st[9, j] + d[6], st[10, j] + d[7], st[11, j] + d[8]
                )
                st[12, j], st[13, j], st[14, j] = (
                    st[12, j] + d[9], st[13, j] + d[10], st[14, j] + d[11]
                )
            if sequential:  # a loop of its own: the batch form's loop does none of this
                reinvert = o + 1 < k
                for j in range(nbp):
                    p00, p01, p02, p11, p12, p22, x0, x1, x2 = _solve_s(
                        st[3, j], st[4, j], st[5, j], st[6, j], st[7, j], st[8, j], st[9, j],
                        st[10, j], st[11, j], st[12, j], st[13, j], st[14, j], st[0, j],
                        st[1, j], st[2, j],
                    )
                    st[0, j], st[1, j], st[2, j] = x0, x1, x2
                    st[15, j], st[16, j], st[17, j] = p00, p01, p02
                    st[18, j], st[19, j], st[20, j] = p11, p12, p22
                    if reinvert:
                        i00, i01, i02, i11, i12, i22 = _inv3s(
                            p00, p01, p02, p01, p11, p12, p02, p12, p22
                        )
                        st[3, j], st[4, j], st[5, j] = i00, i01, i02
                        st[6, j], st[7, j], st[8, j] = i01, i11, i12
                        st[9, j], st[10, j], st[11, j] = i02, i12, i22
                        st[12, j] = 0.0
                        st[13, j] = 0.0
                        st[14, j] = 0.0
        for j in range(nb):
            if sequential:
                p00, p01, p02 = st[15, j], st[16, j], st[17, j]
                p11, p12, p22 = st[18, j], st[19, j], st[20, j]
                x0, x1, x2 = st[0, j], st[1, j], st[2, j]
            else:
                p00, p01, p02, p11, p12, p22, x0, x1, x2 = _solve_s(
                    st[3, j], st[4, j], st[5, j], st[6, j], st[7, j], st[8, j], st[9, j],
                    st[10, j], st[11, j], st[12, j], st[13, j], st[14, j], st[0, j], st[1, j],
                    st[2, j],
                )
            res[0, j], res[1, j], res[2, j] = p00, p01, p02
            res[3, j], res[4, j], res[5, j] = p11, p12, p22
            res[6, j], res[7, j], res[8, j] = x0, x1, x2
        _store_rows(out, res, b0, nb)
    return out


@_jit
def fs2_proposal(
    poses: FloatArray, u: FloatArray, dt: float, wb: float, model: int, q: FloatArray,
    floor: FloatArray, lm_mean: FloatArray, lm_cov: FloatArray, ids: IntArray, z: FloatArray,
    r: FloatArray, sequential: bool = False,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """FastSLAM 2.0 per-step proposal of every particle: ``(x_pred (N,3), Pv0 (N,3,3),
    xv (N,3), Pv (N,3,3))`` with the one-step prior ``Pv0 = Gu Q Gu^T + floor``, Jacobians at
    the predicted pose, observations ``ids`` of mapped landmarks."""
    unused = np.empty((0, 3, 3))
    return _proposal(poses, unused, False, u, dt, wb, model, q, floor, lm_mean, lm_cov, ids, z, r,
                     sequential)  # fmt: skip


@_jit
def fs2_carry(
    poses: FloatArray, pv: FloatArray, u: FloatArray, dt: float, wb: float, model: int,
    q: FloatArray, floor: FloatArray,
) -> None:
    """Carry every particle's pose prior one control step, in place: the mean
    ``poses (N,3) <- f(poses, u)`` (noise-free) and the accumulated covariance
    ``pv (N,3,3) <- Gx pv Gx^T + Gu Q Gu^T + floor`` (Jacobians at the pose before the step;
    :func:`fs2_carry_proposal`'s prior). A particle whose covariance is no longer finite gets a
    NaN pose, so the filter's finiteness check drops it."""
    s = _priors(poses, True, pv, u, dt, wb, model, q, floor)
    for p in range(poses.shape[0]):
        ok = True
        for i in range(3):
            for j in range(3):
                acc = s[3 + 3 * i + j, p]
                pv[p, i, j] = acc
                ok = ok and math.isfinite(acc)
        for i in range(3):
            poses[p, i] = s[i, p] if ok else math.nan


@_jit
def fs2_carry_proposal(
    poses: FloatArray, pv_acc: FloatArray, u: FloatArray, dt: float, wb: float, model: int,
    q: FloatArray, floor: FloatArray, lm_mean: FloatArray, lm_cov: FloatArray, ids: IntArray,
    z: FloatArray, r: FloatArray, sequential: bool = False,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """FastSLAM 2.0 proposal over an interval: the carried prior ``N(poses, pv_acc)`` (the
    predicted means and accumulated covariances since the last sample) carried through this
    step's control as in :func:`fs2_carry`, then refined by the observations as in
    :func:`fs2_proposal`. Returns ``(x_pred, Pv0, xv, Pv)`` like :func:`fs2_proposal`; with
    ``pv_acc = 0`` the result is bit-identical to it. The inputs are not modified."""
    return _proposal(poses, pv_acc, True, u, dt, wb, model, q, floor, lm_mean, lm_cov, ids, z, r,
                     sequential)  # fmt: skip


@_jit
def _proposal(
    poses: FloatArray, pv_acc: FloatArray, carry: bool, u: FloatArray, dt: float, wb: float,
    model: int, q: FloatArray, floor: FloatArray, lm_mean: FloatArray, lm_cov: FloatArray,
    ids: IntArray, z: FloatArray, r: FloatArray, sequential: bool,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The body of :func:`fs2_proposal` (``carry`` False: ``pv_acc`` unused) and
    :func:`fs2_carry_proposal` (``carry`` True): the priors (:func:`_priors`), then
    their refinement by the observations (:func:`_refine`; none: the priors)."""
    n = poses.shape[0]
    k = ids.shape[0]
    x_pred = np.empty((n, 3))
    pv0 = np.empty((n, 3, 3))
    xv = np.empty((n, 3))
    pv = np.empty((n, 3, 3))
    s = _priors(poses, carry, pv_acc, u, dt, wb, model, q, floor)
    if k == 0:
        ref = np.empty((9, 0))
    else:
        ref = _refine(s, lm_mean, lm_cov, ids, z, r, sequential)
    for p in range(n):
        for i in range(3):
            x_pred[p, i] = s[i, p]
            for j in range(3):
                pv0[p, i, j] = s[3 + 3 * i + j, p]
        if k == 0:
            for i in range(3):
                xv[p, i] = s[i, p]
                for j in range(3):
                    pv[p, i, j] = s[3 + 3 * i + j, p]
            continue
        pv[p, 0, 0] = ref[0, p]
        pv[p, 0, 1] = pv[p, 1, 0] = ref[1, p]
        pv[p, 0, 2] = pv[p, 2, 0] = ref[2, p]
        pv[p, 1, 1] = ref[3, p]
        pv[p, 1, 2] = pv[p, 2, 1] = ref[4, p]
        pv[p, 2, 2] = ref[5, p]
        xv[p, 0] = ref[6, p]
        xv[p, 1] = ref[7, p]
        xv[p, 2] = ref[8, p]
    return x_pred, pv0, xv, pv


@_jit_inline
def _sample_s(
    x0: float, x1: float, x2: float, p00: float, p01: float, p02: float, p11: float,
    p12: float, p22: float, e0: float, e1: float, e2: float,
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """``xs = xv + chol(Pv) eps`` (heading wrapped) of one particle, ``Pv`` by its upper
    triangle: ``(xs0, xs1, xs2, l00, l10, l20, l11, l21, l22)`` with the factor."""
    l00, l10, l20, l11, l21, l22 = _chol3s(p00, p01, p02, p11, p12, p22)
    return (
        x0 + l00 * e0, x1 + l10 * e0 + l11 * e1, _wrap(x2 + l20 * e0 + l21 * e1 + l22 * e2),
        l00, l10, l20, l11, l21, l22,
    )


@_jit_inline
def _log_ratio_terms_s(
    s0: float, s1: float, s2: float, xp0: float, xp1: float, xp2: float, q00: float,
    q01: float, q02: float, q11: float, q12: float, q22: float, xv0: float, xv1: float,
    xv2: float, l00: float, l10: float, l20: float, l11: float, l21: float, l22: float,
) -> tuple[float, float, float, float]:
    """:func:`_chol3_quad_s` of the sample ``xs = (s0, s1, s2)`` under the prior ``N(x_pred,
    Pv0)`` (``Pv0`` by its upper triangle ``q..``) and under the proposal ``N(xv, Pv)`` (by
    its factor ``l..``): ``(quad, diag)`` of each, for :func:`_log_ratio_from_terms`."""
    k00, k10, k20, k11, k21, k22 = _chol3s(q00, q01, q02, q11, q12, q22)
    qa, da = _chol3_quad_s(k00, k10, k20, k11, k21, k22, s0 - xp0, s1 - xp1, _wrap(s2 - xp2))
    qb, db = _chol3_quad_s(l00, l10, l20, l11, l21, l22, s0 - xv0, s1 - xv1, _wrap(s2 - xv2))
    return qa, da, qb, db


@_jit
def _log_ratio_from_terms(qa: float, da: float, qb: float, db: float) -> float:
    """``log N(xs; x_pred, Pv0) - log N(xs; xv, Pv)`` from :func:`_log_ratio_terms_s`."""
    return _gauss3_logpdf(qa, da) - _gauss3_logpdf(qb, db)


@_jit
def _log_ratio_s(
    s0: float, s1: float, s2: float, xp0: float, xp1: float, xp2: float, q00: float,
    q01: float, q02: float, q11: float, q12: float, q22: float, xv0: float, xv1: float,
    xv2: float, l00: float, l10: float, l20: float, l11: float, l21: float, l22: float,
) -> float:
    """``log N(xs; x_pred, Pv0) - log N(xs; xv, Pv)`` of one sample ``xs = (s0, s1, s2)``:
    the prior ``Pv0`` by its upper triangle ``q..``, the proposal by its factor ``l..``."""
    qa, da, qb, db = _log_ratio_terms_s(
        s0, s1, s2, xp0, xp1, xp2, q00, q01, q02, q11, q12, q22, xv0, xv1, xv2, l00, l10, l20,
        l11, l21, l22,
    )
    return _log_ratio_from_terms(qa, da, qb, db)


@_jit
def fs2_sample(
    x_pred: FloatArray, pv0: FloatArray, xv: FloatArray, pv: FloatArray, eps: FloatArray,
    weigh: bool,
) -> tuple[FloatArray, FloatArray]:
    """Sample ``xs = xv + chol(Pv) eps`` and, if ``weigh``, the log of ``prior / proposal``
    (``xs (N, 3)``, ``corr (N,)``; the factors read the upper triangles of ``Pv`` and ``Pv0``)."""
    n = xv.shape[0]
    xs = np.empty((n, 3))
    corr = np.zeros(n)
    for p in range(n):
        s0, s1, s2, l00, l10, l20, l11, l21, l22 = _sample_s(
            xv[p, 0], xv[p, 1], xv[p, 2], pv[p, 0, 0], pv[p, 0, 1], pv[p, 0, 2], pv[p, 1, 1],
            pv[p, 1, 2], pv[p, 2, 2], eps[p, 0], eps[p, 1], eps[p, 2],
        )
        xs[p, 0] = s0
        xs[p, 1] = s1
        xs[p, 2] = s2
        if weigh:
            corr[p] = _log_ratio_s(
                s0, s1, s2, x_pred[p, 0], x_pred[p, 1], x_pred[p, 2], pv0[p, 0, 0],
                pv0[p, 0, 1], pv0[p, 0, 2], pv0[p, 1, 1], pv0[p, 1, 2], pv0[p, 2, 2], xv[p, 0],
                xv[p, 1], xv[p, 2], l00, l10, l20, l11, l21, l22,
            )
    return xs, corr


@_jit
def fs2_propose_sample(
    poses: FloatArray, pv_acc: FloatArray, carry: bool, u: FloatArray, dt: float, wb: float,
    model: int, q: FloatArray, floor: FloatArray, lm_mean: FloatArray, lm_cov: FloatArray,
    ids: IntArray, z: FloatArray, r: FloatArray, sequential: bool, eps: FloatArray,
    corr: FloatArray,
) -> None:
    """:func:`fs2_proposal` (``carry`` False) or :func:`fs2_carry_proposal` (``carry``:
    ``pv_acc (N, 3, 3)`` the carried priors), then :func:`fs2_sample` with ``eps (N, 3)``,
    in place: ``poses (N, 3)`` become the samples and ``corr[p]`` is set to ``log prior /
    proposal`` when ``ids`` is not empty (left as is otherwise). The same arithmetic as those
    three, bit for bit, without their ``(N, 3, 3)`` intermediates (the filter's hot path; its
    scratch is the ``(12, N)`` priors and ``(9, N)`` proposals)."""
    n = poses.shape[0]
    k = ids.shape[0]
    s = _priors(poses, carry, pv_acc, u, dt, wb, model, q, floor)
    if k == 0:
        ref = np.empty((9, 0))
    else:
        ref = _refine(s, lm_mean, lm_cov, ids, z, r, sequential)
    if k == 0:  # no mapped landmark observed: sample from the prior (full Pv0)
        for p in range(n):
            x0, x1, x2, _, _, _, _, _, _ = _sample_s(
                s[0, p], s[1, p], s[2, p], s[3, p], s[4, p], s[5, p], s[7, p], s[8, p],
                s[11, p], eps[p, 0], eps[p, 1], eps[p, 2],
            )
            poses[p, 0] = x0
            poses[p, 1] = x1
            poses[p, 2] = x2
        return
    # vectorised across particles in blocks: the samples and the Gaussians' terms, then their
    # logarithms (a C library call) in a loop of their own
    scratch = np.empty((31, _BLOCK))  # one allocation, four parts
    t, sp, rf, ep = scratch[0:7], scratch[7:19], scratch[19:28], scratch[28:31]
    for b0 in range(0, n, _BLOCK):
        nb = min(_BLOCK, n - b0)
        _load_rows(sp, s, b0, nb)
        _load_rows(rf, ref, b0, nb)
        _load_cols(ep, eps, b0, nb)
        for j in range(nb):
            v0, v1, v2 = rf[6, j], rf[7, j], rf[8, j]
            x0, x1, x2, l00, l10, l20, l11, l21, l22 = _sample_s(
                v0, v1, v2, rf[0, j], rf[1, j], rf[2, j], rf[3, j], rf[4, j], rf[5, j],
                ep[0, j], ep[1, j], ep[2, j],
            )
            qa, da, qb, db = _log_ratio_terms_s(
                x0, x1, x2, sp[0, j], sp[1, j], sp[2, j], sp[3, j], sp[4, j], sp[5, j],
                sp[7, j], sp[8, j], sp[11, j], v0, v1, v2, l00, l10, l20, l11, l21, l22,
            )
            t[0, j], t[1, j], t[2, j], t[3, j] = qa, da, qb, db
            t[4, j], t[5, j], t[6, j] = x0, x1, x2
        for j in range(nb):
            pj = np.uintp(b0 + j)
            poses[pj, 0] = t[4, j]
            poses[pj, 1] = t[5, j]
            poses[pj, 2] = t[6, j]
            corr[pj] = _log_ratio_from_terms(t[0, j], t[1, j], t[2, j], t[3, j])


@_jit
def fuse(
    poses: FloatArray, lm_mean: FloatArray, lm_cov: FloatArray, ids: IntArray, z: FloatArray,
    known: NDArray[np.bool_], r: FloatArray,
) -> FloatArray:
    """Map update at the sampled poses, in place; returns the log-likelihood ``(N,)``.

    Observations with ``known[o]`` update their landmark by an EKF step
    (``S = Hf P Hf^T + R``, ``K = P Hf^T S^-1``, ``mu += K v``, ``P -= K S K^T``) and add
    ``log N(v; 0, S)``; the others initialise it from the inverse observation with covariance
    ``Gz R Gz^T``. Every id must occur at most once in a call.

    Vectorised across particles: blocks of :data:`_BLOCK` particles, one observation at a
    time, the landmark's moments copied into a fixed-width scratch (``lm``). A particle's
    log-likelihood is ``-sum v^T S^-1 v / 2 - log(prod |S|) / 2 - k log(2 pi)``: the
    determinants are multiplied in the vectorised loop (:func:`_scaled_product`) and one
    logarithm per particle is taken at the end, rather than one per observation (the maps
    are :func:`_ekf_s`'s bits; the log-likelihood equals the sum of its terms to rounding).
    """
    n = poses.shape[0]
    k = ids.shape[0]
    loglik = np.zeros(n)
    r00, r01, r11 = r[0, 0], 0.5 * (r[0, 1] + r[1, 0]), r[1, 1]
    scratch = np.empty((11, _BLOCK))  # one allocation, two parts
    ps, lm = scratch[0:6], scratch[6:11]
    n_known = 0
    for o in range(k):
        n_known += 1 if known[o] else 0
    for b0 in range(0, n, _BLOCK):
        nb = min(_BLOCK, n - b0)
        nbp = _padded(nb)
        for j in range(nb):
            p = np.uintp(b0 + j)  # unsigned: no negative-index wrap (the loop vectorises)
            ps[0, j], ps[1, j], ps[2, j] = poses[p, 0], poses[p, 1], poses[p, 2]
            ps[3, j] = 0.0  # sum of -v^T S^-1 v / 2
            ps[4, j] = 1.0  # product of |S|, scaled by 2^(-ps[5])
            ps[5, j] = 0.0
        _pad_lanes(ps, nb, nbp)
        for o in range(k):
            lid = ids[o]
            z0, z1 = z[o, 0], z[o, 1]
            if known[o]:
                _load_landmark(lm, lm_mean, lm_cov, lid, b0, nb, nbp)
                for j in range(nbp):
                    mx, my, pa, pb, pc = lm[0, j], lm[1, j], lm[2, j], lm[3, j], lm[4, j]
                    v0, v1, _, _, _, _, m00, m01, m10, m11, s00, s01, s11 = _terms_s(
                        mx, my, pa, pb, pc, ps[0, j], ps[1, j], ps[2, j], z0, z1, r00, r01,
                        r11,
                    )
                    m0, m1, c00, c01, c11, maha, det = _ekf_core_s(
                        mx, my, pa, pb, pc, v0, v1, m00, m01, m10, m11, s00, s01, s11
                    )
                    lm[0, j], lm[1, j], lm[2, j], lm[3, j], lm[4, j] = m0, m1, c00, c01, c11
                    ps[3, j] += -0.5 * maha
                    ps[4, j], ps[5, j] = _scaled_product(ps[4, j], ps[5, j], det)
            else:
                for j in range(nb):
                    m0, m1, c00, c01, c11 = _init_s(
                        ps[0, j], ps[1, j], ps[2, j], z0, z1, r00, r01, r11
                    )
                    lm[0, j], lm[1, j], lm[2, j], lm[3, j], lm[4, j] = m0, m1, c00, c01, c11
            for j in range(nb):
                p = np.uintp(b0 + j)  # unsigned: no negative-index wrap (the loop vectorises)
                lm_mean[p, lid, 0] = lm[0, j]
                lm_mean[p, lid, 1] = lm[1, j]
                lm_cov[p, lid, 0, 0] = lm[2, j]
                lm_cov[p, lid, 0, 1] = lm[3, j]
                lm_cov[p, lid, 1, 0] = lm[3, j]
                lm_cov[p, lid, 1, 1] = lm[4, j]
        for j in range(nb):  # one logarithm per particle (a C library call)
            loglik[b0 + j] = (
                ps[3, j] - 0.5 * (math.log(ps[4, j]) + ps[5, j] * _LN2) - n_known * _LOG_2PI
            )
    return loglik


@_jit
def nonfinite_particles(
    poses: FloatArray, lm_mean: FloatArray, lm_cov: FloatArray, ids: IntArray, logw: FloatArray
) -> NDArray[np.bool_]:
    """``(N,)`` particles whose pose, touched landmarks (``ids``) or log-weight went NaN/inf
    (a log-weight of ``-inf`` is a legitimate zero weight and not flagged). The particles are
    the inner loop and the tests are combined without short-circuits, so the loops
    vectorise."""
    n = poses.shape[0]
    ok = np.empty(n, dtype=np.bool_)
    for p in range(n):
        ok[p] = (
            (not math.isnan(logw[p])) & (logw[p] != math.inf) & math.isfinite(poses[p, 0])
            & math.isfinite(poses[p, 1]) & math.isfinite(poses[p, 2])
        )
    for o in range(ids.shape[0]):
        lid = ids[o]
        for p in range(n):
            ok[p] = ok[p] & (
                math.isfinite(lm_mean[p, lid, 0]) & math.isfinite(lm_mean[p, lid, 1])
                & math.isfinite(lm_cov[p, lid, 0, 0]) & math.isfinite(lm_cov[p, lid, 1, 1])
                & math.isfinite(lm_cov[p, lid, 0, 1])
            )
    return ~ok


@_jit
def pose_moments(w: FloatArray, poses: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(pose_mean (3,), pose_cov (3, 3))``: the weighted mean pose (circular mean of the
    heading) and covariance (heading differences wrapped) of ``poses (N, 3)``."""
    n = poses.shape[0]
    pm = np.zeros(3)
    sc = np.empty((2, n))
    for p in range(n):  # vectorised: the headings' sines and cosines
        sc[0, p], sc[1, p] = sincos(poses[p, 2])
    sx = 0.0
    cx = 0.0
    for p in range(n):  # the sums in particle order (a reduction stays scalar)
        pm[0] += w[p] * poses[p, 0]
        pm[1] += w[p] * poses[p, 1]
        sx += w[p] * sc[0, p]
        cx += w[p] * sc[1, p]
    pm[2] = math.atan2(sx, cx)
    pc = np.zeros((3, 3))
    d = np.empty(3)
    for p in range(n):
        d[0] = poses[p, 0] - pm[0]
        d[1] = poses[p, 1] - pm[1]
        d[2] = _wrap(poses[p, 2] - pm[2])
        for i in range(3):
            for j in range(i, 3):
                pc[i, j] += w[p] * d[i] * d[j]
    for i in range(3):
        for j in range(i):
            pc[i, j] = pc[j, i]
    return pm, pc


@_jit
def belief_moments(
    w: FloatArray, poses: FloatArray, lm_mean: FloatArray, lm_cov: FloatArray,
    seen: NDArray[np.bool_],
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Weighted moments of the particle set for :class:`filters.belief.Belief`.

    Returns ``(pose_mean (3,), pose_cov (3,3), lm_mean (F,2), lm_cov (F,2,2))``: the weighted
    mean pose (circular mean of the heading) and covariance (heading differences wrapped), and
    per landmark the weighted mean of the particles' means and the mixture covariance
    ``sum_n w_n (P_n + (mu_n - mu)(mu_n - mu)^T)``; NaN for unseen landmarks.
    """
    pm, pc = pose_moments(w, poses)
    n = poses.shape[0]
    f = lm_mean.shape[1]
    mu = np.full((f, 2), np.nan)
    cov = np.full((f, 2, 2), np.nan)
    for q in range(f):
        if not seen[q]:
            continue
        m0 = 0.0
        m1 = 0.0
        for p in range(n):
            m0 += w[p] * lm_mean[p, q, 0]
            m1 += w[p] * lm_mean[p, q, 1]
        c00 = 0.0
        c01 = 0.0
        c11 = 0.0
        for p in range(n):
            e0 = lm_mean[p, q, 0] - m0
            e1 = lm_mean[p, q, 1] - m1
            c = lm_cov[p, q]
            c00 += w[p] * (c[0, 0] + e0 * e0)
            c01 += w[p] * (0.5 * (c[0, 1] + c[1, 0]) + e0 * e1)
            c11 += w[p] * (c[1, 1] + e1 * e1)
        mu[q, 0] = m0
        mu[q, 1] = m1
        cov[q, 0, 0] = c00
        cov[q, 0, 1] = c01
        cov[q, 1, 0] = c01
        cov[q, 1, 1] = c11
    return pm, pc, mu, cov


@_jit
def normalise_log_weights(
    logw: FloatArray,
) -> tuple[FloatArray, FloatArray, bool, float, float]:
    """Log-sum-exp normalisation of finite-or-``-inf`` log-weights ``(N,)``.

    Returns ``(log_weights, weights, ok, log_evidence, ess)``: ``ok`` is False when every entry
    is ``-inf`` (all particles impossible), in which case the weights are uniform and
    ``log_evidence`` is ``-inf``; ``log_evidence = log sum exp(logw)``; ``ess = 1 / sum w^2``.
    """
    n = logw.shape[0]
    m = -np.inf
    for i in range(n):
        if logw[i] > m:
            m = logw[i]
    out_lw = np.empty(n)
    w = np.empty(n)
    if m == -np.inf:
        for i in range(n):
            out_lw[i] = -math.log(n)
            w[i] = 1.0 / n
        return out_lw, w, False, -np.inf, float(n)
    s = 0.0
    s2 = 0.0
    for i in range(n):
        e = math.exp(logw[i] - m)
        w[i] = e
        s += e
        s2 += e * e
    log_s = math.log(s)
    for i in range(n):
        w[i] /= s
        out_lw[i] = logw[i] - m - log_s
    # ESS from the unnormalised terms: exactly N for equal weights
    return out_lw, w, True, m + log_s, s * s / s2


@_jit
def first_bad_observation(obs: FloatArray, n_landmarks: int) -> tuple[int, int]:
    """``(row, reason)`` of the first invalid row of ``obs (k, 3)``, or ``(-1, 0)``.

    Reasons: 1 non-finite, 2 non-integer id, 3 id out of ``[0, n_landmarks)``, 4 range <= 0.
    """
    for i in range(obs.shape[0]):
        a, r, b = obs[i, 0], obs[i, 1], obs[i, 2]
        if not (math.isfinite(a) and math.isfinite(r) and math.isfinite(b)):
            return i, 1
        if a != math.floor(a):
            return i, 2
        if a < 0 or a >= n_landmarks:
            return i, 3
        if r <= 0:
            return i, 4
    return -1, 0
