"""Metric definitions of the comparison study — small functions on arrays, one concept each.

Conventions. ``T`` steps, ``R`` runs, ``N`` particles, ``F`` landmark slots. Poses are
``(x [m], y [m], theta [rad])``. The belief after filter step ``t`` is compared with the true pose
after that step, ``trace.true_poses[t + 1]`` (see :mod:`grr_env.trace`).

Estimates
    The pose estimate is the *weighted particle mean* :attr:`filters.belief.Belief.pose_mean`
    (circular mean of the heading), never the best particle. The landmark estimate is
    :attr:`~filters.belief.Belief.landmark_means`, the weighted mean over particles of each
    particle's landmark mean.

Pose (position) error
    ``e_t = ||pose_mean_t[:2] - true_pose_t[:2]||`` [m], the Euclidean xy distance; the heading is
    not part of it (it enters only the NEES). The aligned error (:func:`aligned_position_rms`,
    the field's ATE) is reported beside it where the start pose anchors a whole map: it leaves
    out the rigid rotation and shift an early heading error gives the map and the path.

How Table III and Figs. 6–7 of the paper are read
    The paper gives, per resampler, an "RMS pose error" and a "pose error std" over 50 runs,
    and plots RMS error over time with a std band. We read them as follows:

    * **per-run RMS** (:func:`run_rms`): ``sqrt(mean_t e_t**2)`` over all steps of the run;
    * **Table III "RMS pose error"** = mean over runs of the per-run RMS, and **"pose error
      std"** = the sample standard deviation (``ddof=1``) over runs of the per-run RMS
      (:func:`table_rms`) — the spread of a run's accuracy from run to run, which is what the
      paper's discussion of sudden failures ("the error variance becomes large") points to;
    * **Figs. 6–7** (:func:`across_runs`): at each step, the mean over runs of ``e_t`` with a
      band of ± one standard deviation over runs. The time average of that per-step std is also
      reported (as the alternative reading of "error std").

    The feature rows are read the same way with the per-step feature RMS below in place of
    ``e_t``.

Feature error
    At step ``t``, over the landmarks the filter has initialised so far (``seen``, and with a
    known true position): ``f_t = sqrt(mean_j ||m_j - l_j||**2)`` [m] (:func:`feature_rms`); NaN
    before any landmark is seen. The per-run feature RMS is ``sqrt(mean_t f_t**2)`` over the steps
    where ``f_t`` is defined; the end-of-run feature RMS is ``f_T`` of the last step.

Consistency (NEES)
    ``eps_t = d^T P^-1 d``, ``d = (dx, dy, wrap(dtheta))`` of the mean pose minus the truth and
    ``P`` = :attr:`~filters.belief.Belief.pose_cov` (3 DOF, :func:`pose_nees`); NaN where ``P``
    is not positive definite. Averaged over ``M`` runs at each step (:func:`average_nees`) and
    compared with the two-sided χ² band ``chi2.ppf([0.025, 0.975], 3 M) / M``
    (:func:`nees_band`; ``M = 50`` gives [2.36, 3.72]). Above the band: optimistic.

Diversity
    :func:`ess` (``1 / sum w**2``), :func:`distinct_count` (distinct ancestors in a resampling),
    :func:`unique_ancestors` (how many particles ``k`` steps back the current set descends from;
    path coalescence) and :func:`eep`, the paper's estimation error potential (eq. 3).

GRR selection
    :func:`grr_selection_distances`: mean distance to the true position of GRR's selected
    particles and of all particles, as the resampler saw them (the paper: 0.0109 vs 0.0331).

Sudden estimation failure
    :func:`failure_onsets` / :func:`count_failures` — see there for the definition.

Unknown data association (``association="ml"``, :mod:`filters.association`)
    Particles' maps differ; the landmark estimate is the *best particle's* map
    (:class:`filters.association.AssociationBelief`). Each map landmark is labelled with the true
    landmark it stands for by :class:`filters.association.AssociationScorer` (the true id of the
    observation that created it; a landmark born of a false detection is adopted by the first
    true landmark associated with it). :func:`labelled_landmark_means` puts the labelled map in
    the by-id layout (the oldest landmark of a label represents it), so the feature error above
    applies unchanged. **Association accuracy**: the fraction of (particle, true-landmark
    observation) pairs associated correctly (fused with a landmark of that label, or a new
    landmark when the particle had none), unweighted and weighted by the pre-resampling
    weights. **Map size error** (:class:`filters.association.MapErrors`): *spurious* landmarks
    (map size minus the true landmarks represented: unadopted false detections and duplicates)
    and *missed* ones (true landmarks observed so far but not represented).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats

from filters.motion import wrap_angle

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

#: Defaults of the sudden-failure detector (chosen a priori, see :func:`failure_onsets`).
FAILURE_FACTOR: float = 2.0
FAILURE_WINDOW_S: float = 5.0
FAILURE_MIN_ERROR: float = 0.1


def _as_float(a: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(a, dtype=np.float64)
    return arr


def _check_last_dim(arr: FloatArray, name: str, dim: int) -> None:
    if arr.ndim == 0 or arr.shape[-1] < dim:
        raise ValueError(f"{name} must have shape (..., {dim}) or wider, got {arr.shape}")


# --------------------------------------------------------------------------- pose error


def position_errors(est_poses: ArrayLike, true_poses: ArrayLike) -> FloatArray:
    """Euclidean xy distance [m] between estimated and true poses.

    Args:
        est_poses: ``(..., 2+)`` estimated poses (only x, y are used).
        true_poses: ``(..., 2+)`` true poses, broadcast against ``est_poses``.

    Returns:
        ``(...)`` distances [m].
    """
    est = _as_float(est_poses, "est_poses")
    true = _as_float(true_poses, "true_poses")
    _check_last_dim(est, "est_poses", 2)
    _check_last_dim(true, "true_poses", 2)
    return np.asarray(np.hypot(est[..., 0] - true[..., 0], est[..., 1] - true[..., 1]))


def run_rms(errors: ArrayLike) -> float:
    """Per-run RMS ``sqrt(mean_t e_t**2)`` of a ``(T,)`` error series, ignoring NaN steps.

    NaN when no step has a finite error.
    """
    e = _as_float(errors, "errors")
    if e.ndim != 1:
        raise ValueError(f"errors must be a (T,) series, got shape {e.shape}")
    return finite_rms(e)


def aligned_position_rms(
    est_poses: ArrayLike, true_poses: ArrayLike
) -> tuple[float, float, FloatArray]:
    """The absolute trajectory error after the best rigid alignment (the SLAM field's ATE).

    A SLAM estimate is anchored by its start pose only: an early heading error rotates the
    whole map and path, and the raw error (:func:`position_errors`) counts that rotation at
    every step. The ATE of Sturm et al. (IROS 2012, the TUM RGB-D benchmark) and Zhang &
    Scaramuzza (IROS 2018) first moves the estimated path by the rotation and translation
    (no scale) that minimise the squared position error, in closed form (Horn 1987 / Umeyama
    1991, in 2-D: the angle ``atan2(sum(a x b), sum(a . b))`` of the centred paths), then takes
    the RMS. ``evo_ape tum GT EST --align`` on the replay's TUM files computes the same number.

    Args:
        est_poses: ``(T, 2+)`` estimated poses (x, y [m]; the rest ignored).
        true_poses: ``(T, 2+)`` true poses at the same steps.

    Returns:
        ``(rms [m], rotation [rad], translation (2,) [m])``, the rotation and translation
        applied to the estimate (about the origin, then shifted). Steps where either pose is not
        finite are left out; fewer than two usable steps give NaN throughout.

    Raises:
        ValueError: the arrays are not ``(T, 2+)`` of the same ``T``.
    """
    est = _as_float(est_poses, "est_poses")
    true = _as_float(true_poses, "true_poses")
    for arr, name in ((est, "est_poses"), (true, "true_poses")):
        if arr.ndim != 2 or arr.shape[1] < 2:
            raise ValueError(f"{name} must have shape (T, 2+), got {arr.shape}")
    if est.shape[0] != true.shape[0]:
        raise ValueError(f"est_poses has {est.shape[0]} steps but true_poses {true.shape[0]}")
    ok = np.isfinite(est[:, :2]).all(axis=1) & np.isfinite(true[:, :2]).all(axis=1)
    if np.count_nonzero(ok) < 2:
        return float("nan"), float("nan"), np.full(2, np.nan)
    a, b = est[ok, :2], true[ok, :2]
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    da, db = a - ca, b - cb
    angle = math.atan2(
        float(np.sum(da[:, 0] * db[:, 1] - da[:, 1] * db[:, 0])),
        float(np.sum(da[:, 0] * db[:, 0] + da[:, 1] * db[:, 1])),
    )
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    shift = cb - rot @ ca
    moved = a @ rot.T + shift
    rms = finite_rms(np.hypot(moved[:, 0] - b[:, 0], moved[:, 1] - b[:, 1]))
    return rms, angle, np.asarray(shift, dtype=np.float64)


def finite_rms(values: ArrayLike) -> float:
    """RMS of the finite entries of ``values`` (NaN when none is finite). Errors so large that
    their squares overflow (a diverged run) give ``inf`` without a warning: the caller flags
    such runs, the number itself is not a result."""
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan")
    with np.errstate(over="ignore"):
        return float(np.sqrt(np.mean(v**2)))


def table_rms(per_run_rms: ArrayLike) -> tuple[float, float]:
    """Table III's reading: ``(mean, sample std (ddof=1))`` over runs of the per-run RMS.

    NaN runs are dropped; the std is NaN with fewer than two runs.
    """
    r = _as_float(per_run_rms, "per_run_rms").ravel()
    r = r[np.isfinite(r)]
    if r.size == 0:
        return float("nan"), float("nan")
    std = float(np.std(r, ddof=1)) if r.size > 1 else float("nan")
    return float(np.mean(r)), std


def across_runs(errors: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Figs. 6–7 reading: per-step ``(mean, std)`` over runs of an ``(R, T)`` error array.

    The std is the population std over runs (``ddof=0``, defined for one run); NaN entries are
    ignored (steps where no run is finite give NaN).
    """
    e = _as_float(errors, "errors")
    if e.ndim != 2:
        raise ValueError(f"errors must be (R, T), got shape {e.shape}")
    finite = np.isfinite(e)
    n = finite.sum(axis=0)
    safe = np.where(finite, e, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = safe.sum(axis=0) / n
        var = np.where(finite, (safe - mean) ** 2, 0.0).sum(axis=0) / n
    mean = np.where(n > 0, mean, np.nan)
    std = np.where(n > 0, np.sqrt(var), np.nan)
    return np.asarray(mean), np.asarray(std)


# --------------------------------------------------------------------------- feature error


def feature_errors(
    landmark_means: ArrayLike, true_landmarks: ArrayLike, seen: ArrayLike
) -> FloatArray:
    """Per-landmark position error [m], NaN where unseen or the truth is unknown.

    Args:
        landmark_means: ``(F, 2)`` estimated landmark positions (NaN where unseen).
        true_landmarks: ``(F, 2)`` true positions (NaN rows: unknown).
        seen: ``(F,)`` bool, landmark initialised by the filter.

    Returns:
        ``(F,)`` distances [m].
    """
    m = _as_float(landmark_means, "landmark_means")
    t = _as_float(true_landmarks, "true_landmarks")
    s = np.asarray(seen, dtype=bool)
    if m.ndim != 2 or m.shape[1] != 2 or t.shape != m.shape or s.shape != (m.shape[0],):
        raise ValueError(
            "landmark_means and true_landmarks must be (F, 2) and seen (F,), got "
            f"{m.shape}, {t.shape}, {s.shape}"
        )
    d = np.hypot(m[:, 0] - t[:, 0], m[:, 1] - t[:, 1])
    return np.asarray(np.where(s & np.isfinite(d), d, np.nan))


def feature_rms(landmark_means: ArrayLike, true_landmarks: ArrayLike, seen: ArrayLike) -> float:
    """RMS landmark error [m] over the landmarks seen so far (NaN if none): ``f_t``."""
    return finite_rms(feature_errors(landmark_means, true_landmarks, seen))


def labelled_landmark_means(
    landmark_means: ArrayLike, labels: ArrayLike, n_landmarks: int
) -> tuple[FloatArray, BoolArray]:
    """A map of unknown-association landmarks in the by-id layout of :func:`feature_errors`.

    Args:
        landmark_means: ``(M, 2)`` the map's landmark positions (e.g. the best particle's).
        labels: ``(M,)`` true landmark id each stands for, ``-1`` for none (a false detection).
        n_landmarks: ``F``, the number of true landmark ids.

    Returns:
        ``(means (F, 2), seen (F,))``: for every true id the position of the first map landmark
        with that label (NaN and ``False`` where none).
    """
    m = _as_float(landmark_means, "landmark_means").reshape(-1, 2)
    lab = np.asarray(labels, dtype=np.int64).reshape(-1)
    if lab.shape[0] != m.shape[0]:
        raise ValueError(f"labels must be ({m.shape[0]},), got {lab.shape}")
    if lab.size and (lab.min() < -1 or lab.max() >= n_landmarks):
        raise ValueError(f"labels must lie in [-1, {n_landmarks}), got {lab.min()}..{lab.max()}")
    out = np.full((n_landmarks, 2), np.nan)
    seen = np.zeros(n_landmarks, dtype=bool)
    real = np.flatnonzero(lab >= 0)
    ids, first = np.unique(lab[real], return_index=True)
    out[ids] = m[real[first]]
    seen[ids] = True
    return out, seen


# --------------------------------------------------------------------------- consistency


def pose_nees(est_poses: ArrayLike, pose_covs: ArrayLike, true_poses: ArrayLike) -> FloatArray:
    """Pose NEES ``d^T P^-1 d`` (3 DOF, heading difference wrapped to ``[-pi, pi)``).

    Args:
        est_poses: ``(..., 3)`` estimated poses.
        pose_covs: ``(..., 3, 3)`` their covariances.
        true_poses: ``(..., 3)`` true poses.

    Returns:
        ``(...)`` NEES; NaN where the covariance is not (numerically) positive definite or any
        input is not finite.
    """
    est = _as_float(est_poses, "est_poses")
    cov = _as_float(pose_covs, "pose_covs")
    true = _as_float(true_poses, "true_poses")
    if est.shape[-1:] != (3,) or true.shape[-1:] != (3,) or cov.shape[-2:] != (3, 3):
        raise ValueError(
            f"need poses (..., 3) and covariances (..., 3, 3), got {est.shape}, {true.shape}, "
            f"{cov.shape}"
        )
    d = true - est
    d[..., 2] = wrap_angle(d[..., 2])
    shape = np.broadcast_shapes(d.shape[:-1], cov.shape[:-2])
    d = np.broadcast_to(d, (*shape, 3)).reshape(-1, 3)
    c = np.broadcast_to(cov, (*shape, 3, 3)).reshape(-1, 3, 3)
    out = np.full(d.shape[0], np.nan)
    ok = np.isfinite(d).all(axis=1) & np.isfinite(c).all(axis=(1, 2))
    if ok.any():
        cs = 0.5 * (c[ok] + np.swapaxes(c[ok], 1, 2))
        eig = np.linalg.eigvalsh(cs)
        pd = eig[:, 0] > 1e-12 * np.maximum(eig[:, -1], 1e-300)
        idx = np.flatnonzero(ok)[pd]
        if idx.size:
            sol = np.linalg.solve(cs[pd], d[idx][..., None])[..., 0]
            out[idx] = np.einsum("ni,ni->n", d[idx], sol)
    return out.reshape(shape)


def nees_band(n_runs: int, dof: int = 3, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided χ² band of the NEES averaged over ``n_runs`` runs.

    ``M * mean NEES ~ chi2(dof * M)`` for a consistent filter, so the band is
    ``chi2.ppf([(1 - c)/2, (1 + c)/2], dof * M) / M``; ``M = 50, dof = 3`` gives [2.36, 3.72].
    """
    if n_runs < 1 or dof < 1:
        raise ValueError(f"n_runs and dof must be >= 1, got {n_runs}, {dof}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    a = (1.0 - confidence) / 2.0
    lo, hi = stats.chi2.ppf([a, 1.0 - a], dof * n_runs) / n_runs
    return float(lo), float(hi)


def average_nees(nees: ArrayLike) -> tuple[FloatArray, IntArray]:
    """Per-step mean NEES over runs of an ``(R, T)`` array, and the runs counted at each step.

    Runs whose NEES is NaN at a step (singular covariance) are left out of that step's mean.
    """
    e = _as_float(nees, "nees")
    if e.ndim != 2:
        raise ValueError(f"nees must be (R, T), got shape {e.shape}")
    finite = np.isfinite(e)
    n = finite.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(finite, e, 0.0).sum(axis=0) / n
    return np.asarray(np.where(n > 0, mean, np.nan)), n.astype(np.intp)


def fraction_in_band(avg_nees: ArrayLike, band: tuple[float, float]) -> float:
    """Fraction of (finite) steps whose run-averaged NEES lies inside ``band``."""
    a = _as_float(avg_nees, "avg_nees")
    a = a[np.isfinite(a)]
    if a.size == 0:
        return float("nan")
    return float(np.mean((a >= band[0]) & (a <= band[1])))


# --------------------------------------------------------------------------- diversity


def ess(weights: ArrayLike) -> float:
    """Effective sample size ``1 / sum(w**2)`` of weights (normalised here)."""
    w = _as_float(weights, "weights")
    s = w.sum()
    if w.ndim != 1 or not np.isfinite(s) or s <= 0 or (w < 0).any():
        raise ValueError("weights must be a (N,) non-negative array with a positive finite sum")
    w = w / s
    return float(1.0 / np.sum(w**2))


def copies(ancestors: ArrayLike, n_particles: int | None = None) -> IntArray:
    """``(N,)`` copy counts ``N_n``: how many particles of the new set descend from particle n."""
    a = np.asarray(ancestors)
    n = int(a.shape[0] if n_particles is None else n_particles)
    if a.ndim != 1 or (a.size and (a.min() < 0 or a.max() >= n)):
        raise ValueError(f"ancestors must be a (N,) array of indices in [0, {n})")
    return np.bincount(a.astype(np.intp), minlength=n).astype(np.intp)


def distinct_count(ancestors: ArrayLike) -> int:
    """Distinct ancestors in one resampling (``N`` when every particle survived once)."""
    return int(np.unique(np.asarray(ancestors)).size)


def unique_ancestors(ancestors: ArrayLike, k: int) -> IntArray:
    """Unique ancestors ``k`` steps back of the particle set after each step.

    Args:
        ancestors: ``(T, N)``; row ``t`` maps particle ``i`` after step ``t`` to its parent index
            in the set after step ``t - 1`` (``arange(N)`` for a step without resampling), as in
            :attr:`filters.belief.Belief.ancestors`.
        k: steps to look back, ``>= 1``; ``k = 1`` is the distinct count of step ``t``'s
            resampling.

    Returns:
        ``(T,)`` counts: at step ``t``, the number of distinct particles of the set after step
        ``t - k`` that the current set descends from (composition of rows ``t-k+1 .. t``). For
        ``t < k - 1`` the lineage is followed back to the initial set (all ``t + 1`` rows).
    """
    a = np.asarray(ancestors)
    if a.ndim != 2:
        raise ValueError(f"ancestors must be (T, N), got shape {a.shape}")
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    t_steps, n = a.shape
    out = np.empty(t_steps, dtype=np.intp)
    base = np.arange(n)
    # Compose backwards from each t; vectorised over particles, O(T k) small array ops.
    for t in range(t_steps):
        idx = base
        for s in range(t, max(t - k, -1), -1):
            idx = a[s][idx]
        out[t] = np.unique(idx).size
    return out


def lineage_roots(ancestors: ArrayLike) -> IntArray:
    """``(T,)`` number of particles of the *initial* set the set after step ``t`` descends from."""
    a = np.asarray(ancestors)
    if a.ndim != 2:
        raise ValueError(f"ancestors must be (T, N), got shape {a.shape}")
    root = np.arange(a.shape[1])
    out = np.empty(a.shape[0], dtype=np.intp)
    for t in range(a.shape[0]):
        root = root[a[t]]
        out[t] = np.unique(root).size
    return out


def eep(weights: ArrayLike, poses: ArrayLike, true_pose: ArrayLike, ancestors: ArrayLike) -> float:
    """The paper's estimation error potential (eq. 3) of one resampling.

    ``EEP = sum_n w_n * d_n * N_n`` with ``w_n`` the normalised weight the resampler saw, ``d_n``
    the xy distance [m] of particle ``n`` (as the resampler saw it) to the true pose, and ``N_n``
    the number of copies of particle ``n`` in the resampled set. Units: metres (times a count).

    Args:
        weights: ``(N,)`` pre-resampling weights (:attr:`Belief.pre_resample_weights`).
        poses: ``(N, 2+)`` pre-resampling poses (:attr:`Belief.pre_resample_poses`).
        true_pose: ``(2+,)`` true pose.
        ancestors: ``(N,)`` ancestor indices of the resampling (:attr:`Belief.ancestors`).
    """
    w = _as_float(weights, "weights")
    p = _as_float(poses, "poses")
    if w.ndim != 1 or p.ndim != 2 or p.shape[0] != w.shape[0]:
        raise ValueError(f"weights (N,) and poses (N, 2+) must agree, got {w.shape}, {p.shape}")
    d = position_errors(p, np.asarray(true_pose, dtype=np.float64))
    return float(np.sum(w * d * copies(ancestors, w.shape[0])))


def grr_selection_distances(
    poses: ArrayLike, true_pose: ArrayLike, selected: ArrayLike
) -> tuple[float, float]:
    """``(mean distance of selected particles, mean distance of all particles)`` [m] to the truth.

    Unweighted means of the xy distance of the particles GRR saw; the first is NaN when nothing
    was selected.
    """
    d = position_errors(poses, np.asarray(true_pose, dtype=np.float64))
    sel = np.asarray(selected, dtype=bool)
    if sel.shape != d.shape:
        raise ValueError(f"selected must be (N,) like poses, got {sel.shape} vs {d.shape}")
    mean_sel = float(np.mean(d[sel])) if sel.any() else float("nan")
    return mean_sel, float(np.mean(d))


# --------------------------------------------------------------------------- sudden failure


def failure_onsets(
    errors: ArrayLike,
    window: int,
    factor: float = FAILURE_FACTOR,
    min_error: float = FAILURE_MIN_ERROR,
) -> BoolArray:
    """Onsets of sudden estimation failures in a ``(T,)`` pose-error series.

    Definition: step ``t >= window`` is *in failure* when its error jumps above ``factor`` times
    the median error of the ``window`` steps before it and is above ``min_error`` [m]::

        e_t > factor * median(e_{t-window} .. e_{t-1})   and   e_t > min_error

    A failure is a maximal run of consecutive in-failure steps; its onset is the first step of the
    run. A steady drift does not count (a linear error growth never doubles its own trailing
    median once ``t >= 2 window``), nor do errors below ``min_error``. Defaults are fixed a
    priori, not tuned: ``factor = 2`` (the paper's failure example is 0.6742 m against a 0.3454 m
    average, about twice), a 5 s window (:data:`FAILURE_WINDOW_S`, converted to steps by the
    caller) and ``min_error = 0.1`` m. NaN errors never count.

    Returns:
        ``(T,)`` bool, True at each failure onset.
    """
    e = _as_float(errors, "errors")
    if e.ndim != 1:
        raise ValueError(f"errors must be a (T,) series, got shape {e.shape}")
    if window < 1:
        raise ValueError(f"window must be >= 1 step, got {window}")
    if factor <= 1.0:
        raise ValueError(f"factor must be > 1, got {factor}")
    t_steps = e.shape[0]
    flag = np.zeros(t_steps, dtype=bool)
    if t_steps > window:
        views = np.lib.stride_tricks.sliding_window_view(e, window)[: t_steps - window]
        with np.errstate(invalid="ignore"):
            med = np.median(views, axis=1)
            cur = e[window:]
            flag[window:] = (cur > factor * med) & (cur > min_error) & np.isfinite(med)
    onset = flag.copy()
    onset[1:] &= ~flag[:-1]
    return onset


def count_failures(
    errors: ArrayLike,
    window: int,
    factor: float = FAILURE_FACTOR,
    min_error: float = FAILURE_MIN_ERROR,
) -> int:
    """Number of sudden estimation failures (see :func:`failure_onsets`)."""
    return int(np.count_nonzero(failure_onsets(errors, window, factor, min_error)))


def window_steps(window_s: float, dt: ArrayLike) -> int:
    """A window of ``window_s`` seconds in steps of the trace's median ``dt`` (at least 1)."""
    d = _as_float(dt, "dt")
    if window_s <= 0:
        raise ValueError(f"window_s must be > 0, got {window_s}")
    med = float(np.median(d)) if d.size else 1.0
    return max(1, round(window_s / med))
