"""Compiled kernels (numba) of FastSLAM with per-particle maximum-likelihood data association.

The hot path of :mod:`filters.association`, with the conventions of :mod:`filters.kernels`:
compiled loops over particles × observations × landmarks, no randomness inside a kernel, poses
``(N, 3)`` ``(x [m], y [m], theta [rad])``, observations ``z (k, 2)`` ``(range [m], bearing
[rad])``, ``R`` the ``(2, 2)`` observation covariance.

Per-particle maps: particle ``p`` holds ``counts[p]`` landmarks in slots ``0 .. counts[p]-1`` of
its row of a :class:`filters.landmark_store.LandmarkStore` of one filter (``C`` slots, the
capacity, grown by the caller): slot ``j`` is entry ``j % B`` of block ``table[p, j // B]`` of
the shared pool (``pool_mean (P, B, 2)``, ``pool_cov (P, B, 2, 2)``, ``table (N, C/B)``), and
every write goes through the store's copy on write (a block shared with other particles is
copied first; the caller reserves free blocks), so resampling copies table rows, never a
landmark. Each landmark has a ``key`` (``keys (N, C)`` int64, dense: the index, counted from
the filter's reset, of the observation that created it; ``-1`` in empty slots) and a
visibility counter (``counters (N, C)`` int64, dense). Associations ``slots (N, k)`` give,
per particle and observation, the landmark slot it was fused with, ``-1`` for "new landmark".

The math is in the :mod:`filters.association` module docstring; the EKF update and the
inverse-observation initialisation are the same arithmetic as :func:`filters.kernels.fuse`.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from filters.kernels import (
    _inv3,
    _wrap,
    add_information,
    ekf_apply,
    init_landmark,
    landmark_terms,
    solve_proposal,
)
from filters.landmark_store import _writable

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

_LOG_2PI = math.log(2.0 * math.pi)

_jit = numba.njit(cache=True, fastmath=False, nogil=True)


Int32Array = NDArray[np.int32]
Int64Array = NDArray[np.int64]


#: Relative and absolute slack of :func:`associate`'s block test, far above the rounding error
#: of its distances and variances (a few ulp), so a skipped block provably holds no candidate.
_GATE_SLACK = 1e-6
#: A block is only skipped when its box lies this far from the pose at least (so that no
#: landmark's distance rounds to 0, where the exact score is NaN) and within ``1 / _TINY``.
_TINY = 1e-150


@_jit
def _summarise(pool_mean: FloatArray, pool_cov: FloatArray, b: int, box: FloatArray) -> None:
    """``box[b] = (xmin, xmax, ymin, ymax, pmax)`` over every entry of block ``b``, with
    ``pmax = max(P00, P11) + |(P01 + P10) / 2|`` >= ``f P f^T`` for every unit ``f``
    (Gershgorin); ``pmax = inf`` if any entry is not finite (the block is then never
    skipped)."""
    xmin = ymin = math.inf
    xmax = ymax = -math.inf
    pmax = 0.0
    for s in range(pool_mean.shape[1]):
        mx, my = pool_mean[b, s, 0], pool_mean[b, s, 1]
        c = pool_cov[b, s]
        pa, pb, pcc = c[0, 0], 0.5 * (c[0, 1] + c[1, 0]), c[1, 1]
        if not (math.isfinite(mx) and math.isfinite(my) and math.isfinite(pa)
                and math.isfinite(pb) and math.isfinite(pcc)):  # fmt: skip
            pmax = math.inf
            break
        xmin, xmax = min(xmin, mx), max(xmax, mx)
        ymin, ymax = min(ymin, my), max(ymax, my)
        pmax = max(pmax, max(pa, pcc) + abs(pb))
    box[b, 0], box[b, 1], box[b, 2], box[b, 3], box[b, 4] = xmin, xmax, ymin, ymax, pmax


@_jit
def _block_outside_gate(
    bx: FloatArray, x: float, y: float, qmax: float, r00: float, gate: float, z: FloatArray,
    zmax: float,
) -> bool:
    """Whether no landmark of a block with summary ``bx`` (:func:`_summarise`) can pass the
    range pre-gate of :func:`associate` for any observation: every landmark's distance ``d``
    lies in ``[lo, hi]`` (the box's nearest and farthest points from ``(x, y)``) and its
    ``S00 <= pmax + qmax + r00``, so ``|z_o - d| > sqrt(gate * that)`` (with slack) for every
    ``o`` rejects every pair. ``False`` whenever anything is not finite. ``zmax`` is the largest
    observed range (ranges are > 0): a block beyond it is decided by one comparison."""
    gx = max(bx[0] - x, 0.0, x - bx[1])
    gy = max(bx[2] - y, 0.0, y - bx[3])
    lo = math.sqrt(gx * gx + gy * gy)
    fx = max(abs(x - bx[0]), abs(x - bx[1]))
    fy = max(abs(y - bx[2]), abs(y - bx[3]))
    hi = math.sqrt(fx * fx + fy * fy)
    g = math.sqrt(gate * (bx[4] + qmax + r00))
    if not (lo > _TINY and hi < 1.0 / _TINY and g < 1.0 / _TINY):
        return False  # also False for NaN
    if zmax + g * (1.0 + _GATE_SLACK) + _GATE_SLACK * (zmax + hi) + _TINY < lo:
        return True  # every range <= zmax, and the slack grows with the range
    for o in range(z.shape[0]):
        zr = z[o, 0]
        tol = g * (1.0 + _GATE_SLACK) + _GATE_SLACK * (abs(zr) + hi) + _TINY
        if not (zr + tol < lo or zr - tol > hi):
            return False
    return True


@_jit
def associate(
    poses: FloatArray,
    pose_cov: FloatArray,
    use_pose_cov: bool,
    table: Int32Array,
    pool_mean: FloatArray,
    pool_cov: FloatArray,
    block: int,
    counts: IntArray,
    z: FloatArray,
    r: FloatArray,
    gate: float,
    log_p0: float,
    box: FloatArray,
    box_valid: BoolArray,
) -> IntArray:
    """Maximum-likelihood association of every particle: ``slots (N, k)``, ``-1`` = new.

    For particle ``p`` and landmark ``j`` (read through ``table (N, C/B)``) the innovation
    covariance at ``poses[p]`` is ``S = Hf P_j Hf^T + R`` (+ ``Hv pose_cov[p] Hv^T`` if
    ``use_pose_cov``). A pair ``(o, j)`` is a candidate when its squared Mahalanobis distance
    ``v^T S^-1 v <= gate`` and its log-likelihood ``log N(v; 0, S) >= log_p0``. Candidates are
    assigned greedily by decreasing likelihood, each observation and each landmark at most once
    (mutual exclusion within a step); observations left over are new landmarks. Ties go to the
    lower slot, then the lower observation index.

    Candidate search: a pair is scored only if it passes a range pre-gate
    (``v0^2 <= gate * S00``, implied by the gate since ``v^T S^-1 v >= v0^2 / S00``), and a
    full block of the particle's map is skipped without reading its landmarks when a cached
    bound (``box (P, 5)``, :func:`_summarise`, recomputed where ``box_valid (P,)`` is false and
    then marked valid) proves that none of its landmarks passes the pre-gate for any
    observation (:func:`_block_outside_gate`). Both only drop pairs that cannot be candidates,
    so the associations are those of scoring every pair. The caller invalidates the summary of
    every block it writes (or of all of them when the pool is reallocated).
    """
    n = poses.shape[0]
    k = z.shape[0]
    cap = table.shape[1] * block
    slots = np.full((n, k), -1, dtype=np.int64)
    if k == 0:
        return slots
    cand_ll = np.empty(k * cap)
    cand_o = np.empty(k * cap, dtype=np.int64)
    cand_j = np.empty(k * cap, dtype=np.int64)
    used_o = np.zeros(k, dtype=np.bool_)
    used_j = np.zeros(cap, dtype=np.bool_)
    zb_obs = np.empty(k)
    zmax = 0.0
    for o in range(k):
        zb_obs[o] = _wrap(z[o, 1])
        zmax = max(zmax, z[o, 0])
    r01 = 0.5 * (r[0, 1] + r[1, 0])
    for p in range(n):
        x, y, th = poses[p, 0], poses[p, 1], poses[p, 2]
        qxx = qxy = qyy = qxt = qyt = qtt = 0.0
        if use_pose_cov:
            pc = pose_cov[p]
            qxx, qyy, qtt = pc[0, 0], pc[1, 1], pc[2, 2]
            qxy = 0.5 * (pc[0, 1] + pc[1, 0])
            qxt = 0.5 * (pc[0, 2] + pc[2, 0])
            qyt = 0.5 * (pc[1, 2] + pc[2, 1])
        qmax = max(qxx, qyy) + abs(qxy)  # >= f Qxy f^T for a unit f (Gershgorin)
        nc = 0
        m = counts[p]
        for col in range((m + block - 1) // block):
            b = table[p, col]
            j0 = col * block
            j1 = min(m, j0 + block)
            if j1 - j0 == block:
                if not box_valid[b]:
                    _summarise(pool_mean, pool_cov, b, box)
                    box_valid[b] = True
                if _block_outside_gate(box[b], x, y, qmax, r[0, 0], gate, z, zmax):
                    continue
            for j in range(j0, j1):
                s = j - j0
                dx = pool_mean[b, s, 0] - x
                dy = pool_mean[b, s, 1] - y
                d = math.sqrt(dx * dx + dy * dy)
                inv_d = 1.0 / d
                f00, f01 = dx * inv_d, dy * inv_d
                c = pool_cov[b, s]
                pa, pb, pcc = c[0, 0], 0.5 * (c[0, 1] + c[1, 0]), c[1, 1]
                m00 = pa * f00 + pb * f01
                m10 = pb * f00 + pcc * f01
                s00 = f00 * m00 + f01 * m10 + r[0, 0]
                if use_pose_cov:
                    # Hv = -[[f00, f01, 0], [f10, f11, 1]]: the Hv pose_cov Hv^T terms.
                    a0 = qxx * f00 + qxy * f01
                    a1 = qxy * f00 + qyy * f01
                    s00 += f00 * a0 + f01 * a1
                # Range pre-gate: v^T S^-1 v >= v0^2 / S00 for any v, so a pair failing it
                # fails the gate; the rest of S and the bearing are computed only once a pair
                # passes.
                bound = gate * s00
                ready = False
                i00 = i01 = i11 = norm = zb = 0.0
                for o in range(k):
                    v0 = z[o, 0] - d
                    if v0 * v0 > bound:
                        continue
                    if not ready:
                        f10, f11 = -f01 * inv_d, f00 * inv_d
                        m01 = pa * f10 + pb * f11
                        m11 = pb * f10 + pcc * f11
                        s01 = f00 * m01 + f01 * m11 + r01
                        s11 = f10 * m01 + f11 * m11 + r[1, 1]
                        if use_pose_cov:
                            b0 = qxx * f10 + qxy * f11
                            b1 = qxy * f10 + qyy * f11
                            s01 += f10 * a0 + f11 * a1 + f00 * qxt + f01 * qyt
                            s11 += f10 * b0 + f11 * b1 + 2.0 * (f10 * qxt + f11 * qyt) + qtt
                        det = s00 * s11 - s01 * s01
                        i00, i01, i11 = s11 / det, -s01 / det, s00 / det
                        norm = -0.5 * math.log(det) - _LOG_2PI
                        zb = _wrap(math.atan2(dy, dx) - th)
                        ready = True
                    v1 = zb_obs[o] - zb  # both in [-pi, pi): one conditional wrap suffices
                    if v1 >= math.pi:
                        v1 -= 2.0 * math.pi
                    elif v1 < -math.pi:
                        v1 += 2.0 * math.pi
                    maha = i00 * v0 * v0 + 2.0 * i01 * v0 * v1 + i11 * v1 * v1
                    if maha > gate:
                        continue
                    ll = -0.5 * maha + norm
                    if ll < log_p0:
                        continue
                    cand_ll[nc] = -ll
                    cand_o[nc] = o
                    cand_j[nc] = j
                    nc += 1
        if nc == 0:
            continue
        order = np.argsort(cand_ll[:nc], kind="mergesort")
        used_o[:] = False
        for i in range(nc):
            c_ = order[i]
            o = cand_o[c_]
            j = cand_j[c_]
            if used_o[o] or used_j[j]:
                continue
            used_o[o] = True
            used_j[j] = True
            slots[p, o] = j
        for o in range(k):  # clear only what was set (not O(C) per particle)
            if slots[p, o] >= 0:
                used_j[slots[p, o]] = False
    return slots


@_jit
def fs2_proposal_assoc(
    x_pred: FloatArray,
    pv0: FloatArray,
    table: Int32Array,
    pool_mean: FloatArray,
    pool_cov: FloatArray,
    block: int,
    slots: IntArray,
    z: FloatArray,
    r: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """FastSLAM 2.0 proposal ``(xv (N,3), Pv (N,3,3))`` refined by each particle's associated
    observations (``slots[p, o] >= 0``), Jacobians at the predicted pose ``x_pred``; particles
    with no association keep the prior (``xv = x_pred``, ``Pv = Pv0``). The arithmetic of
    :func:`filters.kernels.fs2_proposal` with a per-particle landmark for each observation."""
    n = x_pred.shape[0]
    k = z.shape[0]
    xv = x_pred.copy()
    pv = pv0.copy()
    info = np.empty((3, 3))
    eta = np.empty(3)
    for p in range(n):
        n_assoc = 0
        for o in range(k):
            if slots[p, o] >= 0:
                n_assoc += 1
        if n_assoc == 0:
            continue
        _inv3(pv0[p], info)
        eta[:] = 0.0
        xp, yp, tp = x_pred[p, 0], x_pred[p, 1], x_pred[p, 2]
        for o in range(k):
            lid = slots[p, o]
            if lid < 0:
                continue
            b = table[p, lid // block]
            s = lid % block
            v0, v1, f00, f01, f10, f11, _, _, _, _, s00, s01, s11 = landmark_terms(
                pool_mean[b, s, 0], pool_mean[b, s, 1], pool_cov[b, s], xp, yp, tp, z[o, 0],
                z[o, 1], r,
            )
            add_information(info, eta, v0, v1, f00, f01, f10, f11, s00, s01, s11)
        solve_proposal(info, eta, x_pred[p], pv[p], xv[p])
    return xv, pv


@_jit
def fuse_assoc(
    poses: FloatArray,
    table: Int32Array,
    lineage: Int64Array,
    owner: Int64Array,
    pool_mean: FloatArray,
    pool_cov: FloatArray,
    free: Int32Array,
    n_free: Int64Array,
    block: int,
    keys: IntArray,
    counters: IntArray,
    counts: IntArray,
    slots: IntArray,
    z: FloatArray,
    r: FloatArray,
    log_p0: float,
    key_base: int,
    box_valid: BoolArray,
) -> tuple[FloatArray, IntArray, IntArray]:
    """Map update at the sampled poses, in place (copy on write: the free list must hold
    ``N * min(k, C/B)`` blocks); returns ``(loglik (N,), assoc_keys (N, k), touched (N, k))``.

    An associated observation (``slots[p, o] = j >= 0``) updates landmark ``j`` by an EKF step
    and adds ``log N(v; 0, S)`` at the sampled pose; a new one (``-1``) is appended at slot
    ``counts[p]`` (``counts`` is incremented; the caller has made room) from the inverse
    observation with covariance ``Gz R Gz^T``, key ``key_base + o`` and counter 1, and adds
    ``log_p0``. ``assoc_keys[p, o]`` is the key of the associated landmark or ``-1`` (new);
    ``touched[p, o]`` the slot written. Every block written is marked in ``box_valid (P,)`` as
    needing a new summary (:func:`associate`).
    """
    n = poses.shape[0]
    k = z.shape[0]
    loglik = np.zeros(n)
    assoc_keys = np.full((n, k), -1, dtype=np.int64)
    touched = np.empty((n, k), dtype=np.int64)
    for p in range(n):
        x, y, th = poses[p, 0], poses[p, 1], poses[p, 2]
        acc = 0.0
        for o in range(k):
            lid = slots[p, o]
            if lid >= 0:
                assoc_keys[p, o] = keys[p, lid]
                touched[p, o] = lid
                b = _writable(
                    table, lineage, owner, pool_mean, pool_cov, free, n_free, p, lid // block
                )
                box_valid[b] = False
                s = lid % block
                v0, v1, _, _, _, _, m00, m01, m10, m11, s00, s01, s11 = landmark_terms(
                    pool_mean[b, s, 0], pool_mean[b, s, 1], pool_cov[b, s], x, y, th, z[o, 0],
                    z[o, 1], r,
                )
                acc += ekf_apply(
                    pool_mean[b, s], pool_cov[b, s], v0, v1, m00, m01, m10, m11, s00, s01, s11
                )
            else:
                lid = counts[p]
                counts[p] = lid + 1
                touched[p, o] = lid
                keys[p, lid] = key_base + o
                counters[p, lid] = 1
                b = _writable(
                    table, lineage, owner, pool_mean, pool_cov, free, n_free, p, lid // block
                )
                box_valid[b] = False
                s = lid % block
                init_landmark(pool_mean[b, s], pool_cov[b, s], x, y, th, z[o, 0], z[o, 1], r)
                acc += log_p0
        loglik[p] = acc
    return loglik, assoc_keys, touched


@_jit
def negative_evidence(
    poses: FloatArray,
    table: Int32Array,
    pool_mean: FloatArray,
    block: int,
    counters: IntArray,
    n_before: IntArray,
    slots: IntArray,
    min_range: float,
    max_range: float,
    half_fov: float,
) -> IntArray:
    """Visibility counters, in place; returns ``first (N,)``, the first slot of each particle
    whose counter fell below 0 (``-1``: none), for :func:`remove_dropped`.

    For each landmark that existed before the step (slots ``< n_before[p]``): observed this
    step (``slots[p, o] == j``) -> counter + 1; not observed but inside the sensor footprint seen
    from ``poses[p]`` (``min_range <= range <= max_range``, ``|bearing| <= half_fov``) -> counter
    − 1; otherwise unchanged. Reads the maps only.
    """
    n = poses.shape[0]
    k = slots.shape[1]
    cap = table.shape[1] * block
    first = np.full(n, -1, dtype=np.int64)
    observed = np.zeros(cap, dtype=np.bool_)
    for p in range(n):
        nb = n_before[p]
        observed[:nb] = False
        for o in range(k):
            j = slots[p, o]
            if j >= 0:
                observed[j] = True
        x, y, th = poses[p, 0], poses[p, 1], poses[p, 2]
        for j in range(nb):
            if observed[j]:
                counters[p, j] += 1
                continue
            b = table[p, j // block]
            s = j % block
            dx = pool_mean[b, s, 0] - x
            dy = pool_mean[b, s, 1] - y
            d = math.sqrt(dx * dx + dy * dy)
            if d < min_range or d > max_range:
                continue
            if abs(_wrap(math.atan2(dy, dx) - th)) > half_fov:
                continue
            counters[p, j] -= 1
            if counters[p, j] < 0 and first[p] < 0:
                first[p] = j
    return first


@_jit
def remove_dropped(
    table: Int32Array,
    lineage: Int64Array,
    owner: Int64Array,
    pool_mean: FloatArray,
    pool_cov: FloatArray,
    free: Int32Array,
    n_free: Int64Array,
    block: int,
    keys: IntArray,
    counters: IntArray,
    counts: IntArray,
    first: IntArray,
    box_valid: BoolArray,
) -> IntArray:
    """Remove every landmark whose counter is below 0 (particles with ``first[p] >= 0``, from
    :func:`negative_evidence`) and compact the remaining slots in order (emptied slots: zero
    mean and covariance, key −1, counter 0), in place, copy on write (the free list must hold
    the blocks of slots ``first[p] .. counts[p]-1`` of every such particle; every block written
    is marked in ``box_valid``); returns the landmarks removed ``(N,)``."""
    n = counts.shape[0]
    removed = np.zeros(n, dtype=np.int64)
    for p in range(n):
        if first[p] < 0:
            continue
        w = first[p]
        m = counts[p]
        bw = -1
        for j in range(first[p], m):
            if counters[p, j] < 0:
                continue
            if w != j:
                bj = table[p, j // block]
                sj = j % block
                bw = _writable(
                    table, lineage, owner, pool_mean, pool_cov, free, n_free, p, w // block
                )
                box_valid[bw] = False
                sw = w % block
                pool_mean[bw, sw, 0] = pool_mean[bj, sj, 0]
                pool_mean[bw, sw, 1] = pool_mean[bj, sj, 1]
                for a in range(2):
                    for c in range(2):
                        pool_cov[bw, sw, a, c] = pool_cov[bj, sj, a, c]
                keys[p, w] = keys[p, j]
                counters[p, w] = counters[p, j]
            w += 1
        for j in range(w, m):
            bw = _writable(table, lineage, owner, pool_mean, pool_cov, free, n_free, p, j // block)
            box_valid[bw] = False
            sw = j % block
            pool_mean[bw, sw, 0] = 0.0
            pool_mean[bw, sw, 1] = 0.0
            for a in range(2):
                for c in range(2):
                    pool_cov[bw, sw, a, c] = 0.0
            keys[p, j] = -1
            counters[p, j] = 0
        removed[p] = m - w
        counts[p] = w
    return removed


@_jit
def nonfinite_assoc(
    poses: FloatArray,
    table: Int32Array,
    pool_mean: FloatArray,
    pool_cov: FloatArray,
    block: int,
    touched: IntArray,
    logw: FloatArray,
) -> BoolArray:
    """``(N,)`` particles whose pose, touched landmark slots (``touched (N, k)``) or log-weight
    went NaN/inf (a log-weight of ``-inf`` is a legitimate zero weight and not flagged)."""
    n = poses.shape[0]
    bad = np.zeros(n, dtype=np.bool_)
    for p in range(n):
        ok = not math.isnan(logw[p]) and logw[p] != math.inf
        for i in range(3):
            ok = ok and math.isfinite(poses[p, i])
        for o in range(touched.shape[1]):
            lid = touched[p, o]
            b = table[p, lid // block]
            s = lid % block
            ok = ok and math.isfinite(pool_mean[b, s, 0]) and math.isfinite(pool_mean[b, s, 1])
            ok = ok and math.isfinite(pool_cov[b, s, 0, 0]) and math.isfinite(pool_cov[b, s, 1, 1])
            ok = ok and math.isfinite(pool_cov[b, s, 0, 1])
        bad[p] = not ok
    return bad
