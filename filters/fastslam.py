"""FastSLAM 1.0 and 2.0 for 2-D point landmarks with range–bearing observations.

Known data association: every observation carries its landmark id. The particle set is held in
arrays — poses ``(N, 3)``, landmark means ``(N, F, 2)``, landmark covariances ``(N, F, 2, 2)``,
log-weights ``(N,)`` — and every step is a fixed number of numpy operations over particles ×
observations, whatever ``N``.

One step (:meth:`FastSLAMBase.step`)
------------------------------------
1. **Sample poses.**
   *FastSLAM 1.0*: each particle draws its own noisy control ``u + e, e ~ N(0, Q)`` and moves by
   the motion model (the proposal is the motion prior).
   *FastSLAM 2.0* (Montemerlo 2003; Thrun, Burgard & Fox, *Probabilistic Robotics* ch. 13; Tim
   Bailey's simulator): the prior ``N(f(x, u), Pv0)`` with ``Pv0 = Gu Q Gu^T + diag(pose_floor^2)``
   is refined by every observation of an already-mapped landmark,
   ``Pv = (Pv0^-1 + sum_j Hv_j^T Sf_j^-1 Hv_j)^-1``,
   ``xv = f(x, u) + Pv sum_j Hv_j^T Sf_j^-1 (z_j - h_j)``, ``Sf_j = Hf_j P_j Hf_j^T + R``,
   all Jacobians taken at the predicted pose ``f(x, u)``. This is the information form of
   Bailey's one-observation-at-a-time refinement linearised at the predicted pose (the two agree
   exactly for one observation and to first order for several); the pose is then sampled from
   ``N(xv, Pv)``. ``pose_floor`` keeps ``Pv0`` invertible: ``Gu Q Gu^T`` has rank 2 (two control
   inputs drive three pose components).
2. **Weight.** ``log w += sum_j log N(z_j; h(x_s, mu_j), Hf P Hf^T + R)`` at the sampled pose
   ``x_s``; FastSLAM 2.0 multiplies by ``prior / proposal = N(x_s; f(x,u), Pv0) / N(x_s; xv, Pv)``
   (Bailey's importance weight: likelihood × prior / proposal). First sightings do not weigh.
3. **Update the map** at the sampled pose: an EKF update per observed landmark, and first
   sightings initialised from the inverse observation (``Gz R Gz^T`` covariance).
4. **Normalise** in the log domain (log-sum-exp). If every particle became impossible (total
   underflow or non-finite likelihoods) the weights are reset to uniform and
   :attr:`Belief.weights_reset` is set — never NaN. Particles whose state became non-finite get
   zero weight and are counted in ``Belief.diagnostics["nonfinite_particles"]``; if all do, the step
   raises :class:`FilterDivergedError`.
5. **Resample** with the configured scheme (every step — the paper — or when
   ``ESS < resample_threshold * N``).

A landmark observed twice in one step is handled in rounds (the second sighting updates the
estimate the first produced); the proposal uses every sighting of a landmark mapped before the step.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Self, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from filters import kernels
from filters.belief import Belief, GrrSelection
from filters.landmarks import symmetrize
from filters.motion import MOTION_MODELS, wrap_angle
from filters.motion import step as motion_step
from filters.registry import register_filter
from filters.resampling import Resampler, get_resampler
from filters.validation import (
    MAX_COORDINATE,
    check_control,
    check_cov,
    check_dt,
    check_observations,
    check_pose,
    check_positive_int,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Default control noise Q: 0.1 m/s on speed, 3 degrees on steering (the simulator's defaults).
DEFAULT_CONTROL_COV: tuple[tuple[float, float], ...] = (
    (0.1**2, 0.0),
    (0.0, float(np.deg2rad(3.0)) ** 2),
)
#: Default observation noise R: 0.1 m on range, 1 degree on bearing (the simulator's defaults).
DEFAULT_OBS_COV: tuple[tuple[float, float], ...] = (
    (0.1**2, 0.0),
    (0.0, float(np.deg2rad(1.0)) ** 2),
)


class FilterDivergedError(FloatingPointError):
    """Every particle's state became non-finite: the filter cannot continue."""


@dataclass(frozen=True)
class _Moments:
    """:meth:`FastSLAMBase.belief`'s moments of one state (``state``: the arrays they came
    from, compared by identity together with ``step``)."""

    state: tuple[NDArray[Any], ...]
    step: int
    weights: FloatArray
    pose_mean: FloatArray
    pose_cov: FloatArray
    landmark_means: FloatArray
    landmark_covs: FloatArray

    def is_current(self, flt: FastSLAMBase) -> bool:
        """Whether ``flt`` still holds the state these moments describe."""
        now = (flt._poses, flt._lm_mean, flt._lm_cov, flt._logw, flt._seen)
        return self.step == flt._step and all(a is b for a, b in zip(now, self.state, strict=True))


def mark_far_poses(poses: FloatArray) -> FloatArray:
    """``poses (N, 3)`` with every particle beyond ``|x|, |y| <=``
    :data:`~filters.validation.MAX_COORDINATE` (or non-finite) set to NaN, in place: float64
    cannot resolve a landmark near such a pose (zero distances in the EKF), so the particle has
    diverged; the step's non-finite check then drops it (all of them:
    :class:`FilterDivergedError`). Call on freshly sampled poses, before the map update."""
    if not np.abs(poses[:, :2]).max() <= MAX_COORDINATE:  # NaN fails this test too
        far = ~(np.abs(poses[:, :2]) <= MAX_COORDINATE).all(axis=1)
        poses[far] = np.nan
    return poses


def _cholesky(cov: FloatArray) -> FloatArray:
    """Batched Cholesky factor; retries with a relative jitter if rounding broke definiteness."""
    try:
        out: FloatArray = np.asarray(np.linalg.cholesky(cov), dtype=np.float64)
        return out
    except np.linalg.LinAlgError:
        scale = np.trace(cov, axis1=-2, axis2=-1)[..., None, None]
        eye = np.eye(cov.shape[-1])
        return np.linalg.cholesky(symmetrize(cov) + 1e-12 * scale * eye + 1e-300 * eye)


def _occurrence_rounds(ids: IntArray) -> list[NDArray[np.intp]]:
    """Split observation rows into rounds in which every landmark id occurs at most once."""
    if ids.size == np.unique(ids).size:
        return [np.arange(ids.size, dtype=np.intp)]
    order = np.argsort(ids, kind="stable")
    sorted_ids = ids[order]
    first = np.r_[True, sorted_ids[1:] != sorted_ids[:-1]]
    group_start = np.maximum.accumulate(np.where(first, np.arange(ids.size), 0))
    rank = np.empty(ids.size, dtype=np.intp)
    rank[order] = np.arange(ids.size) - group_start
    return [np.flatnonzero(rank == r) for r in range(int(rank.max()) + 1)]


class FastSLAMBase:
    """Shared state, map update, weighting and resampling of FastSLAM 1.0 and 2.0.

    Args:
        n_particles: particle count ``N`` (> 0).
        n_landmarks: landmark id capacity ``F``; observation ids must lie in ``0 .. F-1``.
        resampler: scheme name (see :func:`filters.available_resamplers`) or a
            :class:`~filters.resampling.Resampler` instance.
        seed: seed of the filter's own ``numpy.random.Generator`` (or a Generator).
        motion: ``"bicycle"`` (controls ``(V [m/s], G [rad])``) or ``"unicycle"``
            (``(v [m/s], omega [rad/s])``).
        wheelbase: bicycle wheelbase [m].
        control_cov: ``(2, 2)`` control noise covariance Q (units of the controls squared).
        obs_cov: ``(2, 2)`` observation noise covariance R, ``[m^2, rad^2]`` on the diagonal.
        resample_threshold: ``None`` resamples every step (the paper); ``f`` in ``(0, 1]``
            resamples when ``ESS < f * N``.
        resampler_params: keyword arguments of the resampler (e.g. GRR's ``evenness``).
        pose_floor: ``(3,)`` or scalar standard deviations ``[m, m, rad]`` added in quadrature to
            the FastSLAM 2.0 pose prior (keeps it invertible; unused by FastSLAM 1.0).
        association: ``"known"`` (observations carry landmark ids; this class) or ``"ml"``
            (no ids: per-particle maximum-likelihood association). ``"ml"`` constructs the
            subclass :class:`filters.association.FastSLAM2ML` / ``FastSLAM1ML`` instead; see
            :mod:`filters.association`.
        association_params: parameters of ``"ml"`` association
            (:class:`filters.association.AssociationParams` fields, e.g. ``gate``,
            ``new_landmark_likelihood``, ``prune``, ``max_range``, ``fov``).
    """

    name = "fastslam"
    #: Subclasses that implement ``association != "known"`` themselves set this.
    _handles_association = False

    def __new__(cls, *args: Any, association: str = "known", **kwargs: Any) -> Self:
        """Dispatch ``association="ml"`` to the matching subclass in :mod:`filters.association`
        (``association="known"`` constructs ``cls`` itself)."""
        target: type[FastSLAMBase] = cls
        if association != "known" and not cls._handles_association:
            from filters.association import association_class

            target = association_class(cls, association)
        return cast(Self, object.__new__(target))

    def __init__(
        self,
        *,
        n_particles: int = 50,
        n_landmarks: int = 50,
        resampler: str | Resampler = "rsr",
        seed: int | np.random.Generator | None = None,
        motion: str = "bicycle",
        wheelbase: float = 0.5,
        control_cov: ArrayLike = DEFAULT_CONTROL_COV,
        obs_cov: ArrayLike = DEFAULT_OBS_COV,
        resample_threshold: float | None = None,
        resampler_params: dict[str, Any] | None = None,
        pose_floor: ArrayLike = 1e-4,
        association: str = "known",
        association_params: Mapping[str, Any] | None = None,
    ) -> None:
        if association != "known" and not self._handles_association:
            raise ValueError(
                f"unknown association {association!r}; valid: 'known', 'ml' "
                f"('ml' is not implemented for {type(self).__name__})"
            )
        if association_params and not self._handles_association:
            raise ValueError(
                "association_params only apply with association='ml', got "
                f"{sorted(association_params)}"
            )
        self.association = association
        self.n_particles = check_positive_int("n_particles", n_particles)
        self.n_landmarks = check_positive_int("n_landmarks", n_landmarks)
        if motion not in MOTION_MODELS:
            raise ValueError(f"unknown motion model {motion!r}; valid: {', '.join(MOTION_MODELS)}")
        self.motion = motion
        self._model_code = kernels.BICYCLE if motion == "bicycle" else kernels.UNICYCLE
        wheelbase = float(wheelbase)
        if not np.isfinite(wheelbase) or wheelbase <= 0:
            raise ValueError(
                f"wheelbase must be a positive finite number of metres, got {wheelbase}"
            )
        self.wheelbase = wheelbase
        self.control_cov = check_cov("control_cov", control_cov)
        self.obs_cov = check_cov("obs_cov", obs_cov, strictly_positive=True)
        floor = np.broadcast_to(np.asarray(pose_floor, dtype=np.float64), (3,)).copy()
        if not np.all(np.isfinite(floor)) or np.any(floor < 0):
            raise ValueError(f"pose_floor must be finite and non-negative, got {floor}")
        self._floor_cov = np.diag(floor**2)
        if resample_threshold is not None:
            resample_threshold = float(resample_threshold)
            if not 0.0 < resample_threshold <= 1.0:
                raise ValueError(
                    f"resample_threshold must be None or in (0, 1], got {resample_threshold}"
                )
        self.resample_threshold = resample_threshold
        if isinstance(resampler, str):
            self.resampler: Resampler = get_resampler(resampler, **(resampler_params or {}))
        elif resampler_params:
            raise ValueError("resampler_params only apply when resampler is given by name")
        else:
            self.resampler = resampler
        if isinstance(seed, np.random.Generator):
            self.rng = seed
        else:
            self.rng = np.random.default_rng(seed)
        self._chol_q = _cholesky(self.control_cov + 1e-300 * np.eye(2))
        self._initialised = False
        self.reset(np.zeros(3))
        self._initialised = False

    # ------------------------------------------------------------------ state
    def reset(self, initial_pose: ArrayLike, initial_cov: ArrayLike | None = None) -> None:
        """Start over at ``initial_pose (3,)``; every particle there, or drawn from
        ``N(initial_pose, initial_cov (3, 3))`` when given. The map is emptied."""
        pose = check_pose("initial_pose", initial_pose)
        n, f = self.n_particles, self.n_landmarks
        self._poses = np.tile(pose, (n, 1))
        if initial_cov is not None:
            cov = check_cov("initial_cov", initial_cov, dim=3)
            self._poses += self.rng.standard_normal((n, 3)) @ _cholesky(cov + 1e-300).T
            self._poses[:, 2] = wrap_angle(self._poses[:, 2])
        self._lm_mean = np.zeros((n, f, 2))
        self._lm_cov = np.zeros((n, f, 2, 2))
        self._seen = np.zeros(f, dtype=bool)
        self._logw = np.full(n, -np.log(n))
        self._step = 0
        self._ancestors = np.arange(n, dtype=np.intp)
        self._pre_w = np.full(n, 1.0 / n)
        self._pre_poses = self._poses.copy()
        self._ess = float(n)
        self._resampled = False
        self._grr: GrrSelection | None = None
        self._weights_reset = False
        self._diag: dict[str, float] = {}
        self._initialised = True

    @property
    def poses(self) -> FloatArray:
        """``(N, 3)`` particle poses (read-only view)."""
        return _readonly(self._poses)

    @property
    def landmark_means(self) -> FloatArray:
        """``(N, F, 2)`` per-particle landmark means (read-only view; zeros where unseen)."""
        return _readonly(self._lm_mean)

    @property
    def landmark_covs(self) -> FloatArray:
        """``(N, F, 2, 2)`` per-particle landmark covariances (read-only view)."""
        return _readonly(self._lm_cov)

    @property
    def seen(self) -> NDArray[np.bool_]:
        """``(F,)`` landmarks mapped so far (read-only view)."""
        return _readonly(self._seen)

    @property
    def log_weights(self) -> FloatArray:
        """``(N,)`` normalised log weights (read-only view)."""
        return _readonly(self._logw)

    # ------------------------------------------------------------------ step
    def step(self, control: ArrayLike, observations: ArrayLike, dt: float) -> None:
        """Advance by one control over ``dt`` seconds, then fuse ``observations``.

        Args:
            control: ``(2,)`` control, units per ``motion`` (see the class docstring).
            observations: ``(k, 3)`` rows ``(landmark_id, range [m], bearing [rad])``; ``k`` may
                be 0 (an empty array, or ``(0, 3)``).
            dt: step length [s], > 0.
        """
        if not self._initialised:
            raise RuntimeError("call reset(initial_pose) before step()")
        u = check_control(control)
        dt = check_dt(dt)
        obs = check_observations(observations, self.n_landmarks)
        ids = obs[:, 0].astype(np.intp)
        z = obs[:, 1:3]
        known_before = self._seen[ids]

        logw = self._logw.copy()
        logw += self._sample_poses(u, dt, ids[known_before], z[known_before])
        for rows in _occurrence_rounds(ids):
            logw += self._fuse(ids[rows], z[rows])

        nonfinite = kernels.nonfinite_particles(
            self._poses, self._lm_mean, self._lm_cov, ids, logw
        )
        n_bad = self._drop_nonfinite(nonfinite, logw)
        self._finish_step(logw, n_bad, obs.shape[0])

    def _drop_nonfinite(
        self, nonfinite: NDArray[np.bool_], logw: FloatArray, *extra: NDArray[Any]
    ) -> int:
        """Give corrupted particles zero weight and a finite copy of a healthy particle's
        state (``extra``: further per-particle arrays to copy), so that no NaN reaches the
        belief (a zero weight times NaN is still NaN); raise :class:`FilterDivergedError` when
        every particle is corrupted. Returns how many were dropped."""
        n_bad = int(np.count_nonzero(nonfinite))
        if n_bad == self.n_particles:
            raise FilterDivergedError(
                f"step {self._step + 1}: every particle's state became non-finite "
                f"or left |x|, |y| <= {MAX_COORDINATE:g} m (check controls, dt and noise "
                "covariances); reset the filter"
            )
        if n_bad:
            logw[nonfinite] = -np.inf
            good = int(np.flatnonzero(~nonfinite)[0])
            for arr in (self._poses, self._lm_mean, self._lm_cov, *extra):
                arr[nonfinite] = arr[good]
        return n_bad

    def _finish_step(
        self, logw: FloatArray, n_bad: int, n_obs: int, **diagnostics: float
    ) -> None:
        """Normalise the step's log-weights, record the diagnostics and resample."""
        logw_n, w, ok, log_evidence, ess = kernels.normalise_log_weights(logw)
        self._weights_reset = not ok
        self._logw = logw_n
        self._ess = ess
        self._step += 1
        self._diag = {
            "nonfinite_particles": float(n_bad),
            "observations": float(n_obs),
            # log p(z_t | z_1:t-1) estimate: log of the weighted mean weight increment.
            "log_evidence": log_evidence,
            **diagnostics,
        }
        self._resample(w)
        self._moments = self._checked_moments()

    def _checked_moments(self) -> _Moments:
        """The belief's weighted moments of the current state; :class:`FilterDivergedError`
        when any is non-finite although every particle is (a spread beyond ~1e154 m, e.g. from
        a huge control or range, overflows the squared deviations). Kept for :meth:`belief`
        until the state changes."""
        w = np.exp(self._logw)
        mean, pose_cov, lm_mean, lm_cov = kernels.belief_moments(
            w, self._poses, self._lm_mean, self._lm_cov, self._seen
        )
        k = min(self._seen.shape[0], lm_mean.shape[0])  # the ML filter's map has its own size
        seen = self._seen[:k]
        if not (
            np.isfinite(pose_cov).all()
            and np.isfinite(mean).all()
            and np.isfinite(lm_mean[:k][seen]).all()
            and np.isfinite(lm_cov[:k][seen]).all()
        ):
            raise FilterDivergedError(
                f"step {self._step}: the belief's moments overflowed (particles or landmarks "
                "spread beyond float64's range; check controls, ranges and dt); reset the filter"
            )
        return _Moments(
            (self._poses, self._lm_mean, self._lm_cov, self._logw, self._seen),
            self._step,
            w,
            mean,
            pose_cov,
            lm_mean,
            lm_cov,
        )

    def _sample_poses(
        self, u: FloatArray, dt: float, ids: IntArray, z: FloatArray
    ) -> FloatArray:
        """Draw new poses in place; return the proposal's log-weight correction ``(N,)``."""
        raise NotImplementedError

    def _fuse(self, ids: IntArray, z: FloatArray) -> FloatArray:
        """Weight and map update for observations with distinct ids; returns ``(N,)`` log-lik."""
        if ids.size == 0:
            return np.zeros(self.n_particles)
        known = self._seen[ids]
        loglik: FloatArray = kernels.fuse(
            self._poses, self._lm_mean, self._lm_cov, ids, np.ascontiguousarray(z), known,
            self.obs_cov,
        )
        self._seen[ids] = True
        return loglik

    def _resample(self, w: FloatArray) -> None:
        n = self.n_particles
        self._pre_w = w
        self._pre_poses = self._poses.copy()
        due = self.resample_threshold is None or self._ess < self.resample_threshold * n
        self._grr = None
        if not due:
            self._resampled = False
            self._ancestors = np.arange(n, dtype=np.intp)
            return
        # Built-in schemes skip re-validating what the filter guarantees (normalised finite
        # weights, finite poses); plugins go through their validated ``resample``.
        resample = getattr(self.resampler, "resample_unchecked", self.resampler.resample)
        result = resample(w, self.rng, self._poses)
        idx = np.asarray(result.indices, dtype=np.intp)
        if idx.shape != (n,) or (n and (idx.min() < 0 or idx.max() >= n)):
            raise ValueError(
                f"resampler {self.resampler.name!r} returned invalid indices "
                f"(shape {idx.shape}, expected ({n},) in [0, {n}))"
            )
        self._grr = result.grr
        self._ancestors = idx
        self._resampled = True
        self._poses = self._poses[idx]
        self._lm_mean = self._lm_mean[idx]
        self._lm_cov = self._lm_cov[idx]
        self._logw = np.full(n, -np.log(n))

    # ------------------------------------------------------------------ belief
    def belief(self) -> Belief:
        """A snapshot of the current posterior (see :class:`filters.belief.Belief`).

        Every float array is finite (landmark moments are NaN only where unseen): a step whose
        moments overflow raises :class:`FilterDivergedError` (so does this method on a filter
        left in that state).
        """
        m = getattr(self, "_moments", None)
        if m is None or not m.is_current(self):
            m = self._checked_moments()
            self._moments = m
        poses = self._poses
        seen = self._seen.copy()
        w = m.weights.copy()
        mean, pose_cov = m.pose_mean.copy(), m.pose_cov.copy()
        lm_mean, lm_cov = m.landmark_means.copy(), m.landmark_covs.copy()
        return Belief(
            step=self._step,
            pose_mean=mean,
            pose_cov=pose_cov,
            landmark_means=lm_mean,
            landmark_covs=lm_cov,
            seen=seen,
            weights=w,
            log_weights=self._logw.copy(),
            particle_poses=poses.copy(),
            ess=self._ess,
            resampled=self._resampled,
            ancestors=self._ancestors.copy(),
            distinct=int(np.unique(self._ancestors).size),
            pre_resample_weights=self._pre_w.copy(),
            pre_resample_poses=self._pre_poses.copy(),
            grr=self._grr,
            weights_reset=self._weights_reset,
            diagnostics=dict(self._diag),
        )


class FastSLAM1(FastSLAMBase):
    """FastSLAM 1.0: poses sampled from the motion model; weight = observation likelihood."""

    name = "fastslam1"

    def _sample_poses(
        self, u: FloatArray, dt: float, ids: IntArray, z: FloatArray
    ) -> FloatArray:
        noisy = u + self.rng.standard_normal((self.n_particles, 2)) @ self._chol_q.T
        with np.errstate(over="ignore", invalid="ignore"):  # overflow is detected below
            poses = motion_step(self.motion, self._poses, noisy, dt, self.wheelbase)
        self._poses = mark_far_poses(poses)
        return np.zeros(self.n_particles)


class FastSLAM2(FastSLAMBase):
    """FastSLAM 2.0: poses sampled from the observation-refined proposal (see module docs)."""

    name = "fastslam2"

    def _proposal(
        self, u: FloatArray, dt: float, ids: IntArray, z: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(x_pred (N,3), Pv0 (N,3,3), xv (N,3), Pv (N,3,3))`` of the FastSLAM 2.0 proposal."""
        out: tuple[FloatArray, FloatArray, FloatArray, FloatArray] = kernels.fs2_proposal(
            self._poses, u, dt, self.wheelbase, self._model_code, self.control_cov,
            self._floor_cov, self._lm_mean, self._lm_cov, ids, np.ascontiguousarray(z),
            self.obs_cov,
        )
        return out

    def _sample_poses(
        self, u: FloatArray, dt: float, ids: IntArray, z: FloatArray
    ) -> FloatArray:
        x_pred, pv0, xv, pv = self._proposal(u, dt, ids, z)
        eps = self.rng.standard_normal((self.n_particles, 3))
        xs, corr = kernels.fs2_sample(x_pred, pv0, xv, pv, eps, ids.size > 0)
        self._poses = xs
        out: FloatArray = corr
        return out


def _readonly(a: NDArray[Any]) -> NDArray[Any]:
    view = a.view()
    view.flags.writeable = False
    return view


register_filter("fastslam1", FastSLAM1)
register_filter("fastslam2", FastSLAM2)
