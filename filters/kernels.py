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
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

BICYCLE = 0
UNICYCLE = 1
_LOG_2PI = math.log(2.0 * math.pi)

_jit = numba.njit(cache=True, fastmath=False, nogil=True)


@_jit
def _wrap(a: float) -> float:
    x = a + math.pi
    if 0.0 < x < 2.0 * math.pi:
        # the common case, without the float modulo (which returns x itself here): same bits
        return x - math.pi
    return x % (2.0 * math.pi) - math.pi


@_jit
def _predict(
    x: float, y: float, th: float, v: float, g: float, dt: float, wb: float, model: int,
    out: FloatArray, gu: FloatArray,
) -> None:
    """Next pose into ``out (3,)`` and the control Jacobian into ``gu (3, 2)``."""
    if model == BICYCLE:
        a = g + th
        ca, sa = math.cos(a), math.sin(a)
        out[0] = x + v * dt * ca
        out[1] = y + v * dt * sa
        out[2] = _wrap(th + v * dt * math.sin(g) / wb)
        gu[0, 0] = dt * ca
        gu[0, 1] = -v * dt * sa
        gu[1, 0] = dt * sa
        gu[1, 1] = v * dt * ca
        gu[2, 0] = dt * math.sin(g) / wb
        gu[2, 1] = v * dt * math.cos(g) / wb
    else:
        mid = th + 0.5 * g * dt
        cm, sm = math.cos(mid), math.sin(mid)
        out[0] = x + v * dt * cm
        out[1] = y + v * dt * sm
        out[2] = _wrap(th + g * dt)
        gu[0, 0] = dt * cm
        gu[0, 1] = -0.5 * v * dt * dt * sm
        gu[1, 0] = dt * sm
        gu[1, 1] = 0.5 * v * dt * dt * cm
        gu[2, 0] = 0.0
        gu[2, 1] = dt


@_jit
def _inv3(m: FloatArray, out: FloatArray) -> None:
    """Inverse of a symmetric 3×3 matrix by the adjugate; all NaN if it is singular (a zero
    determinant, e.g. a pose prior whose ``Gu Q Gu^T`` dwarfs the floor), so that the particle
    is dropped as non-finite rather than the step failing."""
    a, b, c = m[0, 0], 0.5 * (m[0, 1] + m[1, 0]), 0.5 * (m[0, 2] + m[2, 0])
    d, e, f = m[1, 1], 0.5 * (m[1, 2] + m[2, 1]), m[2, 2]
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    det = a * c00 + b * c01 + c * c02
    if det == 0.0:
        out[:] = math.nan
        return
    out[0, 0] = c00 / det
    out[0, 1] = out[1, 0] = c01 / det
    out[0, 2] = out[2, 0] = c02 / det
    out[1, 1] = (a * f - c * c) / det
    out[1, 2] = out[2, 1] = (b * c - a * e) / det
    out[2, 2] = (a * d - b * b) / det


@_jit
def _chol3(m: FloatArray, out: FloatArray) -> None:
    """Lower Cholesky factor of a symmetric 3×3 matrix (NaN where not positive definite)."""
    l00 = math.sqrt(m[0, 0]) if m[0, 0] > 0 else math.nan
    l10 = m[0, 1] / l00
    l20 = m[0, 2] / l00
    r = m[1, 1] - l10 * l10
    l11 = math.sqrt(r) if r > 0 else math.nan
    l21 = (m[1, 2] - l20 * l10) / l11
    r = m[2, 2] - l20 * l20 - l21 * l21
    l22 = math.sqrt(r) if r > 0 else math.nan
    out[0, 0] = l00
    out[1, 0] = l10
    out[2, 0] = l20
    out[1, 1] = l11
    out[2, 1] = l21
    out[2, 2] = l22
    out[0, 1] = out[0, 2] = out[1, 2] = 0.0


@_jit
def _chol3_logpdf(l: FloatArray, d0: float, d1: float, d2: float) -> float:
    y0 = d0 / l[0, 0]
    y1 = (d1 - l[1, 0] * y0) / l[1, 1]
    y2 = (d2 - l[2, 0] * y0 - l[2, 1] * y1) / l[2, 2]
    return -0.5 * (y0 * y0 + y1 * y1 + y2 * y2) - math.log(l[0, 0] * l[1, 1] * l[2, 2]) - (
        1.5 * _LOG_2PI
    )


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
    dx = mx - x
    dy = my - y
    d2 = dx * dx + dy * dy
    d = math.sqrt(d2)
    f00, f01, f10, f11 = dx / d, dy / d, -dy / d2, dx / d2
    v0 = z0 - d
    v1 = _wrap(z1 - _wrap(math.atan2(dy, dx) - th))
    pa, pb, pc = c[0, 0], 0.5 * (c[0, 1] + c[1, 0]), c[1, 1]
    m00 = pa * f00 + pb * f01
    m01 = pa * f10 + pb * f11
    m10 = pb * f00 + pc * f01
    m11 = pb * f10 + pc * f11
    s00 = f00 * m00 + f01 * m10 + r[0, 0]
    s01 = f00 * m01 + f01 * m11 + 0.5 * (r[0, 1] + r[1, 0])
    s11 = f10 * m01 + f11 * m11 + r[1, 1]
    return v0, v1, f00, f01, f10, f11, m00, m01, m10, m11, s00, s01, s11


@_jit
def add_information(
    info: FloatArray, eta: FloatArray, v0: float, v1: float, f00: float, f01: float,
    f10: float, f11: float, s00: float, s01: float, s11: float,
) -> None:
    """``info += Hv^T S^-1 Hv`` and ``eta += Hv^T S^-1 v`` (the FastSLAM 2.0 refinement)."""
    det = s00 * s11 - s01 * s01
    g00, g01, g11 = s11 / det, -s01 / det, s00 / det
    h0 = (-f00, -f01, 0.0)
    h1 = (-f10, -f11, -1.0)
    w0 = g00 * v0 + g01 * v1
    w1 = g01 * v0 + g11 * v1
    for i in range(3):
        gi0 = g00 * h0[i] + g01 * h1[i]
        gi1 = g01 * h0[i] + g11 * h1[i]
        for j in range(3):
            info[i, j] += gi0 * h0[j] + gi1 * h1[j]
        eta[i] += h0[i] * w0 + h1[i] * w1


@_jit
def ekf_apply(
    mean: FloatArray, c: FloatArray, v0: float, v1: float, m00: float, m01: float, m10: float,
    m11: float, s00: float, s01: float, s11: float,
) -> float:
    """EKF update in place of ``mean (2,)`` and ``c (2, 2)`` (``K = M S^-1``, ``mu += K v``,
    ``P -= K M^T``); returns ``log N(v; 0, S)``."""
    det = s00 * s11 - s01 * s01
    i00, i01, i11 = s11 / det, -s01 / det, s00 / det
    k00 = m00 * i00 + m01 * i01
    k01 = m00 * i01 + m01 * i11
    k10 = m10 * i00 + m11 * i01
    k11 = m10 * i01 + m11 * i11
    mean[0] += k00 * v0 + k01 * v1
    mean[1] += k10 * v0 + k11 * v1
    pa, pb, pc = c[0, 0], 0.5 * (c[0, 1] + c[1, 0]), c[1, 1]
    n01 = pb - (k00 * m10 + k01 * m11)
    c[0, 0] = pa - (k00 * m00 + k01 * m01)
    c[0, 1] = n01
    c[1, 0] = n01
    c[1, 1] = pc - (k10 * m10 + k11 * m11)
    maha = i00 * v0 * v0 + 2.0 * i01 * v0 * v1 + i11 * v1 * v1
    return -0.5 * maha - 0.5 * math.log(det) - _LOG_2PI


@_jit
def init_landmark(
    mean: FloatArray, c: FloatArray, x: float, y: float, th: float, z0: float, z1: float,
    r: FloatArray,
) -> None:
    """First sighting: ``mean = pose + z0 (cos, sin)(th + z1)``, ``c = Gz R Gz^T``."""
    a = th + z1
    ca, sa = math.cos(a), math.sin(a)
    mean[0] = x + z0 * ca
    mean[1] = y + z0 * sa
    r01 = 0.5 * (r[0, 1] + r[1, 0])
    g00, g01, g10, g11 = ca, -z0 * sa, sa, z0 * ca
    t00 = r[0, 0] * g00 + r01 * g01
    t01 = r[0, 0] * g10 + r01 * g11
    t10 = r01 * g00 + r[1, 1] * g01
    t11 = r01 * g10 + r[1, 1] * g11
    c[0, 0] = g00 * t00 + g01 * t10
    c[0, 1] = g00 * t01 + g01 * t11
    c[1, 0] = c[0, 1]
    c[1, 1] = g10 * t01 + g11 * t11


@_jit
def solve_proposal(
    info: FloatArray, eta: FloatArray, x_pred: FloatArray, pv: FloatArray, xv: FloatArray
) -> None:
    """``Pv = info^-1`` and ``xv = x_pred + Pv eta`` (heading wrapped), into ``pv``, ``xv``."""
    _inv3(info, pv)
    for i in range(3):
        acc = x_pred[i]
        for j in range(3):
            acc += pv[i, j] * eta[j]
        xv[i] = acc
    xv[2] = _wrap(xv[2])


@_jit
def _pose_jacobian(th: float, v: float, g: float, dt: float, model: int) -> tuple[float, float]:
    """``(Gx[0, 2], Gx[1, 2])``: the off-identity entries of the pose Jacobian ``Gx`` of the
    motion model at heading ``th`` (``Gx = I`` except ``d x' / d th`` and ``d y' / d th``)."""
    a = g + th if model == BICYCLE else th + 0.5 * g * dt
    return -v * dt * math.sin(a), v * dt * math.cos(a)


@_jit
def _prior(
    pose: FloatArray, pv_prev: FloatArray, carry: bool, u: FloatArray, dt: float, wb: float,
    model: int, q: FloatArray, floor: FloatArray, x_out: FloatArray, pv_out: FloatArray,
    gu: FloatArray, gpg: FloatArray,
) -> None:
    """One control step of a particle's Gaussian pose prior: ``x_out = f(pose, u)`` and
    ``pv_out = [Gx pv_prev Gx^T] + Gu Q Gu^T + floor`` (Jacobians at ``pose``; the bracket only
    if ``carry``; ``gu (3,2)`` and ``gpg (3,3)`` are scratch). ``pv_out`` may be ``pv_prev``.
    With ``pv_prev = 0`` the result is bit-identical to ``carry=False`` (adding exact zeros)."""
    if carry:
        g02, g12 = _pose_jacobian(pose[2], u[0], u[1], dt, model)
        # Gx P Gx^T into gpg: rows 0, 1 of P gain g * row 2, then columns 0, 1 gain g * column 2
        for j in range(3):
            gpg[0, j] = pv_prev[0, j] + g02 * pv_prev[2, j]
            gpg[1, j] = pv_prev[1, j] + g12 * pv_prev[2, j]
            gpg[2, j] = pv_prev[2, j]
        for i in range(3):
            gpg[i, 0] += g02 * gpg[i, 2]
            gpg[i, 1] += g12 * gpg[i, 2]
    _predict(pose[0], pose[1], pose[2], u[0], u[1], dt, wb, model, x_out, gu)
    for i in range(3):
        for j in range(3):
            acc = floor[i, j]
            if carry:
                acc += 0.5 * (gpg[i, j] + gpg[j, i])
            for a in range(2):
                for b in range(2):
                    acc += gu[i, a] * q[a, b] * gu[j, b]
            pv_out[i, j] = acc


@_jit
def _refine(
    x_pred: FloatArray, pv0: FloatArray, lm_mean: FloatArray, lm_cov: FloatArray, ids: IntArray,
    z: FloatArray, r: FloatArray, info: FloatArray, eta: FloatArray, xv: FloatArray,
    pv: FloatArray, sequential: bool,
) -> None:
    """One particle's FastSLAM 2.0 proposal ``(xv (3,), pv (3,3))`` from its prior
    ``N(x_pred, pv0)`` and the observations ``ids``/``z`` of its mapped landmarks
    ``lm_mean (F,2)``, ``lm_cov (F,2,2)``; with no observation the proposal is the prior.

    ``sequential=False`` (``refine="batch"``): information form, every Jacobian and innovation
    at ``x_pred``. ``sequential=True`` (``refine="sequential"``, Bailey's ``sample_proposal``):
    one observation at a time, each linearised at the mean the previous ones refined,
    ``Pv <- (Pv^-1 + Hv^T Sf^-1 Hv)^-1``, ``xv <- xv + Pv Hv^T Sf^-1 v`` (heading wrapped after
    each). For one observation the two are the same arithmetic, bit for bit."""
    k = ids.shape[0]
    if k == 0:
        xv[:] = x_pred
        pv[:] = pv0
        return
    if sequential:
        xv[:] = x_pred
        pv[:] = pv0
        for o in range(k):
            lid = ids[o]
            _inv3(pv, info)
            eta[:] = 0.0
            v0, v1, f00, f01, f10, f11, _, _, _, _, s00, s01, s11 = landmark_terms(
                lm_mean[lid, 0], lm_mean[lid, 1], lm_cov[lid], xv[0], xv[1], xv[2], z[o, 0],
                z[o, 1], r,
            )
            add_information(info, eta, v0, v1, f00, f01, f10, f11, s00, s01, s11)
            solve_proposal(info, eta, xv, pv, xv)  # reads xv[i] before writing it
        return
    _inv3(pv0, info)
    eta[:] = 0.0
    xp, yp, tp = x_pred[0], x_pred[1], x_pred[2]
    for o in range(k):
        lid = ids[o]
        v0, v1, f00, f01, f10, f11, _, _, _, _, s00, s01, s11 = landmark_terms(
            lm_mean[lid, 0], lm_mean[lid, 1], lm_cov[lid], xp, yp, tp, z[o, 0], z[o, 1], r,
        )
        add_information(info, eta, v0, v1, f00, f01, f10, f11, s00, s01, s11)
    solve_proposal(info, eta, x_pred, pv, xv)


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
    the same arithmetic as :func:`fs2_carry_proposal`'s prior, written out in scalars for the
    silent steps' speed). A particle whose covariance is no longer finite gets a NaN pose, so
    the filter's finiteness check drops it."""
    n = poses.shape[0]
    gu = np.empty((3, 2))
    x = np.empty(3)
    q00, q01, q10, q11 = q[0, 0], q[0, 1], q[1, 0], q[1, 1]
    v, g = u[0], u[1]
    for p in range(n):
        th = poses[p, 2]
        g02, g12 = _pose_jacobian(th, v, g, dt, model)
        _predict(poses[p, 0], poses[p, 1], th, v, g, dt, wb, model, x, gu)
        p00, p01, p02 = pv[p, 0, 0], pv[p, 0, 1], pv[p, 0, 2]
        p10, p11, p12 = pv[p, 1, 0], pv[p, 1, 1], pv[p, 1, 2]
        p20, p21, p22 = pv[p, 2, 0], pv[p, 2, 1], pv[p, 2, 2]
        # A = Gx P
        a00, a01, a02 = p00 + g02 * p20, p01 + g02 * p21, p02 + g02 * p22
        a10, a11, a12 = p10 + g12 * p20, p11 + g12 * p21, p12 + g12 * p22
        # C = A Gx^T
        c00, c01, c02 = a00 + g02 * a02, a01 + g12 * a02, a02
        c10, c11, c12 = a10 + g02 * a12, a11 + g12 * a12, a12
        c20, c21, c22 = p20 + g02 * p22, p21 + g12 * p22, p22
        gpg = ((c00, c01, c02), (c10, c11, c12), (c20, c21, c22))
        ok = True
        for i in range(3):
            for j in range(3):
                acc = floor[i, j]
                acc += 0.5 * (gpg[i][j] + gpg[j][i])
                acc += gu[i, 0] * q00 * gu[j, 0]
                acc += gu[i, 0] * q01 * gu[j, 1]
                acc += gu[i, 1] * q10 * gu[j, 0]
                acc += gu[i, 1] * q11 * gu[j, 1]
                pv[p, i, j] = acc
                ok = ok and math.isfinite(acc)
        if ok:
            poses[p, 0] = x[0]
            poses[p, 1] = x[1]
            poses[p, 2] = x[2]
        else:
            poses[p, 0] = math.nan
            poses[p, 1] = math.nan
            poses[p, 2] = math.nan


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
    :func:`fs2_carry_proposal` (``carry`` True): per particle the prior (:func:`_prior`), then
    its refinement by the observations (:func:`_refine`)."""
    n = poses.shape[0]
    x_pred = np.empty((n, 3))
    pv0 = np.empty((n, 3, 3))
    xv = np.empty((n, 3))
    pv = np.empty((n, 3, 3))
    gu = np.empty((3, 2))
    tmp = np.empty((3, 3))
    info = np.empty((3, 3))
    eta = np.empty(3)
    for p in range(n):
        prev = pv_acc[p] if carry else pv0[p]
        _prior(poses[p], prev, carry, u, dt, wb, model, q, floor, x_pred[p], pv0[p], gu, tmp)
        _refine(x_pred[p], pv0[p], lm_mean[p], lm_cov[p], ids, z, r, info, eta, xv[p], pv[p],
                sequential)
    return x_pred, pv0, xv, pv


@_jit
def fs2_sample(
    x_pred: FloatArray, pv0: FloatArray, xv: FloatArray, pv: FloatArray, eps: FloatArray,
    weigh: bool,
) -> tuple[FloatArray, FloatArray]:
    """Sample ``xs = xv + chol(Pv) eps`` and, if ``weigh``, the log of ``prior / proposal``."""
    n = xv.shape[0]
    xs = np.empty((n, 3))
    corr = np.zeros(n)
    lp = np.empty((3, 3))
    l0 = np.empty((3, 3))
    for p in range(n):
        _chol3(pv[p], lp)
        for i in range(3):
            acc = xv[p, i]
            for j in range(i + 1):
                acc += lp[i, j] * eps[p, j]
            xs[p, i] = acc
        xs[p, 2] = _wrap(xs[p, 2])
        if weigh:
            _chol3(pv0[p], l0)
            log_prior = _chol3_logpdf(
                l0, xs[p, 0] - x_pred[p, 0], xs[p, 1] - x_pred[p, 1],
                _wrap(xs[p, 2] - x_pred[p, 2]),
            )
            log_prop = _chol3_logpdf(
                lp, xs[p, 0] - xv[p, 0], xs[p, 1] - xv[p, 1], _wrap(xs[p, 2] - xv[p, 2])
            )
            corr[p] = log_prior - log_prop
    return xs, corr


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
    """
    n = poses.shape[0]
    k = ids.shape[0]
    loglik = np.zeros(n)
    for p in range(n):
        x, y, th = poses[p, 0], poses[p, 1], poses[p, 2]
        acc = 0.0
        for o in range(k):
            lid = ids[o]
            if known[o]:
                v0, v1, _, _, _, _, m00, m01, m10, m11, s00, s01, s11 = landmark_terms(
                    lm_mean[p, lid, 0], lm_mean[p, lid, 1], lm_cov[p, lid], x, y, th, z[o, 0],
                    z[o, 1], r,
                )
                acc += ekf_apply(
                    lm_mean[p, lid], lm_cov[p, lid], v0, v1, m00, m01, m10, m11, s00, s01, s11
                )
            else:
                init_landmark(lm_mean[p, lid], lm_cov[p, lid], x, y, th, z[o, 0], z[o, 1], r)
        loglik[p] = acc
    return loglik


@_jit
def nonfinite_particles(
    poses: FloatArray, lm_mean: FloatArray, lm_cov: FloatArray, ids: IntArray, logw: FloatArray
) -> NDArray[np.bool_]:
    """``(N,)`` particles whose pose, touched landmarks (``ids``) or log-weight went NaN/inf
    (a log-weight of ``-inf`` is a legitimate zero weight and not flagged)."""
    n = poses.shape[0]
    bad = np.zeros(n, dtype=np.bool_)
    for p in range(n):
        ok = not math.isnan(logw[p]) and logw[p] != math.inf
        for i in range(3):
            ok = ok and math.isfinite(poses[p, i])
        for o in range(ids.shape[0]):
            lid = ids[o]
            ok = ok and math.isfinite(lm_mean[p, lid, 0]) and math.isfinite(lm_mean[p, lid, 1])
            ok = ok and math.isfinite(lm_cov[p, lid, 0, 0]) and math.isfinite(lm_cov[p, lid, 1, 1])
            ok = ok and math.isfinite(lm_cov[p, lid, 0, 1])
        bad[p] = not ok
    return bad


@_jit
def pose_moments(w: FloatArray, poses: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(pose_mean (3,), pose_cov (3, 3))``: the weighted mean pose (circular mean of the
    heading) and covariance (heading differences wrapped) of ``poses (N, 3)``."""
    n = poses.shape[0]
    pm = np.zeros(3)
    sx = 0.0
    cx = 0.0
    for p in range(n):
        pm[0] += w[p] * poses[p, 0]
        pm[1] += w[p] * poses[p, 1]
        sx += w[p] * math.sin(poses[p, 2])
        cx += w[p] * math.cos(poses[p, 2])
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
