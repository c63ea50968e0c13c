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

:data:`EXPLORER` (``"explorer"``, the preset the shipped policy starts from,
``agents/pretrained/exploration``, which overrides two weights through ``--env-config``:
``collision`` -20 and ``accuracy`` 0.2, the reasons in its README) is :data:`EXPLORATION` with
``collision`` -5. With the egocentric observation
(:mod:`grr_env.observation`: wall ranges and a frontier direction) driving pays from the first
rollouts, so the "stand still is safest" trap that argued for -1 is gone, while the goal is to
crash no more often than the greedy explorer: measured on random worlds (20 dev episodes, seeds
500-519, never used for the final table), PPO with -1 after 200k steps found 28.4 landmarks
(greedy 31.6) but hit a wall in 14 of 20 episodes (greedy 9). With gamma 0.995 (a 200-step,
20 m horizon) the landmarks a crash forfeits later in the episode are mostly discounted away, so
-1 undervalues survival; -5 prices a crash at five landmarks — about what a crash mid-episode
costs within the horizon. It stays a small fraction of an episode's discovery (20-50), so
exploring still dominates.

:data:`CAREFUL` (``"careful"``) is :data:`EXPLORER` plus one **shaping term that is not an env
term**, ``clearance`` (:class:`ClearanceShaping`, applied as a training wrapper only, so an
evaluation's return is the env's ``explorer`` return): ``-|v| * proximity`` each step, with
``v`` the applied speed / max speed and ``proximity = clip(1 - gap / gap_scale, 0, 1)``, ``gap``
the smallest *estimated* wall range (the egocentric observation's ``wall_ranges``, from the
belief, not the truth) within ``half_angle`` of the direction of motion, less the robot radius.
Why: the ``explorer`` policy crashed in every paper-world episode driving at full speed with
0.4 m clearance while its estimate was 0.05-0.2 m off, i.e. the termination at the wall (a
sparse -5) did not teach it to slow down near walls; this term gives a dense cost of speed near
a wall ahead, which slowing down or keeping to the corridor's middle removes. ``gap_scale`` 1 m:
the term starts 1.25 m from a wall ahead (a 2.5 m corridor's half width; the robot turns on a
1.0 m radius, ``wheelbase / sin(max_steer)``, and drives 0.1 m a step at full speed), and is 0
on a 2.5 m corridor's centre line.
Weight 0.1: full speed with a 0.15 m gap costs 0.085 a step, and a corner taken at full speed
about 0.4, i.e. under half a landmark, well below what a crash costs (5 plus the landmarks it
forfeits), so it cannot make crashing pay.

Measured (one run, 1.2M steps on wider random worlds, evaluation seeds 1000+; tables in
``docs/results/exploration/careful/``): fewer crashes than the shipped ``explorer`` policy
(random worlds 17/40 against 23/40, paper world 8/10 against 10/10) but slower driving and
fewer landmarks (21.8 against 25.0 on random worlds); not significant either way, so not
shipped. The remaining paper-world crashes are slow, at a T junction.
"""

from __future__ import annotations

import copy
import math
from typing import Any, Final, SupportsFloat

import gymnasium as gym
import numpy as np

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

#: Preset the shipped learned explorer starts from (``agents/pretrained/exploration``, with its
#: own overrides; see the module docstring): :data:`EXPLORATION` with a five-landmark collision
#: penalty.
EXPLORER: Final[dict[str, float]] = {**EXPLORATION, "collision": -5.0}

#: :data:`EXPLORER`'s env weights; the preset adds the ``clearance`` shaping term
#: (:data:`SHAPING`, :class:`ClearanceShaping`; see the module docstring).
CAREFUL: Final[dict[str, float]] = dict(EXPLORER)

#: Presets by name; ``"env"`` means the env's own defaults (no override).
PRESETS: Final[dict[str, dict[str, float] | None]] = {
    ENV_DEFAULT: None,
    "exploration": EXPLORATION,
    "explorer": EXPLORER,
    "careful": CAREFUL,
}

#: Shaping terms that are not env terms (applied by a training wrapper), by preset name.
SHAPING: Final[dict[str, dict[str, float]]] = {"careful": {"clearance": 0.1}}

#: Names of the training-only shaping terms (from a preset, :data:`SHAPING`, or
#: ``TrainConfig.shaping``): ``clearance`` (:class:`ClearanceShaping`) and ``residual``
#: (:class:`agents.residual.ResidualCost`, residual policies only).
SHAPING_TERMS: Final[tuple[str, ...]] = ("clearance", "residual")

assert set(EXPLORATION) == set(REWARD_TERMS), "the preset must weight every env reward term"


def reward_preset(name: str) -> dict[str, float] | None:
    """The weights of preset ``name`` (a copy; ``None`` for ``"env"``); ``ValueError`` listing
    the valid names."""
    if name not in PRESETS:
        raise ValueError(f"unknown reward preset {name!r}; valid: {', '.join(PRESETS)}")
    w = PRESETS[name]
    return None if w is None else dict(w)


def shaping_weights(name: str) -> dict[str, float]:
    """The shaping-term weights of preset ``name`` (empty for presets without shaping)."""
    reward_preset(name)  # ValueError for an unknown name
    return dict(SHAPING.get(name, {}))


class ClearanceShaping(gym.Wrapper[Any, Any, Any, Any]):
    """Adds ``weight * clearance`` to the reward; ``clearance = -|v| * proximity`` (see the
    module docstring), also reported unweighted in ``info["reward_terms"]["clearance"]``.

    Reads only the egocentric observation (``config["observation"] = "egocentric"``): its
    ``wall_ranges`` (estimated pose, ``n`` rays anticlockwise from the heading) and ``motion``
    (applied speed / max speed first), so the term uses the belief, never the true pose.

    Args:
        env: a ``GRRSlam-v0`` env with the egocentric observation.
        weight: weight of the term (>= 0).
        gap_scale: gap to the wall [m] below which the term starts (> 0).
        half_angle: rays within this angle of the direction of motion count [rad], in (0, pi].
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        weight: float = 0.1,
        gap_scale: float = 1.0,
        half_angle: float = 3 * math.pi / 8,
    ) -> None:
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, gym.spaces.Dict) or not {"wall_ranges", "motion"} <= set(
            space.spaces
        ):
            raise ValueError(
                "ClearanceShaping needs the egocentric observation (wall_ranges and motion); "
                "set config['observation'] = 'egocentric'"
            )
        if not (math.isfinite(weight) and weight >= 0):
            raise ValueError(f"weight: expected a finite number >= 0, got {weight!r}")
        if not (math.isfinite(gap_scale) and gap_scale > 0):
            raise ValueError(f"gap_scale: expected a finite number > 0, got {gap_scale!r}")
        if not (0 < half_angle <= math.pi):
            raise ValueError(f"half_angle: expected a value in (0, pi], got {half_angle!r}")
        self.weight = float(weight)
        self.gap_scale = float(gap_scale)
        n = int(np.prod(space.spaces["wall_ranges"].shape or (0,)))
        ang = 2 * np.pi * np.arange(n) / n
        self._ahead = np.cos(ang) >= math.cos(half_angle) - 1e-9
        self._behind = np.cos(ang) <= -math.cos(half_angle) + 1e-9
        self.robot_radius = float(env.unwrapped.sim_config.robot_radius)  # type: ignore[attr-defined]

    def clearance(self, obs: dict[str, Any]) -> float:
        """The unweighted term of observation ``obs`` (<= 0)."""
        v = float(obs["motion"][0])
        ranges = np.asarray(obs["wall_ranges"], dtype=np.float64)
        d = float(ranges[self._ahead if v >= 0 else self._behind].min())
        proximity = min(max(1.0 - (d - self.robot_radius) / self.gap_scale, 0.0), 1.0)
        return -abs(v) * proximity

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        term = self.clearance(obs)
        info = dict(info)
        info["reward_terms"] = {**dict(info.get("reward_terms") or {}), "clearance": term}
        return obs, float(reward) + self.weight * term, terminated, truncated, info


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


__all__ = [
    "CAREFUL",
    "ENV_DEFAULT",
    "EXPLORATION",
    "EXPLORER",
    "PRESETS",
    "SHAPING",
    "SHAPING_TERMS",
    "ClearanceShaping",
    "reward_preset",
    "shaping_weights",
    "with_reward",
]
