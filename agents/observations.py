"""Observation wrappers for learned ``GRRSlam-v0`` policies (belief plus the known floor plan).

:class:`WallRanges` adds ``wall_ranges``: the distances from the **estimated** pose (the belief's
``pose`` entry) to the walls of the known floor plan along ``n_rays`` rays — what the greedy
explorer (:mod:`agents.greedy`) plans with, given to a network in a form it can use. The policy
still never sees the ground truth: with a wrong estimate the ranges are wrong, as they would be
for a robot localising in a known building.

Why: from the pose alone a network has to memorise where the walls of one world are, which takes
far more than the few minutes of training the example has; ranges make "do not drive into the
wall ahead" a local rule that also carries over to other worlds (``world="random"``).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Name of the added observation key.
KEY: str = "wall_ranges"


def ray_ranges(
    pose: FloatArray, walls: FloatArray, angles: FloatArray, max_range: float
) -> FloatArray:
    """``(K,)`` distance [m] from ``pose[:2]`` to the nearest wall along each ray.

    Args:
        pose: ``(3,)`` pose ``(x, y, theta)``.
        walls: ``(W, 4)`` wall segments ``(x1, y1, x2, y2)``.
        angles: ``(K,)`` ray directions relative to the heading [rad].
        max_range: ranges are capped here (no wall within it: ``max_range``).
    """
    phi = pose[2] + angles
    d = np.stack([np.cos(phi), np.sin(phi)], axis=1)  # (K, 2)
    if walls.shape[0] == 0:
        return np.full(angles.shape[0], max_range)
    a = walls[:, :2]
    e = walls[:, 2:] - a  # (W, 2)
    ap = a - pose[:2]  # (W, 2)
    denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # (K, W)
    t_num = ap[None, :, 0] * e[None, :, 1] - ap[None, :, 1] * e[None, :, 0]
    u_num = ap[None, :, 0] * d[:, None, 1] - ap[None, :, 1] * d[:, None, 0]
    ok = np.abs(denom) > 1e-12
    safe = np.where(ok, denom, 1.0)
    t = t_num / safe
    u = u_num / safe
    hit = ok & (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
    r = np.where(hit, t, np.inf).min(axis=1)
    return np.asarray(np.minimum(r, max_range), dtype=np.float64)


class WallRanges(gym.ObservationWrapper[dict[str, Any], Any, dict[str, Any]]):
    """Adds ``wall_ranges`` ``(n_rays,)`` float32 in ``[0, max_range]`` [m] to the observation
    dict: ray ``k`` points ``2 pi k / n_rays`` anticlockwise from the estimated heading (ray 0
    straight ahead). The walls are read from ``env.unwrapped.world`` at every step, so a new
    random world at reset is followed.

    Args:
        env: a ``GRRSlam-v0`` env (possibly wrapped).
        n_rays: number of rays, >= 1.
        max_range: range cap [m].
    """

    def __init__(self, env: gym.Env[Any, Any], n_rays: int = 16, max_range: float = 10.0) -> None:
        super().__init__(env)
        if isinstance(n_rays, bool) or not isinstance(n_rays, int) or n_rays < 1:
            raise ValueError(f"n_rays: expected an int >= 1, got {n_rays!r}")
        if not (math.isfinite(max_range) and max_range > 0):
            raise ValueError(f"max_range: expected a finite number > 0, got {max_range!r}")
        base = env.observation_space
        if not isinstance(base, spaces.Dict) or "pose" not in base.spaces:
            raise TypeError(f"WallRanges needs a Dict observation space with 'pose', got {base}")
        if getattr(env.unwrapped, "world", None) is None:
            raise TypeError(f"{type(env.unwrapped).__name__} has no world (not GRRSlam-v0?)")
        self.n_rays = n_rays
        self.max_range = float(max_range)
        self.angles = 2.0 * np.pi * np.arange(n_rays) / n_rays
        self.observation_space = spaces.Dict(
            {
                **base.spaces,
                KEY: spaces.Box(0.0, self.max_range, shape=(n_rays,), dtype=np.float32),
            }
        )

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        """The observation with ``wall_ranges`` added."""
        pose = np.asarray(observation["pose"], dtype=np.float64)
        walls = np.asarray(self.env.unwrapped.world.walls, dtype=np.float64)  # type: ignore[attr-defined]
        r = ray_ranges(pose, walls, self.angles, self.max_range)
        return {**observation, KEY: r.astype(np.float32)}


__all__ = ["KEY", "WallRanges", "ray_ranges"]
