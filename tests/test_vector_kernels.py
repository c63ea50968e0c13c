"""The vector env's compiled kernels (``grr_env.vector_kernels``) against the single env's
numpy reference path: the same bits (``RobotSim.step`` + ``sensor.observe``, the reward terms,
``metrics.feature_rms`` / ``metrics.eep``, ``numpy.sum``)."""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
import pytest

from grr_env import metrics
from grr_env import vector_kernels as vk
from grr_env.env import REWARD_TERMS, GRRSlamEnv
from grr_env.simulate import RobotSim, SimConfig
from grr_env.world import load_world, random_world


def test_pairwise_sum_is_numpy_sum_bit_for_bit() -> None:
    rng = np.random.default_rng(7)
    sizes = [*range(0, 40), 127, 128, 129, 135, 136, 255, 256, 257, 1000, 1031, 4099]
    for n in sizes:
        a = rng.standard_normal(n) * 10.0 ** rng.integers(-6, 6, n)
        assert vk.pairwise_sum(a, n) == np.sum(a), n
        if n:  # a prefix of a longer buffer, as the kernels use it
            buf = np.concatenate([a, rng.standard_normal(5)])
            assert vk.pairwise_sum(buf, n) == np.sum(a), n


def _kernel_sim(world: Any, cfg: SimConfig, start: np.ndarray, actions: np.ndarray,
                seed: int) -> list[tuple[np.ndarray, ...]]:
    """Drive ``actions`` through move_and_sense / draw_sim_noise / add_noise with K = 1, drawing
    from ``default_rng(seed)``; per step (pose, noisy, obs, collided, applied). Equal to
    ``RobotSim`` seeded alike only if the compiled draws follow the single sim's order."""
    env = GRRSlamEnv(resampler="rsr", world=world, config={"sim": cfg.to_dict()})
    drive = env.drive_spec()
    f = world.n_landmarks
    gens = numba.typed.List([np.random.default_rng(seed)])  # the compiled draws' generator
    walls = world.walls[None].copy() if world.walls.shape[0] else np.zeros((1, 1, 4))
    n_walls = np.array([world.walls.shape[0]], dtype=np.int64)
    lm = world.landmarks[None].copy()
    pose = start[None].copy()
    pose[0, 2] = (pose[0, 2] + np.pi) % (2 * np.pi) - np.pi
    steer, t = np.zeros(1), np.zeros(1, dtype=np.int64)
    from grr_env.geometry import min_wall_distance

    wall_dist = np.array([float(min_wall_distance(pose[0, :2], world.walls)[0])])
    command, applied, noisy = np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 2))
    collided = np.zeros(1, dtype=bool)
    rows, counts = np.zeros((1, f, 3)), np.zeros(1, dtype=np.int64)
    draws, keep = np.zeros((1, 2 + 2 * f)), np.ones((1, f), dtype=bool)
    active = np.ones(1, dtype=bool)
    std = np.sqrt(np.diag(cfg.control_cov))
    use_keep = cfg.sensor_noise and cfg.p_detect < 1.0
    code = vk.BICYCLE if cfg.motion == "bicycle" else vk.UNICYCLE
    out = []
    for a in actions:
        vk.move_and_sense(
            a[None].astype(np.float64), active, code, bool(drive.reverse), cfg.max_speed,
            drive.turn_limit, cfg.max_steer, cfg.max_steer_rate, cfg.max_turn_rate, cfg.dt,
            cfg.wheelbase, cfg.robot_radius, cfg.observe_every, cfg.max_range, cfg.min_range,
            cfg.fov, walls, n_walls, lm, pose, steer, wall_dist, t, command, applied, collided,
            rows, counts,
        )
        vk.draw_sim_noise(
            gens, active, counts, cfg.control_noise, cfg.sensor_noise, cfg.p_detect, use_keep,
            draws, keep,
        )
        vk.add_noise(
            active, applied, draws, keep, use_keep, cfg.control_noise, cfg.sensor_noise, std,
            cfg.sigma_r, cfg.sigma_b, rows, counts, noisy,
        )
        out.append((pose[0].copy(), noisy[0].copy(), rows[0, : counts[0]].copy(),
                    bool(collided[0]), applied[0].copy()))
        if collided[0]:
            break
    return out


@pytest.mark.parametrize(
    "sim",
    [
        {},
        {"motion": "unicycle"},
        {"p_detect": 0.7, "observe_every": 2},
        {"control_noise": False, "fov": 2 * math.pi},
        {"sensor_noise": False},
    ],
)
@pytest.mark.parametrize("world_kind", ["paper", "random"])
def test_move_and_sense_equals_robot_sim(sim: dict[str, Any], world_kind: str) -> None:
    cfg = SimConfig(**sim)
    world = load_world("paper") if world_kind == "paper" else random_world(
        np.random.default_rng(3)
    )
    start = world.start_pose("lap") if world_kind == "paper" else world.start_pose(
        next(iter(world.routes))
    )
    env = GRRSlamEnv(resampler="rsr", world=world, config={"sim": cfg.to_dict()})
    drive = env.drive_spec()
    actions = np.random.default_rng(11).uniform(-1.2, 1.2, (300, 2)).astype(np.float32)
    actions[:, 0] = np.abs(actions[:, 0])  # mostly forward: reach walls and landmarks
    got = _kernel_sim(world, cfg, start, actions, seed=5)
    ref = RobotSim(world, cfg, np.random.default_rng(5), start)
    n_obs = 0
    for (pose, noisy, obs, collided, applied), a in zip(got, actions, strict=False):
        s = ref.step(drive.action_to_command(a.astype(np.float64)))
        np.testing.assert_array_equal(pose, s.true_pose)
        np.testing.assert_array_equal(applied, s.applied_control)
        np.testing.assert_array_equal(noisy, s.noisy_control)
        np.testing.assert_array_equal(obs, s.observations)
        assert collided == s.collided
        n_obs += obs.shape[0]
    assert n_obs > 0  # the comparison saw observations


def test_rewards_and_info_equal_single_env() -> None:
    env = GRRSlamEnv(filter="fastslam2", resampler="grr", n_particles=30)
    env.reset(seed=2)
    f = env.n_landmarks
    weights = np.array([float(env._weights[t]) for t in REWARD_TERMS])
    assert vk.TERM_ROWS == REWARD_TERMS
    b = env.belief
    prev_seen = b.seen[None].copy()
    prev_h_lm = np.zeros((1, f))
    prev_h_pose = np.zeros(1)
    vk.belief_logdets(np.ones(1, dtype=bool), b.seen[None], b.landmark_covs[None],
                      b.pose_cov[None], env._eps2, prev_h_lm, prev_h_pose)
    rng = np.random.default_rng(4)
    checked = 0
    for _ in range(120):
        _, reward, term, trunc, info = env.step(rng.uniform([0.2, -0.5], [1.0, 0.5]))
        b = env.belief
        s = env.last_sim_step
        assert s is not None
        tp = s.true_pose[None]
        terms = np.zeros((len(REWARD_TERMS), 1))
        rew = np.zeros(1)
        vk.rewards(
            np.ones(1, dtype=bool), b.seen[None], b.landmark_covs[None], b.pose_mean[None],
            b.pose_cov[None], tp, s.applied_control[None], np.array([s.collided]), env._eps2,
            float(env.config["accuracy_scale"]), env.sim_config.max_speed, weights, prev_seen,
            prev_h_lm, prev_h_pose, terms, rew,
        )
        ref_terms = info["reward_terms"]
        for i, t in enumerate(REWARD_TERMS):
            # exact but for the accuracy term's hypot (CPython's vs the C library's)
            np.testing.assert_allclose(terms[i, 0], ref_terms[t], rtol=1e-15, atol=0, err_msg=t)
        np.testing.assert_allclose(rew[0], reward, rtol=1e-15, atol=1e-300)
        out = np.zeros((len(vk.INFO_ROWS), 1))
        n_seen = np.zeros(1, dtype=np.int64)
        true_lm = env._true_landmarks[None]
        vk.info_values(tp, b.pose_mean[None], b.landmark_means[None], true_lm, b.seen[None],
                       b.pre_resample_weights[None], b.pre_resample_poses[None],
                       b.ancestors[None], out, n_seen)
        ref_map = metrics.feature_rms(b.landmark_means, env._true_landmarks, b.seen)
        assert out[2, 0] == (ref_map if math.isfinite(ref_map) else 0.0)
        assert out[3, 0] == metrics.eep(b.pre_resample_weights, b.pre_resample_poses,
                                        s.true_pose, b.ancestors)
        assert out[1, 0] == info["heading_error"]
        np.testing.assert_allclose(out[0, 0], info["pose_error"], rtol=1e-15, atol=0)
        assert n_seen[0] == info["n_seen"]
        checked += int(b.seen.any())
        if term or trunc:
            break
    assert checked > 10


def test_wall_helpers_equal_numpy_geometry() -> None:
    from grr_env.geometry import (
        min_wall_distance,
        path_crosses_walls,
        segment_meets_walls,
        wall_distance_1,
    )

    world = load_world("paper")
    walls = world.walls
    lo, hi = np.array(world.bounds[::2]), np.array(world.bounds[1::2])
    rng = np.random.default_rng(0)
    pts = lo + (hi - lo) * rng.random((400, 2))
    ends = pts + rng.normal(0.0, 1.5, (400, 2))
    d_ref = min_wall_distance(pts, walls)
    c_ref = path_crosses_walls(pts, ends, walls)
    for i in range(pts.shape[0]):
        x, y = pts[i]
        assert wall_distance_1(x, y, walls, walls.shape[0]) == d_ref[i]
        assert segment_meets_walls(x, y, ends[i, 0], ends[i, 1], walls, walls.shape[0]) == c_ref[i]
    assert 0 < c_ref.sum() < c_ref.size
    assert wall_distance_1(0.0, 0.0, walls, 0) == np.inf


def test_libm_atan2_is_the_c_library_bit_for_bit() -> None:
    """``grr_env.libm.atan2`` (the sensor's bearing) is the C library's ``atan2`` — what the
    compiled kernels call — on every argument, including signed zeros, infinities and NaN,
    whatever numpy's own ``arctan2`` loop is on this CPU; it broadcasts like ``numpy.arctan2``."""
    from grr_env.libm import atan2

    rng = np.random.default_rng(0)
    y = rng.normal(0, 10, 20_000)
    x = rng.normal(0, 10, 20_000)
    special = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 1e-300, -1e300])
    y = np.concatenate([y, np.repeat(special, special.size)])
    x = np.concatenate([x, np.tile(special, special.size)])
    got = atan2(y, x)
    ref = np.array([math.atan2(a, b) for a, b in zip(y, x, strict=True)])
    assert got.dtype == np.float64 and got.shape == y.shape
    np.testing.assert_array_equal(np.signbit(got), np.signbit(ref))
    np.testing.assert_array_equal(got, ref)  # NaN where NaN
    assert atan2(np.ones((3, 1)), np.ones((1, 4))).shape == np.arctan2(
        np.ones((3, 1)), np.ones((1, 4))
    ).shape


def test_libm_log_is_the_c_library_bit_for_bit() -> None:
    """``grr_env.libm.log`` (the information rewards' log det) is the C library's ``log`` on
    positive arguments, and like ``numpy.log`` at 0 (-inf), below 0 and at NaN (NaN)."""
    from grr_env.libm import log

    x = np.random.default_rng(1).lognormal(0, 8, 20_000)
    np.testing.assert_array_equal(log(x), np.array([math.log(v) for v in x]))
    out = log(np.array([0.0, -1.0, np.nan, np.inf]))
    assert out[0] == -np.inf and np.isnan(out[1]) and np.isnan(out[2]) and out[3] == np.inf
