"""K FastSLAM filters of one configuration stepped together: state arrays with an env axis.

:class:`FilterBatch` holds ``K`` independent particle sets (``K`` filters × ``N`` particles) in
stacked arrays — poses ``(K, N, 3)``, the maps in one copy-on-write landmark store
(:class:`filters.landmark_store.LandmarkStore`: ``K × N`` block-table rows into a shared pool
of landmark blocks), log-weights ``(K, N)``, seen flags ``(K, F)`` — and steps all of them in
one call with the observations of every env padded to ``(K, M, 3)`` plus counts ``(K,)``.

One implementation: the compiled per-env work is the single filter's own kernels
(:func:`filters.kernels.fs2_propose_sample`, :func:`~filters.kernels.fs2_carry`,
:func:`~filters.kernels.fuse`, :func:`~filters.kernels.nonfinite_particles`,
:func:`~filters.kernels.normalise_log_weights`, :func:`~filters.kernels.belief_moments`) called
inside a compiled loop over envs, and the FastSLAM 1.0 motion step is the same numpy expression
over the env axis, so every env's result equals the :class:`~filters.fastslam.FastSLAMBase`
filter's bit for bit given the same inputs and seed.

Randomness: env ``k`` has its own ``numpy.random.Generator`` (seeded like the single filter,
``numpy.random.default_rng(seed)``) and its own resampler object; per step each env draws, in the
single filter's order, its pose noise (``(N, 2)`` FastSLAM 1.0, ``(N, 3)`` FastSLAM 2.0) and
then the resampler's draws. For the compiled schemes (RSR, GRR) both draws run in compiled
loops over the envs (:func:`~filters.batch_kernels.draw_pose_noise_batch`,
:func:`~filters.batch_kernels.draw_resampling_uniforms`) on the same generator objects: numba's
``Generator`` shares numpy's bit-generator state and algorithms, so every env's stream is the
single filter's, bit for bit. Other resamplers are called per env in Python; all arithmetic is
batched.

Scope: known data association, observation ids distinct within one env's scan (what the
simulated sensor reports), FastSLAM 1.0 and 2.0 with any registered resampler.
"""

from __future__ import annotations

import numbers
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from filters.batch_kernels import (
    FS1,
    FS2,
    RESAMPLE_GRR,
    RESAMPLE_PYTHON,
    RESAMPLE_RSR,
    belief_moments_batch,
    distinct_batch,
    draw_pose_noise_batch,
    fs1_move,
    gather_particles,
    propose_and_fuse,
    reset_rows,
    weigh_and_resample,
)
from filters.belief import GrrSelection
from filters.fastslam import (
    FastSLAM1,
    FastSLAM2,
    FastSLAMBase,
    FilterDivergedError,
    mark_far_poses,
)
from filters.grr import _ABOVE_MEAN, GrrResampler, _kernel_count
from filters.kdtree import _leaf_level
from filters.kernels import first_bad_observation
from filters.landmark_store import LandmarkStore, batch_block
from filters.resampling import Resampler, RsrResampler, _counts_to_indices, _rsr_counts
from filters.validation import (
    MAX_COORDINATE,
    MIN_RANGE,
    as_real_array,
    check_dt,
    check_pose,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

class FilterBatch:
    """``K`` FastSLAM filters (one filter class, resampler and parameter set) with stacked state.

    Built from a template filter (the parameters are read from it; its state is not used).
    Env ``k`` is (re)started by :meth:`reset_env` with its own seed and initial pose, exactly as
    ``template`` rebuilt with that seed and ``reset(pose)``; :meth:`step` advances every env in
    ``active`` with its control and observations.

    Args:
        template: a :class:`~filters.fastslam.FastSLAM1` or :class:`~filters.fastslam.FastSLAM2`
            instance (known data association).
        n_envs: ``K`` (> 0).
        make_resampler: builds the resampler object of one env (called at every
            :meth:`reset_env`, so per-env resampler state never leaks across episodes).

    Attributes (read-only views for callers; arrays ``(K, ...)``): ``poses``, ``store`` (the
    maps; ``lm_mean`` / ``lm_cov`` materialise them densely on access), ``logw``, ``seen``,
    ``ess``, ``weights_reset``, ``resampled``, ``ancestors``, ``pre_w``, ``pre_poses``,
    ``grr_selected`` (and :meth:`grr`), ``steps``; the belief moments after :meth:`moments`:
    ``pose_mean``, ``pose_cov``, ``mu``, ``cov``, ``weights``.
    """

    def __init__(self, template: FastSLAMBase, n_envs: int, make_resampler: Any) -> None:
        if type(template) not in (FastSLAM1, FastSLAM2):
            raise ValueError(
                f"FilterBatch: only fastslam1/fastslam2 with known association are batched, "
                f"got {type(template).__name__}"
            )
        size: object = n_envs  # (an int annotation does not make it one)
        if isinstance(size, bool) or not isinstance(size, numbers.Integral):
            raise TypeError(f"n_envs: expected an int >= 1, got {type(n_envs).__name__} {n_envs!r}")
        if n_envs < 1:
            raise ValueError(f"n_envs: expected an int >= 1, got {n_envs!r}")
        self.kind = FS2 if isinstance(template, FastSLAM2) else FS1
        self.carry = bool(getattr(template, "_carry", False))
        # FastSLAM 2.0 refine="sequential" (filters.fastslam.FastSLAM2): passed to the kernels
        self.sequential = bool(getattr(template, "_sequential", False))
        self.n_envs = k = int(n_envs)
        self.n_particles = n = template.n_particles
        self.n_landmarks = f = template.n_landmarks
        self.motion = template.motion
        self._model_code = template._model_code
        self.wheelbase = template.wheelbase
        self.control_cov = template.control_cov
        self.obs_cov = template.obs_cov
        self._floor_cov = template._floor_cov
        self._chol_q = template._chol_q
        self.resample_threshold = template.resample_threshold
        self._make_resampler = make_resampler
        self.rngs: list[np.random.Generator] = [np.random.default_rng(0) for _ in range(k)]
        # the same generator objects, for the compiled draws (numba shares their state)
        self._rng_list = numba.typed.List(self.rngs)
        self.resamplers: list[Resampler] = [make_resampler() for _ in range(k)]
        self._resample_fns: list[Any] = [
            getattr(rs, "resample_unchecked", rs.resample) for rs in self.resamplers
        ]
        # RSR and GRR (RSR base) run compiled over all envs: one uniform per env from its
        # generator (as theirs), then one kernel call; other schemes are called per env
        rs0 = self.resamplers[0]
        self._fast: str | None = None
        if type(rs0) is RsrResampler:
            self._fast = "rsr"
        elif type(rs0) is GrrResampler and rs0.base == "rsr":
            self._fast = "grr"
            self._grr_depth = rs0.depth_for(n)
            self._grr_levels = _leaf_level(n, self._grr_depth)
        self._fast_code = {None: RESAMPLE_PYTHON, "rsr": RESAMPLE_RSR, "grr": RESAMPLE_GRR}[
            self._fast
        ]
        # GRR's parameters for the compiled call (placeholders for other schemes: unused)
        self._grr_floor, self._grr_evenness, self._grr_min_size, self._grr_extra = 0.0, 0.0, 0, 0
        if self._fast == "grr":
            assert isinstance(rs0, GrrResampler)
            self._grr_floor = rs0.weight_floor / n * _ABOVE_MEAN
            self._grr_evenness = float(rs0.evenness)
            self._grr_min_size = _kernel_count(rs0.min_group_size, n)
            self._grr_extra = _kernel_count(rs0.extra_copies, n)
        else:
            self._grr_depth = self._grr_levels = 0
        self._due = np.zeros(k, dtype=bool)
        self._v = np.zeros(k)
        self._cells = np.zeros((k, n), dtype=np.intp)
        self._selected = np.zeros((k, n), dtype=bool)
        self._qual = np.zeros((k, max(n, 1)), dtype=np.intp)
        self._n_qual = np.zeros(k, dtype=np.intp)
        self._reserved = np.zeros(k, dtype=np.intp)
        self._capped = np.zeros(k, dtype=bool)
        self._grr_kind = np.zeros(k, dtype=np.int8)  # 0 none, 1 compiled arrays, 2 object
        #: ``(K,)`` particles GRR selected in the last step (0 for other schemes)
        self.grr_selected = np.zeros(k, dtype=np.int64)
        self.poses = np.zeros((k, n, 3))
        #: the maps of every env's particles (copy-on-write blocks; :attr:`lm_mean` and
        #: :attr:`lm_cov` materialise them densely)
        # a filter that left its block to the default gets the batch's (older pickles: kept)
        chosen = not getattr(template, "landmark_block_default", False)
        block = template.landmark_block if chosen else batch_block(f)
        self.store = LandmarkStore(k, n, f, block)
        self.logw = np.full((k, n), -np.log(n))
        self.seen = np.zeros((k, f), dtype=bool)
        self.pv = np.zeros((k, n, 3, 3))
        self.pending = np.zeros(k, dtype=bool)
        self.ess = np.full(k, float(n))
        self.weights_reset = np.zeros(k, dtype=bool)
        self.resampled = np.zeros(k, dtype=bool)
        self.ancestors = np.tile(np.arange(n, dtype=np.intp), (k, 1))
        self.distinct = np.full(k, n, dtype=np.intp)
        self.pre_w = np.full((k, n), 1.0 / n)
        self.pre_poses = np.zeros((k, n, 3))
        self.log_evidence = np.zeros(k)
        self.n_bad = np.zeros(k, dtype=np.intp)
        self._grr_obj: list[GrrSelection | None] = [None] * k
        self.steps = np.zeros(k, dtype=np.int64)
        self.weights = np.full((k, n), 1.0 / n)
        self.pose_mean = np.zeros((k, 3))
        self.pose_cov = np.zeros((k, 3, 3))
        self.mu = np.full((k, f, 2), np.nan)
        self.cov = np.full((k, f, 2, 2), np.nan)
        self._eps = np.zeros((k, n, 3 if self.kind == FS2 else 2))
        #: flat view of the carried priors (for gather_particles)
        self._pv_flat = self.pv.reshape(k, n, 9)
        self._uniform_logw = float(-np.log(n))
        #: envs per chunk of :meth:`step` (default all: smaller chunks, to keep a chunk's
        #: particle sets in cache, measured slower at K = 32, N = 50, F = 50)
        self.chunk = k

    def reset_env(self, k: int, seed: int, pose: FloatArray) -> None:
        """Restart env ``k``: a fresh generator ``default_rng(seed)`` and resampler, every
        particle at ``pose (3,)``, an empty map (the single filter's construction + reset)."""
        index: object = k
        if isinstance(index, bool) or not isinstance(index, numbers.Integral):
            raise TypeError(f"env index must be an int, got {type(index).__name__} {index!r}")
        k = int(k)
        if not 0 <= k < self.n_envs:
            raise IndexError(f"env {k!r} out of range for {self.n_envs} envs")
        p = as_real_array("pose", pose)
        if p.shape != (3,):
            raise ValueError(f"pose: expected shape (3,), got {p.shape}")
        p = check_pose("pose", p)  # finite
        if not np.abs(p[:2]).max() <= MAX_COORDINATE:
            raise ValueError(
                f"pose must have |x|, |y| <= {MAX_COORDINATE:g} m, got {p.tolist()}"
            )
        rng = self.rngs[k]
        # the generator object stays (it is in the compiled draws' typed list, whose item
        # assignment is slow); its state becomes default_rng(seed)'s, the same stream
        # (both built before anything changes, so a bad seed or factory changes nothing)
        state = type(rng.bit_generator)(seed).state
        rs = self._make_resampler()
        rng.bit_generator.state = state
        self.resamplers[k] = rs
        # built-in schemes skip re-validating what the filter guarantees (as the single filter)
        self._resample_fns[k] = getattr(rs, "resample_unchecked", rs.resample)
        st = self.store
        reset_rows(
            int(k), p, self.poses, st.table, st.lineage, st.next_lineage, self.seen, self.pv,
            self.pending, self.logw, self.ess, self.weights_reset, self.resampled,
            self.ancestors, self.distinct, self.pre_w, self.pre_poses, self._grr_kind,
            self.grr_selected, self.steps, self._uniform_logw,
        )
        self._grr_obj[k] = None

    def step(
        self, active: BoolArray, controls: FloatArray, obs: FloatArray, counts: IntArray,
        dt: float, moments: bool = True,
    ) -> None:
        """Advance every env with ``active[k]`` by ``controls[k] (2,)`` over ``dt`` [s] and fuse
        its ``counts[k]`` observation rows ``obs[k, :counts[k]]`` ``(id, range [m], bearing
        [rad])`` (valid ids; the caller's sensor guarantees it); with ``moments`` also compute
        the stepped envs' belief moments (:meth:`moments`).

        The envs are processed in chunks of :attr:`chunk` (pose sampling, weighting, map
        update, resampling, moments), so one chunk's particle sets stay in cache through
        the whole step.

        Raises:
            ValueError, TypeError: an input of the wrong shape, type or value (naming it and,
                for an observation, its env and row); nothing has changed then.
            FilterDivergedError: every particle of some env became non-finite.
        """
        active, controls, obs, counts, dt = self._check_step(active, controls, obs, counts, dt)
        self.step_unchecked(active, controls, obs, counts, dt, moments)

    def step_unchecked(
        self, active: BoolArray, controls: FloatArray, obs: FloatArray, counts: IntArray,
        dt: float, moments: bool = True,
    ) -> None:
        """:meth:`step` without validating its inputs, for a caller whose inputs are valid by
        construction (:class:`grr_env.vector_env.GRRSlamVectorEnv` steps with its own
        sensor's rows): ``active (K,)`` bool, ``controls (K, 2)`` float64 finite for the
        active envs, ``obs (K, M, 3)`` float64 C-contiguous, ``counts (K,)`` intp in ``[0,
        M]``, every active env's first ``counts[k]`` rows valid observations, ``dt > 0``. The
        compiled kernels index with these unchecked: anything else may read or write outside
        the arrays."""
        n = self.n_particles
        act = np.flatnonzero(active)
        eps = self._eps
        # each env's stream of standard_normal((n, d)) from its generator, in one call
        draw_pose_noise_batch(self._rng_list, active, self.kind, self.carry, counts, eps)
        if self.kind == FS1 and act.size:
            with np.errstate(over="ignore", invalid="ignore"):  # overflow is detected below
                moved = fs1_move(
                    self.poses[act], controls[act][:, None, :], eps[act], self._chol_q,
                    self.motion, dt, self.wheelbase,
                )
            self.poses[act] = mark_far_poses(moved.reshape(-1, 3)).reshape(moved.shape)
        for start in range(0, act.size, self.chunk):
            part = act[start : start + self.chunk]
            mask = np.zeros(self.n_envs, dtype=bool)
            mask[part] = True
            st = self.store
            st.reserve(n * int(np.minimum(counts[part], st.n_cols).sum()))
            diverged = propose_and_fuse(
                self.kind, mask, self.poses, controls, dt, self.wheelbase, self._model_code,
                self.control_cov, self._floor_cov, st.table, st.lineage, st.next_lineage,
                st.owner, st.pool_mean, st.pool_cov, st.free, st.n_free, st.block, obs,
                counts, self.seen, self.obs_cov, eps, self.logw, self.n_bad, self.carry,
                self.pv, self.pending, self.sequential,
            )
            if diverged >= 0:
                bad_env = int(diverged)
                raise FilterDivergedError(
                    f"env {bad_env}, step {int(self.steps[bad_env]) + 1}: every particle's "
                    f"state became non-finite or left |x|, |y| <= {MAX_COORDINATE:g} m (check "
                    "controls, dt and noise covariances)"
                )
            self._weigh_and_resample(part, mask)
            if moments:
                self.moments(mask)

    def _check_step(
        self, active: Any, controls: Any, obs: Any, counts: Any, dt: object
    ) -> tuple[BoolArray, FloatArray, FloatArray, IntArray, float]:
        """:meth:`step`'s inputs validated (``ValueError`` / ``TypeError`` naming the problem,
        before anything changes) and as the compiled kernels take them: ``active (K,)`` bool,
        ``controls (K, 2)`` finite for the active envs, ``obs (K, M, 3)`` float, ``counts (K,)``
        integers in ``[0, M]``, and every active env's first ``counts[k]`` rows valid
        observations (:func:`filters.validation.check_observations`: finite, integral ids in
        ``[0, F)``, ranges >= :data:`~filters.validation.MIN_RANGE`). The kernels index
        with these unchecked: a bad id or count would read or write outside the arrays."""
        k = self.n_envs
        act = np.asarray(active)
        if act.dtype != np.bool_ or act.shape != (k,):
            raise ValueError(
                f"active: expected a ({k},) bool array, got {act.dtype} {act.shape}"
            )
        u = np.ascontiguousarray(as_real_array("controls", controls))
        if u.shape != (k, 2):
            raise ValueError(f"controls: expected shape ({k}, 2), got {u.shape}")
        if not np.isfinite(u[act]).all():
            bad = int(np.flatnonzero(act & ~np.isfinite(u).all(axis=1))[0])
            raise ValueError(f"controls[{bad}] must be finite, got {u[bad].tolist()}")
        z = np.ascontiguousarray(as_real_array("obs", obs))
        if z.ndim != 3 or z.shape[0] != k or z.shape[2] != 3:
            raise ValueError(
                f"obs: expected shape ({k}, M, 3) rows (id, range, bearing), got {z.shape}"
            )
        c = np.asarray(counts)
        if c.shape != (k,) or (c.size and c.dtype.kind not in "iu"):
            raise ValueError(f"counts: expected a ({k},) integer array, got {c.dtype} {c.shape}")
        c = c.astype(np.intp, copy=False)
        m = z.shape[1]
        if k and (int(c.min()) < 0 or int(c.max()) > m):
            bad = int(np.flatnonzero((c < 0) | (c > m))[0])
            raise ValueError(f"counts[{bad}] = {int(c[bad])} is outside [0, {m}] (M = {m} rows)")
        step_dt = check_dt(dt)
        if m:
            rows = (np.arange(m) < c[:, None]) & act[:, None]
            if rows.any():
                where = np.flatnonzero(rows)
                sel = np.ascontiguousarray(z.reshape(-1, 3)[where])
                i, reason = first_bad_observation(sel, self.n_landmarks)
                if not reason:
                    short = np.flatnonzero(sel[:, 1] < MIN_RANGE)
                    i, reason = (int(short[0]), 5) if short.size else (-1, 0)
                if reason:
                    env, row = divmod(int(where[i]), m)
                    problem = {
                        1: "is not finite",
                        2: "has a landmark id that is not an integer",
                        3: f"has a landmark id outside [0, {self.n_landmarks})",
                        4: "has a range <= 0",
                        5: f"has a range below the minimum {MIN_RANGE} m",
                    }[int(reason)]
                    raise ValueError(
                        f"obs[{env}, {row}] = {sel[i].tolist()} (id, range, bearing) {problem}"
                    )
        return act, u, z, c, step_dt

    def grr(self, k: int) -> GrrSelection | None:
        """What GRR selected in env ``k``'s last step (``None``: other scheme / no
        resampling), as :attr:`filters.belief.Belief.grr`."""
        kind = int(self._grr_kind[k])
        if kind == 2:
            return self._grr_obj[k]
        if kind == 0:
            return None
        return GrrSelection(
            selected=self._selected[k].copy(),
            cells=self._cells[k].copy(),
            depth=self._grr_depth,
            qualifying_cells=self._qual[k, : self._n_qual[k]].copy(),
            reserved=int(self._reserved[k]),
        )

    def _weigh_and_resample(self, act: IntArray, mask: BoolArray) -> None:
        """Normalise, decide, resample and gather the envs ``act`` (``mask`` the same as a
        ``(K,)`` mask): one compiled call (:func:`~filters.batch_kernels.weigh_and_resample`)
        for RSR and GRR (in a step with a capped GRR env, that env's indices are computed here
        and every due env is gathered here); other resamplers per env here."""
        n = self.n_particles
        thr = self.resample_threshold
        st = self.store
        due = self._due
        n_capped = weigh_and_resample(
            mask, self.logw, self.pre_w, self.ess, self.log_evidence, self.weights_reset,
            self.steps, self.poses, self.pre_poses, thr is None,
            0.0 if thr is None else float(thr), self._fast_code, self._rng_list, self._v,
            self.ancestors, self.resampled, due,
            self._grr_kind, self.grr_selected, self._grr_levels,
            self._grr_depth - self._grr_levels, self._grr_floor, self._grr_evenness,
            self._grr_min_size, self._grr_extra, self._cells, self._selected, self._qual,
            self._n_qual, self._reserved, self._capped, self._uniform_logw, self._pv_flat,
            st.table, st.lineage, st.next_lineage, st._scratch, st._children, self.distinct,
        )
        if self._fast is not None:
            if n_capped:
                capped = due & self._capped
                for k in np.flatnonzero(capped):
                    # GrrResampler.resample_unchecked's capped path, with the same uniform
                    w, p = self.pre_w[k], self.poses[k]
                    rs = self.resamplers[k]
                    assert isinstance(rs, GrrResampler)
                    selection, extra = rs._select(w, p)
                    counts = _rsr_counts(w, n - selection.reserved, float(self._v[k]))
                    if extra is not None:
                        counts += extra
                    self.ancestors[k] = _counts_to_indices(counts)
                    self._grr_obj[k] = selection
                    self._grr_kind[k] = 2
                    self.grr_selected[k] = selection.n_selected
                self._gather(due, mask)
            return
        for k in np.flatnonzero(due):
            result = self._resample_fns[k](self.pre_w[k], self.rngs[k], self.poses[k])
            idx = np.asarray(result.indices, dtype=np.intp)
            if idx.shape != (n,):
                raise ValueError(
                    f"resampler {self.resamplers[k].name!r} returned invalid indices "
                    f"(shape {idx.shape}, expected ({n},) in [0, {n}))"
                )
            self.ancestors[k] = idx
            if result.grr is not None:
                self._grr_obj[k] = result.grr
                self._grr_kind[k] = 2
                self.grr_selected[k] = result.grr.n_selected
        anc = self.ancestors[act]
        if anc.size and (anc.min() < 0 or anc.max() >= n):
            bad = int(act[np.flatnonzero((anc < 0).any(axis=1) | (anc >= n).any(axis=1))[0]])
            raise ValueError(
                f"resampler {self.resamplers[bad].name!r} returned invalid indices "
                f"(expected values in [0, {n}))"
            )
        self._gather(due, mask)

    def _gather(self, due: BoolArray, counted: BoolArray) -> None:
        """Copy the particles of the envs in ``due (K,)`` from their ancestors
        (:attr:`ancestors`) and count the distinct ancestors of the envs in ``counted``."""
        st = self.store
        gather_particles(
            due, self.ancestors, self.poses, self.logw, self._uniform_logw, self._pv_flat,
            st.table, st.lineage, st.next_lineage, st._scratch, st._children,
        )
        distinct_batch(counted, self.ancestors, self.distinct)

    def moments(self, active: BoolArray) -> None:
        """The belief moments of every active env (``weights``, ``pose_mean``, ``pose_cov``,
        ``mu``, ``cov``; :meth:`filters.fastslam.FastSLAMBase.belief`'s arithmetic)."""
        if active.all():
            np.exp(self.logw, out=self.weights)
        else:
            act = np.flatnonzero(active)
            self.weights[act] = np.exp(self.logw[act])
        st = self.store
        k = belief_moments_batch(
            active, self.weights, self.poses, st.table, st.pool_mean, st.pool_cov, st.block,
            self.seen, self.pose_mean, self.pose_cov, self.mu, self.cov,
        )
        if k >= 0:
            # FastSLAMBase._checked_moments
            raise FilterDivergedError(
                f"env {k}, step {int(self.steps[k])}: the belief's moments overflowed "
                "(particles or landmarks spread beyond float64's range)"
            )
        if not self.carry:  # only a carried prior (FastSLAM 2.0 "interval") leaves envs pending
            return
        carried = np.flatnonzero(active & self.pending)
        if carried.size:
            # FastSLAM2.belief: the mixture covariance adds sum_n w_n Pv_n
            for j in carried:
                self.pose_cov[j] = self.pose_cov[j] + np.einsum(
                    "n,nij->ij", self.weights[j], self.pv[j]
                )

    @property
    def lm_mean(self) -> FloatArray:
        """``(K, N, F, 2)`` every env's per-particle landmark means: a dense copy materialised
        from the store on every access (``O(K N F)``; for inspection, not the hot path)."""
        return np.stack([self.store.dense(k)[0] for k in range(self.n_envs)])

    @property
    def lm_cov(self) -> FloatArray:
        """``(K, N, F, 2, 2)`` every env's per-particle landmark covariances (a dense copy,
        as :attr:`lm_mean`)."""
        return np.stack([self.store.dense(k)[1] for k in range(self.n_envs)])

    def memory_bytes(self) -> int:
        """Bytes held by the stacked state arrays and the landmark store."""
        return self.store.memory_bytes() + int(
            sum(
                a.nbytes
                for a in (
                    self.poses, self.pv, self.logw, self.pre_w, self.pre_poses,
                    self.ancestors, self.mu, self.cov, self.weights, self._eps,
                )
            )
        )


__all__ = ["FS1", "FS2", "FilterBatch", "belief_moments_batch"]
