"""``GRRSlamVectorEnv``: ``K`` GRRSlam worlds stepped together (Gymnasium's native vector env).

``gym.make_vec("GRRSlam-v0", num_envs=K, vectorization_mode="vector_entry_point", **kwargs)``
(the same keyword arguments as ``gym.make``) returns it. Sub-env ``k`` behaves exactly like
``gym.make("GRRSlam-v0", **kwargs)`` reset with ``seed + k`` and given the same actions: the
same observations, rewards, flags and info values (tested over whole episodes).

How the batch is laid out (``K`` envs, ``N`` particles, ``F`` landmark slots, ``W`` walls):

* world: landmarks ``(K, F, 2)`` (NaN padding) and walls ``(K, W, 4)`` with counts ``(K,)``
  (random worlds have different wall and landmark counts per sub-env);
* true robot: pose ``(K, 3)``, steering angle, step count and the wall-distance bound ``(K,)``;
* filter: :class:`filters.batch.FilterBatch` (``(K, N, ...)`` particle sets);
* observations of one step: padded ``(K, F, 3)`` rows ``(id, range, bearing)`` + counts ``(K,)``;
* the egocentric observation (``config["observation"] = "egocentric"``): free-cell and
  explored-cell grids ``(K, NX, NY)`` padded to the largest world's grid with each sub-env's
  origin and shape ``(K, 2)``, the applied motion ``(K, 2)``; built every step by the single
  env's compiled builder :func:`grr_env.observation.observe` over all ``K`` envs at once.

One step is a few compiled calls over the env axis (:mod:`grr_env.vector_kernels`: the true
robot, the sensor with occlusion, the noise, the rewards, the info values; the filter: the
single filter's kernels in a compiled loop over envs; the observation: the single env's compiled
observation builder in a compiled loop). The only Python loops over envs are the random draws
(each sub-env has its own ``numpy.random.Generator``, drawn in the single env's order: control
noise, then detection and observation noise; the filter's pose noise and resampler draws from
the filter's generator) and the per-env resets.

Randomness, per sub-env exactly as :class:`grr_env.env.GRRSlamEnv`: at reset one integer from
``np_random`` seeds the filter's generator, then (``world="random"``) the world is drawn, then
each step draws the world noise.

Autoreset (Gymnasium 1.x, ``metadata["autoreset_mode"]``): ``NEXT_STEP`` (default) — the step
after a sub-env terminated or truncated resets it (its ``np_random`` continues, as a single
env's ``reset()`` without a seed) and returns the reset observation with reward 0 and both
flags False; ``SAME_STEP`` — it is reset in the step that ended it, the final observation and
info in ``info["final_obs"]`` / ``info["final_info"]``; ``DISABLED`` — never (use
``reset(options={"reset_mask": mask})``).

``info`` is a dict of ``(K, ...)`` arrays with the single env's keys and a boolean ``_key`` mask
each (``reward_terms`` a dict of arrays with its own masks), as Gymnasium's vector envs merge
sub-env infos. ``render()`` returns one frame per sub-env (``render_mode="rgb_array"``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Final

import gymnasium as gym
import numba
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import ArrayLike, NDArray

from filters.batch import FilterBatch
from filters.belief import Belief
from filters.motion import wrap_angle
from filters.registry import get_resampler
from grr_env import observation as ego
from grr_env import vector_kernels as vk
from grr_env.env import (
    RESET_OPTIONS,
    REWARD_TERMS,
    GRRSlamEnv,
    _fill_observation,
    _Path,
    as_action_array,
    check_start_pose,
)
from grr_env.geometry import min_wall_distance
from grr_env.simulate import SimStep
from grr_env.world import World, random_world

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
ObsDict = dict[str, NDArray[np.float32]]

if vk.TERM_ROWS != REWARD_TERMS:  # pragma: no cover - a guard for whoever edits either
    raise ImportError("grr_env.vector_kernels.TERM_ROWS must list env.REWARD_TERMS in order")

#: ``options`` accepted by :meth:`GRRSlamVectorEnv.reset` (besides the single env's).
VECTOR_RESET_OPTIONS: Final[tuple[str, ...]] = ("reset_mask",)


@numba.njit(cache=True, nogil=True)
def _fill_observations(
    buf: FloatArray, starts: NDArray[np.int64], mean: FloatArray, cov: FloatArray,
    lm_means: FloatArray, lm_covs: FloatArray, seen: BoolArray, ess_frac: FloatArray,
    lo: FloatArray, hi: FloatArray,
) -> None:
    """The single env's observation builder for every env: ``buf (K, size)``."""
    for k in range(buf.shape[0]):
        _fill_observation(
            buf[k], starts, mean[k], cov[k], lm_means[k], lm_covs[k], seen[k], ess_frac[k],
            lo, hi,
        )


def _as_autoreset_mode(mode: AutoresetMode | str) -> AutoresetMode:
    try:
        return mode if isinstance(mode, AutoresetMode) else AutoresetMode(mode)
    except ValueError:
        valid = ", ".join(m.value for m in AutoresetMode)
        raise ValueError(f"autoreset_mode: unknown mode {mode!r}; valid: {valid}") from None


class GRRSlamVectorEnv(VectorEnv[dict[str, Any], NDArray[np.float32], NDArray[Any]]):
    """``num_envs`` copies of :class:`grr_env.env.GRRSlamEnv` stepped in one batched call.

    Args:
        num_envs: ``K`` (>= 1).
        filter, resampler, n_particles, world, route, render_mode, config: as
            :class:`~grr_env.env.GRRSlamEnv` (the same validation and defaults). Supported:
            ``fastslam1``/``fastslam2`` with known data association (sensor ``report_ids``,
            no clutter); other combinations raise ``ValueError`` (use
            ``vectorization_mode="sync"`` for them).
        max_episode_steps: like ``gym.make(..., max_episode_steps=T)`` (a ``TimeLimit``):
            truncate after ``T`` steps too.
        autoreset_mode: ``"NextStep"`` (default), ``"SameStep"`` or ``"Disabled"`` (or the
            :class:`gymnasium.vector.AutoresetMode`).

    Spaces: ``single_observation_space``/``single_action_space`` are the single env's;
    ``observation_space`` is a Dict of ``(K, ...)`` float32 Boxes, ``action_space`` a
    ``(K, 2)`` Box. Rewards are ``(K,)`` float64, flags ``(K,)`` bool.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012
        "render_modes": ["rgb_array"],
        "render_fps": 10,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        filter: str = "fastslam2",
        resampler: str = "grr",
        n_particles: int = 50,
        world: str | World = "paper",
        route: str = "lap",
        render_mode: str | None = None,
        config: dict[str, Any] | None = None,
        max_episode_steps: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs: expected an int >= 1, got {num_envs!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode: unknown mode {render_mode!r}; valid: None, "
                f"{', '.join(self.metadata['render_modes'])}"
            )
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, int | np.integer)
            or max_episode_steps < 1
        ):
            raise ValueError(
                f"max_episode_steps: expected None or an int >= 1, got {max_episode_steps!r}"
            )
        mode = _as_autoreset_mode(autoreset_mode)
        # the single env validates everything and is the source of spaces, layout and limits
        proto = GRRSlamEnv(filter, resampler, n_particles, world, route, None, config)
        self._proto = proto
        sim = proto.sim_config
        if not sim.report_ids or sim.clutter_rate > 0:
            raise ValueError(
                "GRRSlamVectorEnv: only sensors that report landmark ids (sim report_ids=True, "
                "clutter_rate=0) are batched; use vectorization_mode='sync'"
            )
        self.num_envs = k = int(num_envs)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": proto.metadata["render_fps"],
                         "autoreset_mode": mode}
        self.autoreset_mode = mode
        self.config = proto.config
        self.sim_config = sim
        self.filter_name = filter
        self.resampler_name = resampler
        self.n_particles = int(n_particles)
        self.route = route
        self.n_landmarks = f = proto.n_landmarks
        self.max_steps = proto.max_steps
        self.max_episode_steps = max_episode_steps
        self.single_observation_space = proto.observation_space
        self.single_action_space = proto.action_space
        self.observation_space = batch_space(self.single_observation_space, k)
        self.action_space = batch_space(self.single_action_space, k)

        rparams = dict(self.config["filter_params"].get("resampler_params") or {})
        self._fb = FilterBatch(
            proto.filter, k, lambda: get_resampler(resampler, **rparams)
        )

        # world arrays
        self._random_world = proto._random_world
        self.worlds: list[World] = [proto.world] * k
        self._drives = [proto.drive_spec()] * k
        self._lm = np.full((k, f, 2), np.nan)
        self._n_walls = np.zeros(k, dtype=np.int64)
        self._walls = np.zeros((k, max(1, proto.world.walls.shape[0]), 4))
        for j in range(k):
            self._set_world(j, proto.world)

        # true robot
        self._pose = np.zeros((k, 3))
        self._steer = np.zeros(k)
        self._t = np.zeros(k, dtype=np.int64)
        self._wall_dist = np.zeros(k)
        self._noise_std = np.sqrt(np.diag(sim.control_cov))
        self._command = np.zeros((k, 2))
        self._applied = np.zeros((k, 2))
        self._collided = np.zeros(k, dtype=bool)
        self._obs_rows = np.zeros((k, f, 3))
        self._counts = np.zeros(k, dtype=np.int64)

        # reward state
        self._weights = proto._weights
        self._eps2 = proto._eps2
        self._prev_seen = np.zeros((k, f), dtype=bool)
        self._prev_h_lm = np.zeros((k, f))
        self._prev_h_pose = np.zeros(k)
        self._terms_arr = np.zeros((len(REWARD_TERMS), k))
        self._weight_rows = np.array([float(self._weights[t]) for t in REWARD_TERMS])
        # each step's standard normal draws per env (control, then observations) and the
        # detection draws (p_detect < 1), filled by vector_kernels.draw_sim_noise
        self._draws = np.zeros((k, 2 + 2 * f))
        self._keep = np.ones((k, f), dtype=bool)
        self._applied_noisy = np.zeros((k, 2))
        self._motion_code = vk.BICYCLE if sim.motion == "bicycle" else vk.UNICYCLE

        # observation layout (the single env's): the belief or the egocentric observation
        self._egocentric = bool(proto._egocentric)
        if self._egocentric:
            self._ego_params = proto._ego_params
            self._ego_layout = proto._ego_layout
            self._obs_buf = np.zeros((k, self._ego_layout.size))
            self._slices = dict(self._ego_layout.slices)
            self._ego_origin = np.zeros((k, 2))
            self._ego_dims = np.ones((k, 2), dtype=np.int64)
            nx, ny = ego.grid_shape(proto.world.bounds, self._ego_params.cell)
            self._free = np.zeros((k, nx, ny), dtype=np.bool_)
            self._explored = np.zeros((k, nx, ny), dtype=np.bool_)
            self._ego_world: list[World | None] = [None] * k  # world whose free grid is set
            self._motion = np.zeros((k, 2))
            turn = sim.max_steer if sim.motion == "bicycle" else sim.max_turn_rate
            self._motion_scale = np.array([sim.max_speed, turn])
        else:
            self._obs_buf = np.zeros((k, proto._obs_size))
            self._slices = proto._slices

        self._np_randoms: list[np.random.Generator | None] = [None] * k
        self._rng_list: Any = None  # numba.typed.List of the same generators (first reset)
        self._np_random_seeds: list[int | None] = [None] * k
        self._started = False
        self._done = np.zeros(k, dtype=bool)
        self._paths: tuple[list[_Path], list[_Path]] | None = None
        if render_mode is not None:
            self._paths = (
                [_Path(self.max_steps + 1) for _ in range(k)],
                [_Path(self.max_steps + 1) for _ in range(k)],
            )
        self._views: list[GRRSlamEnv | None] = [None] * k
        self._last_obs_rows: list[FloatArray] = [np.zeros((0, 3))] * k
        #: per sub-env: (world, start pose, wrapped true pose, wall distance) of the route's
        #: start on that world (reused by every reset on the same world object)
        self._start_cache: list[tuple[World, FloatArray, FloatArray, float] | None] = [None] * k

    # ------------------------------------------------------------------ helpers
    def _set_world(self, j: int, world: World) -> None:
        self.worlds[j] = world
        n_lm = world.n_landmarks
        self._lm[j] = np.nan
        self._lm[j, :n_lm] = world.landmarks
        w = world.walls.shape[0]
        if w > self._walls.shape[1]:
            grown = np.zeros((self.num_envs, w, 4))
            grown[:, : self._walls.shape[1]] = self._walls
            self._walls = grown
        self._walls[j, :w] = world.walls
        self._n_walls[j] = w

    @property
    def np_randoms(self) -> list[np.random.Generator]:
        """Each sub-env's ``np_random`` (created unseeded on first use, like a single env's)."""
        for j in range(self.num_envs):
            if self._np_randoms[j] is None:
                self._np_randoms[j], self._np_random_seeds[j] = seeding.np_random(None)
        return [g for g in self._np_randoms if g is not None]

    @property
    def filter_batch(self) -> FilterBatch:
        """The batched filter (state arrays ``(K, N, ...)``)."""
        return self._fb

    def drive_spec(self, k: int = 0) -> Any:
        """Sub-env ``k``'s :class:`grr_env.env.DriveSpec` (random worlds: of its current world)."""
        return self._drives[k]

    @property
    def true_poses(self) -> FloatArray:
        """``(K, 3)`` true poses now (a copy; ground truth for analysis, not for agents)."""
        return self._pose.copy()

    def belief(self, k: int) -> Belief:
        """Sub-env ``k``'s :class:`filters.belief.Belief` after the last reset/step."""
        fb = self._fb
        return Belief(
            step=int(fb.steps[k]),
            pose_mean=fb.pose_mean[k].copy(),
            pose_cov=fb.pose_cov[k].copy(),
            landmark_means=fb.mu[k].copy(),
            landmark_covs=fb.cov[k].copy(),
            seen=fb.seen[k].copy(),
            weights=fb.weights[k].copy(),
            log_weights=fb.logw[k].copy(),
            particle_poses=fb.poses[k].copy(),
            ess=float(fb.ess[k]),
            resampled=bool(fb.resampled[k]),
            ancestors=fb.ancestors[k].copy(),
            distinct=int(fb.distinct[k]),
            pre_resample_weights=fb.pre_w[k].copy(),
            pre_resample_poses=fb.pre_poses[k].copy(),
            grr=fb.grr(k),
            weights_reset=bool(fb.weights_reset[k]),
            diagnostics={
                "nonfinite_particles": float(fb.n_bad[k]),
                "observations": float(self._counts[k]),
                "log_evidence": float(fb.log_evidence[k]),
            },
        )

    def memory_bytes(self) -> int:
        """Bytes held by the batch's state arrays (filter, world, robot, observation)."""
        own = sum(
            a.nbytes
            for a in (self._lm, self._walls, self._obs_rows, self._obs_buf, self._prev_h_lm,
                      self._prev_seen, self._draws, self._keep, self._terms_arr)
        )
        return int(own + self._fb.memory_bytes())

    # ------------------------------------------------------------------ reset
    def _reset_env(self, j: int, start_opt: FloatArray | None) -> None:
        """The single env's ``reset`` body for sub-env ``j`` (its ``np_random`` already set)."""
        rng = self._np_randoms[j]
        assert rng is not None
        filter_seed = int(rng.integers(0, 2**63 - 1))
        if self._random_world:
            w = random_world(rng, **self.config["random_world"])
            self._set_world(j, w)
            proto = self._proto
            proto.world = w
            self._drives[j] = proto._make_drive_spec()
            self._views[j] = None
        world = self.worlds[j]
        cached = self._start_cache[j]
        if start_opt is None and cached is not None and cached[0] is world:
            start, pose, wall_dist = cached[1], cached[2], cached[3]
        else:
            if start_opt is None:
                start = world.start_pose(self.route)
            else:
                check_start_pose(world, start_opt, self.sim_config.robot_radius)
                start = start_opt
            start = start.copy()
            start[2] = float(wrap_angle(start[2]))
            pose = start.copy()
            pose[2] = float(wrap_angle(pose[2]))  # RobotSim wraps again
            wall_dist = float(min_wall_distance(pose[:2], world.walls)[0])
            if start_opt is None:  # the route's start: the same every reset on this world
                self._start_cache[j] = (world, start, pose, wall_dist)
        self._pose[j] = pose
        self._steer[j] = 0.0
        self._t[j] = 0
        self._wall_dist[j] = wall_dist
        self._fb.reset_env(j, filter_seed, start)
        self._command[j] = 0.0
        self._applied[j] = 0.0
        self._collided[j] = False
        self._counts[j] = 0
        self._last_obs_rows[j] = np.zeros((0, 3))
        if self._egocentric:
            self._reset_ego_env(j)
        if self._paths is not None:
            for p in self._paths:
                p[j].clear()
            self._paths[0][j].append(start[:2])

    def _reset_ego_env(self, j: int) -> None:
        """Sub-env ``j``'s explored grid (cleared) and free cells (of its current world), as
        the single env's ``_reset_ego_state``; grids padded to the largest world's shape."""
        p = self._ego_params
        world = self.worlds[j]
        nx, ny = ego.grid_shape(world.bounds, p.cell)
        NX, NY = self._free.shape[1:]
        if nx > NX or ny > NY:
            shape = (self.num_envs, max(nx, NX), max(ny, NY))
            free = np.zeros(shape, dtype=np.bool_)
            explored = np.zeros(shape, dtype=np.bool_)
            free[:, :NX, :NY] = self._free
            explored[:, :NX, :NY] = self._explored
            self._free, self._explored = free, explored
        self._explored[j] = False
        self._motion[j] = 0.0
        if self._ego_world[j] is world:
            return
        xmin, _, ymin, _ = world.bounds
        self._ego_origin[j] = (xmin, ymin)
        self._ego_dims[j] = (nx, ny)
        src = next((i for i, w in enumerate(self._ego_world) if w is world), None)
        if src is not None:  # same world (e.g. the paper world in every sub-env): copy
            self._free[j] = self._free[src]
        else:
            sl = slice(j, j + 1)
            ego.free_cells(
                self._free[sl], self._walls[sl], self._n_walls[sl], self._ego_origin[sl],
                self._ego_dims[sl], p.cell, p.clearance,
            )
        self._ego_world[j] = world

    def explored_cells(self, k: int) -> NDArray[np.bool_]:
        """Sub-env ``k``'s ``(nx, ny)`` explored grid of the egocentric observation (a copy, as
        :meth:`grr_env.env.GRRSlamEnv.explored_cells`); empty with the belief observation."""
        if not self._egocentric or not self._started:
            return np.zeros((0, 0), dtype=bool)
        nx, ny = self._ego_dims[k]
        return np.array(self._explored[k, :nx, :ny])

    def _after_reset(self, mask: BoolArray) -> None:
        """Belief moments and reward state of the freshly reset sub-envs."""
        fb = self._fb
        fb.moments(mask)
        vk.belief_logdets(
            mask, fb.seen, fb.cov, fb.pose_cov, self._eps2, self._prev_h_lm, self._prev_h_pose
        )
        self._prev_seen[mask] = fb.seen[mask]
        self._terms_arr[:, mask] = 0.0
        if self._paths is not None:
            for j in np.flatnonzero(mask):
                self._paths[1][j].append(fb.pose_mean[j, :2])

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Reset sub-envs; ``seed=s`` seeds sub-env ``k`` with ``s + k`` (a list: one seed
        each). ``options``: ``start_pose`` (``(3,)`` for all or ``(K, 3)``) and
        ``reset_mask`` (``(K,)`` bool: reset only those; the others keep their state)."""
        k = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * k
        elif isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            seeds = [int(seed) + j for j in range(k)]
        elif isinstance(seed, list | tuple):
            seeds = list(seed)
            if len(seeds) != k:
                raise ValueError(f"seed: expected an int or {k} seeds, got {len(seeds)}")
        else:
            raise ValueError(f"seed: expected None, an int or a list of {k}, got {seed!r}")
        if options is not None and not isinstance(options, Mapping):
            raise TypeError(
                f"reset options: expected a mapping such as {{'reset_mask': mask}} or None, "
                f"got {type(options).__name__} {options!r}"
            )
        mask = np.ones(k, dtype=bool)
        starts: FloatArray | None = None
        if options:
            valid = (*RESET_OPTIONS, *VECTOR_RESET_OPTIONS)
            unknown = sorted(set(options) - set(valid))
            if unknown:
                raise ValueError(
                    f"reset options: unknown key(s) {', '.join(map(repr, unknown))}; "
                    f"valid: {', '.join(valid)}"
                )
            if options.get("reset_mask") is not None:
                m = np.asarray(options["reset_mask"])
                if m.shape != (k,) or m.dtype != np.bool_:
                    raise ValueError(f"reset options['reset_mask']: expected ({k},) bool")
                mask = m.copy()
            if options.get("start_pose") is not None:
                s = np.asarray(options["start_pose"], dtype=np.float64)
                if s.shape == (3,):
                    s = np.tile(s, (k, 1))
                if s.shape != (k, 3) or not np.isfinite(s).all():
                    raise ValueError(
                        f"reset options['start_pose']: expected (3,) or ({k}, 3) finite "
                        f"numbers, got {options['start_pose']!r}"
                    )
                starts = s
        if not self._started and not mask.all():
            raise RuntimeError("the first reset must reset every sub-env (no reset_mask)")
        try:
            for j in np.flatnonzero(mask):
                if seeds[j] is not None:
                    self._np_randoms[j], self._np_random_seeds[j] = seeding.np_random(seeds[j])
                elif self._np_randoms[j] is None:
                    self._np_randoms[j], self._np_random_seeds[j] = seeding.np_random(None)
                self._reset_env(int(j), None if starts is None else starts[j])
        except Exception:
            # the sub-envs before the failing one were reset, the others not: the batch is
            # inconsistent, so (as a single env after a failed reset) it needs a full reset
            self._started = False
            raise
        # the sub-envs' generators for the compiled draws (the same objects: shared state)
        if self._rng_list is None:
            self._rng_list = numba.typed.List(self.np_randoms)
        else:
            for i in np.flatnonzero(mask).tolist():
                self._rng_list[i] = self._np_randoms[i]
        self._after_reset(mask)
        self._started = True
        self._done[mask] = False
        obs = self._observe(mask)
        info = self._info(reset=mask)
        return obs, info

    # ------------------------------------------------------------------ step
    def step(
        self, actions: ArrayLike
    ) -> tuple[dict[str, Any], NDArray[Any], NDArray[Any], NDArray[Any], dict[str, Any]]:
        """Step every sub-env with ``actions (K, 2)`` (clipped to the box; NaN raises)."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        k = self.num_envs
        a = as_action_array(actions, "actions")
        if a.shape != (k, 2):
            raise ValueError(f"actions: expected shape ({k}, 2), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError("actions: expected finite numbers (NaN or inf found)")
        mode = self.autoreset_mode
        if mode == AutoresetMode.NEXT_STEP:
            to_reset = self._done.copy()
        else:
            if mode == AutoresetMode.DISABLED and self._done.any():
                raise RuntimeError(
                    f"sub-env(s) {np.flatnonzero(self._done).tolist()} ended: reset them "
                    "(reset(options={'reset_mask': ...})) before stepping (autoreset disabled)"
                )
            to_reset = np.zeros(k, dtype=bool)
        active = ~to_reset
        self._simulate(a, active)
        try:
            # the env's own sensor rows: valid by construction (FilterBatch.step checks them)
            self._fb.step_unchecked(
                active, self._applied_noisy, self._obs_rows, self._counts, self.sim_config.dt
            )
        except Exception:
            # the robots have moved but (some of) the beliefs not: the batch needs a full reset
            self._started = False
            raise
        for j in np.flatnonzero(to_reset):
            self._reset_env(int(j), None)
        if to_reset.any():
            self._after_reset(to_reset)
        reward = self._rewards(active)
        terminated = self._collided & active
        truncated = active & ~terminated & (self._t >= self.max_steps)
        if self.max_episode_steps is not None:
            truncated |= active & (self._t >= self.max_episode_steps)
        obs = self._observe()
        info = self._info(reset=to_reset)
        done = terminated | truncated
        self._done = done.copy()
        if mode == AutoresetMode.SAME_STEP and done.any():
            final_obs = np.full(k, None, dtype=object)
            final_info = np.full(k, None, dtype=object)
            for j in np.flatnonzero(done):
                final_obs[j] = {key: v[j].copy() for key, v in obs.items()}
                final_info[j] = _unbatch_info(info, int(j))
            obs, reset_info = self.reset(options={"reset_mask": done})
            info = _merge_reset_info(info, reset_info, done)
            info["final_obs"] = final_obs
            info["_final_obs"] = done.copy()
            info["final_info"] = final_info
            info["_final_info"] = done.copy()
        return obs, reward, terminated, truncated, info

    def _simulate(self, a: FloatArray, active: BoolArray) -> None:
        """The true robot (RobotSim.step) and the sensor (sensor.observe) of every active env:
        two compiled calls around the per-env random draws."""
        c = self.sim_config
        drive = self._drives[0]
        counts = self._counts
        vk.move_and_sense(
            a, active, self._motion_code, bool(drive.reverse), c.max_speed, drive.turn_limit,
            c.max_steer, c.max_steer_rate, c.max_turn_rate, c.dt, c.wheelbase, c.robot_radius,
            int(c.observe_every), c.max_range, c.min_range, c.fov, self._walls, self._n_walls,
            self._lm, self._pose, self._steer, self._wall_dist, self._t, self._command,
            self._applied, self._collided, self._obs_rows, counts,
        )
        if self._egocentric:
            self._motion[active] = self._applied[active] / self._motion_scale
        # random draws, per sub-env in the single env's order (its generator's stream)
        sensor_noise = bool(c.sensor_noise)
        p_detect = float(c.p_detect)
        use_keep = sensor_noise and p_detect < 1.0
        assert self._rng_list is not None  # built by the first reset
        vk.draw_sim_noise(
            self._rng_list, active, counts, bool(c.control_noise), sensor_noise, p_detect,
            use_keep, self._draws, self._keep,
        )
        act = np.flatnonzero(active).tolist()
        vk.add_noise(
            active, self._applied, self._draws, self._keep, use_keep, bool(c.control_noise),
            sensor_noise, self._noise_std, c.sigma_r, c.sigma_b, self._obs_rows, counts,
            self._applied_noisy,
        )
        if self._paths is not None or self.render_mode is not None:
            for j in act:
                self._last_obs_rows[j] = self._obs_rows[j, : counts[j]].copy()
                if self._paths is not None:
                    self._paths[0][j].append(self._pose[j, :2])

    # ------------------------------------------------------------------ reward, obs, info
    def _rewards(self, active: BoolArray) -> FloatArray:
        fb = self._fb
        reward = np.empty(self.num_envs)
        vk.rewards(
            active, fb.seen, fb.cov, fb.pose_mean, fb.pose_cov, self._pose, self._applied,
            self._collided, self._eps2, float(self.config["accuracy_scale"]),
            self.sim_config.max_speed, self._weight_rows, self._prev_seen, self._prev_h_lm,
            self._prev_h_pose, self._terms_arr, reward,
        )
        if self._paths is not None:
            for j in np.flatnonzero(active):
                self._paths[1][j].append(fb.pose_mean[j, :2])
        return reward

    def _observe(self, mask: BoolArray | None = None) -> ObsDict:
        """The observations of every sub-env (the single env's builders); with ``mask`` only
        those sub-envs' rows are rebuilt (the others keep their last observation)."""
        fb = self._fb
        idx: NDArray[np.intp] | slice = slice(None)
        buf = self._obs_buf
        part = False
        if mask is not None and not mask.all():
            part = True
            idx = np.flatnonzero(mask)
            buf = np.empty((idx.shape[0], self._obs_buf.shape[1]))
        ess_frac = fb.ess[idx] / self.n_particles
        if self._egocentric:
            p = self._ego_params
            lay = self._ego_layout
            explored = self._explored[idx] if part else self._explored
            ego.observe(
                buf, explored, self._free[idx], self._ego_origin[idx], self._ego_dims[idx],
                self._walls[idx], self._n_walls[idx], fb.pose_mean[idx], fb.pose_cov[idx],
                fb.mu[idx], fb.cov[idx], fb.seen[idx], ess_frac, self._motion[idx],
                lay.starts, lay.lo, lay.hi, p.n_landmarks, p.n_rays, p.ray_range, p.cell,
                float(p.explore_range or 0.0), self.sim_config.fov, p.lookahead, p.n_sectors,
                p.coverage_radius, self._pose[idx], p.n_proximity, p.proximity_range,
            )
            if part:
                self._explored[idx] = explored
        else:
            proto = self._proto
            _fill_observations(
                buf, proto._obs_starts, fb.pose_mean[idx], fb.pose_cov[idx], fb.mu[idx],
                fb.cov[idx], fb.seen[idx], ess_frac, proto._flat_lo, proto._flat_hi,
            )
        if part:
            self._obs_buf[idx] = buf
        out = self._obs_buf.astype(np.float32)
        return {key: out[:, s] for key, s in self._slices.items()}

    def _info(self, reset: BoolArray) -> dict[str, Any]:
        fb = self._fb
        k = self.num_envs
        tp = self._pose.copy()
        vals = np.empty((len(vk.INFO_ROWS), k))
        n_seen = np.empty(k, dtype=np.int64)
        vk.info_values(
            tp, fb.pose_mean, fb.mu, self._lm, fb.seen, fb.pre_w, fb.pre_poses, fb.ancestors,
            vals, n_seen,
        )
        command = self._command.copy()
        n_obs = self._counts.copy()
        collided = self._collided.copy()
        if reset.any():
            command[reset] = 0.0
            n_obs[reset] = 0
            collided[reset] = False
        info: dict[str, Any] = {
            "true_pose": tp,
            "pose_error": vals[0],
            "heading_error": vals[1],
            "map_error": vals[2],
            "n_seen": n_seen,
            "n_observed": n_obs,
            "ess": fb.ess.copy(),
            "distinct": fb.distinct.astype(np.int64),
            "resampled": fb.resampled.copy(),
            "grr_selected": fb.grr_selected.copy(),
            "eep": vals[3],
            "weights_reset": fb.weights_reset.copy(),
            "collided": collided,
            "command": command,
            "step": self._t.copy(),
        }
        rows = self._terms_arr.copy()
        terms: dict[str, Any] = {t: rows[i] for i, t in enumerate(REWARD_TERMS)}
        # every mask True: rows of one array (one allocation; each key its own row)
        masks = np.ones((len(REWARD_TERMS) + len(info) + 1, k), dtype=bool)
        for i, t in enumerate(REWARD_TERMS):
            terms["_" + t] = masks[i]
        keys = (*info, "reward_terms")
        info["reward_terms"] = terms
        for i, key in enumerate(keys):
            info["_" + key] = masks[len(REWARD_TERMS) + i]
        return info

    # ------------------------------------------------------------------ rendering
    def _view(self, j: int) -> GRRSlamEnv:
        """A single env that renders sub-env ``j`` (its scene built from the batch state)."""
        view = self._views[j]
        if view is None:
            proto = self._proto
            view = GRRSlamEnv.__new__(GRRSlamEnv)
            view.__dict__.update(proto.__dict__)
            view.render_mode = "rgb_array"
            view.world = self.worlds[j]
            view._true_landmarks = self._lm[j]
            view._renderer = None
            view._window = None
            self._views[j] = view
        return view

    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        """``rgb_array``: a tuple of ``K`` frames ``(H, W, 3)`` uint8 (sub-env order)."""
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. "
                'Set render_mode="rgb_array" when making the vector env.'
            )
            return None
        if not self._started:
            raise RuntimeError("call reset() before render()")
        assert self._paths is not None
        frames = []
        for j in range(self.num_envs):
            view = self._view(j)
            view._belief = self.belief(j)
            view._true_pose = self._pose[j].copy()
            view._t = int(self._t[j])
            view._true_path = self._paths[0][j]
            view._est_path = self._paths[1][j]
            if self._t[j] == 0:
                view._last = None
            else:
                view._last = SimStep(
                    true_pose=self._pose[j].copy(),
                    noisy_control=self._applied[j].copy(),
                    observations=self._last_obs_rows[j],
                    collided=bool(self._collided[j]),
                    applied_control=self._applied[j].copy(),
                )
            frame = view.render()
            assert frame is not None
            frames.append(frame)
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release (no windows, no sub-processes)."""
        self._views = [None] * self.num_envs


def _unbatch_info(info: dict[str, Any], j: int) -> dict[str, Any]:
    """Sub-env ``j``'s info as the single env reports it (scalars and arrays)."""
    out: dict[str, Any] = {}
    for key, v in info.items():
        if key.startswith("_"):
            continue
        if isinstance(v, dict):
            out[key] = {t: float(a[j]) for t, a in v.items() if not t.startswith("_")}
        elif isinstance(v, np.ndarray) and v.ndim > 1:
            out[key] = v[j].copy()
        else:
            out[key] = v[j].item()
    return out


def _merge_reset_info(
    info: dict[str, Any], reset_info: dict[str, Any], mask: BoolArray
) -> dict[str, Any]:
    """``info`` with the reset sub-envs' entries replaced by ``reset_info``'s."""
    out: dict[str, Any] = {}
    for key, v in info.items():
        r = reset_info[key]
        if key.startswith("_"):
            out[key] = v.copy()
        elif isinstance(v, dict):
            out[key] = _merge_reset_info(v, r, mask)
        else:
            a = v.copy()
            a[mask] = r[mask]
            out[key] = a
    return out


__all__ = ["VECTOR_RESET_OPTIONS", "GRRSlamVectorEnv"]
