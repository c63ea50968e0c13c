"""stable-baselines3 ``VecEnv`` interface over the native vector env ``GRRSlamVectorEnv``.

SB3 expects its own vector API: ``reset() -> obs``, ``step_wait() -> (obs, rewards, dones,
infos)`` with a list of per-env info dicts, and a same-step autoreset that puts the episode's
last observation in ``infos[k]["terminal_observation"]``. :class:`NativeVecEnv` gives that on top
of a :class:`grr_env.vector_env.GRRSlamVectorEnv` in ``SAME_STEP`` autoreset mode: one batched
call per step, no sub-processes.

    >>> from agents.native_vec import make_native_vec_env
    >>> venv = make_native_vec_env(4, seed=0, n_particles=10)   # a VecMonitor'ed NativeVecEnv
    >>> obs = venv.reset()
    >>> obs["pose"].shape
    (4, 3)

Per-env infos carry only what SB3 uses (``terminal_observation``, ``TimeLimit.truncated``;
``VecMonitor`` adds ``episode``); the full batched info of the last step is
:attr:`NativeVecEnv.last_info`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from agents.observations import KEY as WALL_KEY
from agents.observations import ray_ranges
from grr_env.vector_env import GRRSlamVectorEnv


class NativeVecEnv(VecEnv):
    """An SB3 ``VecEnv`` stepping all sub-envs of a :class:`GRRSlamVectorEnv` in one call.

    Args:
        venv: the vector env; it must use ``autoreset_mode=SAME_STEP`` (SB3's convention).
        seed: optional base seed of the first :meth:`reset` (sub-env ``k`` gets ``seed + k``);
            ``VecEnv.seed`` works as for SB3's own vector envs.
        info_keywords: scalar keys of the single env's info copied (from the episode's last
            step) into ``infos[k]`` when sub-env ``k`` ends (what ``Monitor``/``VecMonitor``'s
            ``info_keywords`` read).
        wall_rays: ``> 0`` adds the :class:`agents.observations.WallRanges` observation
            (``wall_ranges``, ``(wall_rays,)``, computed from the estimated pose by the same
            :func:`~agents.observations.ray_ranges`; per sub-env, a loop over envs).
        wall_max_range: its range cap [m].
    """

    def __init__(
        self, venv: GRRSlamVectorEnv, seed: int | None = None,
        info_keywords: Sequence[str] = (), wall_rays: int = 0, wall_max_range: float = 10.0,
    ) -> None:
        if venv.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                "NativeVecEnv: the vector env must use autoreset_mode='SameStep' "
                f"(SB3 resets in the step that ends an episode), got {venv.autoreset_mode}"
            )
        self.venv = venv
        obs_space = venv.single_observation_space
        assert isinstance(obs_space, gym.spaces.Dict)
        self._wall_rays = int(wall_rays)
        self._wall_max_range = float(wall_max_range)
        self._angles = 2.0 * np.pi * np.arange(self._wall_rays) / max(self._wall_rays, 1)
        if self._wall_rays > 0:
            obs_space = gym.spaces.Dict(
                {
                    **obs_space.spaces,
                    WALL_KEY: gym.spaces.Box(
                        0.0, self._wall_max_range, shape=(self._wall_rays,), dtype=np.float32
                    ),
                }
            )
        super().__init__(venv.num_envs, obs_space, venv.single_action_space)
        self.render_mode = venv.render_mode
        self.metadata = venv.metadata
        self.last_info: dict[str, Any] = {}
        self._info_keywords = tuple(info_keywords)
        self._episode_walls: list[np.ndarray] = []
        self._actions: np.ndarray = np.zeros((venv.num_envs, 2), dtype=np.float32)
        if seed is not None:
            self.seed(seed)

    def reset(self) -> dict[str, np.ndarray]:
        """Reset every sub-env (with the seeds set by :meth:`seed`, once)."""
        seeds = self._seeds
        seed: list[int | None] | None = None if all(s is None for s in seeds) else list(seeds)
        obs, info = self.venv.reset(seed=seed, options=self._vector_options())
        self.last_info = info
        self._reset_seeds()
        self._reset_options()
        return self._with_walls(obs)

    def _vector_options(self) -> dict[str, Any] | None:
        """The per-env options of :meth:`set_options` as one vector-env ``options`` dict
        (``None`` when none are set): ``start_pose`` stacked to ``(K, 3)``; every sub-env must
        set the same keys (the vector env resets all of them with one call)."""
        opts = [dict(o or {}) for o in self._options]
        if not any(opts):
            return None
        out: dict[str, Any] = {}
        for key in sorted(set().union(*opts)):
            missing = [k for k, o in enumerate(opts) if key not in o]
            if missing:
                raise ValueError(
                    f"reset options: {key!r} is set for some sub-envs but not for {missing} "
                    "(set_options: give every sub-env the same keys)"
                )
            if key == "start_pose":
                try:
                    out[key] = np.asarray([o[key] for o in opts], dtype=np.float64)
                except (TypeError, ValueError):
                    out[key] = [o[key] for o in opts]  # the vector env names the problem
            else:
                out[key] = opts[0][key]
        return out

    def _wall_ranges(self, pose: np.ndarray, k: int) -> np.ndarray:
        walls = np.asarray(self.venv.worlds[k].walls, dtype=np.float64)
        r = ray_ranges(np.asarray(pose, dtype=np.float64), walls, self._angles,
                       self._wall_max_range)
        return np.asarray(r, dtype=np.float32)

    def _with_walls(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        if self._wall_rays == 0:
            return obs
        ranges = np.stack([self._wall_ranges(obs["pose"][k], k) for k in range(self.num_envs)])
        return {**obs, WALL_KEY: ranges}

    def step_async(self, actions: np.ndarray) -> None:
        """Store the ``(K, 2)`` actions for :meth:`step_wait`."""
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        """One batched step; ended sub-envs are already reset (SB3 semantics)."""
        if self._wall_rays > 0:
            self._episode_walls = [
                np.asarray(w.walls, dtype=np.float64) for w in self.venv.worlds
            ]
        obs, rew, term, trunc, info = self.venv.step(self._actions)
        self.last_info = info
        dones = term | trunc
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            final = info["final_obs"]
            final_info = info["final_info"]
            for k in np.flatnonzero(dones):
                for key in self._info_keywords:
                    infos[k][key] = final_info[k][key]
                term_obs = final[k]
                if self._wall_rays > 0:
                    # the episode's world: sub-env k was reset already, but a random world
                    # is only replaced at reset, so use the ranges from before the step
                    term_obs = {**term_obs, WALL_KEY: self._final_walls(term_obs, int(k))}
                infos[k]["terminal_observation"] = term_obs
                infos[k]["TimeLimit.truncated"] = bool(trunc[k] and not term[k])
        return self._with_walls(obs), rew.astype(np.float32), dones, infos

    def _final_walls(self, obs: dict[str, np.ndarray], k: int) -> np.ndarray:
        walls = self._episode_walls[k]
        r = ray_ranges(np.asarray(obs["pose"], dtype=np.float64), walls, self._angles,
                       self._wall_max_range)
        return np.asarray(r, dtype=np.float32)

    def close(self) -> None:
        """Close the vector env."""
        self.venv.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One ``rgb_array`` frame per sub-env."""
        frames = self.venv.render()
        return [None] * self.num_envs if frames is None else list(frames)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The vector env's attribute, once per requested index (the sub-envs share it)."""
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the vector env (shared by every sub-env)."""
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """Call a vector-env method with the sub-env index as first argument
        (e.g. ``env_method("drive_spec")``, ``env_method("belief")``)."""
        fn = getattr(self.venv, method_name)
        return [fn(int(i), *method_args, **method_kwargs) for i in self._get_indices(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        """Sub-envs are not gym wrappers: always False."""
        return [False for _ in self._get_indices(indices)]


def make_native_vec_env(
    n_envs: int, seed: int | None = None, info_keywords: Sequence[str] = (), wall_rays: int = 0,
    **env_kwargs: Any,
) -> VecMonitor:
    """A :class:`NativeVecEnv` over ``GRRSlamVectorEnv(num_envs=n_envs, **env_kwargs)``
    (same-step autoreset), wrapped in SB3's ``VecMonitor`` (episode statistics, and the
    ``info_keywords`` of each episode's last step)."""
    venv = GRRSlamVectorEnv(num_envs=n_envs, autoreset_mode=AutoresetMode.SAME_STEP,
                            **env_kwargs)
    keys = tuple(info_keywords)
    native = NativeVecEnv(venv, seed=seed, info_keywords=keys, wall_rays=wall_rays)
    return VecMonitor(native, info_keywords=keys)


__all__ = ["NativeVecEnv", "make_native_vec_env"]
