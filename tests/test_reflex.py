"""The scripted wall reflex on the proximity ring (agents/reflex.py)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import grr_env  # noqa: F401
from agents.reflex import (
    REFLEX_SCALE,
    WallReflex,
    reflex_env_kwargs,
    reflex_policy,
    turning_radius,
)
from filters.motion import bicycle_step

RING = {"observation": "egocentric", "egocentric": {"n_proximity": 8}}


def _reflex() -> WallReflex:
    env = gym.make("GRRSlam-v0", config=RING)
    return WallReflex.from_env(env)


def test_turning_radius_of_the_default_car() -> None:
    env = gym.make("GRRSlam-v0")
    spec = env.unwrapped.drive_spec()
    # theta' = theta + V dt sin(G) / L: a circle of radius L / sin(G) = 1 m at full lock
    assert turning_radius(spec) == pytest.approx(1.0)
    pose = np.zeros(3)
    path = [pose[:2].copy()]
    for _ in range(2000):  # full lock, small steps: the path is the turning circle
        pose = bicycle_step(pose, np.array([1.0, spec.sim.max_steer]), 0.001, spec.sim.wheelbase)
        path.append(pose[:2].copy())
    xy = np.array(path)
    # fit x^2 + y^2 + a x + b y + c = 0
    A = np.column_stack([xy, np.ones(len(xy))])
    a, b, c = np.linalg.lstsq(A, -(xy ** 2).sum(axis=1), rcond=None)[0]
    assert math.sqrt(a * a / 4 + b * b / 4 - c) == pytest.approx(turning_radius(spec), rel=1e-3)


def test_passes_the_explorer_through_when_the_way_ahead_is_clear() -> None:
    r = _reflex()
    base = np.array([0.8, -0.3], dtype=np.float32)
    ring = np.full(8, 2.0)
    ring[2] = 0.3  # a wall close on the left (90 deg) is outside the front sector
    np.testing.assert_array_equal(r.desired(base, ring), base)


def test_turns_away_from_a_wall_ahead_and_slows_down() -> None:
    r = _reflex()
    spec = r.spec
    base = np.array([1.0, 0.0], dtype=np.float32)  # full speed straight on
    # rays at 0, 45, 90, ... deg: a wall 0.6 m ahead, open on the right, closer on the left
    ring = np.array([0.6, 0.9, 1.0, 2.0, 2.0, 2.0, 2.0, 2.0])
    out = r.desired(base, ring)
    assert out[1] == -1.0  # full lock to the right (more free range)
    clearance = 0.6 - spec.sim.robot_radius
    speed = spec.action_to_command(out)[0]
    assert speed == pytest.approx(spec.sim.max_speed * clearance / r.trigger, rel=1e-5)
    mirrored = r.desired(base, ring[[0, 7, 6, 5, 4, 3, 2, 1]])
    assert mirrored[1] == 1.0


def test_watches_the_direction_of_travel_not_just_the_heading() -> None:
    r = _reflex()
    base = np.array([1.0, -1.0], dtype=np.float32)  # the explorer steers hard right
    ring = np.full(8, 2.0)
    ring[7] = 0.8  # a wall 45 deg to the right
    np.testing.assert_array_equal(r.desired(base, ring, steer=0.0), base)  # outside +-30 deg
    out = r.desired(base, ring, steer=-math.radians(30.0))  # travelling 30 deg to the right
    assert out[1] == 1.0  # turns left, away from it


def test_residual_applies_the_desired_action_through_the_wrapper() -> None:
    spec = reflex_policy({"world": "paper"})
    env = spec.wrapper(gym.make("GRRSlam-v0", **spec.env_kwargs))
    assert env.scale == REFLEX_SCALE
    env.reset(seed=3)
    for base, want in (((1.0, -1.0), (-1.0, 1.0)), ((-1.0, 1.0), (1.0, -1.0)),
                       ((0.3, 0.2), (-0.5, 1.0))):
        env._base = np.array(base, dtype=np.float32)
        b, w = np.array(base, dtype=np.float32), np.array(want, dtype=np.float32)
        np.testing.assert_allclose(env.applied((w - b) / REFLEX_SCALE), w, atol=1e-6)
    # in an episode the policy's residual applies exactly what the reflex wants
    obs, _ = env.reset(seed=3)
    policy = spec.factory(env, 3)
    for _ in range(5):
        a, _ = policy.predict(obs)
        steer = float(obs["motion"][1]) * policy.spec.turn_limit
        want = policy.desired(obs["base_action"], obs["proximity"], steer)
        np.testing.assert_allclose(env.applied(a), want, atol=1e-6)
        obs, *_ = env.step(a)


def test_needs_the_ring() -> None:
    with pytest.raises(ValueError, match="n_proximity"):
        WallReflex.from_env(gym.make("GRRSlam-v0", config={"observation": "egocentric"}))
    with pytest.raises(ValueError, match="proximity"):
        _reflex().desired(np.zeros(2), np.ones(5))
    short = {"observation": "egocentric", "egocentric": {"n_proximity": 8, "proximity_range": 1.0}}
    with pytest.raises(ValueError, match="proximity_range"):
        WallReflex.from_env(gym.make("GRRSlam-v0", config=short))
    with pytest.raises(ValueError, match="n_proximity"):
        WallReflex(_reflex().spec, 3)
    with pytest.raises(ValueError, match="front_angle"):
        WallReflex(_reflex().spec, 8, front_angle=-0.1)
    kw = {"config": {"reward": {"collision": -20.0}}}
    out = reflex_env_kwargs(kw)
    assert out["config"]["egocentric"]["n_proximity"] == 16
    assert "egocentric" not in kw["config"]  # the argument is not modified
