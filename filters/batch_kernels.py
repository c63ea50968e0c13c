"""Compiled FastSLAM step over K filters at once (arrays with a leading env axis).

The known-association FastSLAM 1.0/2.0 step has one implementation: :func:`propose_and_fuse`
(pose sampling, weighting, map update, dropping non-finite particles) and :func:`normalise`
over ``K`` particle sets, each env's work done by the per-filter kernels of
:mod:`filters.kernels`. :meth:`filters.fastslam.FastSLAMBase.step` calls them with ``K = 1``
(views of its own arrays) and :class:`filters.batch.FilterBatch` with ``K`` envs, so a batched
env's results equal the single filter's bit for bit.

Shapes: poses ``(K, N, 3)``, the maps in a :class:`filters.landmark_store.LandmarkStore` (block
table ``(K, N, F/B)`` into a shared pool), log-weights ``(K, N)``, seen ``(K, F)``, FastSLAM 2.0
carried covariances ``(K, N, 3, 3)``, ``active (K,)`` the envs to step. Randomness enters only
through each env's own ``numpy.random.Generator`` (``gens[k]``: numba shares its state and
algorithms), in the single filter's order: the pose noise first
(:func:`draw_pose_noise_batch`, :func:`draws_pose_noise`), then the resampler's uniform
(:func:`draw_resampling_uniforms`, inside :func:`weigh_and_resample`).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from filters import kernels
from filters.grr import _grr_kernel
from filters.landmark_store import (
    copy_row,
    empty_maps,
    gather,
    landmark_moments,
    resample_rows,
    scatter,
)
from filters.motion import step as motion_step
from filters.resampling import _rsr_counts
from filters.validation import MAX_COORDINATE

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]
Int32Array = NDArray[np.int32]
Int64Array = NDArray[np.int64]

_jit = numba.njit(cache=True, fastmath=False, nogil=True)

#: Filter kinds of the kernels.
FS1 = 1
FS2 = 2


@_jit
def draws_pose_noise(kind: int, carry: bool, n_obs: int) -> bool:
    """Whether a step with ``n_obs`` observation rows draws pose noise from the filter's
    generator (before the resampler's draws): FastSLAM 1.0 always (``(N, 2)``), FastSLAM 2.0
    (``(N, 3)``) unless it carries its prior (``proposal="interval"``) through a step without
    observations."""
    return kind == FS1 or not carry or n_obs > 0


@_jit
def draw_pose_noise_batch(
    gens: list[np.random.Generator], active: BoolArray, kind: int, carry: bool,
    counts: IntArray, eps: FloatArray,
) -> None:
    """Every active env's pose noise from its own generator ``gens[k]``, in place: ``eps[k]``
    ``(N, d)`` gets ``standard_normal((N, d))`` in C order when :func:`draws_pose_noise` says
    the step draws (the stream ``gens[k].standard_normal(out=eps[k])`` would give, bit for bit:
    numba's ``Generator`` shares numpy's bit generator state and algorithms)."""
    for k in range(eps.shape[0]):
        if not active[k] or not draws_pose_noise(kind, carry, counts[k]):
            continue
        g = gens[k]
        e = eps[k]
        for p in range(e.shape[0]):
            for j in range(e.shape[1]):
                e[p, j] = g.standard_normal()


@_jit
def draw_resampling_uniforms(
    gens: list[np.random.Generator], due: BoolArray, v: FloatArray
) -> None:
    """``v[k] = 1 - U`` from ``gens[k].random()`` for every env with ``due[k]``: the one
    uniform of the RSR / GRR resamplers (in float64, as theirs)."""
    for k in range(v.shape[0]):
        if due[k]:
            v[k] = 1.0 - gens[k].random()


def fs1_move(
    poses: FloatArray, u: FloatArray, eps: FloatArray, chol_q: FloatArray, motion: str,
    dt: float, wheelbase: float,
) -> FloatArray:
    """FastSLAM 1.0's proposal: every particle moves by its own noisy control
    ``u + chol_q eps`` (``poses (..., N, 3)``, ``u (..., 1, 2)`` or ``(2,)``, ``eps (..., N,
    2)`` standard normals); returns the new poses."""
    noisy = u + eps @ chol_q.T
    out: FloatArray = motion_step(motion, poses, noisy, dt, wheelbase)
    return out


@_jit
def _mark_far(poses: FloatArray) -> None:
    """:func:`filters.fastslam.mark_far_poses` of one env's freshly sampled poses ``(N, 3)``:
    a particle beyond ``|x|, |y| <= MAX_COORDINATE`` (or non-finite) becomes NaN, in place."""
    for p in range(poses.shape[0]):
        if not (abs(poses[p, 0]) <= MAX_COORDINATE and abs(poses[p, 1]) <= MAX_COORDINATE):
            poses[p, 0] = math.nan
            poses[p, 1] = math.nan
            poses[p, 2] = math.nan


@_jit
def propose_and_fuse(
    kind: int, active: BoolArray, poses: FloatArray, u: FloatArray, dt: float, wb: float,
    model: int, q: FloatArray, floor: FloatArray, table: Int32Array, lineage: Int64Array,
    next_lineage: Int64Array, owner: Int64Array, pool_mean: FloatArray, pool_cov: FloatArray,
    free: Int32Array, n_free: Int64Array, block: int,
    obs: FloatArray, counts: IntArray, seen: BoolArray, r: FloatArray, eps: FloatArray,
    logw: FloatArray, n_bad: IntArray, carry: bool, pv: FloatArray, pending: BoolArray,
    sequential: bool = False,
) -> int:
    """Pose sampling (FastSLAM 2.0 proposal; FastSLAM 1.0 poses are already moved), weighting
    and map update of every active env, in place: the known-association FastSLAM step before
    normalisation (:meth:`filters.fastslam.FastSLAMBase.step` calls it with ``K = 1``).
    ``obs (K, M, 3)`` rows ``(id, range, bearing)``, ``counts (K,)`` rows used per env;
    ``logw (K, N)`` gains the proposal correction and the log-likelihoods.
    ``n_bad[k]``: particles found non-finite, given zero weight and a healthy particle's state
    (``N``: every particle, the env diverged and is left as is). Returns the first env that
    diverged so, or -1.

    FastSLAM 2.0 with ``carry`` (``proposal="interval"``): ``pv (K, N, 3, 3)`` are the carried
    prior covariances and ``pending[k]`` whether env ``k`` carries one (the poses are then the
    predicted means); a step without an observation of a mapped landmark carries the prior
    (:func:`filters.kernels.fs2_carry`), and one with observations samples once from ``eps[k]``
    (drawn by the caller iff the env has observations or ``carry`` is off). ``sequential``:
    FastSLAM 2.0's ``refine="sequential"`` (the proposal refined one observation at a time,
    :func:`filters.kernels._refine`); the default is ``refine="batch"``.

    The maps are a :class:`filters.landmark_store.LandmarkStore`'s arrays (``table (K, N,
    F/B)``, ``lineage (K, N)``, the pool, its owners and free list, ``block`` = B): each env's
    observed landmarks are gathered into a dense working set ``(N, u, ...)`` of the ``u``
    distinct ids of its scan, the per-filter kernels run on it (the dense arithmetic, bit for
    bit) and it is written back copy-on-write. The free list must hold ``N * counts[k]``
    blocks per active env (:meth:`~filters.landmark_store.LandmarkStore.reserve`)."""
    n_env = poses.shape[0]
    n = poses.shape[1]
    # work buffers for the largest scan, reused by every env (views of the first rows)
    m_max = 0
    for k in range(n_env):
        if active[k] and counts[k] > m_max:
            m_max = counts[k]
    ids_buf = np.empty(m_max, dtype=np.intp)
    uid_buf = np.empty(m_max, dtype=np.intp)
    z_buf = np.empty((m_max, 2))
    known_buf = np.empty(m_max, dtype=np.bool_)
    wm_buf = np.empty(n * m_max * 2)
    wc_buf = np.empty(n * m_max * 4)
    corr = np.empty(n)
    diverged = -1
    for k in range(n_env):
        if not active[k]:
            continue
        m = counts[k]
        # ids[o]: the local index (into uid, the scan's distinct landmark ids) of row o
        ids = ids_buf[:m]
        uid = uid_buf[:m]
        nu = 0
        z = z_buf[:m]
        known = known_buf[:m]
        n_known = 0
        for o in range(m):
            lid = np.intp(obs[k, o, 0])
            loc = -1
            for j in range(nu):
                if uid[j] == lid:
                    loc = j
            if loc < 0:
                loc = nu
                uid[nu] = lid
                nu += 1
            ids[o] = loc
            z[o, 0] = obs[k, o, 1]
            z[o, 1] = obs[k, o, 2]
            known[o] = seen[k, lid]
            if known[o]:
                n_known += 1
        uid = uid[:nu]
        wm = wm_buf[: n * nu * 2].reshape((n, nu, 2))
        wc = wc_buf[: n * nu * 4].reshape((n, nu, 2, 2))
        gather(table[k], pool_mean, pool_cov, uid, block, wm, wc)
        lw = logw[k]
        corr[:] = 0.0
        if kind == FS2:
            if carry and n_known == 0:
                kernels.fs2_carry(poses[k], pv[k], u[k], dt, wb, model, q, floor)
                pending[k] = True
            else:
                kid = np.empty(n_known, dtype=np.intp)
                kz = np.empty((n_known, 2))
                j = 0
                for o in range(m):
                    if known[o]:
                        kid[j] = ids[o]
                        kz[j, 0] = z[o, 0]
                        kz[j, 1] = z[o, 1]
                        j += 1
                kernels.fs2_propose_sample(
                    poses[k], pv[k], pending[k], u[k], dt, wb, model, q, floor, wm, wc, kid, kz,
                    r, sequential, eps[k], corr,
                )
                _mark_far(poses[k])
                if pending[k]:
                    pv[k] = 0.0
                    pending[k] = False
        for p in range(n):
            lw[p] += corr[p]
        if kind == FS2 and m > 0 and pending[k]:
            # only new landmarks while a prior is carried: sample from the carried prior
            xs, _ = kernels.fs2_sample(poses[k], pv[k], poses[k], pv[k], eps[k], False)
            poses[k] = xs
            _mark_far(poses[k])
            pv[k] = 0.0
            pending[k] = False
        # map update in rounds in which every id occurs once (a landmark observed twice
        # updates the estimate its first sighting produced), rows in order within a round
        rank = np.zeros(m, dtype=np.intp)
        n_rounds = 1 if m > 0 else 0
        for o in range(m):
            for prev in range(o):
                if ids[prev] == ids[o]:
                    rank[o] += 1
            if rank[o] + 1 > n_rounds:
                n_rounds = rank[o] + 1
        for rnd in range(n_rounds):
            mr = 0
            for o in range(m):
                if rank[o] == rnd:
                    mr += 1
            rid = np.empty(mr, dtype=np.intp)
            rz = np.empty((mr, 2))
            rknown = np.empty(mr, dtype=np.bool_)
            j = 0
            for o in range(m):
                if rank[o] == rnd:
                    rid[j] = ids[o]
                    rz[j, 0] = z[o, 0]
                    rz[j, 1] = z[o, 1]
                    rknown[j] = seen[k, uid[ids[o]]]
                    j += 1
            loglik = kernels.fuse(poses[k], wm, wc, rid, rz, rknown, r)
            for p in range(n):
                lw[p] += loglik[p]
            for o in range(mr):
                seen[k, uid[rid[o]]] = True
        bad = kernels.nonfinite_particles(poses[k], wm, wc, ids, lw)
        nb = 0
        good = -1
        for p in range(n):
            if bad[p]:
                nb += 1
            elif good < 0:
                good = p
        n_bad[k] = nb
        if nb == 0 or nb == n:
            bad[:] = False
        scatter(
            table[k], lineage[k], owner, pool_mean, pool_cov, free, n_free, uid, block, wm, wc,
            bad,
        )
        if nb == n and diverged < 0:
            diverged = k
        if nb == 0 or nb == n:
            continue
        # zero weight and a healthy particle's state (its whole map: the table row)
        for p in range(n):
            if bad[p]:
                lw[p] = -np.inf
                poses[k, p] = poses[k, good]
                copy_row(table[k], lineage[k], next_lineage, p, good)
                if kind == FS2:
                    pv[k, p] = pv[k, good]
    return diverged


@_jit
def reset_rows(
    k: int, pose: FloatArray, poses: FloatArray, table: Int32Array, lineage: Int64Array,
    next_lineage: Int64Array, seen: BoolArray, pv: FloatArray, pending: BoolArray,
    logw: FloatArray, ess: FloatArray, weights_reset: BoolArray, resampled: BoolArray,
    ancestors: IntArray, distinct: IntArray, pre_w: FloatArray, pre_poses: FloatArray,
    grr_kind: NDArray[np.int8], grr_selected: Int64Array, steps: Int64Array,
    uniform_logw: float,
) -> None:
    """Env ``k``'s state rows as a fresh filter's (:meth:`filters.batch.FilterBatch.reset_env`):
    every particle at ``pose (3,)`` with log-weight ``uniform_logw`` (``-log N``, computed by
    the caller as the single filter does), an empty map
    (:func:`filters.landmark_store.empty_maps`), no carried prior, no resampling record, step 0."""
    n = poses.shape[1]
    empty_maps(table[k], lineage[k], next_lineage)
    for p in range(n):
        for i in range(3):
            poses[k, p, i] = pose[i]
            pre_poses[k, p, i] = pose[i]
        for i in range(3):
            for j in range(3):
                pv[k, p, i, j] = 0.0
        logw[k, p] = uniform_logw
        ancestors[k, p] = p
        pre_w[k, p] = 1.0 / n
    seen[k, :] = False
    pending[k] = False
    ess[k] = float(n)
    weights_reset[k] = False
    resampled[k] = False
    distinct[k] = n
    grr_kind[k] = 0
    grr_selected[k] = 0
    steps[k] = 0


@_jit
def normalise(
    active: BoolArray, logw: FloatArray, w: FloatArray, ok: BoolArray, ess: FloatArray,
    log_evidence: FloatArray,
) -> None:
    """:func:`filters.kernels.normalise_log_weights` of every active env, in place."""
    for k in range(logw.shape[0]):
        if not active[k]:
            continue
        lw, wk, okk, le, e = kernels.normalise_log_weights(logw[k])
        logw[k] = lw
        w[k] = wk
        ok[k] = okk
        ess[k] = e
        log_evidence[k] = le


@_jit
def gather_particles(
    resampled: BoolArray, idx: IntArray, poses: FloatArray, logw: FloatArray,
    uniform_logw: float, pv: FloatArray, table: Int32Array, lineage: Int64Array,
    next_lineage: Int64Array, scratch: Int32Array, children: IntArray,
) -> None:
    """``state[k] = state[k][idx[k]]`` for every resampled env, log-weights set uniform.

    Poses ``(K, N, 3)`` and the carried prior covariances (flat view ``pv (K, N, 9)``) are
    copied; the maps are not: each particle takes its ancestor's block-table row
    (:func:`filters.landmark_store.resample_rows`, ``O(N * F / B)`` ints). Rows that keep their
    own particle (``idx[k, p] == p``) are not copied (all sources are read before any row is
    written). ``scratch (N, F/B)`` and ``children (N,)`` are work buffers."""
    n = poses.shape[1]
    p3 = np.empty((n, 3))
    p9 = np.empty((n, 9))
    for k in range(poses.shape[0]):
        if not resampled[k]:
            continue
        for p in range(n):
            s = idx[k, p]
            if s == p:
                continue
            for i in range(3):
                p3[p, i] = poses[k, s, i]
            for i in range(9):
                p9[p, i] = pv[k, s, i]
        for p in range(n):
            logw[k, p] = uniform_logw
            if idx[k, p] == p:
                continue
            for i in range(3):
                poses[k, p, i] = p3[p, i]
            for i in range(9):
                pv[k, p, i] = p9[p, i]
        resample_rows(table[k], lineage[k], next_lineage, idx[k], scratch, children)


@_jit
def belief_moments_batch(
    active: BoolArray, w: FloatArray, poses: FloatArray, table: Int32Array,
    pool_mean: FloatArray, pool_cov: FloatArray, block: int, seen: BoolArray,
    pose_mean: FloatArray, pose_cov: FloatArray, mu: FloatArray, cov: FloatArray,
) -> int:
    """:func:`filters.kernels.belief_moments` of every active env into ``pose_mean (K, 3)``,
    ``pose_cov (K, 3, 3)``, ``mu (K, F, 2)`` and ``cov (K, F, 2, 2)`` (NaN where unseen), the
    maps read through the landmark store. Returns the first env some of whose pose moments or
    seen landmarks' moments are not finite (the single filter's check), or -1."""
    f = seen.shape[1]
    qs = np.empty(f, dtype=np.intp)
    first_bad = -1
    for k in range(poses.shape[0]):
        if not active[k]:
            continue
        pm, pc = kernels.pose_moments(w[k], poses[k])
        pose_mean[k] = pm
        pose_cov[k] = pc
        ns = 0
        for q in range(f):
            if seen[k, q]:
                qs[ns] = q
                ns += 1
            else:
                mu[k, q] = np.nan
                cov[k, q] = np.nan
        ok = landmark_moments(w[k], table[k], pool_mean, pool_cov, block, qs[:ns], mu[k], cov[k])
        for i in range(3):
            ok = ok and math.isfinite(pm[i])
            for j in range(3):
                ok = ok and math.isfinite(pc[i, j])
        if not ok and first_bad < 0:
            first_bad = k
    return first_bad


__all__ = [
    "FS1",
    "FS2",
    "RESAMPLE_GRR",
    "RESAMPLE_PYTHON",
    "RESAMPLE_RSR",
    "belief_moments_batch",
    "distinct_batch",
    "draws_pose_noise",
    "fs1_move",
    "gather_particles",
    "grr_batch",
    "normalise",
    "propose_and_fuse",
    "resample_batch",
    "reset_rows",
    "rsr_batch",
    "weigh_and_resample",
]


@_jit
def distinct_batch(active: BoolArray, idx: IntArray, out: IntArray) -> None:
    """``out[k]``: distinct values in ``idx[k] (N,)`` (values in ``0 .. N-1``) of every active
    env."""
    n = idx.shape[1]
    marks = np.zeros(n, dtype=np.bool_)
    for k in range(idx.shape[0]):
        if not active[k]:
            continue
        marks[:] = False
        c = 0
        for p in range(n):
            s = idx[k, p]
            if not marks[s]:
                marks[s] = True
                c += 1
        out[k] = c


@_jit
def rsr_batch(due: BoolArray, w: FloatArray, v: FloatArray, idx: IntArray) -> None:
    """RSR (:func:`filters.resampling.rsr`, offset ``v[k]`` = one ``1 - U`` draw) of every due
    env: ancestor indices ``idx (K, N)``, ascending."""
    n = w.shape[1]
    for k in range(w.shape[0]):
        if not due[k]:
            continue
        counts = _rsr_counts(w[k], n, v[k])
        j = 0
        for i in range(n):
            for _ in range(counts[i]):
                idx[k, j] = i
                j += 1


@_jit
def grr_batch(
    due: BoolArray, poses: FloatArray, w: FloatArray, v: FloatArray, levels: int, shift: int,
    w_floor: float, evenness: float, min_size: int, k_extra: int, idx: IntArray,
    cells: IntArray, selected: BoolArray, qualifying: IntArray, n_qual: IntArray,
    reserved: IntArray, capped: BoolArray,
) -> None:
    """GRR with the RSR base (:func:`filters.grr._grr_kernel`, offset ``v[k]``) of every due
    env: indices ``idx (K, N)``, the groups (``cells``, ``selected (K, N)``, ``qualifying[k,
    :n_qual[k]]``), ``reserved`` slots; ``capped[k]``: too many selected, the caller's capped
    path computes that env's indices."""
    for k in range(w.shape[0]):
        if not due[k]:
            continue
        ik, ck, sk, qk, rk, cap = _grr_kernel(
            poses[k], w[k], levels, shift, w_floor, evenness, min_size, k_extra, v[k]
        )
        capped[k] = cap
        cells[k] = ck
        selected[k] = sk
        n_qual[k] = qk.shape[0]
        qualifying[k, : qk.shape[0]] = qk
        reserved[k] = rk
        if not cap:
            idx[k] = ik


@_jit
def resample_batch(
    grr: bool, due: BoolArray, poses: FloatArray, w: FloatArray, v: FloatArray, levels: int,
    shift: int, w_floor: float, evenness: float, min_size: int, k_extra: int, idx: IntArray,
    cells: IntArray, selected: BoolArray, qualifying: IntArray, n_qual: IntArray,
    reserved: IntArray, capped: BoolArray,
) -> None:
    """The compiled resamplers behind one call: GRR with the RSR base (:func:`grr_batch`)
    when ``grr``, else RSR (:func:`rsr_batch`; the GRR arguments are unused). RSR and GRR go
    through the same call, so their cost differs only by the grouping and selection."""
    if grr:
        grr_batch(
            due, poses, w, v, levels, shift, w_floor, evenness, min_size, k_extra, idx, cells,
            selected, qualifying, n_qual, reserved, capped,
        )
    else:
        rsr_batch(due, w, v, idx)


#: ``fast`` codes of :func:`weigh_and_resample`: the resampler runs in Python per env, or
#: compiled RSR, or compiled GRR with the RSR base.
RESAMPLE_PYTHON = 0
RESAMPLE_RSR = 1
RESAMPLE_GRR = 2


@_jit
def weigh_and_resample(
    active: BoolArray, logw: FloatArray, pre_w: FloatArray, ess: FloatArray,
    log_evidence: FloatArray, weights_reset: BoolArray, steps: Int64Array, poses: FloatArray,
    pre_poses: FloatArray, every_step: bool, threshold: float, fast: int,
    gens: list[np.random.Generator],
    v: FloatArray, idx: IntArray, resampled: BoolArray, due: BoolArray, grr_kind: NDArray[np.int8],
    grr_selected: Int64Array, levels: int, shift: int, w_floor: float, evenness: float,
    min_size: int, k_extra: int, cells: IntArray, selected: BoolArray, qualifying: IntArray,
    n_qual: IntArray, reserved: IntArray, capped: BoolArray, uniform_logw: float,
    pv: FloatArray, table: Int32Array, lineage: Int64Array, next_lineage: Int64Array,
    scratch: Int32Array, children: IntArray, distinct: IntArray,
) -> int:
    """The rest of a batched step after :func:`propose_and_fuse`, for every active env, in
    place: :func:`normalise` (``pre_w``, ``ess``, ``log_evidence``; ``weights_reset[k]``
    when the weights had to be reset), ``steps[k] += 1``, ``pre_poses[k] = poses[k]``, and
    the resampling decision ``due[k]`` (``ess[k] < threshold * N``, or every step with
    ``every_step``: the filter's ``resample_threshold=None``), copied to ``resampled``; an
    env not due keeps its particles (``idx[k]`` the identity), and ``grr_kind``,
    ``grr_selected`` are cleared.

    With ``fast`` = :data:`RESAMPLE_RSR` or :data:`RESAMPLE_GRR` the due envs are also
    resampled: one ``1 - U`` draw each from ``gens[k]`` (:func:`draw_resampling_uniforms`),
    :func:`resample_batch`, then (GRR) ``grr_kind[k] = 1`` and ``grr_selected[k]`` the
    selected count, and :func:`gather_particles` and :func:`distinct_batch`. Returns how many
    due envs are ``capped``: if any, it stops before the gather, and the caller computes
    their indices (the capped GRR path) and gathers every due env, as before, in env order.
    With :data:`RESAMPLE_PYTHON` it stops after the decision (the caller resamples the due
    envs and gathers).

    One call instead of about ten, with their Python bookkeeping between them; every value
    is computed by the same kernels, so the results are the separate calls', bit for bit.
    """
    n_env, n = logw.shape
    ok = np.ones(n_env, dtype=np.bool_)
    normalise(active, logw, pre_w, ok, ess, log_evidence)
    for k in range(n_env):
        due[k] = False
        if not active[k]:
            continue
        weights_reset[k] = not ok[k]
        steps[k] += 1
        pre_poses[k] = poses[k]
        d = every_step or ess[k] < threshold * n
        due[k] = d
        resampled[k] = d
        grr_kind[k] = 0
        grr_selected[k] = 0
        if not d:
            for p in range(n):
                idx[k, p] = p
    if fast == RESAMPLE_PYTHON:
        return 0
    draw_resampling_uniforms(gens, due, v)
    resample_batch(
        fast == RESAMPLE_GRR, due, poses, pre_w, v, levels, shift, w_floor, evenness, min_size,
        k_extra, idx, cells, selected, qualifying, n_qual, reserved, capped,
    )
    n_capped = 0
    for k in range(n_env):
        if due[k] and fast == RESAMPLE_GRR:
            grr_kind[k] = 1
            c = 0
            for p in range(n):
                if selected[k, p]:
                    c += 1
            grr_selected[k] = c
            if capped[k]:
                n_capped += 1
    if n_capped:
        return n_capped  # the caller computes the capped envs' indices, then gathers
    gather_particles(
        due, idx, poses, logw, uniform_logw, pv, table, lineage, next_lineage, scratch, children
    )
    distinct_batch(active, idx, distinct)
    return 0
