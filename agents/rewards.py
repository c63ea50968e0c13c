"""Reward presets for training on ``GRRSlam-v0`` (weights of the env's named reward terms).

The env (:class:`grr_env.env.GRRSlamEnv`) already defines the active-SLAM terms; a preset only
re-weights them through ``config["reward"]``:

* ``discovery`` — landmarks newly in the map: coverage of the landmark map, the exploration
  drive of frontier methods (Yamauchi 1997) counted in features rather than in area.
* ``map_information`` / ``pose_information`` — decrease of ``0.5 log det`` of the landmark and
  pose position covariances: D-optimality, i.e. the information-gain (entropy-reduction)
  criterion of active SLAM (Feder, Leonard & Smith 1999; Stachniss, Grisetti & Burgard 2005 for
  Rao-Blackwellised particle filters; Carrillo et al., ICRA 2012, who compare A-, D- and
  E-optimality and argue for D-optimality). They telescope over an episode (potential-based
  shaping, Ng, Harada & Russell 1999), so they cannot be farmed by waiting.
* ``accuracy`` — ``exp(-e / s)`` of the true position error ``e``; ``step`` — a constant per step;
  ``collision`` — hitting a wall (ends the episode).

Why a preset is needed (measured). With the env's defaults (``accuracy`` 0.01, ``step`` 0,
``collision`` -10), ``accuracy`` is worth up to 0.01 per step *alive*: 19.5 over a full episode,
for free, by standing still (the estimate cannot drift without motion), whereas driving risks
-10 for a few landmarks. PPO finds exactly that: after 60,000 steps (seed 0, 2 envs) the
deterministic policy parks at the start (speed 0 for 1,952 steps, return 25.6, 5 landmarks).

:data:`EXPLORATION` keeps only the exploration drive and the information shaping:

* ``accuracy`` 0 and ``step`` 0: no per-step term at all. A per-step bonus rewards survival
  (standing still, above); a per-step penalty, e.g. ``accuracy`` 0.01 with ``step`` -0.01 (an
  error penalty ``0.01 (exp(-e/s) - 1)``), rewards ending the episode once the landmarks are
  found (-0.003 a step at e = 0.2 m outweighs a -1 collision 300 steps before the end).
  Accuracy then enters only through the information terms (uncertainty, not the true error);
  the pose error is measured, not optimised.
* ``collision`` -1: the termination already costs every landmark not yet found; a large
  penalty (-10 = ten landmarks) makes "stand still" the safest policy early in training, when
  driving straight ahead finds about three landmarks before the first wall.
* ``discovery`` 1, ``map_information`` 0.1, ``pose_information`` 0.1: the env's.

The only terms that are not potential-based shaping are then ``discovery`` (bounded by the
landmark count) and ``collision``.

:data:`EXPLORER` (``"explorer"``, the shipped policy's, ``agents/pretrained/exploration``) is
:data:`EXPLORATION` with ``collision`` -5. With the egocentric observation
(:mod:`grr_env.observation`: wall ranges and a frontier direction) driving pays from the first
rollouts, so the "stand still is safest" trap that argued for -1 is gone, while the goal is to
crash no more often than the greedy explorer: measured on random worlds (20 dev episodes, seeds
500-519, never used for the final table), PPO with -1 after 200k steps found 28.4 landmarks
(greedy 31.6) but hit a wall in 14 of 20 episodes (greedy 9). With gamma 0.995 (a 200-step,
20 m horizon) the landmarks a crash forfeits later in the episode are mostly discounted away, so
-1 undervalues survival; -5 prices a crash at five landmarks — about what a crash mid-episode
costs within the horizon. It stays a small fraction of an episode's discovery (20-50), so
exploring still dominates.
"""

from __future__ import annotations

import copy
from typing import Any, Final

from grr_env.env import REWARD_TERMS

#: The env's default weights (``grr_env.env.default_config()["reward"]``), for reference.
ENV_DEFAULT: Final[str] = "env"

#: Exploration preset (see the module docstring).
EXPLORATION: Final[dict[str, float]] = {
    "discovery": 1.0,
    "map_information": 0.1,
    "pose_information": 0.1,
    "accuracy": 0.0,
    "collision": -1.0,
    "step": 0.0,
}

#: Preset of the shipped learned explorer (``agents/pretrained/exploration``; see the module
#: docstring): :data:`EXPLORATION` with a five-landmark collision penalty.
EXPLORER: Final[dict[str, float]] = {**EXPLORATION, "collision": -5.0}

#: Presets by name; ``"env"`` means the env's own defaults (no override).
PRESETS: Final[dict[str, dict[str, float] | None]] = {
    ENV_DEFAULT: None,
    "exploration": EXPLORATION,
    "explorer": EXPLORER,
}

assert set(EXPLORATION) == set(REWARD_TERMS), "the preset must weight every env reward term"


def reward_preset(name: str) -> dict[str, float] | None:
    """The weights of preset ``name`` (a copy; ``None`` for ``"env"``); ``ValueError`` listing
    the valid names."""
    if name not in PRESETS:
        raise ValueError(f"unknown reward preset {name!r}; valid: {', '.join(PRESETS)}")
    w = PRESETS[name]
    return None if w is None else dict(w)


def with_reward(env_kwargs: dict[str, Any], preset: str) -> dict[str, Any]:
    """``env_kwargs`` with ``config["reward"]`` set from ``preset`` (weights already given in
    ``env_kwargs`` win); unchanged for ``"env"``."""
    weights = reward_preset(preset)
    out = copy.deepcopy(env_kwargs)
    if weights is None:
        return out
    cfg = dict(out.get("config") or {})
    cfg["reward"] = {**weights, **dict(cfg.get("reward") or {})}
    out["config"] = cfg
    return out


__all__ = ["ENV_DEFAULT", "EXPLORATION", "EXPLORER", "PRESETS", "reward_preset", "with_reward"]
