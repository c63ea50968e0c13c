"""A residual policy on the greedy explorer: the learned policy corrects a scripted one.

Residual policy learning (Silver, Allen, Tenenbaum & Kaelbling, "Residual policy learning",
arXiv:1812.06298, 2018; Johannink et al., "Residual reinforcement learning for robot control",
ICRA 2019) trains a policy ``pi`` whose action is *added* to a hand-written controller's:

    applied = clip(base(obs) + scale * pi(obs, base(obs)), -1, 1)

With ``pi = 0`` the agent is the base controller, so learning starts from its behaviour rather
than from a random walk, and the policy only has to learn where the controller is wrong. Here
the base is :class:`agents.greedy.GreedyExplorer` (frontier targets and pure pursuit on the
known floor plan, from the belief): strong where its routes are right (the paper world), weak
where it drives into walls (it hits a wall in about half of the random-world episodes). The
residual sees the same belief the explorer does (the egocentric observation of
:mod:`grr_env.observation` by default) plus the explorer's proposed action, and learns, for
instance, to slow down or steer away when the wall ranges say a crash is coming.

:class:`GreedyResidual` is a Gymnasium wrapper that does the composition inside the env, so an
SB3 model trained on it is an ordinary policy over a ``Box(-1, 1, (2,))`` action space and
``model.predict`` on the wrapped env's observation gives the residual:

* **Observation**: the wrapped env's observation dict plus ``base_action`` ``(2,)`` float32 in
  ``[-1, 1]``: the explorer's normalised action ``(speed, steering)`` for this observation.
* **Action**: the residual ``(2,)`` in ``[-1, 1]``; the env receives ``clip(base_action + scale
  * action, -1, 1)``, its speed at most ``base_action[0] + max_speedup`` when ``max_speedup``
  is set (``0``: the residual may slow the explorer down and steer, never speed it up).
  ``info["base_action"]`` and ``info["applied_action"]`` report both.
* **Explorer**: rebuilt from the env at every reset (the world changes at every reset with
  ``world="random"``; a fixed world's grid is reused), with its memory (coverage, target)
  cleared. It reads the belief observation (``env.unwrapped.belief_observation``), never the
  ground truth, whatever observation the policy sees.

The wrapper is the run's (``TrainConfig.base_policy = "greedy"``): training and evaluation
apply the same one, so a saved model is never run without its base. With ``base_policy =
"greedy_relocalise"`` the explorer also relocalises on the proximity ring's lost signal (see
:mod:`agents.greedy`, Relocalising): the wrapper computes the signal from each observation.

:class:`ResidualCost` is an L2 penalty on the correction: ``-mean(action^2)`` of the residual,
in action units before ``scale``, added with a weight to the reward. It is a training-only shaping
term (``TrainConfig.shaping = {"residual": w}``, :data:`agents.rewards.SHAPING_TERMS`), so an
evaluation's return is the env's. Its purpose: a correction of the explorer must pay for itself
in the env's terms (a crash avoided, landmarks, accuracy); without it, nothing holds a policy
near the explorer where deviating neither helps nor hurts the return. Measured once (round 9,
weight 0.5, ``docs/results/exploration/residual_cost/``): it did not shrink the correction (mean
square 0.075 against 0.04 without it) and the policy was not more accurate.
"""

from __future__ import annotations

import math
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from agents.greedy import GreedyExplorer
from grr_env.observation import PROXIMITY_KEY, wall_mismatch

#: Base controllers a residual policy can sit on: the greedy explorer, and the greedy explorer
#: relocalising on the proximity ring's lost signal (:class:`GreedyResidual`, ``relocalise``).
BASE_POLICIES: tuple[str, ...] = ("greedy", "greedy_relocalise")

#: ``(on, off)`` lost-signal thresholds [m] of the relocalising base
#: (:func:`grr_env.observation.wall_mismatch`): set once from the signal's precision on
#: diagnostic seeds (above 0.3 m, 97% of steps are lost by more than 0.5 m; below 0.1 m the
#: estimate holds), before any run with them (``docs/results/exploration/lost_signal.md``).
RELOCALISE_THRESHOLDS: tuple[float, float] = (0.3, 0.1)

#: Observation key of the base controller's action.
BASE_KEY = "base_action"


class GreedyResidual(gym.Wrapper[dict[str, Any], NDArray[np.float32], dict[str, Any], Any]):
    """Residual policy wrapper on :class:`~agents.greedy.GreedyExplorer` (module docstring).

    Args:
        env: a (wrapped) ``GRRSlam-v0`` env with a dict observation and the ``Box(-1, 1, (2,))``
            action space.
        scale: residual scale; the applied action is ``clip(base + scale * action, -1, 1)``
            (``scale = 2`` lets the residual reach any action from any base action).
        max_speedup: ``None`` (default): no bound; else the applied speed action is at most the
            explorer's plus this (action units, ``>= 0``; ``0``: never faster than the explorer).
        explorer_kwargs: keyword arguments of :class:`~agents.greedy.GreedyExplorer`.
        relocalise: the explorer relocalises on the proximity ring's lost signal
            (:data:`RELOCALISE_THRESHOLDS`, :func:`grr_env.observation.wall_mismatch` of each
            observation); needs the egocentric observation with the ring, with as many ring
            rays as wall rays (``ValueError`` otherwise).
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        scale: float = 1.0,
        explorer_kwargs: dict[str, Any] | None = None,
        relocalise: bool = False,
        max_speedup: float | None = None,
    ) -> None:
        super().__init__(env)
        if not (isinstance(scale, int | float) and math.isfinite(scale) and scale > 0):
            raise ValueError(f"scale: expected a finite number > 0, got {scale!r}")
        space = env.observation_space
        if not isinstance(space, spaces.Dict):
            raise TypeError(f"env: expected a Dict observation space, got {type(space).__name__}")
        if BASE_KEY in space.spaces:
            raise ValueError(f"env: the observation already has a {BASE_KEY!r} key")
        act = env.action_space
        if not (isinstance(act, spaces.Box) and act.shape == (2,)):
            raise TypeError(f"env: expected a Box action space of shape (2,), got {act!r}")
        self.scale = float(scale)
        if max_speedup is not None and (
            isinstance(max_speedup, bool) or not isinstance(max_speedup, int | float)
            or not (math.isfinite(max_speedup) and max_speedup >= 0)
        ):
            raise ValueError(f"max_speedup: expected None or a finite number >= 0, got "
                             f"{max_speedup!r}")  # fmt: skip
        self.max_speedup = None if max_speedup is None else float(max_speedup)
        self.explorer_kwargs = dict(explorer_kwargs or {})
        self._ring_range: float | None = None
        if relocalise:
            wr, ring = space.spaces.get("wall_ranges"), space.spaces.get(PROXIMITY_KEY)
            if not (isinstance(wr, spaces.Box) and isinstance(ring, spaces.Box)):
                raise ValueError(
                    "relocalise: needs the egocentric observation with the proximity ring "
                    "(config['observation'] = 'egocentric', config['egocentric']['n_proximity'] "
                    "> 0)"
                )
            if wr.shape != ring.shape:
                raise ValueError(
                    f"relocalise: {wr.shape[0]} wall rays but {ring.shape[0]} ring rays; set "
                    "config['egocentric']['n_proximity'] equal to 'n_rays'"
                )
            self._ring_range = float(np.max(ring.high))
            self.explorer_kwargs.setdefault("relocalise", RELOCALISE_THRESHOLDS)
        self._low = np.asarray(act.low, dtype=np.float32)
        self._high = np.asarray(act.high, dtype=np.float32)
        self.observation_space = spaces.Dict(
            {**space.spaces, BASE_KEY: spaces.Box(self._low, self._high, dtype=np.float32)}
        )
        self._explorer: GreedyExplorer | None = None
        self._explorer_world: Any = None
        self._base = np.zeros(2, dtype=np.float32)

    @property
    def base_action(self) -> NDArray[np.float32]:
        """``(2,)`` the explorer's action for the current observation (a copy)."""
        return self._base.copy()

    def _belief_obs(self) -> dict[str, Any]:
        u: Any = self.env.unwrapped
        return dict(u.belief_observation(u.belief))

    def _plan(self, episode_start: bool, obs: dict[str, Any] | None = None) -> None:
        assert self._explorer is not None
        lost = None
        if self._ring_range is not None and obs is not None:
            lost = np.array([wall_mismatch(obs, self._ring_range)])
        a, _ = self._explorer.predict(
            self._belief_obs(),
            episode_start=np.array([episode_start]),
            deterministic=True,
            wall_mismatch=lost,
        )
        self._base = np.clip(np.asarray(a, dtype=np.float32), self._low, self._high)

    def _with_base(self, obs: dict[str, Any]) -> dict[str, Any]:
        return {**obs, BASE_KEY: self._base.copy()}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Reset the env, rebuild the explorer on a new world, and plan its first action."""
        obs, info = self.env.reset(seed=seed, options=options)
        world = getattr(self.env.unwrapped, "world", None)
        if self._explorer is None or world is not self._explorer_world:
            self._explorer = GreedyExplorer.from_env(self.env, **self.explorer_kwargs)
            self._explorer_world = world
        self._plan(episode_start=True, obs=obs)
        return self._with_base(obs), info

    def applied(self, action: Any) -> NDArray[np.float32]:
        """``(2,)`` the action the env receives for the residual ``action``."""
        a = np.asarray(action, dtype=np.float32).reshape(-1)
        if a.shape != (2,):
            raise ValueError(f"action: expected shape (2,), got {np.shape(action)}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action: expected finite values, got {a.tolist()}")
        a = np.clip(a, self._low, self._high)
        out = np.clip(self._base + np.float32(self.scale) * a, self._low, self._high)
        if self.max_speedup is not None:
            out[0] = min(out[0], self._base[0] + np.float32(self.max_speedup))
        return out

    def step(self, action: Any) -> tuple[dict[str, Any], SupportsFloat, bool, bool, dict[str, Any]]:
        """Step with ``clip(base + scale * action)``; plan the next base action."""
        if self._explorer is None:
            raise RuntimeError("step() before reset()")
        base = self._base.copy()
        applied = self.applied(action)
        obs, reward, terminated, truncated, info = self.env.step(applied)
        info = {**info, "base_action": base, "applied_action": applied}
        if not (terminated or truncated):
            self._plan(episode_start=False, obs=obs)
        return self._with_base(obs), reward, terminated, truncated, info


class ResidualCost(gym.Wrapper[dict[str, Any], NDArray[np.float32], dict[str, Any], Any]):
    """Adds ``weight * residual`` to the reward, ``residual = -mean(clip(action, -1, 1)^2)`` of
    the residual action (module docstring); also reported unweighted in
    ``info["reward_terms"]["residual"]``.

    Args:
        env: a :class:`GreedyResidual`-wrapped env (its observation has ``base_action``).
        weight: weight of the term (finite, >= 0).
    """

    def __init__(self, env: gym.Env[Any, Any], weight: float) -> None:
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, spaces.Dict) or BASE_KEY not in space.spaces:
            raise ValueError(
                "ResidualCost needs a residual policy's env (GreedyResidual: the observation "
                f"has {BASE_KEY!r}); set base_policy"
            )
        if isinstance(weight, bool) or not (
            isinstance(weight, int | float) and math.isfinite(weight) and weight >= 0
        ):
            raise ValueError(f"weight: expected a finite number >= 0, got {weight!r}")
        self.weight = float(weight)

    @staticmethod
    def residual(action: Any) -> float:
        """The unweighted term of a residual ``action`` ``(2,)`` (<= 0)."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        return -float(np.mean(a * a))

    def step(self, action: Any) -> tuple[dict[str, Any], SupportsFloat, bool, bool, dict[str, Any]]:
        """The wrapped step, its reward plus ``weight * residual(action)``."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        term = self.residual(action)
        info = dict(info)
        info["reward_terms"] = {**dict(info.get("reward_terms") or {}), "residual": term}
        return obs, float(reward) + self.weight * term, terminated, truncated, info


def residual_wrapper(
    base: str, scale: float = 1.0, cruise: float = 1.0, max_speedup: float | None = None
) -> type[GreedyResidual] | Any:  # a callable env -> env
    """The wrapper of base controller ``base`` (:data:`BASE_POLICIES`), ``ValueError`` else;
    ``cruise`` is the explorer's cruise speed as a fraction of the env's
    (:class:`~agents.greedy.GreedyExplorer`), ``max_speedup`` :class:`GreedyResidual`'s."""
    if base not in BASE_POLICIES:
        raise ValueError(f"base_policy: unknown {base!r}; valid: {', '.join(BASE_POLICIES)}")
    kwargs = {} if cruise == 1.0 else {"cruise": cruise}

    def wrap(env: gym.Env[Any, Any]) -> gym.Env[Any, Any]:
        return GreedyResidual(
            env, scale=scale, explorer_kwargs=kwargs, relocalise=base == "greedy_relocalise",
            max_speedup=max_speedup,
        )

    return wrap


__all__ = [
    "BASE_KEY",
    "BASE_POLICIES",
    "RELOCALISE_THRESHOLDS",
    "GreedyResidual",
    "ResidualCost",
    "residual_wrapper",
]
