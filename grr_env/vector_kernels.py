"""Compiled kernels of :class:`grr_env.vector_env.GRRSlamVectorEnv` over the env axis.

One step of ``K`` envs outside the filter is four calls here (plus the per-env random draws in
Python, which keep every sub-env's generator stream):

* :func:`move_and_sense` — action to command, vehicle limits, motion, collision (the single
  sim's wall-distance shortcut), and the sensor's true range/bearing, range and field-of-view
  test and occlusion for every landmark slot (:class:`grr_env.simulate.RobotSim.step`,
  :func:`grr_env.sensor.observe` without noise);
* :func:`add_noise` — the control noise and the observation noise (detection draws with
  ``p_detect < 1``), from the draws of each sub-env's generator;
* :func:`rewards` — the reward terms and the reward (:meth:`grr_env.env.GRRSlamEnv._reward_terms`);
* :func:`info_values` — the per-env numbers of ``info`` (pose and heading error, map error,
  EEP, counts).

Every kernel repeats the single env's floating-point operations in the single env's order
(``+ - * /``, ``sqrt`` and comparisons are exact in IEEE arithmetic; ``sin``, ``cos`` and
``hypot`` are the C library's in numpy and in numba, and where numpy's own SIMD loop may differ
the single env calls the C library's through :mod:`grr_env.libm`, e.g. the sensor's ``atan2``),
and sums
are :func:`pairwise_sum`, numpy's summation order; so the kernels give the single env's bits.
``tests/test_vector_kernels.py`` checks them against the single env's numpy functions.
"""

from __future__ import annotations

import math
from typing import Final

import numba
import numpy as np
from numpy.typing import NDArray

from filters.kernels import _wrap
from grr_env.geometry import segment_meets_walls, wall_distance_1

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

#: motion model codes of :func:`move_and_sense`
BICYCLE: Final[int] = 0
UNICYCLE: Final[int] = 1

#: the rows of :func:`rewards`' ``terms`` (``grr_env.env.REWARD_TERMS``' order)
TERM_ROWS: Final[tuple[str, ...]] = (
    "discovery", "map_information", "pose_information", "accuracy", "collision", "step",
)

#: the rows of :func:`info_values`' ``out`` (float64 values of ``info``)
INFO_ROWS: Final[tuple[str, ...]] = ("pose_error", "heading_error", "map_error", "eep")

_jit = numba.njit(cache=True, nogil=True)


@_jit
def _clip_lo(x: float, lo: float) -> float:
    """Python's ``max(x, lo)`` (the first argument unless the second is larger)."""
    return lo if lo > x else x


@_jit
def _clip_hi(x: float, hi: float) -> float:
    """Python's ``min(x, hi)``."""
    return hi if hi < x else x


@_jit
def _pairwise_block(a: FloatArray, lo: int, n: int) -> float:
    """numpy's ``pairwise_sum`` of ``a[lo:lo + n]`` for ``n <= 128`` (its unrolled leaf)."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    m = n - n % 8
    i = 8
    while i < m:
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@_jit
def _split(n: int) -> int:
    h = n // 2
    return h - h % 8


@_jit
def pairwise_sum(a: FloatArray, n: int) -> float:
    """``numpy.sum(a[:n])`` in numpy's order (pairwise: halves down to blocks of <= 128
    summed by 8 accumulators), so the same bits; ``a`` contiguous float64.

    The halving is walked with an explicit stack (numba's cache does not support recursion).
    """
    if n <= 128:
        return _pairwise_block(a, 0, n)
    los = np.empty(64, dtype=np.int64)
    ns = np.empty(64, dtype=np.int64)
    stage = np.zeros(64, dtype=np.int64)
    left = np.empty(64)
    top = 0
    los[0], ns[0], stage[0] = 0, n, 0
    have = False
    v = 0.0
    while True:
        if have:  # deliver v to the frame on top
            if top < 0:
                return v
            if stage[top] == 1:  # its left half is done: now the right half
                left[top] = v
                stage[top] = 2
                h = _split(ns[top])
                top += 1
                los[top], ns[top], stage[top] = los[top - 1] + h, ns[top - 1] - h, 0
                have = False
            else:  # both halves done
                v = left[top] + v
                top -= 1
            continue
        lo, m = los[top], ns[top]
        if m <= 128:
            v = _pairwise_block(a, lo, m)
            top -= 1
            have = True
            continue
        stage[top] = 1
        top += 1
        los[top], ns[top], stage[top] = lo, _split(m), 0


@_jit
def move_and_sense(
    actions: FloatArray, active: BoolArray, motion: int, reverse: bool, max_speed: float,
    turn_limit: float, max_steer: float, max_steer_rate: float, max_turn_rate: float,
    dt: float, wheelbase: float, robot_radius: float, observe_every: int, max_range: float,
    min_range: float, fov: float, walls: FloatArray, n_walls: IntArray, landmarks: FloatArray,
    pose: FloatArray, steer: FloatArray, wall_dist: FloatArray, t: IntArray,
    command: FloatArray, applied: FloatArray, collided: BoolArray, rows: FloatArray,
    counts: IntArray,
) -> None:
    """Move the true robot of every ``active[k]`` env and sense (no noise); in place.

    Args:
        actions: ``(K, 2)`` actions (clipped to ``[-1, 1]``).
        active: ``(K,)`` envs to step (the others are untouched but ``collided[k] = False``
            and ``counts[k] = 0``).
        motion: :data:`BICYCLE` or :data:`UNICYCLE`; the remaining scalars are
            :class:`grr_env.simulate.SimConfig`'s (and the drive's ``reverse`` and
            ``turn_limit``).
        walls, n_walls: ``(K, W, 4)`` walls [m] and counts ``(K,)``.
        landmarks: ``(K, F, 2)`` true landmark positions [m] (NaN rows: padding).
        pose, steer, wall_dist, t: ``(K, 3)``, ``(K,)``, ``(K,)``, ``(K,)`` robot state.
        command, applied: ``(K, 2)`` written for active envs: the command of the action and
            the command after the vehicle limits.
        collided: ``(K,)`` written: the move met a wall.
        rows, counts: ``(K, F, 3)`` and ``(K,)`` written: the visible landmarks
            ``(id, true range [m], true bearing [rad])`` by increasing id (observing steps).
    """
    two_pi = 2.0 * math.pi
    limited_fov = fov < two_pi
    half_fov = 0.5 * fov
    for k in range(actions.shape[0]):
        collided[k] = False
        counts[k] = 0
        if not active[k]:
            continue
        # DriveSpec.action_to_command (np.clip to [-1, 1])
        a0 = min(max(actions[k, 0], -1.0), 1.0)
        a1 = min(max(actions[k, 1], -1.0), 1.0)
        c0 = a0 * max_speed if reverse else 0.5 * (a0 + 1.0) * max_speed
        c1 = a1 * turn_limit
        command[k, 0] = c0
        command[k, 1] = c1
        # RobotSim.clip
        v = _clip_hi(_clip_lo(c0, -max_speed), max_speed)
        if motion == BICYCLE:
            g = _clip_hi(_clip_lo(c1, -max_steer), max_steer)
            dg = max_steer_rate * dt
            g = _clip_hi(_clip_lo(g, steer[k] - dg), steer[k] + dg)
        else:
            g = _clip_hi(_clip_lo(c1, -max_turn_rate), max_turn_rate)
        applied[k, 0] = v
        applied[k, 1] = g
        # filters.motion.step
        x, y, th = pose[k, 0], pose[k, 1], pose[k, 2]
        vdt = v * dt
        if motion == BICYCLE:
            nx = x + vdt * math.cos(g + th)
            ny = y + vdt * math.sin(g + th)
            nth = _wrap(th + vdt * math.sin(g) / wheelbase)
        else:
            mid = th + 0.5 * g * dt
            nx = x + vdt * math.cos(mid)
            ny = y + vdt * math.sin(mid)
            nth = _wrap(th + g * dt)
        # collision: a lower bound of the wall distance, exact tests where it may fail
        nw = n_walls[k]
        if nw > 0:
            wk = walls[k]
            ds = math.hypot(nx - x, ny - y)
            bound = wall_dist[k] - ds
            if bound < robot_radius:
                d_new = wall_distance_1(nx, ny, wk, nw)
                hit = d_new < robot_radius
                if not hit and ds >= wall_dist[k]:
                    hit = segment_meets_walls(x, y, nx, ny, wk, nw)
                collided[k] = hit
                bound = d_new
            wall_dist[k] = bound
        pose[k, 0] = nx
        pose[k, 1] = ny
        pose[k, 2] = nth
        if motion == BICYCLE:
            steer[k] = g
        t[k] += 1
        if t[k] % observe_every != 0:
            continue
        # sensor: range, field of view, occlusion (sensor._visible)
        c = 0
        for q in range(landmarks.shape[1]):
            dx = landmarks[k, q, 0] - nx
            dy = landmarks[k, q, 1] - ny
            if abs(dx) > max_range or abs(dy) > max_range:
                continue  # hypot(dx, dy) >= max(|dx|, |dy|) > max_range: out of range
            r = math.hypot(dx, dy)
            if not (r <= max_range and r >= min_range):
                continue
            b = _wrap(math.atan2(dy, dx) - nth)
            if limited_fov and not abs(b) <= half_fov:
                continue
            if nw > 0 and segment_meets_walls(
                nx, ny, landmarks[k, q, 0], landmarks[k, q, 1], walls[k], nw
            ):
                continue
            rows[k, c, 0] = q
            rows[k, c, 1] = r
            rows[k, c, 2] = b
            c += 1
        counts[k] = c


@_jit
def draw_sim_noise(
    gens: list[np.random.Generator], active: BoolArray, counts: IntArray, control_noise: bool,
    sensor_noise: bool, p_detect: float, use_keep: bool, draws: FloatArray, keep: BoolArray,
) -> None:
    """Every active sub-env's simulation draws from its own ``np_random`` ``gens[j]``, in the
    single env's order (:meth:`grr_env.simulate.RobotSim.step`, :func:`grr_env.sensor.observe`):
    ``draws[j, :2]`` the control noise (``standard_normal(2)``) if ``control_noise``; with
    ``use_keep`` one uniform per observation row (``random(n) < p_detect`` into ``keep[j, :n]``)
    and then ``standard_normal((kept, 2))`` into ``draws[j, 2:]``, else
    ``standard_normal((n, 2))`` if ``sensor_noise``. numba's ``Generator`` shares numpy's
    bit-generator state and algorithms: the same stream, bit for bit."""
    for j in range(draws.shape[0]):
        if not active[j]:
            continue
        g = gens[j]
        d = draws[j]
        if control_noise:
            d[0] = g.standard_normal()
            d[1] = g.standard_normal()
        nj = counts[j]
        if not sensor_noise or nj == 0:
            continue
        nk = nj
        if use_keep:
            nk = 0
            for o in range(nj):
                kept = g.random() < p_detect
                keep[j, o] = kept
                if kept:
                    nk += 1
        for i in range(2, 2 + 2 * nk):
            d[i] = g.standard_normal()


@_jit
def add_noise(
    active: BoolArray, applied: FloatArray, draws: FloatArray, keep: BoolArray,
    use_keep: bool, control_noise: bool, sensor_noise: bool, noise_std: FloatArray,
    sigma_r: float, sigma_b: float, rows: FloatArray, counts: IntArray, noisy: FloatArray,
) -> None:
    """The noisy control and the noisy, detected observations of every ``active[k]`` env.

    ``draws (K, 2 + 2F)`` hold each env's standard normal draws in its generator's order: the
    control noise ``[0:2]`` (when ``control_noise``), then two per detected observation.
    ``keep (K, F)`` (read when ``use_keep``): the detection draws of the ``counts[k]`` rows.
    Writes ``noisy (K, 2)`` (``applied`` plus noise; inactive envs: ``applied``) and compacts
    ``rows``/``counts`` to the detected rows with noise added, in place.
    """
    for k in range(applied.shape[0]):
        if control_noise and active[k]:
            noisy[k, 0] = applied[k, 0] + noise_std[0] * draws[k, 0]
            noisy[k, 1] = applied[k, 1] + noise_std[1] * draws[k, 1]
        else:
            noisy[k, 0] = applied[k, 0]
            noisy[k, 1] = applied[k, 1]
        if not active[k]:
            continue
        q = 0
        for i in range(counts[k]):
            if use_keep and not keep[k, i]:
                continue
            r = rows[k, i, 1]
            b = rows[k, i, 2]
            if sensor_noise:
                r = r + sigma_r * draws[k, 2 + 2 * q]
                b = _wrap(b + sigma_b * draws[k, 3 + 2 * q])
            rows[k, q, 0] = rows[k, i, 0]
            rows[k, q, 1] = r
            rows[k, q, 2] = b
            q += 1
        counts[k] = q


@_jit
def _logdet2(a: float, b: float, d: float, eps2: float) -> float:
    """``grr_env.env._logdet2`` for one matrix (``np.maximum`` keeps NaN)."""
    det = (a + eps2) * (d + eps2) - b * b
    floor = eps2 * eps2
    if not det < floor:  # det >= floor or NaN
        return 0.5 * math.log(det)
    return 0.5 * math.log(floor)


@_jit
def belief_logdets(
    mask: BoolArray, seen: BoolArray, lm_cov: FloatArray, pose_cov: FloatArray, eps2: float,
    h_lm: FloatArray, h_pose: FloatArray,
) -> None:
    """For every ``mask[k]`` env: ``h_lm[k] (F,)`` the landmarks' ``0.5 log det(P + eps2 I)``
    (0 where unseen) and ``h_pose[k]`` the pose's (xy block); in place."""
    for k in range(seen.shape[0]):
        if not mask[k]:
            continue
        for q in range(seen.shape[1]):
            if seen[k, q]:
                P = lm_cov[k, q]
                h_lm[k, q] = _logdet2(P[0, 0], 0.5 * (P[0, 1] + P[1, 0]), P[1, 1], eps2)
            else:
                h_lm[k, q] = 0.0
        Q = pose_cov[k]
        h_pose[k] = _logdet2(Q[0, 0], 0.5 * (Q[0, 1] + Q[1, 0]), Q[1, 1], eps2)


@_jit
def rewards(
    active: BoolArray, seen: BoolArray, lm_cov: FloatArray, pose_mean: FloatArray,
    pose_cov: FloatArray, true_pose: FloatArray, applied: FloatArray, collided: BoolArray,
    eps2: float, accuracy_scale: float, max_speed: float, weights: FloatArray,
    prev_seen: BoolArray, prev_h_lm: FloatArray, prev_h_pose: FloatArray, terms: FloatArray,
    reward: FloatArray,
) -> None:
    """The reward terms ``terms (T, K)`` (rows :data:`TERM_ROWS`; 0 for inactive envs) and
    ``reward (K,)`` = ``sum_t weights[t] terms[t]``; then every env's ``prev_*`` state becomes
    the current belief's (``seen``, landmark and pose log-determinants). In place."""
    n_env, n_lm = seen.shape
    diff = np.empty(n_lm)
    h = np.empty(n_lm)
    for k in range(n_env):
        for q in range(n_lm):
            if seen[k, q]:
                P = lm_cov[k, q]
                h[q] = _logdet2(P[0, 0], 0.5 * (P[0, 1] + P[1, 0]), P[1, 1], eps2)
            else:
                h[q] = 0.0
        Q = pose_cov[k]
        hp = _logdet2(Q[0, 0], 0.5 * (Q[0, 1] + Q[1, 0]), Q[1, 1], eps2)
        if active[k]:
            new = 0
            m = 0
            for q in range(n_lm):
                if seen[k, q] and not prev_seen[k, q]:
                    new += 1
                if prev_seen[k, q]:
                    diff[m] = prev_h_lm[k, q] - h[q]
                    m += 1
            err = math.hypot(pose_mean[k, 0] - true_pose[k, 0], pose_mean[k, 1] - true_pose[k, 1])
            terms[0, k] = float(new)
            terms[1, k] = pairwise_sum(diff, m)
            terms[2, k] = prev_h_pose[k] - hp
            terms[3, k] = math.exp(-err / accuracy_scale) * abs(applied[k, 0]) / max_speed
            terms[4, k] = 1.0 if collided[k] else 0.0
            terms[5, k] = 1.0
        else:
            for i in range(terms.shape[0]):
                terms[i, k] = 0.0
        total = 0.0
        for i in range(terms.shape[0]):
            total = total + weights[i] * terms[i, k]
        reward[k] = total
        for q in range(n_lm):
            prev_seen[k, q] = seen[k, q]
            prev_h_lm[k, q] = h[q]
        prev_h_pose[k] = hp


@_jit
def info_values(
    true_pose: FloatArray, pose_mean: FloatArray, lm_mean: FloatArray, true_lm: FloatArray,
    seen: BoolArray, pre_w: FloatArray, pre_poses: FloatArray, ancestors: IntArray,
    out: FloatArray, n_seen: IntArray,
) -> None:
    """``out (4, K)``: rows :data:`INFO_ROWS` — pose error [m] (xy), heading error [rad]
    (``|wrap(mean - true)|``), map error [m] (``metrics.feature_rms`` over seen landmarks with
    finite error, 0 if none or not finite), EEP (``metrics.eep``); ``n_seen (K,)``."""
    n_env, n_lm = seen.shape
    n = pre_w.shape[1]
    sq = np.empty(n_lm)
    prod = np.empty(n)
    copies = np.empty(n, dtype=np.int64)
    for k in range(n_env):
        tx, ty = true_pose[k, 0], true_pose[k, 1]
        out[0, k] = math.hypot(pose_mean[k, 0] - tx, pose_mean[k, 1] - ty)
        out[1, k] = abs(_wrap(pose_mean[k, 2] - true_pose[k, 2]))
        m = 0
        ns = 0
        for q in range(n_lm):
            if not seen[k, q]:
                continue
            ns += 1
            d = math.hypot(lm_mean[k, q, 0] - true_lm[k, q, 0], lm_mean[k, q, 1] - true_lm[k, q, 1])
            if math.isfinite(d):
                sq[m] = d * d
                m += 1
        n_seen[k] = ns
        rms = math.sqrt(pairwise_sum(sq, m) / m) if m > 0 else 0.0
        out[2, k] = rms if math.isfinite(rms) else 0.0
        copies[:] = 0
        for i in range(n):
            copies[ancestors[k, i]] += 1
        for i in range(n):
            d = math.hypot(pre_poses[k, i, 0] - tx, pre_poses[k, i, 1] - ty)
            prod[i] = pre_w[k, i] * d * float(copies[i])
        out[3, k] = pairwise_sum(prod, n)


__all__ = [
    "BICYCLE",
    "INFO_ROWS",
    "TERM_ROWS",
    "UNICYCLE",
    "add_noise",
    "belief_logdets",
    "info_values",
    "move_and_sense",
    "pairwise_sum",
    "rewards",
]
