"""Range-bearing sensor for point landmarks, with maximum range, field of view and wall occlusion.

A landmark ``l`` is observed from the true pose ``p = (x, y, theta)`` when

* its range ``r = |l - p_xy|`` satisfies ``min_range <= r <= max_range``,
* its true bearing ``b = wrap(atan2(ly - y, lx - x) - theta)`` lies in the field of view,
  ``|b| <= fov / 2`` (the field of view is centred straight ahead), and
* the segment robot -> landmark crosses no wall (occlusion; touching a wall end counts as
  crossing it).

Each observation is ``(id, r + e_r, wrap(b + e_b))`` with independent ``e_r ~ N(0, sigma_r^2)`` and
``e_b ~ N(0, sigma_b^2)`` drawn from the caller's generator, rows ordered by landmark id. Visibility
is decided on the *true* range and bearing; a noisy range is not clipped (with ``min_range``
several ``sigma_r`` above zero it stays positive). All landmarks are tested in one batched
expression (no Python loop over landmarks or walls).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.random import Generator
from numpy.typing import ArrayLike, NDArray

from filters.motion import wrap_angle
from grr_env.geometry import segments_intersect
from grr_env.world import World

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class SensorParams(Protocol):
    """What :func:`observe` needs (``SimConfig`` provides it)."""

    @property
    def max_range(self) -> float:
        """Maximum range [m]."""
        ...

    @property
    def min_range(self) -> float:
        """Minimum range [m]."""
        ...

    @property
    def fov(self) -> float:
        """Field of view [rad], centred ahead, in ``(0, 2 pi]``."""
        ...

    @property
    def sigma_r(self) -> float:
        """Range noise standard deviation [m]."""
        ...

    @property
    def sigma_b(self) -> float:
        """Bearing noise standard deviation [rad]."""
        ...


def true_range_bearing(true_pose: ArrayLike, landmarks: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Noise-free ``(ranges (F,), bearings (F,))`` of ``landmarks (F, 2)`` from a pose ``(3,)``."""
    p = np.asarray(true_pose, dtype=np.float64)
    lm = np.asarray(landmarks, dtype=np.float64).reshape(-1, 2)
    dx = lm[:, 0] - p[0]
    dy = lm[:, 1] - p[1]
    return np.hypot(dx, dy), wrap_angle(np.arctan2(dy, dx) - p[2])


def visible(true_pose: ArrayLike, world: World, params: SensorParams) -> BoolArray:
    """``(F,)`` which landmarks the sensor sees from ``true_pose`` (range, field of view, walls)."""
    return _visible(true_pose, world, params)[0]


def _visible(
    true_pose: ArrayLike, world: World, params: SensorParams
) -> tuple[BoolArray, FloatArray, FloatArray]:
    """``(mask (F,), ranges (F,), bearings (F,))``: visibility and the true range and bearing."""
    p = np.asarray(true_pose, dtype=np.float64)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise ValueError(f"true_pose: expected 3 finite numbers, got {true_pose!r}")
    r, b = true_range_bearing(p, world.landmarks)
    mask = (r <= params.max_range) & (r >= params.min_range)
    if params.fov < 2 * np.pi:
        mask &= np.abs(b) <= 0.5 * params.fov
    idx = np.flatnonzero(mask)
    if idx.size and world.walls.shape[0]:
        origin = np.broadcast_to(p[:2], (idx.size, 2))
        blocked = segments_intersect(origin, world.landmarks[idx], world.walls).any(axis=1)
        mask[idx[blocked]] = False
    return mask, r, b


def observe(
    true_pose: ArrayLike,
    world: World,
    config: SensorParams,
    rng: Generator | None,
) -> FloatArray:
    """Noisy observations of the visible landmarks.

    Args:
        true_pose: ``(3,)`` true pose ``(x [m], y [m], theta [rad])``.
        world: the world (landmarks and walls).
        config: sensor parameters (:class:`~grr_env.simulate.SimConfig` or any
            :class:`SensorParams`).
        rng: generator for the noise; ``None`` gives noise-free observations.

    Returns:
        ``(k, 3)`` float64 rows ``(landmark_id, range [m], bearing [rad])`` by increasing id
        (``k`` may be 0).
    """
    mask, r_all, b_all = _visible(true_pose, world, config)
    idx = np.flatnonzero(mask)
    out = np.empty((idx.size, 3), dtype=np.float64)
    if idx.size == 0:
        return out
    r, b = r_all[idx], b_all[idx]
    if rng is not None:
        e = rng.standard_normal((idx.size, 2))
        r = r + config.sigma_r * e[:, 0]
        b = wrap_angle(b + config.sigma_b * e[:, 1])
    out[:, 0] = idx
    out[:, 1] = r
    out[:, 2] = b
    return out
