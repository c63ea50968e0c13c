"""Unknown data association: FastSLAM with per-particle maximum-likelihood correspondences.

``filters.make("fastslam2" | "fastslam1", association="ml", association_params={...}, ...)``
builds a :class:`FastSLAM2ML` / :class:`FastSLAM1ML` (subclasses of the known-association
filters; ``association="known"``, the default, is the filter of :mod:`filters.fastslam`,
unchanged). Observations carry no identities: every particle decides for itself which of *its*
landmarks produced each observation, or that the observation is a new landmark, so every
particle's map grows to its own size — FastSLAM's multi-hypothesis data association
(Montemerlo 2003; Thrun, Burgard & Fox, *Probabilistic Robotics*, Table 13.3).

Observations (ML mode)
----------------------
``(k, 2)`` rows ``(range [m], bearing [rad])``, or ``(k, 3)`` rows whose first column is
**ignored** (so a :class:`~grr_env.trace.Trace`'s ``(id, range, bearing)`` rows replay unchanged,
and a sensor without identities may put anything there, e.g. ``-1`` or NaN). Ranges must be
finite and > 0, bearings finite; anything else is a ``ValueError``.

One step
--------
1. **Predict and associate.** *FastSLAM 2.0*: every particle predicts its pose ``x̂ = f(x, u)``
   with the prior covariance ``Pv0`` (as in the known case) and scores each observation ``z_o``
   against each of its landmarks ``j`` by the innovation ``v = z_o - h(x̂, mu_j)`` (bearing
   wrapped) and its covariance with the pose marginalised,
   ``S = Hv Pv0 Hv^T + Hf P_j Hf^T + R``. *FastSLAM 1.0*: the pose is sampled from the motion
   model first and scored at the sample, ``S = Hf P_j Hf^T + R``.
   A pair is a **candidate** when ``v^T S^-1 v <= gate`` (Mahalanobis gating) and
   ``log N(v; 0, S) >= log p0`` (``p0 = new_landmark_likelihood``, the likelihood of "a landmark
   not yet in the map": the ML choice between the map's landmarks and a new one).
   Candidates are assigned greedily in order of decreasing likelihood with mutual exclusion —
   one observation per landmark and one landmark per observation within a step (the
   one-measurement ML rule of Table 13.3, extended to a scan). Observations left over start new
   landmarks. (Table 13.3 samples a pose per candidate landmark to score it; the marginal
   ``S`` above is the closed-form score at the predicted pose and draws no random numbers.)
2. **Sample the pose** (FastSLAM 2.0): the known-association proposal refined by the
   particle's associated observations; particles with none sample the prior.
3. **Weight and update** at the sampled pose: an associated observation contributes its
   likelihood ``log N(v; 0, Hf P Hf^T + R)`` and updates its landmark by an EKF step (exactly as
   with known association); a new one contributes ``log p0`` and is appended to the particle's
   map from the inverse observation. FastSLAM 2.0 adds ``log prior / proposal``.
4. **Negative evidence** (``prune=True``): each landmark holds a visibility counter — 1 when
   created, +1 when observed, −1 when it lies inside the sensor footprint seen from the
   particle's pose (``min_range <= range <= max_range``, ``|bearing| <= fov / 2``) but was not
   observed; it is removed when the counter drops below 0 (Table 13.3). The filter knows no
   walls, so an occluded landmark counts as missed; leave pruning off where occlusion is common.
5. **Normalise and resample** as with known association; maps travel with their particles.

Per-particle maps and keys
--------------------------
Particle ``p`` holds :attr:`~FastSLAM2ML.landmark_counts` ``[p]`` landmarks in slots
``0 .. count-1`` of its map (``landmark_means (N, C, 2)`` / ``landmark_covs (N, C, 2, 2)`` are
dense copies made on access). The capacity ``C`` starts at ``n_landmarks`` and doubles whenever
a step needs more room (amortised ``O(1)`` per landmark). The maps live in the known-association
filter's shared copy-on-write block store (:mod:`filters.landmark_store`): resampling copies
block-table rows, not landmarks, and a step writes only the blocks of the landmarks it updates
or adds. Association reads the map through the store and skips every full block whose cached
bound proves that none of its landmarks can pass the gate (:func:`filters.kernels_ml.associate`;
the associations are exactly those of scoring every landmark). Keys and visibility counters
are dense ``(N, C)`` ints, copied at resampling.

Slots are renumbered when landmarks are removed, so every landmark also carries a stable
**key**: the index, counted from :meth:`reset`, of the observation that created it (for a
replayed :class:`~grr_env.trace.Trace` that is the row of ``trace.obs``, so a scorer maps a key to
the true landmark behind it).

Belief
------
:meth:`~FastSLAM2ML.belief` returns an :class:`AssociationBelief`. Particles' maps differ, so
its ``landmark_means``/``landmark_covs``/``seen`` are **the map of the best particle** — the
current particle whose ancestor had the highest weight before resampling (with no resampling,
the highest-weight particle) — with ``M`` rows, all ``seen``; ``landmark_keys (M,)`` are that
map's keys. ``associations (N, k)`` is the last step's association per particle and
observation: the key of the landmark it was fused with, or ``-1`` for a new landmark; its rows
are the particles as they entered the step (the order of ``pre_resample_weights``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from filters import kernels, kernels_ml
from filters.belief import Belief
from filters.fastslam import (
    TRUSTED_RESAMPLERS,
    FastSLAM1,
    FastSLAM2,
    FastSLAMBase,
    FilterDivergedError,
    _StepSnapshot,
    set_association_resolver,
)
from filters.validation import check_control, check_dt

FloatArray = NDArray[np.float64]
Int64Array = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: Valid values of ``filters.make(..., association=...)``.
ASSOCIATIONS: tuple[str, ...] = ("known", "ml")

#: The 99.9 % quantile of the chi-square distribution with 2 degrees of freedom,
#: ``-2 ln(0.001)``: the default Mahalanobis gate (a correct pairing falls outside it 0.1 % of the
#: time when the innovation covariance is right).
CHI2_2DOF_999 = -2.0 * math.log(1e-3)


def _finite_real(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(
            f"association_params[{name!r}] must be a real number, got "
            f"{type(value).__name__} {value!r}"
        )
    return float(value)


@dataclass(frozen=True)
class AssociationParams:
    """Parameters of maximum-likelihood data association (see the module docstring).

    Attributes:
        gate: squared Mahalanobis distance gate (> 0; ``inf`` disables gating). Default
            :data:`CHI2_2DOF_999` ≈ 13.82.
        new_landmark_likelihood: ``p0`` [1/(m rad)], the likelihood density below which an
            observation starts a new landmark, and the weight factor a new landmark gives its
            particle (finite, > 0). The default ``1e-3`` lies below the likelihood at the default
            gate of any pairing whose innovation standard deviations are under about
            ``0.5 m × 0.08 rad``, so the gate, not ``p0``, decides in the usual regime, and a
            particle that fails to recognise a mapped landmark (a duplicate) loses several orders
            of magnitude of weight to one that does.
        prune: remove landmarks by negative evidence (needs ``max_range``).
        max_range: sensor maximum range [m] for negative evidence (finite, > ``min_range``).
        min_range: sensor minimum range [m] (>= 0).
        fov: sensor field of view centred ahead [rad], in ``(0, 2 pi]``.
    """

    gate: float = CHI2_2DOF_999
    new_landmark_likelihood: float = 1e-3
    prune: bool = False
    max_range: float | None = None
    min_range: float = 0.0
    fov: float = 2.0 * math.pi

    def __post_init__(self) -> None:
        gate = _finite_real("gate", self.gate)
        if math.isnan(gate) or gate <= 0:
            raise ValueError(
                f"association_params['gate'] (squared Mahalanobis distance) must be > 0, "
                f"got {self.gate!r}"
            )
        p0 = _finite_real("new_landmark_likelihood", self.new_landmark_likelihood)
        if not math.isfinite(p0) or p0 <= 0:
            raise ValueError(
                "association_params['new_landmark_likelihood'] (a likelihood density, "
                f"1/(m rad)) must be finite and > 0, got {self.new_landmark_likelihood!r}"
            )
        if not isinstance(self.prune, bool | np.bool_):
            raise TypeError(
                f"association_params['prune'] must be a bool, got {type(self.prune).__name__}"
            )
        lo = _finite_real("min_range", self.min_range)
        if not math.isfinite(lo) or lo < 0:
            raise ValueError(
                f"association_params['min_range'] must be finite and >= 0 m, got {self.min_range!r}"
            )
        if self.max_range is not None:
            hi = _finite_real("max_range", self.max_range)
            if not math.isfinite(hi) or hi <= lo:
                raise ValueError(
                    f"association_params['max_range'] must be finite and > min_range ({lo} m), "
                    f"got {self.max_range!r}"
                )
        elif self.prune:
            raise ValueError(
                "association_params: prune=True (negative evidence) needs the sensor's "
                "max_range [m] (and fov [rad] if it is not 2 pi)"
            )
        fov = _finite_real("fov", self.fov)
        if not 0.0 < fov <= 2.0 * math.pi + 1e-12:
            raise ValueError(
                f"association_params['fov'] must be in (0, 2 pi] rad, got {self.fov!r}"
            )

    @classmethod
    def from_mapping(
        cls, params: Mapping[str, Any] | AssociationParams | None
    ) -> AssociationParams:
        """Build from a ``dict`` (unknown keys raise ``ValueError`` naming the accepted ones)."""
        if params is None:
            return cls()
        if isinstance(params, AssociationParams):
            return params
        if not isinstance(params, Mapping):
            raise TypeError(f"association_params must be a mapping, got {type(params).__name__}")
        accepted = [f.name for f in fields(cls)]
        unknown = sorted(set(params) - set(accepted))
        if unknown:
            raise ValueError(
                f"association_params: unknown key(s) {unknown}; accepted: {', '.join(accepted)}"
            )
        return cls(**dict(params))


def check_association(name: object) -> str:
    """``name`` if it is a valid association mode (:data:`ASSOCIATIONS`), else ``ValueError``."""
    if not isinstance(name, str) or name not in ASSOCIATIONS:
        raise ValueError(
            f"unknown association {name!r}; valid: {', '.join(map(repr, ASSOCIATIONS))}"
        )
    return name


def check_ml_observations(value: ArrayLike) -> FloatArray:
    """Observations without identities as a contiguous ``(k, 2)`` array ``(range, bearing)``.

    Accepts ``(k, 2)`` rows ``(range [m], bearing [rad])`` or ``(k, 3)`` rows whose first
    column (an identity) is ignored; an empty input gives ``(0, 2)``. Ranges must be finite and
    > 0, bearings finite.
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(
            f"observations must be numeric, got {type(value).__name__}: {exc}"
        ) from None
    if arr.size == 0:
        return np.zeros((0, 2))
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise ValueError(
            "observations (association='ml') must have shape (k, 2) rows (range, bearing) or "
            f"(k, 3) rows (ignored id, range, bearing), got {arr.shape}"
        )
    z = np.ascontiguousarray(arr[:, -2:])
    bad = ~np.all(np.isfinite(z), axis=1)
    if np.any(bad):
        row = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"observations row {row}: range and bearing must be finite, got {arr[row]}"
        )
    if np.any(z[:, 0] <= 0):
        row = int(np.flatnonzero(z[:, 0] <= 0)[0])
        raise ValueError(f"observations row {row}: range must be > 0, got {z[row, 0]}")
    return z


def _empty_int(shape: tuple[int, ...]) -> Int64Array:
    return np.zeros(shape, dtype=np.int64)


@dataclass(frozen=True)
class AssociationBelief(Belief):
    """A :class:`~filters.belief.Belief` of a filter with unknown association.

    ``landmark_means (M, 2)``, ``landmark_covs (M, 2, 2)`` and ``seen (M,)`` (all true) are the
    best particle's map (module docstring), ``M`` its landmark count.

    Attributes:
        associations: ``(N, k)`` int64, the last step's association per particle (rows: the
            particles as they entered the step, the order of ``pre_resample_weights``) and
            observation: the key of the landmark it was fused with, ``-1`` = new landmark.
        landmark_keys: ``(M,)`` int64 keys of the best particle's landmarks (the index, from
            :meth:`reset`, of the observation that created each).
        landmark_counts: ``(N,)`` int64 map size of every particle (current particles).
        best_particle: index (current particles) of the particle whose map is reported.
    """

    associations: Int64Array = field(default_factory=lambda: _empty_int((0, 0)))
    landmark_keys: Int64Array = field(default_factory=lambda: _empty_int((0,)))
    landmark_counts: Int64Array = field(default_factory=lambda: _empty_int((0,)))
    best_particle: int = 0


class _MLFastSLAM(FastSLAMBase):
    """The per-particle ML association machinery shared by :class:`FastSLAM1ML` and
    :class:`FastSLAM2ML` (module docstring)."""

    _handles_association = True

    def __init__(
        self,
        *,
        association: str = "ml",
        association_params: Mapping[str, Any] | AssociationParams | None = None,
        **kwargs: Any,
    ) -> None:
        if check_association(association) != "ml":
            raise ValueError(
                f"{type(self).__name__} is the association='ml' filter; got association="
                f"{association!r} (use filters.make(..., association='known'))"
            )
        self.params = AssociationParams.from_mapping(association_params)
        self._log_p0 = math.log(self.params.new_landmark_likelihood)
        super().__init__(**kwargs)
        self.association = "ml"

    # ------------------------------------------------------------------ state
    def reset(self, initial_pose: ArrayLike, initial_cov: ArrayLike | None = None) -> None:
        """Start over at ``initial_pose (3,)`` (see :meth:`FastSLAMBase.reset`); every
        particle's map is emptied and the capacity returns to ``n_landmarks``."""
        super().reset(initial_pose, initial_cov)
        n, c = self.n_particles, self.n_landmarks
        self._counts = np.zeros(n, dtype=np.int64)
        self._keys = np.full((n, c), -1, dtype=np.int64)
        self._counters = np.zeros((n, c), dtype=np.int64)
        self._assoc = np.zeros((n, 0), dtype=np.int64)
        self._n_obs = 0
        self._zero_pose_cov = np.zeros((n, 3, 3))
        self._no_map_mean = np.zeros((n, 0, 2))
        self._no_map_cov = np.zeros((n, 0, 2, 2))
        self._box_key: tuple[int, int, int] | None = None

    # ------------------------------------------------------------------ maps
    # Per-particle maps of different sizes, renumbered when landmarks are pruned, in the shared
    # copy-on-write block store of the known-association filter (FastSLAMBase._init_maps; its
    # ``F`` is the capacity ``C`` and grows): resampling copies table rows, never a landmark.
    # Keys and visibility counters are small dense ``(N, C)`` int arrays.
    def _maps_replaced(self) -> None:
        self._box_key = None  # every block rewritten: the association's summaries are stale

    def _block_summaries(self) -> tuple[FloatArray, BoolArray]:
        """``(box (P, 5), valid (P,))``: the per-block bounds :func:`kernels_ml.associate`
        uses to skip blocks (computed lazily there; the kernels that write a block mark it
        stale). All stale when the pool was reallocated (grown or compacted: block ids move)."""
        st = self._store
        key = (id(st), st.growths, st.compactions)
        if self._box_key != key:
            self._box = np.empty((st.n_blocks, 5))
            self._box_valid = np.zeros(st.n_blocks, dtype=np.bool_)
            self._box_key = key
        return self._box, self._box_valid

    def _landmark_moments(self, w: FloatArray, landmarks: NDArray[np.intp]) -> bool:
        return True  # the belief's map is the best particle's (belief), not a mixture

    def _belief_landmarks(self, m: Any) -> tuple[FloatArray, FloatArray]:
        c = self.capacity
        return np.full((c, 2), np.nan), np.full((c, 2, 2), np.nan)

    @property
    def capacity(self) -> int:
        """Landmark slots per particle ``C`` (grows by doubling as maps grow)."""
        return int(self._store.n_landmarks)

    @property
    def landmark_counts(self) -> Int64Array:
        """``(N,)`` landmarks in each particle's map (read-only view)."""
        return _readonly(self._counts)

    @property
    def landmark_keys(self) -> Int64Array:
        """``(N, C)`` key of every landmark slot, ``-1`` where empty (read-only view)."""
        return _readonly(self._keys)

    @property
    def visibility_counters(self) -> Int64Array:
        """``(N, C)`` negative-evidence counters (maintained only with ``prune=True``; without
        it every landmark's counter stays 1, so they are derived from the map sizes)."""
        if not self.params.prune:
            out: Int64Array = (np.arange(self.capacity) < self._counts[:, None]).astype(np.int64)
            return _readonly(out)
        return _readonly(self._counters)

    @property
    def seen(self) -> BoolArray:
        """``(N, C)`` occupied landmark slots, ``slot < landmark_counts[p]`` (a copy; with known
        association this is ``(F,)``)."""
        out: BoolArray = np.arange(self.capacity) < self._counts[:, None]
        return out

    @property
    def last_associations(self) -> Int64Array:
        """``(N, k)`` the last step's associations (keys, ``-1`` = new; read-only view)."""
        return _readonly(self._assoc)

    def _ensure_capacity(self, needed: int) -> None:
        cap = self.capacity
        if needed <= cap:
            return
        new = max(needed, 2 * cap)
        n = self.n_particles
        keys = np.full((n, new), -1, dtype=np.int64)
        counters = np.zeros((n, new), dtype=np.int64)
        keys[:, :cap] = self._keys
        counters[:, :cap] = self._counters
        self._keys, self._counters = keys, counters
        self._store.grow(new)

    # ------------------------------------------------------------------ step
    def step(self, control: ArrayLike, observations: ArrayLike, dt: float) -> None:
        """Advance by one control over ``dt`` seconds, then associate and fuse ``observations``.

        Args:
            control: ``(2,)`` control, units per ``motion``.
            observations: ``(k, 2)`` rows ``(range [m], bearing [rad])`` or ``(k, 3)`` rows with
                the first column ignored; ``k`` may be 0.
            dt: step length [s], > 0.
        """
        if not self._initialised:
            raise RuntimeError("call reset(initial_pose) before step()")
        u = check_control(control)
        dt = check_dt(dt)
        z = check_ml_observations(observations)
        k = z.shape[0]
        # a resampler outside the built-in schemes may fail after the maps were updated: the
        # step is then rolled back (filters.fastslam._StepSnapshot; the whole store is saved,
        # since maps grow and shrink here), so a raised error leaves the filter as it was
        saved = None
        if type(self.resampler) not in TRUSTED_RESAMPLERS:
            saved = _StepSnapshot(self)
            saved.save_store(self._store)
        try:
            logw = self._logw.copy()
            slots, corr = self._sample_and_associate(u, dt, z)
            logw += corr
            n_before = self._counts.copy()
            n_new = np.count_nonzero(slots < 0, axis=1)
            st = self._store
            if k:
                self._ensure_capacity(int((n_before + n_new).max()))
                st.reserve(self.n_particles * min(k, st.n_cols))
            loglik, assoc_keys, touched = kernels_ml.fuse_assoc(
                self._poses,
                st.table[0],
                st.lineage[0],
                st.owner,
                st.pool_mean,
                st.pool_cov,
                st.free,
                st.n_free,
                st.block,
                self._keys,
                self._counters,
                self._counts,
                slots,
                z,
                self.obs_cov,
                self._log_p0,
                self._n_obs,
                self._block_summaries()[1],
            )
            logw += loglik

            nonfinite = kernels_ml.nonfinite_assoc(
                self._poses, st.table[0], st.pool_mean, st.pool_cov, st.block, touched, logw
            )
            n_bad = self._drop_nonfinite(
                nonfinite, logw, self._keys, self._counters, self._counts, slots, n_before
            )
            removed = 0.0
            if self.params.prune:
                assert self.params.max_range is not None
                first = kernels_ml.negative_evidence(
                    self._poses,
                    st.table[0],
                    st.pool_mean,
                    st.block,
                    self._counters,
                    n_before,
                    slots,
                    float(self.params.min_range),
                    float(self.params.max_range),
                    0.5 * float(self.params.fov),
                )
                dropping = first >= 0
                if dropping.any():
                    b = st.block
                    last = (self._counts[dropping] - 1) // b
                    st.reserve(int(np.sum(last - first[dropping] // b + 1)))
                    dropped = kernels_ml.remove_dropped(
                        st.table[0], st.lineage[0], st.owner, st.pool_mean, st.pool_cov, st.free,
                        st.n_free, b, self._keys, self._counters, self._counts, first,
                        self._block_summaries()[1],
                    )
                    removed = float(dropped.mean())

            self._assoc = assoc_keys
            self._n_obs += k
            self._finish_step(
                logw,
                n_bad,
                k,
                new_landmarks=float(n_new.mean()) if k else 0.0,
                removed_landmarks=removed,
                map_size_mean=float(self._counts.mean()),
                capacity=float(self.capacity),
            )
        except Exception as exc:
            if saved is not None and not isinstance(exc, FilterDivergedError):
                saved.restore(self)
            raise

    def _sample_and_associate(
        self, u: FloatArray, dt: float, z: FloatArray
    ) -> tuple[Int64Array, FloatArray]:
        """Draw new poses in place and associate; return ``(slots (N, k), log-weight
        correction (N,))``."""
        raise NotImplementedError

    def _resample(self, w: FloatArray) -> None:
        super()._resample(w)
        if self._resampled:
            idx = self._ancestors
            self._counts = self._counts[idx]
            self._keys = self._keys[idx]
            if self.params.prune:  # without pruning no step reads them (visibility_counters)
                self._counters = self._counters[idx]

    # ------------------------------------------------------------------ belief
    def _best_row(self) -> int:
        """Current particle whose ancestor had the highest pre-resampling weight."""
        return int(np.argmax(self._pre_w[self._ancestors]))

    def belief(self) -> AssociationBelief:
        """A snapshot of the posterior; the map is the best particle's (module docstring)."""
        base = super().belief()
        best = self._best_row()
        m = int(self._counts[best])
        values = {f.name: getattr(base, f.name) for f in fields(Belief)}
        mean, cov = self._store.particle_map(0, best, m)
        values.update(
            landmark_means=mean,
            landmark_covs=cov,
            seen=np.ones(m, dtype=bool),
        )
        diagnostics = dict(base.diagnostics)
        diagnostics["map_size_best"] = float(m)
        values["diagnostics"] = diagnostics
        return AssociationBelief(
            **values,
            associations=self._assoc.copy(),
            landmark_keys=self._keys[best, :m].copy(),
            landmark_counts=self._counts.copy(),
            best_particle=best,
        )


class FastSLAM1ML(_MLFastSLAM, FastSLAM1):
    """FastSLAM 1.0 with per-particle ML association (poses from the motion model, scored at
    the sampled pose)."""

    def _sample_and_associate(
        self, u: FloatArray, dt: float, z: FloatArray
    ) -> tuple[Int64Array, FloatArray]:
        no_ids = np.zeros(0, dtype=np.intp)
        corr = self._sample_poses(u, dt, no_ids, z[:0])
        st = self._store
        slots: Int64Array = kernels_ml.associate(
            self._poses,
            self._zero_pose_cov,
            False,
            st.table[0],
            st.pool_mean,
            st.pool_cov,
            st.block,
            self._counts,
            z,
            self.obs_cov,
            float(self.params.gate),
            self._log_p0,
            *self._block_summaries(),
        )
        return slots, corr


class FastSLAM2ML(_MLFastSLAM, FastSLAM2):
    """FastSLAM 2.0 with per-particle ML association (scored at the predicted pose with the
    pose prior marginalised; the proposal uses each particle's own associations). It samples
    every step from the one-step prior (``proposal="per_step"``, the only one it implements):
    the motion prior is not carried between observations."""

    proposals = ("per_step",)

    def _sample_and_associate(
        self, u: FloatArray, dt: float, z: FloatArray
    ) -> tuple[Int64Array, FloatArray]:
        no_ids = np.zeros(0, dtype=np.intp)
        # The one-step prior (no observation of a mapped landmark refines it here): the
        # proposal kernel reads no map, so it gets empty ones.
        x_pred, pv0, _, _ = kernels.fs2_proposal(
            self._poses, u, dt, self.wheelbase, self._model_code, self.control_cov,
            self._floor_cov, self._no_map_mean, self._no_map_cov, no_ids, z[:0], self.obs_cov,
            self._sequential,
        )
        st = self._store
        slots: Int64Array = kernels_ml.associate(
            x_pred,
            pv0,
            True,
            st.table[0],
            st.pool_mean,
            st.pool_cov,
            st.block,
            self._counts,
            z,
            self.obs_cov,
            float(self.params.gate),
            self._log_p0,
            *self._block_summaries(),
        )
        xv, pv = kernels_ml.fs2_proposal_assoc(
            x_pred, pv0, st.table[0], st.pool_mean, st.pool_cov, st.block, slots, z,
            self.obs_cov,
        )
        eps = self.rng.standard_normal((self.n_particles, 3))
        xs, corr = kernels.fs2_sample(x_pred, pv0, xv, pv, eps, True)
        self._poses = xs
        out: FloatArray = corr
        return slots, out


_ML_CLASSES: dict[type[FastSLAMBase], type[_MLFastSLAM]] = {
    FastSLAM1: FastSLAM1ML,
    FastSLAM2: FastSLAM2ML,
}


def association_class(cls: type[FastSLAMBase], association: object) -> type[FastSLAMBase]:
    """The class implementing ``association`` for the filter class ``cls``.

    ``"known"`` gives ``cls``; ``"ml"`` gives :class:`FastSLAM1ML` / :class:`FastSLAM2ML`
    (other filter classes have no ML variant: ``ValueError``).
    """
    if check_association(association) == "known":
        return cls
    for base, ml in _ML_CLASSES.items():
        if issubclass(cls, ml):
            return cls
        if cls is base:
            return ml
    raise ValueError(
        f"association='ml' is implemented for FastSLAM1 and FastSLAM2, not {cls.__name__}"
    )


set_association_resolver(association_class)


def _readonly(a: NDArray[Any]) -> NDArray[Any]:
    view = a.view()
    view.flags.writeable = False
    return view


# ---------------------------------------------------------------------------------------------
# Scoring against the truth (simulation studies)


@dataclass(frozen=True)
class MapErrors:
    """Map size error of one map against the true landmarks observed so far.

    Attributes:
        map_size: landmarks in the map.
        observed: distinct true landmarks observed so far (by the sensor).
        represented: distinct true landmarks the map holds (by label, see
            :class:`AssociationScorer`).
        spurious: ``map_size - represented``: landmarks born of false detections and never
            adopted, plus duplicates of represented landmarks.
        missed: ``observed - represented``: observed true landmarks the map lacks.
    """

    map_size: int
    observed: int
    represented: int
    spurious: int
    missed: int


class AssociationScorer:
    """Scores per-particle ML association against the true identity of every observation.

    Labels: a map landmark is labelled with the true landmark id of the observation that created
    it (its key indexes ``true_ids``). A landmark born of a false detection (label ``-1``) is
    **adopted** by the first true landmark whose observation is associated with it (the first
    particle, then the first observation, in row order), since from then on it stands for that
    landmark. After each step's adoptions, a (particle, observation of true landmark ``j``)
    pair is **correct** when the observation was fused with a landmark labelled ``j``, or started
    a new landmark while the particle's map (as it entered the step) held none labelled ``j``.
    It is a *false new* when it started a new landmark although one labelled ``j`` existed, and
    *wrong* when fused with a landmark of another label. False detections are not counted in the
    accuracy; :attr:`clutter_association_rate` is the fraction of (particle, false detection)
    pairs fused with a landmark labelled as a true one.

    Args:
        true_ids: ``(M,)`` true landmark id of every observation of the run, in the order the
            filter receives them (for a :class:`~grr_env.trace.Trace`, by row of ``obs``), ``-1``
            for a false detection.

    Use::

        scorer = AssociationScorer(true_ids)
        for t in range(T):
            keys = flt.landmark_keys.copy()        # the maps as they enter the step
            flt.step(u[t], z[t], dt[t])
            scorer.update(keys, flt.belief())
        scorer.accuracy, scorer.weighted_accuracy, scorer.map_errors(flt.belief().landmark_keys)
    """

    def __init__(self, true_ids: ArrayLike) -> None:
        ids = np.asarray(true_ids, dtype=np.float64)
        if ids.ndim != 1:
            raise ValueError(f"true_ids must be 1-D (one id per observation), got {ids.shape}")
        if not np.all(ids == np.round(ids)) or (ids.size and ids.min() < -1):
            raise ValueError(
                "true_ids must be integer landmark ids >= 0, or -1 for a false detection"
            )
        self.true_ids = ids.astype(np.int64)
        self.labels = self.true_ids.copy()
        self._base = 0
        self.pairs = 0
        self.correct = 0
        self.false_new = 0
        self.wrong = 0
        self.real_observations = 0
        self.weighted_correct = 0.0
        self.clutter_pairs = 0
        self.clutter_associated = 0

    def update(self, keys_before: ArrayLike, belief: AssociationBelief) -> None:
        """Score one step: ``keys_before (N, C)`` the filter's :attr:`landmark_keys` before the
        step, ``belief`` the belief after it."""
        a = np.asarray(belief.associations, dtype=np.int64)
        kb = np.asarray(keys_before, dtype=np.int64)
        if kb.ndim != 2 or a.ndim != 2 or kb.shape[0] != a.shape[0]:
            raise ValueError(
                f"keys_before must be (N, C) and belief.associations (N, k) with the same N, "
                f"got {kb.shape} and {a.shape}"
            )
        k = a.shape[1]
        if self._base + k > self.true_ids.size:
            raise ValueError(
                f"more observations scored ({self._base + k}) than true_ids holds "
                f"({self.true_ids.size})"
            )
        tid = self.true_ids[self._base : self._base + k]
        self._base += k
        if k == 0:
            return
        fused = a >= 0
        # Adoption of landmarks born of false detections.
        adopt = fused & (tid[None, :] >= 0)
        if np.any(adopt):
            keys_a = a[adopt]
            tids = np.broadcast_to(tid, a.shape)[adopt]
            orphan = self.labels[keys_a] < 0
            if np.any(orphan):
                uk, first = np.unique(keys_a[orphan], return_index=True)
                self.labels[uk] = tids[orphan][first]
        lab_before = np.where(kb >= 0, self.labels[np.maximum(kb, 0)], -2)
        had = (lab_before[:, :, None] == tid[None, None, :]).any(axis=1)
        lab_a = np.where(fused, self.labels[np.maximum(a, 0)], -3)
        ok = np.where(fused, lab_a == tid[None, :], ~had)
        real = tid >= 0
        w = np.asarray(belief.pre_resample_weights, dtype=np.float64)
        self.pairs += int(ok[:, real].size)
        self.correct += int(np.count_nonzero(ok[:, real]))
        self.false_new += int(np.count_nonzero((~fused & had)[:, real]))
        self.wrong += int(np.count_nonzero((fused & ~ok)[:, real]))
        self.real_observations += int(np.count_nonzero(real))
        self.weighted_correct += float(w @ ok[:, real].sum(axis=1))
        self.clutter_pairs += int(a.shape[0] * np.count_nonzero(~real))
        self.clutter_associated += int(np.count_nonzero(lab_a[:, ~real] >= 0))

    @property
    def accuracy(self) -> float:
        """Fraction of (particle, true-landmark observation) pairs associated correctly."""
        return self.correct / self.pairs if self.pairs else float("nan")

    @property
    def weighted_accuracy(self) -> float:
        """The same, each particle weighted by its pre-resampling weight (the filter's view)."""
        return (
            self.weighted_correct / self.real_observations
            if self.real_observations
            else float("nan")
        )

    @property
    def clutter_association_rate(self) -> float:
        """Fraction of (particle, false detection) pairs fused with a true landmark's estimate."""
        return self.clutter_associated / self.clutter_pairs if self.clutter_pairs else float("nan")

    def map_errors(self, landmark_keys: ArrayLike) -> MapErrors:
        """Map size error of a map given by its landmarks' keys (e.g. the belief's
        ``landmark_keys``) against the true landmarks observed so far."""
        keys = np.asarray(landmark_keys, dtype=np.int64).reshape(-1)
        if keys.size and (keys.min() < 0 or keys.max() >= self._base):
            raise ValueError("landmark_keys must be keys of observations already scored")
        lab = self.labels[keys]
        represented = int(np.unique(lab[lab >= 0]).size)
        seen = self.true_ids[: self._base]
        observed = int(np.unique(seen[seen >= 0]).size)
        return MapErrors(
            map_size=int(keys.size),
            observed=observed,
            represented=represented,
            spurious=int(keys.size) - represented,
            missed=observed - represented,
        )
