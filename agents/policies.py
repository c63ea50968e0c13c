"""Scripted policies for ``GRRSlam-v0`` with stable-baselines3's ``predict`` signature.

Both take an observation (one env's dict, or a vector env's batched dict) and return
``(actions, state)`` like ``BasePolicy.predict``::

    action, state = policy.predict(obs, state=None, episode_start=None, deterministic=True)

so scripted and learned policies are interchangeable (``stable_baselines3.common.evaluation.
evaluate_policy`` accepts them). Neither is recurrent in SB3's sense: ``state`` is returned as
``None``; per-env memory (the autopilot's current waypoint) is kept inside the policy object and
cleared for env ``i`` when ``episode_start[i]`` is true, or for all envs by :meth:`reset`.

:class:`WaypointAutopilot` drives the env's route. By default (``pose_source="belief"``) it
steers from the **estimated** pose (the ``pose`` entry of the observation, i.e. the filter's
belief), never from the ground truth: the honest baseline an agent has to beat, which inherits
the filter's errors (an estimate more than about 1 m off steers it into a corridor wall). With
``pose_source="truth"`` it reads the true pose from the env object instead (in-process envs
only: a plain env or a Gymnasium ``SyncVectorEnv`` / SB3 ``DummyVecEnv``), like the simulator's
follower that drives the comparison study's traces: a privileged driver for scoring the
estimator along the route, not a baseline for agents. Either way it reuses the simulator's
:class:`~grr_env.simulate.WaypointFollower` (one steering law in one place).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from grr_env.env import DriveSpec
from grr_env.simulate import WaypointFollower

Obs = dict[str, NDArray[Any]] | NDArray[Any]
Actions = NDArray[np.float32]


def _as_bool_vector(episode_start: Any, n: int) -> NDArray[np.bool_] | None:
    if episode_start is None:
        return None
    e = np.asarray(episode_start, dtype=bool).reshape(-1)
    if e.size == 1 and n != 1:
        e = np.repeat(e, n)
    if e.shape != (n,):
        raise ValueError(f"episode_start: expected {n} flags, got shape {np.shape(episode_start)}")
    return e


def _unwrap_spaces(env: Any) -> tuple[spaces.Space[Any], spaces.Space[Any]]:
    """``(single observation space, single action space)`` of an env or a vector env."""
    obs_space = getattr(env, "single_observation_space", None) or env.observation_space
    act_space = getattr(env, "single_action_space", None) or env.action_space
    return obs_space, act_space


def observed_poses(observation: Obs) -> tuple[NDArray[np.float64], bool]:
    """``(poses (n, 3), single)`` from a GRRSlam-v0 observation's ``pose`` entry, one env's
    ``(3,)`` or a vector env's ``(n, 3)``; ``ValueError`` naming the problem otherwise."""
    assert isinstance(observation, dict)
    pose = np.asarray(observation["pose"], dtype=np.float64)
    if pose.shape[-1] != 3 or pose.ndim not in (1, 2):
        raise ValueError(f"observation['pose']: expected shape (3,) or (n, 3), got {pose.shape}")
    single = pose.ndim == 1
    return (pose[None] if single else pose), single


def _batch_size(observation: Obs, single_space: spaces.Space[Any] | None) -> int | None:
    """Number of envs in a batched observation, ``None`` for one env's observation."""
    if isinstance(observation, dict):
        if not observation:
            raise ValueError("observation: empty dict")
        key = "pose" if "pose" in observation else next(iter(observation))
        arr = np.asarray(observation[key])
        if isinstance(single_space, spaces.Dict) and key in single_space.spaces:
            ndim = len(single_space.spaces[key].shape or ())
        else:
            ndim = 1
    else:
        arr = np.asarray(observation)
        ndim = len(single_space.shape or ()) if single_space is not None else 1
    if arr.ndim == ndim:
        return None
    if arr.ndim == ndim + 1:
        return int(arr.shape[0])
    raise ValueError(
        f"observation: expected {ndim} or {ndim + 1} dimensions, got shape {arr.shape}"
    )


class RandomPolicy:
    """Uniformly random actions in the action box, from the policy's own generator.

    Args:
        env_or_space: an env, a vector env (its single action space is used) or a ``Box``.
        seed: seed of the policy's ``numpy.random.Generator`` (one seed, one action sequence).

    ``deterministic`` is accepted for signature compatibility and ignored: the policy *is* the
    uniform distribution (a "mode" would be one constant action, not a random baseline).
    """

    def __init__(self, env_or_space: Any, seed: int | None = None) -> None:
        if isinstance(env_or_space, spaces.Box):
            self.observation_space: spaces.Space[Any] | None = None
            self.action_space = env_or_space
        else:
            self.observation_space, act = _unwrap_spaces(env_or_space)
            if not isinstance(act, spaces.Box):
                raise TypeError(f"RandomPolicy needs a Box action space, got {act}")
            self.action_space = act
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        """Nothing to forget (kept for symmetry with :class:`WaypointAutopilot`)."""

    def predict(
        self,
        observation: Obs,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Actions, None]:
        """``(actions, None)``: ``(2,)`` for one observation, ``(n, 2)`` for a batch of ``n``."""
        n = _batch_size(observation, self.observation_space)
        shape = self.action_space.shape if n is None else (n, *self.action_space.shape)
        low = self.action_space.low
        high = self.action_space.high
        a = self.rng.uniform(low, high, size=shape).astype(self.action_space.dtype)
        return a, None


def _is_env(obj: object) -> bool:
    """Whether ``obj`` looks like an env, a Gymnasium vector env or an SB3 ``VecEnv`` (rather
    than a :class:`DriveSpec` or a sequence of them)."""
    return (
        hasattr(obj, "unwrapped")
        or hasattr(obj, "env_method")
        or (hasattr(obj, "call") and hasattr(obj, "num_envs"))
    )


def _iterable(obj: object) -> bool:
    try:
        iter(obj)  # type: ignore[call-overload]
    except TypeError:
        return False
    return True


class WaypointAutopilot:
    """Drives an env's route from the belief's pose estimate (see the module docstring).

    Args:
        spec: the env's :class:`~grr_env.env.DriveSpec` (route, vehicle limits, action
            scaling), or one per sub-env of a vector env.
        pose_source: ``"belief"`` (steer from ``obs["pose"]``) or ``"truth"`` (from the true
            pose of ``envs``).
        envs: for ``pose_source="truth"``: the unwrapped env objects, one per observation row.

    ``WaypointAutopilot(env)`` with an env (a ``GRRSlamEnv``, wrapped or not, a Gymnasium
    vector env or a stable-baselines3 ``VecEnv``) in place of ``spec`` is :meth:`from_env`.
    With ``world="random"`` the route changes at every reset: rebuild the autopilot
    (``from_env``) after each reset of a single env.
    """

    POSE_SOURCES: tuple[str, ...] = ("belief", "truth")

    def __init__(
        self,
        spec: DriveSpec | Sequence[DriveSpec] | Any,
        pose_source: str = "belief",
        envs: Sequence[Any] | None = None,
    ) -> None:
        if not isinstance(spec, DriveSpec) and _is_env(spec):
            built = type(self).from_env(spec, pose_source)
            spec = built.specs
            envs = built._envs if envs is None else envs
        specs = [spec] if isinstance(spec, DriveSpec) else list(spec) if _iterable(spec) else []
        if not specs or not all(isinstance(s, DriveSpec) for s in specs):
            raise TypeError(
                "spec: expected a DriveSpec, a non-empty sequence of them, or a GRRSlam-v0 env "
                "(wrapped or vectorised)"
            )
        if pose_source not in self.POSE_SOURCES:
            raise ValueError(
                f"pose_source: unknown {pose_source!r}; valid: {', '.join(self.POSE_SOURCES)}"
            )
        if pose_source == "truth" and not envs:
            raise ValueError("pose_source='truth' needs the env objects (use from_env)")
        self.specs: list[DriveSpec] = specs
        self.pose_source = pose_source
        self._envs: list[Any] = list(envs) if envs is not None else []
        self._followers: list[WaypointFollower] = []

    @classmethod
    def from_env(cls, env: Any, pose_source: str = "belief") -> WaypointAutopilot:
        """The autopilot for ``env``: a (wrapped) ``GRRSlamEnv``, a Gymnasium ``VectorEnv``
        (``env.call``) or an SB3 ``VecEnv`` (``env.env_method``).

        ``pose_source="truth"`` needs in-process envs (``SyncVectorEnv``, ``DummyVecEnv``);
        sub-process vector envs raise ``ValueError``.
        """
        envs: list[Any] | None = None
        if hasattr(env, "env_method"):  # stable-baselines3 VecEnv
            specs = list(env.env_method("drive_spec"))
            if pose_source == "truth":
                envs = [e.unwrapped for e in cls._local_envs(env, "envs")]
        elif hasattr(env, "call") and hasattr(env, "num_envs"):  # gymnasium VectorEnv
            specs = list(env.call("drive_spec"))
            if pose_source == "truth":
                envs = [e.unwrapped for e in cls._local_envs(env, "envs")]
        else:
            unwrapped = getattr(env, "unwrapped", env)
            fn = getattr(unwrapped, "drive_spec", None)
            if fn is None:
                raise TypeError(f"{type(env).__name__} is not a GRRSlam-v0 env (no drive_spec())")
            specs = [fn()]
            envs = [unwrapped]
        return cls(specs, pose_source=pose_source, envs=envs)

    @staticmethod
    def _local_envs(vec: Any, attr: str) -> list[Any]:
        local = getattr(vec, attr, None)
        if local is None:
            raise ValueError(
                f"pose_source='truth' needs in-process sub-envs; {type(vec).__name__} runs them "
                "in other processes (use SyncVectorEnv / DummyVecEnv, or pose_source='belief')"
            )
        return list(local)

    def reset(self) -> None:
        """Forget every env's progress along the route (call after ``env.reset()`` in a plain
        loop, or pass ``episode_start``)."""
        self._followers = []

    def _spec(self, i: int) -> DriveSpec:
        return self.specs[i] if len(self.specs) > 1 else self.specs[0]

    def _ensure(self, n: int) -> None:
        if len(self.specs) > 1 and len(self.specs) != n:
            raise ValueError(
                f"observation batch of {n} envs, but the autopilot has {len(self.specs)} specs"
            )
        if len(self._followers) != n:
            self._followers = [self._new_follower(i) for i in range(n)]

    def _new_follower(self, i: int) -> WaypointFollower:
        s = self._spec(i)
        return WaypointFollower(s.waypoints, s.sim)

    def predict(
        self,
        observation: Obs,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Actions, None]:
        """``(actions, None)`` steering each env toward its next waypoint from ``obs["pose"]``.

        Args:
            observation: a ``GRRSlam-v0`` observation dict, or a batch of them (vector env).
            state: ignored (not recurrent).
            episode_start: ``(n,)`` flags; env ``i``'s route progress restarts where true.
            deterministic: ignored (the autopilot is deterministic).
        """
        if not isinstance(observation, dict) or "pose" not in observation:
            raise ValueError("observation: expected a GRRSlam-v0 observation dict with 'pose'")
        poses, single = observed_poses(observation)
        n = poses.shape[0]
        self._ensure(n)
        if self.pose_source == "truth":
            if len(self._envs) != n:
                raise ValueError(f"observation batch of {n} envs, but {len(self._envs)} envs given")
            poses = np.stack([e.true_pose for e in self._envs])
        starts = _as_bool_vector(episode_start, n)
        actions = np.empty((n, 2), dtype=np.float32)
        for i in range(n):  # one follower per env (envs, not particles)
            if starts is not None and starts[i]:
                self._followers[i] = self._new_follower(i)
            spec = self._spec(i)
            cmd = self._followers[i].command(poses[i], spec.sim.dt)
            actions[i] = spec.command_to_action(cmd)
        return (actions[0] if single else actions), None


__all__ = ["RandomPolicy", "WaypointAutopilot"]
