"""A scripted wall reflex on the greedy explorer: what the proximity ring buys without learning.

The learned explorer may read the env's optional proximity ring (``config["egocentric"]
["n_proximity"]``, :mod:`grr_env.observation`: ranges to the real walls from the true pose), a
sensor the greedy explorer (:mod:`agents.greedy`) does not use. A policy that beats the explorer
with it could owe the gain to the sensor rather than to learning. :class:`WallReflex` is the
hand-written use of the same sensor, the baseline that tells the two apart: it passes the
explorer's action through unless a wall is near ahead, and then turns away from it.

**Rule** (constants from the vehicle's geometry, set once, not tuned on any episode):

* *Direction of travel*: the heading plus the applied steering angle (the bicycle's reference
  point moves along ``theta + G``; the applied steering is the observation's ``motion[1]`` times
  its limit), the heading for the unicycle.
* *Front clearance* ``c``: the shortest ring range within ``front_angle`` (30 deg) of the
  direction of travel, minus the robot radius [m] (with the default 16 rays, 22.5 deg apart,
  two or three rays; the ray nearest the direction always).
* *Trigger* ``d``: the vehicle's minimum turning radius (``wheelbase / sin(max_steer)`` for the
  bicycle, whose heading changes at ``V sin(G) / wheelbase``; ``speed / max_turn_rate`` for the
  unicycle; 1.0 m for the default car) — the room a car needs to turn away from a wall it drives
  at. The ring must reach farther than ``d + robot_radius`` (``ValueError`` otherwise: the
  reflex would fire on every step).
* While ``c < d``: steer at full lock towards the side whose ring rays (0..90 deg left against
  0..90 deg right of the heading) read more free range in total, and drive at
  ``max(0.25, c / d)`` of the explorer's speed command (slower as the wall nears, never stopped:
  a car cannot turn in place). Otherwise: the explorer's action.

A first version (evaluated once, reported in the policy's README) looked along the heading only
and used ``wheelbase / tan(max_steer)`` (0.87 m): it missed walls on the side the car was
already steering towards.

It is a residual policy on the greedy explorer's wrapper (:class:`agents.residual.GreedyResidual`
with ``scale = 2``, so the residual ``(desired - base) / 2`` in ``[-1, 1]`` applies ``desired``
exactly): the same explorer, the same env, only the reflex added. Build the wrapper with
:func:`reflex_wrapper`.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from agents.evaluate import PolicySpec
from agents.residual import BASE_KEY, GreedyResidual
from grr_env.env import DriveSpec
from grr_env.observation import PROXIMITY_KEY, EgoParams

#: Residual scale of the reflex's wrapper: ``clip(base + 2 * (desired - base) / 2) = desired``.
REFLEX_SCALE = 2.0


def turning_radius(spec: DriveSpec) -> float:
    """The vehicle's minimum turning radius [m] at its cruise speed: ``wheelbase /
    sin(max_steer)`` for the bicycle (:mod:`filters.motion`: ``theta' = theta + V dt sin(G) /
    wheelbase``), ``speed / max_turn_rate`` for the unicycle."""
    sim = spec.sim
    if sim.motion == "bicycle":
        return sim.wheelbase / math.sin(sim.max_steer)
    return sim.speed / sim.max_turn_rate


class WallReflex:
    """The explorer's action with a wall reflex on the proximity ring (module docstring).

    Args:
        spec: the env's :class:`~grr_env.env.DriveSpec` (``env.unwrapped.drive_spec()``).
        n_rays: rays of the ring (``config["egocentric"]["n_proximity"]``).
        front_angle: half-angle of the front sector [rad].
        trigger: front clearance [m] below which the reflex acts; default the minimum turning
            radius (:func:`turning_radius`).
    """

    def __init__(
        self, spec: DriveSpec, n_rays: int, *, front_angle: float = math.radians(30.0),
        trigger: float | None = None,
    ) -> None:
        if isinstance(n_rays, bool) or not isinstance(n_rays, int) or n_rays < 4:
            raise ValueError(
                f"n_rays (config['egocentric']['n_proximity']): expected an int >= 4, got "
                f"{n_rays!r}"
            )
        if not (math.isfinite(front_angle) and 0 < front_angle <= math.pi):
            raise ValueError(f"front_angle: expected a number in (0, pi], got {front_angle!r}")
        self.spec = spec
        self.n_rays = n_rays
        self.front_angle = float(front_angle)
        self.trigger = turning_radius(spec) if trigger is None else float(trigger)
        if not (math.isfinite(self.trigger) and self.trigger > 0):
            raise ValueError(f"trigger: expected a finite number > 0, got {trigger!r}")
        self._angles = 2.0 * np.pi * np.arange(n_rays) / n_rays
        rel = np.remainder(self._angles + np.pi, 2.0 * np.pi) - np.pi  # (-pi, pi] from heading
        self._left = (rel > 0) & (rel <= 0.5 * np.pi + 1e-9)
        self._right = (rel < 0) & (rel >= -0.5 * np.pi - 1e-9)

    def front(self, steer: float) -> NDArray[np.bool_]:
        """``(n_rays,)`` the rays within ``front_angle`` of the direction of travel, ``steer``
        [rad] from the heading (never empty: the ray nearest the direction is always in)."""
        rel = np.abs(np.remainder(self._angles - steer + np.pi, 2.0 * np.pi) - np.pi)
        out = rel <= self.front_angle + 1e-9
        out[int(np.argmin(rel))] = True
        return out

    def desired(
        self, base: NDArray[Any], ring: NDArray[Any], steer: float = 0.0
    ) -> NDArray[np.float32]:
        """``(2,)`` the action to apply given the explorer's ``base`` ``(2,)``, the ring
        ``(n_rays,)`` [m] and the applied steering angle ``steer`` [rad] (direction of travel
        relative to the heading; 0 for the unicycle)."""
        ring = np.asarray(ring, dtype=np.float64).reshape(-1)
        if ring.shape != (self.n_rays,):
            raise ValueError(f"proximity: expected shape ({self.n_rays},), got {ring.shape}")
        base = np.asarray(base, dtype=np.float32).reshape(2)
        clearance = float(ring[self.front(steer)].min()) - self.spec.sim.robot_radius
        if clearance >= self.trigger:
            return base.copy()
        command = self.spec.action_to_command(base)
        turn = 1.0 if ring[self._left].sum() >= ring[self._right].sum() else -1.0
        command[0] *= max(0.25, clearance / self.trigger)
        out = self.spec.command_to_action(command)
        out[1] = turn
        return out

    def predict(
        self, observation: dict[str, NDArray[Any]], state: Any = None,
        episode_start: Any = None, deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], None]:
        """``(residual (2,), None)`` for one observation of :func:`reflex_wrapper`'s env (keys
        ``base_action`` and ``proximity``)."""
        for k in (BASE_KEY, PROXIMITY_KEY):
            if k not in observation:
                raise ValueError(
                    f"observation: no {k!r} key (run the reflex on reflex_wrapper(env) with the "
                    "proximity ring on)"
                )
        base = np.asarray(observation[BASE_KEY], dtype=np.float32).reshape(2)
        steer = 0.0
        if self.spec.sim.motion == "bicycle" and "motion" in observation:
            steer = float(np.asarray(observation["motion"]).reshape(-1)[1]) * self.spec.turn_limit
        want = self.desired(base, observation[PROXIMITY_KEY], steer)
        return np.clip((want - base) / REFLEX_SCALE, -1.0, 1.0).astype(np.float32), None

    @classmethod
    def from_env(cls, env: gym.Env[Any, Any]) -> WallReflex:
        """The reflex for a (wrapped) ``GRRSlam-v0`` env with the proximity ring on."""
        u: Any = env.unwrapped
        params = EgoParams.from_dict(u.config["egocentric"])  # the defaults live there
        n = params.n_proximity
        if u.config["observation"] != "egocentric" or n == 0:
            raise ValueError(
                "the wall reflex needs the egocentric observation with the proximity ring "
                "(config['observation'] = 'egocentric', config['egocentric']['n_proximity'] > 0)"
            )
        reflex = cls(u.drive_spec(), n)
        reach = float(params.proximity_range)
        radius = reflex.spec.sim.robot_radius
        if reach <= reflex.trigger + radius:
            raise ValueError(
                f"config['egocentric']['proximity_range'] = {reach:g} m: the wall reflex needs a "
                f"ring reaching farther than its trigger plus the robot radius "
                f"({reflex.trigger:.3g} + {radius:g} m), or it fires on every step"
            )
        return reflex


def reflex_wrapper(env: gym.Env[Any, Any]) -> gym.Env[Any, Any]:
    """The explorer's residual wrapper at :data:`REFLEX_SCALE` (the reflex's env)."""
    return GreedyResidual(env, scale=REFLEX_SCALE)


def reflex_env_kwargs(env_kwargs: dict[str, Any], n_rays: int = 16) -> dict[str, Any]:
    """``env_kwargs`` (``gym.make`` arguments, not modified) with the egocentric observation and
    a proximity ring of ``n_rays`` unless it already has one."""
    kw = copy.deepcopy(env_kwargs)
    cfg = kw.setdefault("config", {})
    cfg["observation"] = "egocentric"
    ego = cfg.setdefault("egocentric", {})
    if not ego.get("n_proximity"):
        ego["n_proximity"] = n_rays
    return kw


def reflex_policy(env_kwargs: dict[str, Any] | None = None) -> PolicySpec:
    """The :class:`~agents.evaluate.PolicySpec` of the reflex (name ``"greedy+reflex"``) on the
    env of ``env_kwargs`` with the ring added (:func:`reflex_env_kwargs`)."""
    return PolicySpec(
        name="greedy+reflex",
        factory=lambda env, seed: WallReflex.from_env(env),
        env_kwargs=reflex_env_kwargs(env_kwargs or {}),
        wrapper=reflex_wrapper,
    )


__all__ = [
    "REFLEX_SCALE",
    "WallReflex",
    "reflex_env_kwargs",
    "reflex_policy",
    "reflex_wrapper",
    "turning_radius",
]
