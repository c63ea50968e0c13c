"""FastSLAM 1.0 and 2.0 for 2-D point landmarks with range–bearing observations.

Known data association: every observation carries its landmark id. The particle set is held in
arrays — poses ``(N, 3)``, log-weights ``(N,)``, FastSLAM 2.0's carried motion-prior
covariances ``(N, 3, 3)`` — and the ``N`` maps of ``F`` landmarks (means ``(2,)``, covariances
``(2, 2)``) in one :class:`~filters.landmark_store.LandmarkStore`: copy-on-write blocks shared
between particles until one of them updates a landmark (issue 15). Every step is a fixed number
of compiled passes over particles × observed landmarks, whatever ``N``; nothing per step reads
the whole map (resampling copies ``F / B`` block ids per particle, ``B = 16`` landmarks a
block).

One step (:meth:`FastSLAMBase.step`)
------------------------------------
1. **Sample poses.**
   *FastSLAM 1.0*: each particle draws its own noisy control ``u + e, e ~ N(0, Q)`` and moves by
   the motion model (the proposal is the motion prior).
   *FastSLAM 2.0*: each particle's pose is drawn from its motion prior refined by the
   observations of already-mapped landmarks (below). By default (``proposal="interval"``) the
   prior is carried over the steps that observe no mapped landmark and the pose is sampled once,
   at the next step that does; ``proposal="per_step"`` samples every step.
2. **Weight.** ``log w += sum_j log N(z_j; h(x_s, mu_j), Hf P Hf^T + R)`` at the sampled pose
   ``x_s``; FastSLAM 2.0 multiplies by ``prior / proposal = N(x_s; x_pred, Pv0) / N(x_s; xv, Pv)``
   (Bailey's importance weight: likelihood × prior / proposal). First sightings do not weigh.
3. **Update the map** at the sampled pose: an EKF update per observed landmark, and first
   sightings initialised from the inverse observation (``Gz R Gz^T`` covariance).
4. **Normalise** in the log domain (log-sum-exp). If every particle became impossible (total
   underflow or non-finite likelihoods) the weights are reset to uniform and
   :attr:`Belief.weights_reset` is set — never NaN. Particles whose state became non-finite get
   zero weight and are counted in ``Belief.diagnostics["nonfinite_particles"]``; if all do, the step
   raises :class:`FilterDivergedError`. FastSLAM 1.0 also counts a particle driven beyond
   ``|x|, |y| <=`` :data:`~filters.validation.MAX_COORDINATE` (1e9 m, where float64 stops
   resolving :data:`~filters.validation.MIN_RANGE`) as non-finite.
5. **Resample** with the configured scheme (every step — the paper — or when
   ``ESS < resample_threshold * N``). A copy carries everything its ancestor carries,
   including a carried motion prior; its map is shared with the ancestor's (block-table rows),
   not copied, until one of them updates a landmark.
6. **Check** the belief's moments: the weighted mean and covariance of the poses (kept for
   :meth:`~FastSLAMBase.belief`) and the mixture moments of the landmarks this step updated
   (no other landmark changed). If any is non-finite (a spread beyond ~1e154 m overflows the
   squares) the step raises :class:`FilterDivergedError`; after that error the filter must be
   ``reset``. :meth:`~FastSLAMBase.belief` computes the whole map's moments when it is asked
   (and raises the same way).

FastSLAM 2.0: the proposal, and the motion prior carried between observations
-----------------------------------------------------------------------------
Sources: M. Montemerlo, *FastSLAM: A Factored Solution to the Simultaneous Localization and
Mapping Problem With Unknown Data Association*, PhD thesis, CMU 2003, ch. 3 (and Montemerlo,
Thrun, Koller & Wegbreit, IJCAI 2003); Thrun, Burgard & Fox, *Probabilistic Robotics* ch. 13.3;
T. Bailey and J. Nieto, FastSLAM 2.0 simulator (MATLAB, 2006: ``fastslam2/predict.m``,
``sample_proposal.m``, ``fastslam2_sim.m``).

*Accumulated prior.* Let particle ``n`` have been sampled at step ``s`` (pose ``x_s``) and let
steps ``s+1 .. t`` bring controls ``u_k`` but no observation of a mapped landmark. Linearising
the motion model ``x_k = f(x_{k-1}, u_k + e_k)``, ``e_k ~ N(0, Q)``, at the noise-free
predicted means ``x̄_k = f(x̄_{k-1}, u_k)``, ``x̄_s = x_s``, gives the Gaussian prior of the pose
at step ``t`` given ``x_s`` (Bailey's ``predict``)::

    Pv_s = 0,    Pv_k = Gx_k Pv_{k-1} Gx_k^T + Gu_k Q Gu_k^T + F,    k = s+1 .. t

with ``Gx_k = d f / d x`` and ``Gu_k = d f / d u`` taken at ``(x̄_{k-1}, u_k)`` (the pose before
the step, as Bailey does) and ``F = diag(pose_floor^2)``, a tiny per-step pose noise that keeps
``Pv`` invertible after a single step (``Gu Q Gu^T`` has rank 2: two control inputs drive three
pose components). Between samples the particle stores only ``(x̄_k, Pv_k)``; no random number is
drawn.

*Refined proposal* (at the step ``t`` that observes mapped landmarks ``j``, with per-particle
landmark estimates ``(mu_j, P_j)``): with ``Hv_j, Hf_j`` the Jacobians of ``h`` with respect to
pose and landmark at ``(x̄_t, mu_j)``, ``Sf_j = Hf_j P_j Hf_j^T + R`` and innovations
``v_j = z_j - h(x̄_t, mu_j)`` (bearing wrapped)::

    Pv = (Pv_t^-1 + sum_j Hv_j^T Sf_j^-1 Hv_j)^-1,    xv = x̄_t + Pv sum_j Hv_j^T Sf_j^-1 v_j

and ``x_t ~ N(xv, Pv)``. This (``refine="batch"``, the default) is the information form of
Bailey's one-observation-at-a-time refinement. ``refine="sequential"`` is his loop itself: the
observations in order, each linearised at the mean the previous ones refined::

    Pv <- (Pv^-1 + Hv_j^T Sf_j^-1 Hv_j)^-1,    xv <- xv + Pv Hv_j^T Sf_j^-1 v_j(xv)

from ``(xv, Pv) = (x̄_t, Pv_t)``. The two are the same arithmetic for one observation (bit for
bit) and agree to first order for several: the difference is second order in the prior's
spread, which is small against the landmark ranges. On Bailey's scenario (``webmap``: 0-2
mapped landmarks per observation) the two proposal means differ by at most ~5e-4 standard
deviations (``docs/results/sparse/README.md``).

*Weight over the interval.* The target density of the pose at ``t`` given ``x_s`` is the
accumulated prior times the observation likelihood with the map marginalised,
``p(z_t | x_t) = prod_j N(z_j; h(x_t, mu_j), Sf_j(x_t))``, and the particle's pose was drawn from
``N(xv, Pv)``; the importance weight over the whole interval ``s+1 .. t`` is therefore (Bailey's
``sample_proposal``; Montemerlo 2003, ch. 3, FastSLAM 2.0's importance weight with the
one-step prior replaced by the accumulated one)::

    w_t = w_s × p(z_t | x_t) N(x_t; x̄_t, Pv_t) / N(x_t; xv, Pv)

The silent steps do not change the weights (no observation, no likelihood). After the sample
``Pv`` is reset to zero (Bailey: ``Pv = zeros(3)``). With an observation of a mapped landmark
at every step this *is* the per-step proposal (``Pv_{t-1} = 0``), bit for bit.

*A step that observes only new landmarks* (none mapped, so nothing refines the prior): the pose
is sampled from the accumulated prior ``N(x̄_t, Pv_t)`` — prior / proposal = 1, the weights are
unchanged — and the landmarks are initialised from the sample (Bailey's ``fastslam2_sim``). So
with an observation every step the result is again the per-step filter's, bit for bit.

*Belief between observations.* :meth:`FastSLAM2.belief` reports the particles' predicted means
as ``particle_poses`` and ``pose_cov`` is the covariance of the mixture
``sum_n w_n N(x̄_n, Pv_n)``: the weighted spread of the means plus ``sum_n w_n Pv_n``, so the
reported uncertainty keeps growing between observations as the particles' would.

*Resampling between observations* (possible with ``resample_threshold=None``, which resamples
every step) copies the predicted means and the accumulated covariances with their particles.
With uniform weights RSR and GRR keep every particle; the random schemes duplicate some, whose
copies diverge at the next sample.

*Per-step proposal* (``proposal="per_step"``): every step samples from the one-step prior
``N(f(x, u), Gu Q Gu^T + F)`` refined by that step's observations of mapped landmarks — the
prior alone when there are none. Where observations are sparser than controls it refines only
the last step's prior, and the proposal misses the noise of the steps before it, so the weights
are more uneven (lower ESS) than they need be. Kept for comparison (``fastslam2_per_step``),
and because the carried Gaussian is an approximation too: on simulated sparse traces the carried
prior raises the ESS, cuts the resampling and is not less accurate; on MRCLAM robot 1 which
proposal is the more accurate depends on the odometry noise model
(``docs/results/sparse/README.md``).

A landmark observed twice in one step is handled in rounds (the second sighting updates the
estimate the first produced); the proposal uses every sighting of a landmark mapped before the step.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Self, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from filters import batch_kernels, kernels
from filters.belief import Belief, GrrSelection
from filters.grr import _ABOVE_MEAN, GrrResampler, _kernel_count
from filters.kdtree import _leaf_level
from filters.landmark_store import DEFAULT_BLOCK, LandmarkStore, landmark_moments
from filters.landmarks import symmetrize
from filters.motion import MOTION_MODELS, wrap_angle
from filters.registry import _looks_like_resampler, get_resampler, register_filter
from filters.resampling import (
    MultinomialResampler,
    Resampler,
    ResidualResampler,
    RsrResampler,
    StratifiedResampler,
    SystematicResampler,
    _counts_to_indices,
    _rsr_counts,
)
from filters.validation import (
    MAX_COORDINATE,
    as_real_array,
    check_control,
    check_cov,
    check_dt,
    check_observations,
    check_pose,
    check_positive_int,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

_NO_IDS = np.zeros(0, dtype=np.intp)
_NO_Z = np.zeros((0, 2))
_ONE_ACTIVE = np.ones(1, dtype=np.bool_)

#: FastSLAM 2.0 proposals (:class:`FastSLAM2` ``proposal=``); the first is the default.
PROPOSALS: tuple[str, ...] = ("interval", "per_step")
#: FastSLAM 2.0 refinements of the proposal by several observations (:class:`FastSLAM2`
#: ``refine=``); the first is the default.
REFINEMENTS: tuple[str, ...] = ("batch", "sequential")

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
    """:meth:`FastSLAMBase.belief`'s pose moments of one state (``state``: the arrays they came
    from, compared by identity, and the filter's state ``version``)."""

    state: tuple[NDArray[Any], ...]
    version: int
    weights: FloatArray
    pose_mean: FloatArray
    pose_cov: FloatArray

    def is_current(self, flt: FastSLAMBase) -> bool:
        """Whether ``flt`` still holds the state these moments describe."""
        now = (flt._poses, flt._logw, flt._seen)
        return self.version == flt._version and all(
            a is b for a, b in zip(now, self.state, strict=True)
        )


#: Maps ``(filter class, association name)`` to the class implementing that association;
#: installed by :mod:`filters.association` (:func:`set_association_resolver`).
_association_resolver: Callable[[type[FastSLAMBase], object], type[FastSLAMBase]] | None = None


def set_association_resolver(
    resolver: Callable[[type[FastSLAMBase], object], type[FastSLAMBase]],
) -> None:
    """Install the function that :meth:`FastSLAMBase.__new__` asks for the class implementing
    an ``association`` other than ``"known"`` (:func:`filters.association.association_class`)."""
    global _association_resolver
    _association_resolver = resolver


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


def _diagonal_cov_2x2(value: object) -> FloatArray | None:
    """``value`` as a float ``(2, 2)`` copy when it is a plain float64 array with zero off-diagonal
    and finite non-negative diagonal (a valid covariance, no eigen-decomposition needed);
    ``None`` for anything else, which :func:`~filters.validation.check_cov` then judges."""
    if not (type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (2, 2)):
        return None
    a, b, c, d = (float(x) for x in value.ravel())
    if b != 0.0 or c != 0.0 or not (0.0 <= a < math.inf and 0.0 <= d < math.inf):
        return None
    return value.copy()


def _cholesky(cov: FloatArray) -> FloatArray:
    """Batched Cholesky factor; retries with a relative jitter if rounding broke definiteness."""
    try:
        out: FloatArray = np.asarray(np.linalg.cholesky(cov), dtype=np.float64)
        return out
    except np.linalg.LinAlgError:
        scale = np.trace(cov, axis1=-2, axis2=-1)[..., None, None]
        eye = np.eye(cov.shape[-1])
        return np.linalg.cholesky(symmetrize(cov) + 1e-12 * scale * eye + 1e-300 * eye)


#: Resampler classes whose ``resample`` cannot fail on the filter's (valid) weights and poses:
#: a step with one of them takes no snapshot (:class:`_StepSnapshot`).
TRUSTED_RESAMPLERS: frozenset[type] = frozenset(
    {
        RsrResampler, SystematicResampler, StratifiedResampler, MultinomialResampler,
        ResidualResampler, GrrResampler,
    }
)


def _has_resampler_interface(obj: object) -> bool:
    """:func:`filters.registry._looks_like_resampler` as a plain ``bool`` (its ``TypeGuard``
    would narrow the constructor's ``resampler`` argument for mypy)."""
    return _looks_like_resampler(obj)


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
            the FastSLAM 2.0 pose prior at every control step (keeps it invertible; unused by
            FastSLAM 1.0).
        association: ``"known"`` (observations carry landmark ids; this class) or ``"ml"``
            (no ids: per-particle maximum-likelihood association). ``"ml"`` constructs the
            subclass :class:`filters.association.FastSLAM2ML` / ``FastSLAM1ML`` instead; see
            :mod:`filters.association`.
        association_params: parameters of ``"ml"`` association
            (:class:`filters.association.AssociationParams` fields, e.g. ``gate``,
            ``new_landmark_likelihood``, ``prune``, ``max_range``, ``fov``).
        landmark_block: landmarks per copy-on-write block of the shared map storage
            (:class:`filters.landmark_store.LandmarkStore`); default
            :data:`~filters.landmark_store.DEFAULT_BLOCK` (16), and in a
            :class:`filters.batch.FilterBatch` :func:`~filters.landmark_store.batch_block`.
            Changes speed and memory only, never a result.
    """

    name = "fastslam"
    #: :mod:`filters.batch_kernels` kind of the compiled step (set by the subclasses).
    _kernel_kind = 0
    #: Subclasses that implement ``association != "known"`` themselves set this.
    _handles_association = False

    def __new__(cls, *args: Any, association: str = "known", **kwargs: Any) -> Self:
        """Dispatch ``association="ml"`` to the matching subclass in :mod:`filters.association`
        (``association="known"`` constructs ``cls`` itself). The dispatch is installed by that
        module, imported with the package, so this module imports nothing above it."""
        target: type[FastSLAMBase] = cls
        if association != "known" and not cls._handles_association:
            if _association_resolver is None:  # pragma: no cover - the package installs it
                raise ValueError(
                    f"association={association!r} needs filters.association (import filters)"
                )
            target = _association_resolver(cls, association)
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
        landmark_block: int | None = None,
    ) -> None:
        #: whether ``landmark_block`` was left to the default (a batch then picks its own)
        self.landmark_block_default = landmark_block is None
        self.landmark_block = check_positive_int(
            "landmark_block", DEFAULT_BLOCK if landmark_block is None else landmark_block
        )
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
        given: object = wheelbase  # (a float annotation does not make it one)
        if isinstance(given, bool) or not isinstance(given, numbers.Real):
            raise TypeError(
                f"wheelbase must be a real number of metres, got {type(wheelbase).__name__} "
                f"{wheelbase!r}"
            )
        wheelbase = float(wheelbase)
        if not np.isfinite(wheelbase) or wheelbase <= 0:
            raise ValueError(
                f"wheelbase must be a positive finite number of metres, got {wheelbase}"
            )
        self.wheelbase = wheelbase
        self.control_cov = check_cov("control_cov", control_cov)
        self.obs_cov = check_cov("obs_cov", obs_cov, strictly_positive=True)
        floor_in = as_real_array("pose_floor", pose_floor)
        if floor_in.shape not in ((), (1,), (3,)):
            raise ValueError(
                f"pose_floor must be a scalar or have shape (3,) [m, m, rad], got {floor_in.shape}"
            )
        floor = np.broadcast_to(floor_in, (3,)).copy()
        if not np.all(np.isfinite(floor)) or np.any(floor < 0):
            raise ValueError(f"pose_floor must be finite and non-negative, got {floor}")
        self._floor_cov = np.diag(floor**2)
        if resample_threshold is not None:
            threshold: object = resample_threshold
            if isinstance(threshold, bool) or not isinstance(threshold, numbers.Real):
                raise TypeError(
                    "resample_threshold must be None or a real number in (0, 1], got "
                    f"{type(resample_threshold).__name__} {resample_threshold!r}"
                )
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
        elif not _has_resampler_interface(resampler):
            raise TypeError(
                "resampler must be a scheme name (see filters.available_resamplers()) or a "
                "Resampler (name, needs_poses, resample(weights, rng, poses)), got "
                f"{type(resampler).__name__} {resampler!r}"
            )
        else:
            self.resampler = resampler
        if isinstance(seed, np.random.Generator):
            self.rng = seed
        else:
            self.rng = np.random.default_rng(seed)
        self._initialised = False
        self.reset(np.zeros(3))
        self._initialised = False

    @property
    def control_cov(self) -> FloatArray:
        """``(2, 2)`` control noise covariance Q of a step (units of the controls squared).

        Assignable between steps (validated: finite, symmetric, positive semi-definite), e.g. to
        give each step of a log with uneven steps its own ``diag(psd) / dt``
        (:class:`grr_env.replay.robust.RobustFilter`). Read-only view: assign a new array to
        change it.
        """
        return _readonly(self._control_cov)

    @control_cov.setter
    def control_cov(self, value: ArrayLike) -> None:
        q = _diagonal_cov_2x2(value)  # the per-step case, checked in a few scalar tests
        if q is not None:
            chol = np.diag(np.sqrt(np.diag(q) + 1e-300))  # what cholesky gives a diagonal
        else:
            q = check_cov("control_cov", value)
            chol = _cholesky(q + 1e-300 * np.eye(2))
        self._chol_q = chol
        self._control_cov = q

    # ------------------------------------------------------------------ state
    def reset(self, initial_pose: ArrayLike, initial_cov: ArrayLike | None = None) -> None:
        """Start over at ``initial_pose (3,)``; every particle there, or drawn from
        ``N(initial_pose, initial_cov (3, 3))`` when given. The map is emptied."""
        pose = check_pose("initial_pose", initial_pose)
        if not np.abs(pose[:2]).max() <= MAX_COORDINATE:
            raise ValueError(
                f"initial_pose must have |x|, |y| <= {MAX_COORDINATE:g} m "
                f"(filters.validation.MAX_COORDINATE), got {pose.tolist()}"
            )
        cov = None if initial_cov is None else check_cov("initial_cov", initial_cov, dim=3)
        n, f = self.n_particles, self.n_landmarks
        poses = np.tile(pose, (n, 1))
        if cov is not None:
            rng_state = self.rng.bit_generator.state
            poses += self.rng.standard_normal((n, 3)) @ _cholesky(cov + 1e-300).T
            poses[:, 2] = wrap_angle(poses[:, 2])
            if not np.abs(poses[:, :2]).max() <= MAX_COORDINATE:  # NaN fails this test too
                self.rng.bit_generator.state = rng_state  # a rejected call changes nothing
                raise ValueError(
                    f"initial_cov is too wide: particles drawn from it leave |x|, |y| <= "
                    f"{MAX_COORDINATE:g} m (filters.validation.MAX_COORDINATE)"
                )
        # (nothing below can fail: the state changes only after every check passed)
        self._poses = poses
        self._version = getattr(self, "_version", 0) + 1
        self._init_maps()
        self._seen = np.zeros(f, dtype=bool)
        self._touched = _NO_IDS
        self._mu = np.full((f, 2), np.nan)
        self._cov = np.full((f, 2, 2), np.nan)
        self._logw = np.full(n, -np.log(n))
        self._step = 0
        self._ancestors = np.arange(n, dtype=np.intp)
        self._pre_w = np.full(n, 1.0 / n)
        self._pre_poses = self._poses.copy()
        self._ess = float(n)
        self._resampled = False
        self._weights_reset = False
        self._diag: dict[str, float] = {}
        self._grr_state: tuple[Any, ...] | None = None
        self._plan: tuple[Resampler, tuple[Any, ...] | None] | None = None
        self._idx = np.empty((1, n), dtype=np.intp)
        self._v1 = np.zeros(1)
        self._initialised = True

    # ------------------------------------------------------------------ maps
    def _init_maps(self) -> None:
        """Empty maps: a :class:`~filters.landmark_store.LandmarkStore` of one filter."""
        self._store = LandmarkStore(1, self.n_particles, self.n_landmarks, self.landmark_block)

    @property
    def _lm_mean(self) -> FloatArray:
        """``(N, F, 2)`` per-particle landmark means: a dense copy materialised from the
        store (``O(N F)``; for inspection and tests, no step reads it)."""
        return self._store.dense(0)[0]

    @_lm_mean.setter
    def _lm_mean(self, value: FloatArray) -> None:
        self._store.load(0, value, self._store.dense(0)[1])
        self._version += 1
        self._maps_replaced()

    @property
    def _lm_cov(self) -> FloatArray:
        """``(N, F, 2, 2)`` per-particle landmark covariances (a dense copy, as
        :attr:`_lm_mean`)."""
        return self._store.dense(0)[1]

    @_lm_cov.setter
    def _lm_cov(self, value: FloatArray) -> None:
        self._store.load(0, self._store.dense(0)[0], value)
        self._version += 1
        self._maps_replaced()

    def _maps_replaced(self) -> None:
        """Hook called after :attr:`_lm_mean` or :attr:`_lm_cov` was assigned (every block of
        the maps rewritten): subclasses drop what they cached about the maps."""

    def _resample_maps(self, idx: IntArray) -> None:
        """Particle ``p`` takes the map of particle ``idx[p]`` (table rows, no landmark
        copied)."""
        self._store.resample(0, idx)

    @property
    def poses(self) -> FloatArray:
        """``(N, 3)`` particle poses (read-only view)."""
        return _readonly(self._poses)

    @property
    def landmark_means(self) -> FloatArray:
        """``(N, F, 2)`` per-particle landmark means (zeros where unseen; read-only). With
        known association the maps live in shared blocks and this is a dense copy made on
        every access, ``O(N F)``."""
        return _readonly(self._lm_mean)

    @property
    def landmark_covs(self) -> FloatArray:
        """``(N, F, 2, 2)`` per-particle landmark covariances (read-only; a dense copy, as
        :attr:`landmark_means`)."""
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
        obs = np.ascontiguousarray(check_observations(observations, self.n_landmarks))
        m = obs.shape[0]
        # A resampler that is not a built-in scheme may fail (or return bad indices) after the
        # state was updated: then the step is rolled back (_StepSnapshot), so a raised error
        # leaves the filter as it was. Built-in schemes cannot fail here and pay nothing.
        saved = None if type(self.resampler) in TRUSTED_RESAMPLERS else _StepSnapshot(self)
        try:
            n = self.n_particles
            kind = self._kernel_kind
            carry = bool(getattr(self, "_carry", False))
            # The compiled step is batch_kernels.propose_and_fuse over K = 1 filter (views of this
            # filter's arrays): the same implementation the batched vector env runs over K envs.
            if kind == batch_kernels.FS1:
                self._sample_poses(u, dt, _NO_IDS, _NO_Z)
                eps = np.zeros((n, 2))
            elif batch_kernels.draws_pose_noise(kind, carry, m):
                eps = self.rng.standard_normal((n, 3))
            else:
                eps = np.zeros((n, 3))
            pv = getattr(self, "_pv", None)
            if pv is None:
                pv = np.zeros((n, 3, 3))
            pending = np.array([bool(getattr(self, "_pending", False))])
            logw = self._logw.copy()[None]
            n_bad = np.zeros(1, dtype=np.intp)
            st = self._store
            st.reserve(n * st.blocks_for(obs[:, 0].astype(np.intp)))
            if saved is not None:
                saved.save_blocks(st, obs[:, 0].astype(np.intp))
            batch_kernels.propose_and_fuse(
                kind, _ONE_ACTIVE, self._poses[None], u[None], dt, self.wheelbase,
                self._model_code, self.control_cov, self._floor_cov, st.table, st.lineage,
                st.next_lineage, st.owner, st.pool_mean, st.pool_cov, st.free, st.n_free,
                st.block, obs[None], np.array([m], dtype=np.intp), self._seen[None],
                self.obs_cov, eps[None], logw, n_bad, carry, pv[None], pending,
                bool(getattr(self, "_sequential", False)),
            )
            self._touched = obs[:, 0].astype(np.intp)
            if hasattr(self, "_pending"):
                self._pending = bool(pending[0])
            if n_bad[0] == n:
                raise FilterDivergedError(
                    f"step {self._step + 1}: every particle's state became non-finite "
                    f"or left |x|, |y| <= {MAX_COORDINATE:g} m (check controls, dt and noise "
                    "covariances); reset the filter"
                )
            self._finish_step(logw[0], int(n_bad[0]), m)
        except Exception as exc:
            if saved is not None and not isinstance(exc, FilterDivergedError):
                saved.restore(self)
            raise

    def _drop_nonfinite(
        self, nonfinite: NDArray[np.bool_], logw: FloatArray, *extra: NDArray[Any]
    ) -> int:
        """Give corrupted particles zero weight and a finite copy of a healthy particle's
        state — pose, FastSLAM 2.0's carried covariance, ``extra`` (further per-particle
        arrays) and the map (the healthy particle's store row: both then share frozen blocks) —
        so that no NaN reaches the belief (a zero weight times NaN is still NaN); raise
        :class:`FilterDivergedError` when every particle is corrupted. Returns how many were
        dropped. (The known-association step does this inside its compiled batch; the ML
        association step calls this.)"""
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
            pv = getattr(self, "_pv", None)
            for arr in (self._poses, *(() if pv is None else (pv,)), *extra):
                arr[nonfinite] = arr[good]
            for p in np.flatnonzero(nonfinite):
                self._store.copy_particle(0, int(p), good)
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
        self._version += 1
        self._moments = self._checked_moments(self._touched)

    def _diverged(self) -> FilterDivergedError:
        return FilterDivergedError(
            f"step {self._step}: the belief's moments overflowed (particles or landmarks "
            "spread beyond float64's range; check controls, ranges and dt); reset the filter"
        )

    def _checked_moments(self, landmarks: IntArray) -> _Moments:
        """The belief's pose moments of the current state, kept for :meth:`belief` until the
        state changes, and the moments of ``landmarks`` (the ids the step updated: no other
        landmark changed, so the step's check touches only these, never the whole map);
        :class:`FilterDivergedError` when any is non-finite although every particle is (a
        spread beyond ~1e154 m, e.g. from a huge control or range, overflows the squared
        deviations)."""
        w = np.exp(self._logw)
        mean, pose_cov = kernels.pose_moments(w, self._poses)
        ok = self._landmark_moments(w, landmarks)
        if not (ok and np.isfinite(pose_cov).all() and np.isfinite(mean).all()):
            raise self._diverged()
        return _Moments((self._poses, self._logw, self._seen), self._version, w, mean, pose_cov)

    def _landmark_moments(self, w: FloatArray, landmarks: IntArray) -> bool:
        """Mixture moments of ``landmarks`` into the ``(F, 2)``/``(F, 2, 2)`` buffers the
        belief copies (:func:`filters.landmark_store.landmark_moments`); whether all are
        finite."""
        st = self._store
        return bool(
            landmark_moments(
                w, st.table[0], st.pool_mean, st.pool_cov, st.block, landmarks, self._mu,
                self._cov,
            )
        )

    def _belief_landmarks(self, m: _Moments) -> tuple[FloatArray, FloatArray]:
        """``(landmark_means (F, 2), landmark_covs (F, 2, 2))`` of the belief (NaN where
        unseen): every seen landmark's moments, computed here — ``O(N * seen)``, the one
        place the whole map is read (:meth:`belief` is not the filter's hot path)."""
        if not self._landmark_moments(m.weights, np.flatnonzero(self._seen)):
            raise self._diverged()
        return self._mu.copy(), self._cov.copy()

    def _sample_poses(
        self, u: FloatArray, dt: float, ids: IntArray, z: FloatArray
    ) -> FloatArray:
        """Draw new poses in place; return the proposal's log-weight correction ``(N,)``."""
        raise NotImplementedError

    def _draw_ancestors(self, w: FloatArray) -> IntArray:
        """Ancestor indices ``(N,)`` of one resampling; sets :attr:`_grr_state`. RSR and GRR
        (RSR base) run compiled into preallocated buffers (the batched filter's
        :func:`~filters.batch_kernels.resample_batch`, the same uniform draw as the resampler
        objects); GRR's :class:`~filters.belief.GrrSelection` is built only when
        :attr:`_grr` is read. Other schemes go through the resampler object."""
        n = self.n_particles
        rs = self.resampler
        plan = self._compiled_plan(rs)
        if plan is not None:
            is_grr, depth, levels, w_floor, evenness, min_size, k_extra = plan[:7]
            cells, selected, qual, n_qual, reserved, capped = plan[7:]
            self._v1[0] = 1.0 - self.rng.random()
            batch_kernels.resample_batch(
                is_grr, _ONE_ACTIVE, self._poses[None], w[None], self._v1, levels,
                depth - levels, w_floor, evenness, min_size, k_extra, self._idx, cells,
                selected, qual, n_qual, reserved, capped,
            )
            if not is_grr:
                return self._idx[0].copy()
            if not capped[0]:
                self._grr_state = (depth, cells, selected, qual, n_qual, reserved)
                return self._idx[0].copy()
            # GrrResampler.resample_unchecked's capped path, with the same uniform
            assert isinstance(rs, GrrResampler)
            selection, extra = rs._select(w, self._poses)
            counts = _rsr_counts(w, n - selection.reserved, float(self._v1[0]))
            if extra is not None:
                counts += extra
            self._grr_state = (selection,)
            return _counts_to_indices(counts)
        # Built-in schemes skip re-validating what the filter guarantees (normalised finite
        # weights, finite poses); plugins go through their validated ``resample``.
        resample = getattr(rs, "resample_unchecked", rs.resample)
        result = resample(w, self.rng, self._poses)
        idx = np.asarray(result.indices, dtype=np.intp)
        if idx.shape != (n,) or (n and (idx.min() < 0 or idx.max() >= n)):
            raise ValueError(
                f"resampler {rs.name!r} returned invalid indices "
                f"(shape {idx.shape}, expected ({n},) in [0, {n}))"
            )
        self._grr_state = None if result.grr is None else (result.grr,)
        return idx

    def _compiled_plan(self, rs: Resampler) -> tuple[Any, ...] | None:
        """The compiled path's parameters and buffers for ``rs`` (``None``: not RSR or GRR
        with the RSR base): ``(is_grr, depth, levels, w_floor, evenness, min_size, k_extra,
        cells, selected, qualifying, n_qual, reserved, capped)``, built once per resampler."""
        cached: tuple[Resampler, tuple[Any, ...] | None] | None = getattr(self, "_plan", None)
        if cached is not None and cached[0] is rs:
            out: tuple[Any, ...] | None = cached[1]
            return out
        n = self.n_particles
        kind = type(rs)
        if kind is GrrResampler and rs.base == "rsr":  # type: ignore[attr-defined]
            assert isinstance(rs, GrrResampler)
            depth = rs.depth_for(n)
            head: tuple[Any, ...] = (
                True, depth, _leaf_level(n, depth), rs.weight_floor / n * _ABOVE_MEAN,
                float(rs.evenness), _kernel_count(rs.min_group_size, n),
                _kernel_count(rs.extra_copies, n),
            )
        elif kind is RsrResampler:
            head = (False, 0, 0, 0.0, 0.0, 0, 0)
        else:
            self._plan = (rs, None)
            return None
        plan: tuple[Any, ...] = (
            *head, np.zeros((1, n), dtype=np.intp), np.zeros((1, n), dtype=bool),
            np.zeros((1, max(n, 1)), dtype=np.intp), np.zeros(1, dtype=np.intp),
            np.zeros(1, dtype=np.intp), np.zeros(1, dtype=bool),
        )  # fmt: skip
        self._plan = (rs, plan)
        return plan

    @property
    def _grr(self) -> GrrSelection | None:
        """What GRR selected at the last resampling (built from the compiled path's buffers
        on first access, with copies), ``None`` for other schemes or no resampling."""
        st = self._grr_state
        if st is None:
            return None
        if len(st) == 1:
            sel: GrrSelection = st[0]
            return sel
        depth, cells, selected, qual, n_qual, reserved = st
        sel = GrrSelection(
            selected=selected[0].copy(), cells=cells[0].copy(), depth=depth,
            qualifying_cells=qual[0, : n_qual[0]].copy(), reserved=int(reserved[0]),
        )
        self._grr_state = (sel,)
        return sel

    def _resample(self, w: FloatArray) -> None:
        n = self.n_particles
        self._pre_w = w
        self._pre_poses = self._poses.copy()
        due = self.resample_threshold is None or self._ess < self.resample_threshold * n
        self._grr_state = None
        if not due:
            self._resampled = False
            self._ancestors = np.arange(n, dtype=np.intp)
            return
        idx = self._draw_ancestors(w)
        self._ancestors = idx
        self._resampled = True
        self._poses = self._poses[idx]
        self._resample_maps(idx)
        self._logw = np.full(n, -np.log(n))

    # ------------------------------------------------------------------ belief
    def belief(self) -> Belief:
        """A snapshot of the current posterior (see :class:`filters.belief.Belief`).

        Every float array is finite (landmark moments are NaN only where unseen): a step whose
        moments overflow raises :class:`FilterDivergedError` (so does this method on a filter
        left in that state). The landmark moments are computed here, on demand, from the
        shared map storage (``O(N * seen landmarks)``; the step itself only checks the
        landmarks it updated).
        """
        m = getattr(self, "_moments", None)
        if m is None or not m.is_current(self):
            m = self._checked_moments(np.flatnonzero(self._seen))
            self._moments = m
        poses = self._poses
        seen = self._seen.copy()
        w = m.weights.copy()
        mean, pose_cov = m.pose_mean.copy(), m.pose_cov.copy()
        lm_mean, lm_cov = self._belief_landmarks(m)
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


class _StepSnapshot:
    """What one step of a filter may change, saved before the step so that an error after the
    state was updated (a plugin resampler that raises or returns bad indices) leaves the
    filter as it was: the attributes (references), the contents of its arrays, its
    generator's state and — :meth:`save_blocks` (known association, after the store's
    ``reserve``) — the block tables, lineages, free count and the pool blocks the step may
    write in place, or — :meth:`save_store` (maps that grow and shrink) — the whole store.
    Taken only for resamplers outside :data:`TRUSTED_RESAMPLERS` (it costs ``O(N + F)``, and
    ``O(pool)`` with :meth:`save_store`)."""

    def __init__(self, flt: FastSLAMBase) -> None:
        self.attrs = dict(flt.__dict__)
        self.arrays = [
            (a, a.copy())
            for a in self.attrs.values()
            if isinstance(a, np.ndarray) and a.flags.writeable
        ]
        self.rng_state = flt.rng.bit_generator.state
        self.blocks: tuple[Any, ...] | None = None
        self.store: tuple[LandmarkStore, dict[str, Any], list[Any]] | None = None

    def save_blocks(self, st: LandmarkStore, ids: IntArray) -> None:
        """Known association: a step writes in place only blocks its particles own in the
        columns of ``ids``; every other write goes to a block from the free list."""
        blocks = st.table[0][:, ids // st.block].ravel()
        blocks = blocks[blocks >= 0]
        self.blocks = (
            st, st.table.copy(), st.lineage.copy(), int(st.n_free[0]), blocks,
            st.pool_mean[blocks], st.pool_cov[blocks],
        )  # fmt: skip

    def save_store(self, st: LandmarkStore) -> None:
        """Every attribute and array of the store (a step may grow, write and prune it)."""
        attrs = dict(st.__dict__)
        arrays = [(a, a.copy()) for a in attrs.values() if isinstance(a, np.ndarray)]
        self.store = (st, attrs, arrays)

    def restore(self, flt: FastSLAMBase) -> None:
        """Put ``flt`` back in the saved state."""
        flt.__dict__.clear()
        flt.__dict__.update(self.attrs)
        for a, copy in self.arrays:
            a[...] = copy
        flt.rng.bit_generator.state = self.rng_state
        if self.blocks is not None:
            st, table, lineage, n_free, blocks, mean, cov = self.blocks
            st.table[...] = table
            st.lineage[...] = lineage
            st.n_free[0] = n_free
            st.pool_mean[blocks] = mean
            st.pool_cov[blocks] = cov
        if self.store is not None:
            store, attrs, arrays = self.store
            store.__dict__.clear()
            store.__dict__.update(attrs)
            for a, copy in arrays:
                a[...] = copy


class FastSLAM1(FastSLAMBase):
    """FastSLAM 1.0: poses sampled from the motion model; weight = observation likelihood."""

    name = "fastslam1"
    _kernel_kind = batch_kernels.FS1

    def _sample_poses(
        self, u: FloatArray, dt: float, ids: IntArray, z: FloatArray
    ) -> FloatArray:
        eps = self.rng.standard_normal((self.n_particles, 2))
        with np.errstate(over="ignore", invalid="ignore"):  # overflow is detected below
            poses = batch_kernels.fs1_move(
                self._poses, u, eps, self._chol_q, self.motion, dt, self.wheelbase
            )
        self._poses = mark_far_poses(poses)
        return np.zeros(self.n_particles)


class FastSLAM2(FastSLAMBase):
    """FastSLAM 2.0: poses sampled from the observation-refined proposal (see module docs).

    Args:
        proposal: ``"interval"`` (default; Bailey's simulator) carries each particle's motion
            prior — the predicted mean and the accumulated covariance — over steps without an
            observation of a mapped landmark and samples once, at the next such step, from the
            prior refined by the observations; ``"per_step"`` samples every step from the
            one-step prior refined by that step's observations (the project's FastSLAM 2.0
            before issue 16). The two coincide bit for bit when every step observes a mapped
            landmark. See the module docstring.
        refine: how the observations of several mapped landmarks refine the prior:
            ``"batch"`` (default; information form, all linearised at the predicted pose) or
            ``"sequential"`` (Bailey's ``sample_proposal``: one at a time, each re-linearised
            at the mean refined by the previous ones). Identical with one observation per
            step. See the module docstring.
        **kwargs: see :class:`FastSLAMBase`.
    """

    name = "fastslam2"
    _kernel_kind = batch_kernels.FS2
    #: Proposals this class implements; the first is the default.
    proposals: tuple[str, ...] = PROPOSALS

    def __init__(
        self, *, proposal: str | None = None, refine: str = "batch", **kwargs: Any
    ) -> None:
        if refine not in REFINEMENTS:
            raise ValueError(
                f"unknown refine {refine!r}; valid: " + ", ".join(map(repr, REFINEMENTS))
            )
        if refine != "batch" and type(self)._handles_association:
            raise ValueError(
                f"refine={refine!r} is implemented for association='known' only"
            )
        self.refine = refine
        self._sequential = refine == "sequential"
        valid = type(self).proposals
        if proposal is None:
            proposal = valid[0]
        if proposal not in valid:
            raise ValueError(
                f"unknown proposal {proposal!r} for {type(self).__name__}; valid: "
                + ", ".join(map(repr, valid))
            )
        self.proposal = proposal
        self._carry = proposal == "interval"
        super().__init__(**kwargs)

    def reset(self, initial_pose: ArrayLike, initial_cov: ArrayLike | None = None) -> None:
        """Start over (see :meth:`FastSLAMBase.reset`); no motion prior is carried."""
        super().reset(initial_pose, initial_cov)
        self._pv = np.zeros((self.n_particles, 3, 3))
        self._pending = False

    @property
    def carried_covariances(self) -> FloatArray:
        """``(N, 3, 3)`` accumulated pose-prior covariance of every particle since its pose was
        last sampled (zeros right after an observation of a mapped landmark, and always with
        ``proposal="per_step"``); :attr:`poses` are then the predicted means (read-only view)."""
        return _readonly(self._pv)

    def _proposal(
        self, u: FloatArray, dt: float, ids: IntArray, z: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(x_pred (N,3), Pv0 (N,3,3), xv (N,3), Pv (N,3,3))`` of the FastSLAM 2.0 proposal:
        the prior carried one step further (``Pv0`` accumulated since the last sample; the
        one-step prior when none is carried) and its refinement by ``ids``/``z``."""
        zc = np.ascontiguousarray(z)
        if self._pending:
            out: tuple[FloatArray, FloatArray, FloatArray, FloatArray] = (
                kernels.fs2_carry_proposal(
                    self._poses, self._pv, u, dt, self.wheelbase, self._model_code,
                    self.control_cov, self._floor_cov, self._lm_mean, self._lm_cov, ids, zc,
                    self.obs_cov, self._sequential,
                )
            )
            return out
        out = kernels.fs2_proposal(
            self._poses, u, dt, self.wheelbase, self._model_code, self.control_cov,
            self._floor_cov, self._lm_mean, self._lm_cov, ids, zc, self.obs_cov,
            self._sequential,
        )
        return out

    def _resample(self, w: FloatArray) -> None:
        super()._resample(w)
        if self._resampled and self._pending:
            self._pv = self._pv[self._ancestors]

    def belief(self) -> Belief:
        """A snapshot of the posterior (see :meth:`FastSLAMBase.belief`). While a motion prior
        is carried, ``particle_poses`` are the predicted means and ``pose_cov`` adds the
        weighted mean of the particles' accumulated covariances to the spread of the means:
        ``sum_n w_n (Pv_n + (x_n - x)(x_n - x)^T)``, the covariance of the mixture
        ``sum_n w_n N(x_n, Pv_n)``."""
        b = super().belief()
        if not self._pending:
            return b
        carried = np.einsum("n,nij->ij", b.weights, self._pv)
        return dataclasses.replace(b, pose_cov=b.pose_cov + carried)


def _readonly(a: NDArray[Any]) -> NDArray[Any]:
    view = a.view()
    view.flags.writeable = False
    return view


def fastslam2_per_step(**params: Any) -> FastSLAM2:
    """:class:`FastSLAM2` with ``proposal="per_step"`` (registered as ``"fastslam2_per_step"``,
    so studies that pick filters by name can compare the two proposals on the same traces)."""
    if "proposal" in params:
        raise ValueError("fastslam2_per_step fixes proposal='per_step'; use 'fastslam2' to choose")
    return FastSLAM2(proposal="per_step", **params)


register_filter("fastslam1", FastSLAM1)
register_filter("fastslam2", FastSLAM2)
register_filter("fastslam2_per_step", fastslam2_per_step)
