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

Imperfect detection (for unknown data association; off by default)
------------------------------------------------------------------
If the parameters have ``p_detect < 1``, each visible landmark is detected with probability
``p_detect`` (one uniform draw per visible landmark, before the noise draws); if they have
``clutter_rate > 0``, ``Poisson(clutter_rate)`` false detections per scan are added, uniform over
the footprint's area (``r = sqrt(U(min_range^2, max_range^2))``, ``b ~ U(-fov/2, fov/2)``; walls
are not consulted), after the real rows, with id ``-1``. These draws happen only when enabled,
so the default random stream is unchanged. Parameter objects without these attributes behave as
``p_detect = 1``, ``clutter_rate = 0``. With ``rng=None`` (noise-free) neither applies.

:func:`hide_identities` turns a scan into what a sensor without identities reports: rows in
bearing order (as a scanner sweeps; the id order would leak identities) with the id column set
to ``-1``, and the true ids returned separately for scoring.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.random import Generator
from numpy.typing import ArrayLike, NDArray

from filters.motion import wrap_angle
from grr_env.geometry import rays_blocked
from grr_env.libm import atan2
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
    return np.hypot(dx, dy), wrap_angle(atan2(dy, dx) - p[2])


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
        blocked = rays_blocked(p[:2].copy(), world.landmarks[idx], world.walls)
        mask[idx[blocked]] = False
    return mask, r, b


def _clutter(params: SensorParams, n: int, rng: Generator) -> FloatArray:
    """``(n, 3)`` false detections ``(-1, range, bearing)`` uniform over the footprint's area."""
    lo2, hi2 = params.min_range**2, params.max_range**2
    u = rng.random((n, 2))
    out = np.empty((n, 3), dtype=np.float64)
    out[:, 0] = -1.0
    out[:, 1] = np.sqrt(lo2 + (hi2 - lo2) * u[:, 0])
    half = 0.5 * min(params.fov, 2 * np.pi)
    out[:, 2] = wrap_angle(-half + 2.0 * half * u[:, 1])
    return out


def hide_identities(rows: ArrayLike) -> tuple[FloatArray, NDArray[np.intp]]:
    """A scan as a sensor without identities reports it.

    Args:
        rows: ``(k, 3)`` observations ``(id, range, bearing)`` (id ``-1``: false detection).

    Returns:
        ``(hidden (k, 3), true_ids (k,))``: the rows sorted by bearing (stable) with column 0
        set to ``-1``, and the true id of each sorted row.
    """
    obs = np.asarray(rows, dtype=np.float64).reshape(-1, 3)
    order = np.argsort(obs[:, 2], kind="stable")
    hidden = obs[order]
    true_ids = hidden[:, 0].astype(np.intp)
    hidden[:, 0] = -1.0
    return hidden, true_ids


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
        ``(k, 3)`` float64 rows ``(landmark_id, range [m], bearing [rad])`` by increasing id,
        then the false detections (id ``-1``) when ``clutter_rate > 0`` (``k`` may be 0).
    """
    mask, r_all, b_all = _visible(true_pose, world, config)
    idx = np.flatnonzero(mask)
    p_detect = float(getattr(config, "p_detect", 1.0))
    clutter_rate = float(getattr(config, "clutter_rate", 0.0))
    if rng is not None and p_detect < 1.0 and idx.size:
        idx = idx[rng.random(idx.size) < p_detect]
    out = np.empty((idx.size, 3), dtype=np.float64)
    if idx.size:
        r, b = r_all[idx], b_all[idx]
        if rng is not None:
            e = rng.standard_normal((idx.size, 2))
            r = r + config.sigma_r * e[:, 0]
            b = wrap_angle(b + config.sigma_b * e[:, 1])
        out[:, 0] = idx
        out[:, 1] = r
        out[:, 2] = b
    if rng is not None and clutter_rate > 0.0:
        n_false = int(rng.poisson(clutter_rate))
        if n_false:
            out = np.concatenate([out, _clutter(config, n_false, rng)], axis=0)
    return out
