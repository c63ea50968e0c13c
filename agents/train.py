"""Train PPO or SAC on ``GRRSlam-v0`` with stable-baselines3; save and load trained models.

A run writes, in its output directory ``DIR``:

* ``DIR/model.zip`` — the SB3 model (``model.save``);
* ``DIR/config.json`` — everything needed to rebuild the env and to tell what was trained
  (:class:`TrainConfig` as JSON, plus library versions): :func:`load_model` reads it to pick
  the algorithm and the evaluation rebuilds the same env from it;
* ``DIR/checkpoints/model_<steps>_steps.zip`` — every ``checkpoint_every`` timesteps;
* ``DIR/tb/`` — TensorBoard logs when ``tensorboard=True`` (needs the ``tensorboard`` package;
  it is in the ``rl`` extra);
* ``DIR/learning_curve.png`` and ``DIR/learning_curve.csv`` — episode return, landmarks
  discovered and collisions against timesteps (:mod:`agents.curve`), rewritten every 20
  rollouts and at the end.

Choices:

* **Observation scaling inside the policy.** The belief observation mixes metres of world
  position (0–37 m), metres of relative landmark position (±50 m), standard deviations (cm) and
  flags. :class:`BoxScaler`, the policy's features extractor, maps every entry of every ``Box``
  affinely from its bounds to ``[-1, 1]`` and adds ``cos``/``sin`` of the estimated heading
  (so the network never sees the ``±pi`` wrap). The scaling is fixed by the observation space,
  needs no running statistics (unlike ``VecNormalize``, nothing else has to be saved), and the
  model keeps the env's own observation space, so :func:`load_model` can check it against an
  env exactly.
* **Vectorised envs.** :func:`make_env` builds ``n_envs`` copies with SB3's ``make_vec_env``
  (each wrapped in a ``Monitor`` that also records the final ``n_seen``, ``pose_error``,
  ``map_error`` and ``collided``), in sub-processes (``SubprocVecEnv``, start method
  ``forkserver`` or ``spawn`` — never ``fork`` once torch is loaded) or in-process
  (``DummyVecEnv``). Env ``k`` is seeded with ``seed + k``; the model with ``seed``.
* **Residual policies** (``base_policy="greedy"``): the policy's action is added to the greedy
  frontier explorer's (:mod:`agents.residual`), so learning starts from the scripted explorer
  and only has to correct it; the wrapper is part of the run (:meth:`TrainConfig.wrapper`), so
  evaluation and loading apply it too.
* **Wall-clock budget** (``max_minutes``): :class:`WallClockLimit` stops ``learn`` at the first
  env step after the limit (the partial rollout is not trained on); ``config.json`` records
  ``timesteps_done``, ``train_seconds`` and ``stopped_by_time_limit``.
* **One torch thread** by default (``torch_threads=1``): the env is the bottleneck and torch's
  thread pool slows down badly on two busy cores.
* **Default hyper-parameters** (:data:`DEFAULT_ALGO_KWARGS`): SB3's, except PPO's rollout
  (``n_steps=512`` per env, ``batch_size=256``, ``n_epochs=5``) and ``gamma=0.995`` (a landmark
  found 20 s later still counts); networks ``[64, 64]``. Chosen for a small budget on two
  cores, not tuned on the evaluation seeds. SAC takes a gradient step per env step and is much
  slower per timestep; PPO is the default.
"""

from __future__ import annotations

import copy
import functools
import importlib.util
import json
import math
import multiprocessing
import platform
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

import grr_env  # noqa: F401  (registers GRRSlam-v0 in this process)
from agents.curve import LearningCurveCallback
from agents.observations import WallRanges
from agents.residual import BASE_POLICIES, ResidualCost, residual_wrapper
from agents.rewards import (
    SHAPING_TERMS,
    ClearanceShaping,
    reward_preset,
    shaping_weights,
    with_reward,
)
from agents.validation import SELECT_RULES, ValidationCallback
from grr_env.registration import ENV_ID

#: Algorithms by name.
ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}

#: Hyper-parameters that differ from SB3's defaults, per algorithm (see the module docstring).
DEFAULT_ALGO_KWARGS: dict[str, dict[str, Any]] = {
    "ppo": {"n_steps": 512, "batch_size": 256, "n_epochs": 5, "gamma": 0.995},
    "sac": {"buffer_size": 100_000, "learning_starts": 1_000, "batch_size": 256, "gamma": 0.995},
}

#: Network sizes by algorithm (``policy_kwargs["net_arch"]``).
DEFAULT_NET_ARCH: list[int] = [64, 64]

#: The env id the env factory uses: the ``module:id`` form imports ``grr_env`` in sub-processes.
GYM_ID: str = f"grr_env:{ENV_ID}"

#: Extra ``info`` keys the ``Monitor`` records at each episode's end.
MONITOR_KEYS: tuple[str, ...] = ("n_seen", "pose_error", "map_error", "collided")

#: Name of the model and config files inside a run directory.
MODEL_FILE: str = "model.zip"
CONFIG_FILE: str = "config.json"

#: ``vec_env`` choices.
VEC_ENVS: tuple[str, ...] = ("auto", "subproc", "dummy", "native")

#: Keyword arguments of ``gym.make("GRRSlam-v0", ...)`` a config may set.
ENV_KWARGS: tuple[str, ...] = ("filter", "resampler", "n_particles", "world", "route", "config")


class BoxScaler(BaseFeaturesExtractor):
    """Features extractor: each ``Box`` of a ``Dict`` observation scaled from its bounds to
    ``[-1, 1]``, flattened and concatenated (keys in the space's order), plus ``cos``/``sin`` of
    ``pose[2]`` (the heading) when a ``pose`` key is present.

    Entries with infinite or equal bounds pass through unscaled. ``features_dim`` is the total
    flat size (+2 for the heading).

    Args:
        observation_space: a ``Dict`` of ``Box`` es.
    """

    def __init__(self, observation_space: spaces.Dict) -> None:
        if not isinstance(observation_space, spaces.Dict) or not all(
            isinstance(s, spaces.Box) for s in observation_space.spaces.values()
        ):
            raise TypeError(f"BoxScaler needs a Dict of Box spaces, got {observation_space}")
        keys = list(observation_space.spaces)
        total = 0
        centres: list[np.ndarray] = []
        halves: list[np.ndarray] = []
        for k in keys:
            box = observation_space.spaces[k]
            assert isinstance(box, spaces.Box)
            lo = np.asarray(box.low, dtype=np.float64).ravel()
            hi = np.asarray(box.high, dtype=np.float64).ravel()
            ok = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
            centres.append(np.where(ok, 0.5 * (lo + hi), 0.0))
            halves.append(np.where(ok, 0.5 * (hi - lo), 1.0))
            total += lo.size
        heading = "pose" in keys and observation_space.spaces["pose"].shape == (3,)
        super().__init__(observation_space, features_dim=total + (2 if heading else 0))
        self.keys = keys
        self.heading = heading
        self.obs_centre: torch.Tensor
        self.obs_half: torch.Tensor
        self.register_buffer(
            "obs_centre", torch.as_tensor(np.concatenate(centres), dtype=torch.float32)
        )
        self.register_buffer(
            "obs_half", torch.as_tensor(np.concatenate(halves), dtype=torch.float32)
        )

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        """``(B, features_dim)`` features of a batch of observations."""
        flat = torch.cat([observations[k].flatten(start_dim=1) for k in self.keys], dim=1)
        out = (flat - self.obs_centre) / self.obs_half
        if not self.heading:
            return out
        theta = observations["pose"].flatten(start_dim=1)[:, 2:3]
        return torch.cat([out, torch.cos(theta), torch.sin(theta)], dim=1)


@dataclass
class TrainConfig:
    """One training run (saved as ``config.json`` beside the model).

    Attributes:
        algo: ``"ppo"`` or ``"sac"`` (:data:`ALGORITHMS`).
        timesteps: total env steps over all envs.
        n_envs: parallel envs.
        seed: seed of the model and (``seed + k``) of env ``k``.
        env_kwargs: keyword arguments of ``gym.make("GRRSlam-v0", ...)`` (:data:`ENV_KWARGS`;
            ``world`` must be a name or a path, so the config stays JSON).
        reward: reward preset (:data:`agents.rewards.PRESETS`: ``"exploration"``, or ``"env"``
            for the env's defaults); weights in ``env_kwargs["config"]["reward"]`` win.
        wall_rays: rays of the :class:`~agents.observations.WallRanges` observation added to
            the belief (``0``: the env's observation only).
        algo_kwargs: algorithm keyword arguments over :data:`DEFAULT_ALGO_KWARGS`.
        net_arch: hidden layer sizes of the policy and value networks.
        vec_env: ``"subproc"``, ``"dummy"`` or ``"auto"`` (sub-processes when ``n_envs > 1``),
            or ``"native"`` (one batched ``GRRSlamVectorEnv``, :mod:`agents.native_vec`).
        start_method: multiprocessing start method of ``SubprocVecEnv`` (``None``: SB3's
            default, ``forkserver`` where available); ``"fork"`` is refused.
        checkpoint_every: save a checkpoint every this many timesteps (``None``: never).
        tensorboard: write TensorBoard logs to ``DIR/tb``.
        progress_bar: show SB3's progress bar (tqdm + rich).
        torch_threads: ``torch.set_num_threads`` value.
        verbose: SB3 verbosity (0, 1, 2).
        base_policy: ``None`` (the policy drives), or a scripted controller the policy learns a
            residual on (:data:`agents.residual.BASE_POLICIES`: ``"greedy"``); the wrapper
            :class:`agents.residual.GreedyResidual` is applied in training and evaluation.
        residual_scale: the residual's scale (applied action ``clip(base + scale * action)``).
        base_cruise: the base explorer's cruise speed as a fraction of the env's, in ``(0, 1]``
            (:class:`agents.greedy.GreedyExplorer`'s ``cruise``; only with a ``base_policy``).
        residual_max_speedup: ``None``, or the most the residual may add to the explorer's speed
            action (``>= 0``; :class:`agents.residual.GreedyResidual`'s ``max_speedup``).
        max_minutes: stop training at the first rollout step after this many minutes of wall
            clock (``None``: run all ``timesteps``); ``config.json`` records the timesteps done,
            and rerunning with ``timesteps`` set to that count (and no limit) reproduces the
            model.
        validate_every: evaluate the deterministic policy every this many timesteps on
            validation episodes and ship the best (:mod:`agents.validation`; ``None``: ship the
            final model).
        validation_episodes: episodes per validation.
        validation_seed: first validation episode seed (disjoint from the evaluation seeds).
        validation_select: the model-selection rule (:data:`agents.validation.SELECT_RULES`):
            ``"return"`` (the best mean return) or ``"goals"`` (the exploration goals against
            the greedy explorer on the same episodes, the equal-time pose error first).
        shaping: training-only shaping weights over the preset's
            (:data:`agents.rewards.SHAPING_TERMS`: ``clearance`` needs the egocentric
            observation, ``residual`` a ``base_policy``); evaluation never applies them.
    """

    algo: str = "ppo"
    timesteps: int = 50_000
    n_envs: int = 2
    seed: int = 0
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    reward: str = "exploration"
    wall_rays: int = 16
    algo_kwargs: dict[str, Any] = field(default_factory=dict)
    net_arch: list[int] = field(default_factory=lambda: list(DEFAULT_NET_ARCH))
    vec_env: str = "auto"
    start_method: str | None = None
    checkpoint_every: int | None = None
    tensorboard: bool = False
    progress_bar: bool = False
    torch_threads: int = 1
    verbose: int = 0
    base_policy: str | None = None
    residual_scale: float = 1.0
    base_cruise: float = 1.0
    residual_max_speedup: float | None = None
    max_minutes: float | None = None
    validate_every: int | None = None
    validation_episodes: int = 20
    validation_seed: int = 100_000
    validation_select: str = "return"
    shaping: dict[str, float] = field(default_factory=dict)

    def validate(self) -> None:
        """``ValueError``/``TypeError`` naming the bad field."""
        if self.algo not in ALGORITHMS:
            raise ValueError(
                f"algo: unknown algorithm {self.algo!r}; valid: {', '.join(ALGORITHMS)}"
            )
        for name in ("timesteps", "n_envs", "torch_threads"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}: expected an int >= 1, got {v!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed: expected an int >= 0, got {self.seed!r}")
        if self.vec_env not in VEC_ENVS:
            raise ValueError(f"vec_env: unknown {self.vec_env!r}; valid: {', '.join(VEC_ENVS)}")
        if self.start_method == "fork":
            raise ValueError(
                "start_method: 'fork' is unsafe once torch is loaded; use 'forkserver' or 'spawn'"
            )
        if self.start_method not in (None, "forkserver", "spawn"):
            raise ValueError(
                f"start_method: expected None, 'forkserver' or 'spawn', got {self.start_method!r}"
            )
        ce = self.checkpoint_every
        if ce is not None and (isinstance(ce, bool) or not isinstance(ce, int) or ce < 1):
            raise ValueError(f"checkpoint_every: expected None or an int >= 1, got {ce!r}")
        if not isinstance(self.env_kwargs, dict):
            raise TypeError(f"env_kwargs: expected a dict, got {type(self.env_kwargs).__name__}")
        unknown = sorted(set(self.env_kwargs) - set(ENV_KWARGS))
        if unknown:
            raise ValueError(
                f"env_kwargs: unknown key(s) {', '.join(map(repr, unknown))}; "
                f"valid: {', '.join(ENV_KWARGS)}"
            )
        world = self.env_kwargs.get("world", "paper")
        if not isinstance(world, str | Path):
            raise TypeError(
                f"env_kwargs['world']: expected a world name or a JSON path (the config is saved "
                f"as JSON), got {type(world).__name__}"
            )
        reward_preset(self.reward)  # ValueError listing the presets
        if not isinstance(self.shaping, dict):
            raise TypeError(f"shaping: expected a dict, got {type(self.shaping).__name__}")
        for term, w in self.shaping.items():
            if term not in SHAPING_TERMS:
                raise ValueError(
                    f"shaping: unknown term {term!r}; valid: {', '.join(SHAPING_TERMS)}"
                )
            if isinstance(w, bool) or not (isinstance(w, int | float) and math.isfinite(w)
                                           and w >= 0):  # fmt: skip
                raise ValueError(f"shaping[{term!r}]: expected a finite number >= 0, got {w!r}")
        if self.shaping.get("residual", 0.0) > 0 and self.base_policy is None:
            raise ValueError("shaping['residual'] penalises a residual policy's correction: "
                             "it needs base_policy")  # fmt: skip
        where = f"reward preset {self.reward!r}" if shaping_weights(self.reward) else "shaping"
        if self.shaping_weights().get("clearance", 0.0) > 0 and self.observation != "egocentric":
            raise ValueError(
                f"{where}: the clearance shaping term reads the egocentric observation; set "
                "env_kwargs['config']['observation'] = 'egocentric'"
            )
        if any(w > 0 for w in self.shaping_weights().values()) and self.vec_env == "native":
            raise ValueError(
                f"{where}: a shaping term is a wrapper, which the native vector env does not "
                "support; use vec_env 'subproc' or 'auto'"
            )
        if self.base_policy is not None:
            if self.base_policy not in BASE_POLICIES:
                raise ValueError(
                    f"base_policy: unknown {self.base_policy!r}; valid: None, "
                    f"{', '.join(BASE_POLICIES)}"
                )
            if self.vec_env == "native":
                raise ValueError(
                    "base_policy: a residual policy runs its base controller in a wrapper, which "
                    "the native vector env does not support; use vec_env 'subproc' or 'auto'"
                )
        mm = self.max_minutes
        if mm is not None and (
            isinstance(mm, bool) or not isinstance(mm, int | float) or not (
                math.isfinite(mm) and mm > 0
            )
        ):
            raise ValueError(f"max_minutes: expected None or a finite number > 0, got {mm!r}")
        for name in ("validation_episodes", "validation_seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < (1 if "ep" in name else 0):
                bound = 1 if "ep" in name else 0
                raise ValueError(f"{name}: expected an int >= {bound}, got {v!r}")
        if self.validation_select not in SELECT_RULES:
            raise ValueError(
                f"validation_select: unknown {self.validation_select!r}; valid: "
                f"{', '.join(SELECT_RULES)}"
            )
        ve = self.validate_every
        if ve is not None and (isinstance(ve, bool) or not isinstance(ve, int) or ve < 1):
            raise ValueError(f"validate_every: expected None or an int >= 1, got {ve!r}")
        rs = self.residual_scale
        if (
            isinstance(rs, bool)
            or not isinstance(rs, int | float)
            or not (math.isfinite(rs) and rs > 0)
        ):
            raise ValueError(f"residual_scale: expected a finite number > 0, got {rs!r}")
        bc = self.base_cruise
        if isinstance(bc, bool) or not isinstance(bc, int | float) or not (
            math.isfinite(bc) and 0.0 < bc <= 1.0
        ):
            raise ValueError(f"base_cruise: expected a fraction in (0, 1], got {bc!r}")
        if bc != 1.0 and self.base_policy is None:
            raise ValueError("base_cruise: the cruise speed of a base controller needs base_policy")
        ms = self.residual_max_speedup
        if ms is not None:
            if isinstance(ms, bool) or not isinstance(ms, int | float) or not (
                math.isfinite(ms) and ms >= 0
            ):
                raise ValueError(
                    f"residual_max_speedup: expected None or a finite number >= 0, got {ms!r}"
                )
            if self.base_policy is None:
                raise ValueError("residual_max_speedup: bounds a residual, it needs base_policy")
        wr = self.wall_rays
        if isinstance(wr, bool) or not isinstance(wr, int) or wr < 0:
            raise ValueError(f"wall_rays: expected an int >= 0, got {wr!r}")
        if wr > 0 and self.observation == "egocentric":
            raise ValueError(
                "wall_rays: the egocentric observation has its own wall ranges "
                "(config['egocentric']['n_rays']); set wall_rays to 0 (--wall-rays 0)"
            )
        if not isinstance(self.algo_kwargs, dict):
            raise TypeError(f"algo_kwargs: expected a dict, got {type(self.algo_kwargs).__name__}")
        if not self.net_arch or not all(
            isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in self.net_arch
        ):
            raise ValueError(
                f"net_arch: expected a non-empty list of ints >= 1, got {self.net_arch!r}"
            )

    @property
    def observation(self) -> str:
        """The env's observation (``env_kwargs["config"]["observation"]``, default
        ``"belief"``)."""
        cfg = self.env_kwargs.get("config") or {}
        return str(cfg.get("observation", "belief")) if isinstance(cfg, dict) else "belief"

    def resolved_env_kwargs(self) -> dict[str, Any]:
        """The ``gym.make`` arguments of the run: ``env_kwargs`` with the reward preset."""
        kw = with_reward(self.env_kwargs, self.reward)
        if isinstance(kw.get("world"), Path):
            kw["world"] = str(kw["world"])
        return kw

    def wrapper(self) -> Callable[[gym.Env[Any, Any]], gym.Env[Any, Any]] | None:
        """The wrapper of the run outside training: :class:`~agents.observations.WallRanges`
        with ``wall_rays``, then the residual base controller with ``base_policy`` (``None``
        when neither applies)."""
        return training_wrapper(
            self.wall_rays, None, self.base_policy, self.residual_scale, self.base_cruise,
            self.residual_max_speedup,
        )

    def train_wrapper(self) -> Callable[[gym.Env[Any, Any]], gym.Env[Any, Any]] | None:
        """The wrapper of the training envs: :meth:`wrapper` and then the reward preset's
        shaping terms (:func:`agents.rewards.shaping_weights`; evaluation uses :meth:`wrapper`
        only, so its return is the env's)."""
        return training_wrapper(
            self.wall_rays, self.shaping_weights(), self.base_policy, self.residual_scale,
            self.base_cruise, self.residual_max_speedup,
        )

    def shaping_weights(self) -> dict[str, float]:
        """The training-only shaping weights: the preset's, then :attr:`shaping` over them."""
        return {**shaping_weights(self.reward), **{k: float(v) for k, v in self.shaping.items()}}

    def make_single_env(self, **overrides: Any) -> gym.Env[Any, Any]:
        """One env as the run trained on (reward preset and observation wrapper applied);
        ``overrides`` are ``gym.make`` arguments over :meth:`resolved_env_kwargs`."""
        env = gym.make(ENV_ID, **{**self.resolved_env_kwargs(), **overrides})
        wrap = self.wrapper()
        return env if wrap is None else wrap(env)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict (``world`` paths become strings)."""
        d = asdict(self)
        if isinstance(d["env_kwargs"].get("world"), Path):
            d["env_kwargs"]["world"] = str(d["env_kwargs"]["world"])
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise ``ValueError``."""
        valid = [f.name for f in fields(cls)]
        unknown = sorted(set(data) - set(valid))
        if unknown:
            raise ValueError(f"train config: unknown key(s) {unknown}; valid: {', '.join(valid)}")
        cfg = cls(**copy.deepcopy(data))
        cfg.validate()
        return cfg


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` produced."""

    model: BaseAlgorithm
    model_path: Path
    config_path: Path
    config: TrainConfig


class WallClockLimit(BaseCallback):
    """Stops ``learn`` at the first env step after ``seconds`` of wall clock since training
    started (``time.monotonic``)."""

    def __init__(self, seconds: float) -> None:
        super().__init__()
        self.seconds = float(seconds)
        self.start = time.monotonic()
        self.stopped = False

    def _on_training_start(self) -> None:
        self.start = time.monotonic()

    def _on_step(self) -> bool:
        if time.monotonic() - self.start > self.seconds:
            self.stopped = True
            return False
        return True


class EpisodeMetricsCallback(BaseCallback):
    """Logs the SLAM metrics of finished episodes (``slam/landmarks``, ``slam/pose_error``,
    ``slam/map_error``, ``slam/collision_rate``) as running means in SB3's logger (shown with
    ``verbose=1`` and in TensorBoard)."""

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", ()):
            if "episode" not in info:
                continue
            self.logger.record_mean("slam/landmarks", float(info.get("n_seen", math.nan)))
            self.logger.record_mean("slam/pose_error", float(info.get("pose_error", math.nan)))
            self.logger.record_mean("slam/map_error", float(info.get("map_error", math.nan)))
            self.logger.record_mean("slam/collision_rate", float(bool(info.get("collided"))))
        return True


def tensorboard_available() -> bool:
    """Whether the ``tensorboard`` package is installed (SB3 needs it for ``tensorboard_log``)."""
    return importlib.util.find_spec("tensorboard") is not None


def _wrap(
    env: gym.Env[Any, Any],
    wall_rays: int,
    shaping: dict[str, float],
    base_policy: str | None = None,
    residual_scale: float = 1.0,
    base_cruise: float = 1.0,
    max_speedup: float | None = None,
) -> gym.Env[Any, Any]:
    if wall_rays > 0:
        env = WallRanges(env, n_rays=wall_rays)
    if base_policy is not None:
        env = residual_wrapper(base_policy, residual_scale, base_cruise, max_speedup)(env)
    if shaping.get("clearance", 0.0) > 0:
        env = ClearanceShaping(env, weight=shaping["clearance"])
    if shaping.get("residual", 0.0) > 0:
        env = ResidualCost(env, weight=shaping["residual"])
    return env


def training_wrapper(
    wall_rays: int,
    shaping: dict[str, float] | None = None,
    base_policy: str | None = None,
    residual_scale: float = 1.0,
    base_cruise: float = 1.0,
    max_speedup: float | None = None,
) -> Callable[[gym.Env[Any, Any]], gym.Env[Any, Any]] | None:
    """The training env wrapper: :class:`~agents.observations.WallRanges` with
    ``wall_rays > 0``, then the residual base controller (:mod:`agents.residual`) with a
    ``base_policy``, then :class:`~agents.rewards.ClearanceShaping` with a ``clearance`` weight
    and :class:`~agents.residual.ResidualCost` with a ``residual`` weight in ``shaping``;
    ``None`` when none applies."""
    shaping = dict(shaping or {})
    unknown = sorted(set(shaping) - set(SHAPING_TERMS))
    if unknown:
        raise ValueError(f"shaping: unknown term(s) {unknown}; valid: {', '.join(SHAPING_TERMS)}")
    if wall_rays == 0 and not shaping and base_policy is None:
        return None
    return functools.partial(
        _wrap,
        wall_rays=wall_rays,
        shaping=shaping,
        base_policy=base_policy,
        residual_scale=residual_scale,
        base_cruise=base_cruise,
        max_speedup=max_speedup,
    )


def make_env(
    env_kwargs: dict[str, Any] | None = None,
    n_envs: int = 1,
    seed: int = 0,
    vec_env: str = "auto",
    start_method: str | None = None,
    wall_rays: int = 0,
    shaping: dict[str, float] | None = None,
    base_policy: str | None = None,
    residual_scale: float = 1.0,
    base_cruise: float = 1.0,
    max_speedup: float | None = None,
) -> VecEnv:
    """``n_envs`` ``GRRSlam-v0`` envs in a ``Monitor`` each (and a
    :class:`~agents.observations.WallRanges` wrapper with ``wall_rays > 0``, then the residual
    and shaping wrappers of :func:`training_wrapper`), vectorised (see the module docstring);
    env ``k`` is seeded with ``seed + k`` at its first reset."""
    if vec_env not in VEC_ENVS:
        raise ValueError(f"vec_env: unknown {vec_env!r}; valid: {', '.join(VEC_ENVS)}")
    if vec_env == "native" and shaping:
        raise ValueError("shaping: the native vector env does not support shaping wrappers")
    if vec_env == "native" and base_policy is not None:
        raise ValueError("base_policy: the native vector env does not support residual wrappers")
    if vec_env == "native":
        from agents.native_vec import make_native_vec_env

        kw = dict(env_kwargs or {})
        if isinstance(kw.get("world"), Path):
            kw["world"] = str(kw["world"])
        return make_native_vec_env(
            n_envs, seed=seed, info_keywords=MONITOR_KEYS, wall_rays=wall_rays, **kw
        )
    use_subproc = vec_env == "subproc" or (vec_env == "auto" and n_envs > 1)
    if use_subproc:
        _preload_forkserver(start_method)
    kwargs = dict(env_kwargs or {})
    if isinstance(kwargs.get("world"), Path):
        kwargs["world"] = str(kwargs["world"])
    return make_vec_env(
        GYM_ID,
        n_envs=n_envs,
        seed=seed,
        env_kwargs=kwargs,
        vec_env_cls=SubprocVecEnv if use_subproc else DummyVecEnv,
        vec_env_kwargs={"start_method": start_method} if use_subproc else None,
        monitor_kwargs={"info_keywords": MONITOR_KEYS},
        wrapper_class=training_wrapper(
            wall_rays, shaping, base_policy, residual_scale, base_cruise, max_speedup
        ),
    )


#: Modules the forkserver imports once, so that its children (the envs) start without
#: re-importing torch, stable-baselines3 and the filters (seconds each on a busy machine).
FORKSERVER_PRELOAD: tuple[str, ...] = (
    "stable_baselines3.common.vec_env.subproc_vec_env",
    "grr_env.env",
)


def _preload_forkserver(start_method: str | None) -> None:
    """Ask the forkserver (SB3's default start method where available) to preload
    :data:`FORKSERVER_PRELOAD`; no effect on ``spawn`` or once the forkserver runs."""
    if start_method is None and "forkserver" not in multiprocessing.get_all_start_methods():
        return
    if start_method in (None, "forkserver"):
        multiprocessing.get_context("forkserver").set_forkserver_preload(list(FORKSERVER_PRELOAD))


def _library_versions() -> dict[str, str]:
    import stable_baselines3

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "torch": torch.__version__,
        "gymnasium": gym.__version__,
        "stable_baselines3": stable_baselines3.__version__,
    }


def build_model(
    config: TrainConfig, env: VecEnv, tensorboard_log: str | None = None
) -> BaseAlgorithm:
    """The untrained SB3 model of ``config`` on ``env`` (``MultiInputPolicy`` with
    :class:`BoxScaler`)."""
    config.validate()
    cls = ALGORITHMS[config.algo]
    kwargs = {**DEFAULT_ALGO_KWARGS[config.algo], **config.algo_kwargs}
    policy_kwargs = {
        "features_extractor_class": BoxScaler,
        "net_arch": list(config.net_arch),
        **kwargs.pop("policy_kwargs", {}),
    }
    try:
        return cls(
            "MultiInputPolicy",
            env,
            seed=config.seed,
            device="cpu",
            verbose=config.verbose,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            **kwargs,
        )
    except TypeError as exc:  # an unknown hyper-parameter name
        raise ValueError(f"algo_kwargs for {config.algo}: {exc}") from exc


def train(config: TrainConfig, out_dir: str | Path) -> TrainResult:
    """Train ``config`` and save ``out_dir/model.zip`` and ``out_dir/config.json``.

    The config is written before training starts (so checkpoints have it beside them) and again,
    with the library versions and the timesteps actually done, at the end.
    """
    config.validate()
    if config.tensorboard and not tensorboard_available():
        raise ValueError(
            "tensorboard: the 'tensorboard' package is not installed "
            "(pip install tensorboard, or train without --tensorboard)"
        )
    torch.set_num_threads(config.torch_threads)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    config_path = out / CONFIG_FILE
    model_path = out / MODEL_FILE
    _write_config(config_path, config, extra={"status": "training"})
    started = time.monotonic()

    env = make_env(
        config.resolved_env_kwargs(),
        config.n_envs,
        config.seed,
        config.vec_env,
        config.start_method,
        config.wall_rays,
        config.shaping_weights(),
        config.base_policy,
        config.residual_scale,
        config.base_cruise,
        config.residual_max_speedup,
    )
    try:
        tb = str(out / "tb") if config.tensorboard else None
        model = build_model(config, env, tensorboard_log=tb)
        title = (
            f"{config.algo} on {config.env_kwargs.get('world', 'paper')} "
            f"({config.observation} observation), seed {config.seed}"
        )
        callbacks: list[BaseCallback] = [
            EpisodeMetricsCallback(),
            LearningCurveCallback(out, title=title),
        ]
        limit = WallClockLimit(60.0 * config.max_minutes) if config.max_minutes else None
        if limit is not None:
            callbacks.append(limit)
        check = (
            ValidationCallback(
                config, out, config.validate_every, config.validation_episodes,
                config.validation_seed, select=config.validation_select,
            )
            if config.validate_every is not None
            else None
        )
        if check is not None:
            callbacks.append(check)
        if config.checkpoint_every is not None:
            callbacks.append(
                CheckpointCallback(
                    save_freq=max(1, config.checkpoint_every // config.n_envs),
                    save_path=str(out / "checkpoints"),
                    name_prefix="model",
                )
            )
        model.learn(
            total_timesteps=config.timesteps,
            callback=CallbackList(callbacks),
            progress_bar=config.progress_bar,
            tb_log_name=config.algo,
        )
        model.save(model_path)
        selected = _select_best(check, model, out) if check is not None else None
    finally:
        env.close()
    _write_config(
        config_path,
        config,
        extra={
            "status": "done",
            "timesteps_done": int(model.num_timesteps),
            "train_seconds": round(time.monotonic() - started, 1),
            "stopped_by_time_limit": bool(limit is not None and limit.stopped),
            **({"selected": selected} if selected is not None else {}),
        },
    )
    return TrainResult(model=model, model_path=model_path, config_path=config_path, config=config)


def _select_best(check: ValidationCallback, model: BaseAlgorithm, out: Path) -> dict[str, Any]:
    """Validate the final model too (unless it is the last validated one); ship the best
    validated one as ``model.zip`` (the final one stays in ``final/model.zip``). Returns what
    was selected, for ``config.json``."""
    final = check.validate_final()
    best = check.best
    assert best is not None
    (out / "final").mkdir(exist_ok=True)
    shutil.copyfile(out / MODEL_FILE, out / "final" / MODEL_FILE)
    if best is not final:
        shutil.copyfile(check.best_path, out / MODEL_FILE)
    return {
        "timesteps": best.timesteps,
        "validation_return": best.ret,
        "validation_landmarks": best.landmarks,
        "validation_collisions": best.collisions,
        "validation_pose_rms": best.pose_rms,
        "validation_select": check.select,
        **(
            {
                "validation_equal_time_vs_greedy": best.equal_time_vs_greedy,
                "validation_eligible": best.eligible,
            }
            if check.select == "goals"
            else {}
        ),
        "validation_episodes": check.episodes,
        "validation_seed": check.seed,
        "final_timesteps": final.timesteps,
        "final_validation_return": final.ret,
    }


def _write_config(path: Path, config: TrainConfig, extra: dict[str, Any]) -> None:
    doc = {
        "env_id": ENV_ID,
        "train": config.to_dict(),
        "env_kwargs": config.resolved_env_kwargs(),
        "versions": _library_versions(),
        **extra,
    }
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")
    tmp.replace(path)


def read_run_config(model_path: str | Path) -> TrainConfig | None:
    """The :class:`TrainConfig` saved beside ``model_path`` (``config.json`` in its directory,
    or one level up for checkpoints in ``DIR/checkpoints/``), ``None`` if there is none."""
    p = Path(model_path)
    for d in (p.parent, p.parent.parent):
        cfg_path = d / CONFIG_FILE
        if cfg_path.is_file():
            try:
                doc = json.loads(cfg_path.read_text(encoding="utf-8"))
            except (ValueError, RecursionError, OSError) as exc:  # not UTF-8, JSON, readable
                raise ValueError(
                    f"{cfg_path}: not valid JSON ({type(exc).__name__}: {exc})"
                ) from exc
            if not isinstance(doc, dict) or not isinstance(doc.get("train"), dict):
                raise ValueError(f"{cfg_path}: expected an object with a 'train' section")
            try:
                return TrainConfig.from_dict(doc["train"])
            except (ValueError, TypeError) as exc:
                raise ValueError(f"{cfg_path}: not a valid train config ({exc})") from exc
    return None


def resolve_model_path(path: str | Path) -> Path:
    """``path`` itself, ``path + ".zip"``, or ``path/model.zip``; ``FileNotFoundError`` naming
    what was tried."""
    p = Path(path)
    tried = [p, p.with_name(p.name + ".zip"), p / MODEL_FILE]
    for cand in tried:
        if cand.is_file():
            return cand
    raise FileNotFoundError(f"model file not found: tried {', '.join(str(t) for t in tried)}")


def check_spaces(model: BaseAlgorithm, env: Any, what: str = "model") -> None:
    """``ValueError`` when ``model``'s observation or action space differs from ``env``'s,
    naming the differing keys (``env`` may be an env or a vector env)."""
    env_obs = getattr(env, "single_observation_space", None) or env.observation_space
    env_act = getattr(env, "single_action_space", None) or env.action_space
    m_obs, m_act = model.observation_space, model.action_space
    if m_obs != env_obs:
        detail = ""
        if isinstance(m_obs, spaces.Dict) and isinstance(env_obs, spaces.Dict):
            diffs = []
            for k in sorted(set(m_obs.spaces) | set(env_obs.spaces)):
                a, b = m_obs.spaces.get(k), env_obs.spaces.get(k)
                if a is None or b is None:
                    diffs.append(f"{k!r} only in the {'env' if a is None else what}")
                elif a != b:
                    diffs.append(
                        f"{k!r}: {what} {a.shape} vs env {b.shape}"
                        + ("" if a.shape != b.shape else " (bounds differ)")
                    )
            detail = "; " + "; ".join(diffs)
        raise ValueError(
            f"{what}'s observation space does not match the env's{detail} "
            "(was it trained on another world, landmark count or config?)"
        )
    if m_act != env_act:
        raise ValueError(f"{what}'s action space {m_act} does not match the env's {env_act}")


def load_model(
    path: str | Path,
    env: Any = None,
    algo: str | None = None,
    torch_threads: int = 1,
) -> tuple[BaseAlgorithm, TrainConfig]:
    """Load a trained model and the config saved beside it, **without unpickling** anything
    from the model file (:mod:`agents.safe_load`: the network is rebuilt from the config with
    :func:`build_model` and only the zip's ``policy.pth`` tensors are read).

    Without a ``config.json`` (beside the model, or one level up for a checkpoint) the network
    is rebuilt from :class:`TrainConfig` defaults for ``algo`` (the default env, 16 wall rays,
    ``net_arch`` :data:`DEFAULT_NET_ARCH`); a model trained otherwise then fails with a
    ``ValueError`` naming the mismatching weights, and the remedy is to put the run's
    ``config.json`` beside it. Without both, the call is refused: the architecture cannot be
    read from the zip without unpickling it.

    Args:
        path: ``DIR``, ``DIR/model.zip`` or a checkpoint ``.zip``.
        env: when given, its spaces are checked against the model's (``ValueError`` naming the
            differing keys).
        algo: the algorithm, when there is no ``config.json`` beside the model (with one, it
            must agree with the config's).
        torch_threads: ``torch.set_num_threads`` value.

    Returns:
        ``(model, config)``: ``config`` is the one the network was rebuilt from: the run's
        ``config.json``, or ``TrainConfig(algo=algo)`` without one (so an evaluation rebuilds
        the env and observation wrapper the network expects).

    Raises:
        FileNotFoundError: no model file at ``path``.
        ValueError: naming the file: no config and no ``algo``, an unknown algorithm, a zip
            without ``policy.pth``, weights that are not plain tensors or do not fit the config.
    """
    from agents.safe_load import safe_load

    torch.set_num_threads(torch_threads)
    model_path = resolve_model_path(path)
    cfg = read_run_config(model_path)
    build_cfg = _load_config(model_path, cfg, algo)
    model = safe_load(model_path, build_cfg)
    if env is not None:
        check_spaces(model, env)
    return model, build_cfg


def _load_config(model_path: Path, cfg: TrainConfig | None, algo: str | None) -> TrainConfig:
    """The config :func:`load_model` rebuilds the network from (see there)."""
    if algo is not None and algo not in ALGORITHMS:
        raise ValueError(f"algo: unknown algorithm {algo!r}; valid: {', '.join(ALGORITHMS)}")
    if cfg is not None:
        if algo is not None and algo != cfg.algo:
            raise ValueError(
                f"{model_path}: its {CONFIG_FILE} says algo {cfg.algo!r}, but {algo!r} was asked"
            )
        return cfg
    if algo is None:
        raise ValueError(
            f"{model_path}: no {CONFIG_FILE} beside it to rebuild the network from (the model "
            "file itself is never unpickled); copy the run's config.json beside it, or pass algo "
            f"({', '.join(ALGORITHMS)}) to rebuild from the training defaults"
        )
    return TrainConfig(algo=algo)


def default_env_kwargs() -> dict[str, Any]:
    """The env arguments a run uses when none are given (``GRRSlam-v0``'s defaults)."""
    return {"filter": "fastslam2", "resampler": "grr", "n_particles": 50, "world": "paper"}


__all__ = [
    "ALGORITHMS",
    "CONFIG_FILE",
    "DEFAULT_ALGO_KWARGS",
    "MODEL_FILE",
    "BoxScaler",
    "EpisodeMetricsCallback",
    "TrainConfig",
    "TrainResult",
    "build_model",
    "check_spaces",
    "default_env_kwargs",
    "load_model",
    "make_env",
    "read_run_config",
    "resolve_model_path",
    "tensorboard_available",
    "train",
]
