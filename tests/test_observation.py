"""The egocentric observation (grr_env.observation) and its use as the env's observation."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import grr_env  # noqa: F401
from grr_env import observation as ego

EGO = {"observation": "egocentric"}


def _box_walls(w: float, h: float) -> np.ndarray:
    return np.array(
        [[0, 0, w, 0], [w, 0, w, h], [w, h, 0, h], [0, h, 0, 0]], dtype=np.float64
    )


def _call(
    p: ego.EgoParams,
    walls: np.ndarray,
    dims: tuple[int, int],
    pose: np.ndarray,
    lm: np.ndarray,
    seen: np.ndarray,
    explored: np.ndarray | None = None,
    fov: float = 2 * math.pi,
    true_pose: np.ndarray | None = None,
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """One env (K = 1) through the compiled kernels; returns the observation and the grid."""
    lay = ego.layout(p)
    nx, ny = dims
    W = walls[None].copy()
    nw = np.array([walls.shape[0]], dtype=np.int64)
    origin = np.zeros((1, 2))
    d = np.array([[nx, ny]], dtype=np.int64)
    free = np.zeros((1, nx, ny), dtype=bool)
    ego.free_cells(free, W, nw, origin, d, p.cell, p.clearance)
    ex = np.zeros((1, nx, ny), dtype=bool) if explored is None else explored[None].copy()
    F = lm.shape[0]
    out = np.empty((1, lay.size))
    ego.observe(
        out, ex, free, origin, d, W, nw, pose[None], np.eye(3)[None] * 0.01, lm[None],
        np.tile(np.eye(2) * 0.04, (1, F, 1, 1)), seen[None], np.array([0.5]), np.zeros((1, 2)),
        lay.starts, lay.lo, lay.hi, p.n_landmarks, p.n_rays, p.ray_range, p.cell,
        float(p.explore_range or 4.5), fov, p.lookahead, p.n_sectors, p.coverage_radius,
        (pose if true_pose is None else true_pose)[None], p.n_proximity, p.proximity_range,
    )
    return {k: out[0, s] for k, s in lay.slices.items()}, ex[0]


def test_space_does_not_depend_on_the_world() -> None:
    spaces_ = []
    for world in ("paper", "random"):
        env = gym.make("GRRSlam-v0", world=world, n_particles=10, config=EGO)
        obs, _ = env.reset(seed=1)
        assert env.observation_space.contains(obs)
        for _ in range(30):
            obs, *_ = env.step(np.array([0.0, 0.0], dtype=np.float32))
            assert env.observation_space.contains(obs)
        spaces_.append(env.observation_space)
        env.close()
    assert spaces_[0] == spaces_[1]
    assert sorted(spaces_[0].spaces) == sorted(ego.KEYS)


def test_landmarks_nearest_first_in_the_robot_frame() -> None:
    p = ego.EgoParams(n_landmarks=3)
    lm = np.array([[9.0, 5.0], [5.0, 7.0], [1.0, 1.0], [5.0, 5.5]])
    seen = np.array([True, True, False, True])
    # robot at (5, 5) heading +y: forward is +y, left is -x
    obs, _ = _call(p, _box_walls(10, 10), (20, 20), np.array([5.0, 5.0, math.pi / 2]), lm, seen)
    slots = obs["landmarks"].reshape(3, 5)
    np.testing.assert_allclose(slots[0, :2], [0.5, 0.0], atol=1e-6)  # (5, 5.5): 0.5 ahead
    np.testing.assert_allclose(slots[1, :2], [2.0, 0.0], atol=1e-6)  # (5, 7): 2 ahead
    np.testing.assert_allclose(slots[2, :2], [0.0, -4.0], atol=1e-6)  # (9, 5): 4 to the right
    np.testing.assert_allclose(slots[:, 2:4], 0.2, atol=1e-6)  # isotropic 0.2 m std
    np.testing.assert_array_equal(slots[:, 4], 1.0)
    # with only one landmark mapped the other slots are empty
    obs, _ = _call(p, _box_walls(10, 10), (20, 20), np.array([5.0, 5.0, 0.0]), lm,
                   np.array([False, True, False, False]))
    slots = obs["landmarks"].reshape(3, 5)
    np.testing.assert_array_equal(slots[1:], 0.0)
    np.testing.assert_allclose(slots[0, :2], [0.0, 2.0], atol=1e-6)


def test_wall_ranges_in_a_box() -> None:
    p = ego.EgoParams(n_rays=4, ray_range=10.0)
    obs, _ = _call(p, _box_walls(10, 6), (20, 12), np.array([3.0, 2.0, 0.0]),
                   np.zeros((1, 2)), np.zeros(1, dtype=bool))
    np.testing.assert_allclose(obs["wall_ranges"], [7.0, 4.0, 3.0, 2.0], atol=1e-9)


def test_frontier_points_to_the_unexplored_end_of_a_corridor() -> None:
    # a 2 m x 20 m corridor along x, robot at x = 4 heading +x, cells with x < 6 explored
    p = ego.EgoParams(cell=0.5, clearance=0.3)
    walls = _box_walls(20, 2)
    nx, ny = 40, 4
    explored = np.zeros((nx, ny), dtype=bool)
    explored[:12] = True
    for heading, ahead_exists in ((0.0, True), (math.pi, False)):
        obs, ex = _call(p, walls, (nx, ny), np.array([4.0, 1.0, heading]), np.zeros((1, 2)),
                        np.zeros(1, dtype=bool), explored, fov=math.radians(60))
        fr = obs["frontier"]
        assert fr[3] == 1.0
        bearing = math.atan2(fr[1], fr[0])
        expected = 0.0 if heading == 0.0 else math.pi
        assert abs(math.remainder(bearing - expected, 2 * math.pi)) < 0.3
        # heading +x the footprint ahead gets explored; heading -x it was explored already
        assert (ex.sum() > explored.sum()) == (heading == 0.0)
        # turning round (heading -x): no frontier reachable without a U-turn
        assert (fr[7] == 1.0) == ahead_exists


def test_explored_grid_follows_the_estimate_and_resets() -> None:
    env = gym.make("GRRSlam-v0", world="paper", n_particles=10, config=EGO)
    env.reset(seed=0)
    base = env.unwrapped
    first = base.explored_cells().sum()
    assert first > 0
    for _ in range(50):
        env.step(np.array([0.0, 0.0], dtype=np.float32))
    later = base.explored_cells()
    assert later.sum() > first
    env.reset(seed=0)
    assert base.explored_cells().sum() == first


def test_batched_call_equals_single_calls() -> None:
    p = ego.EgoParams()
    lay = ego.layout(p)
    rng = np.random.default_rng(3)
    walls = _box_walls(12, 8)
    K, F, nx, ny = 3, 6, 24, 16
    W = np.tile(walls, (K, 1, 1))
    nw = np.full(K, 4, dtype=np.int64)
    origin = np.zeros((K, 2))
    dims = np.tile([nx, ny], (K, 1)).astype(np.int64)
    free = np.zeros((K, nx, ny), dtype=bool)
    ego.free_cells(free, W, nw, origin, dims, p.cell, p.clearance)
    poses = np.column_stack([rng.uniform(2, 10, K), rng.uniform(2, 6, K), rng.uniform(-3, 3, K)])
    lm = rng.uniform(0, 8, (K, F, 2))
    seen = rng.random((K, F)) < 0.6
    covs = np.tile(np.eye(2) * 0.01, (K, F, 1, 1))
    pc = np.tile(np.eye(3) * 0.02, (K, 1, 1))
    args = (p.n_landmarks, p.n_rays, p.ray_range, p.cell, 4.5, math.radians(270), p.lookahead,
            p.n_sectors, p.coverage_radius)
    out = np.empty((K, lay.size))
    ex = np.zeros((K, nx, ny), dtype=bool)
    ego.observe(out, ex, free, origin, dims, W, nw, poses, pc, lm, covs, seen,
                np.full(K, 0.7), np.zeros((K, 2)), lay.starts, lay.lo, lay.hi, *args, poses,
                0, 2.0)
    for k in range(K):
        o1 = np.empty((1, lay.size))
        e1 = np.zeros((1, nx, ny), dtype=bool)
        ego.observe(o1, e1, free[k:k + 1], origin[k:k + 1], dims[k:k + 1], W[k:k + 1],
                    nw[k:k + 1], poses[k:k + 1], pc[k:k + 1], lm[k:k + 1], covs[k:k + 1],
                    seen[k:k + 1], np.full(1, 0.7), np.zeros((1, 2)), lay.starts, lay.lo,
                    lay.hi, *args, poses[k:k + 1], 0, 2.0)
        np.testing.assert_array_equal(o1[0], out[k])
        np.testing.assert_array_equal(e1[0], ex[k])


def test_bad_egocentric_config_is_named() -> None:
    with pytest.raises(ValueError, match="observation"):
        gym.make("GRRSlam-v0", config={"observation": "pixels"})
    with pytest.raises(ValueError, match="n_rays"):
        gym.make("GRRSlam-v0", config={**EGO, "egocentric": {"n_rays": 0}})
    with pytest.raises(ValueError, match="unknown key"):
        gym.make("GRRSlam-v0", config={**EGO, "egocentric": {"rays": 4}})
    for bad in (-1, 2.5, True):
        with pytest.raises(ValueError, match="n_proximity"):
            gym.make("GRRSlam-v0", config={**EGO, "egocentric": {"n_proximity": bad}})
    with pytest.raises(ValueError, match="proximity_range"):
        gym.make("GRRSlam-v0", config={**EGO, "egocentric": {"n_proximity": 4,
                                                              "proximity_range": 0.0}})


def test_proximity_ring_reads_the_true_pose_not_the_estimate() -> None:
    p = ego.EgoParams(n_proximity=4, proximity_range=2.5)
    assert ego.keys(p)[-1] == ego.PROXIMITY_KEY
    walls = _box_walls(10, 6)
    # the estimate says (5, 3) (far from every wall); the robot is really at (1, 1), heading +x
    obs, _ = _call(p, walls, (20, 12), np.array([5.0, 3.0, 0.0]), np.zeros((1, 2)),
                   np.zeros(1, dtype=bool), true_pose=np.array([1.0, 1.0, 0.0]))
    # rays: ahead (+x) 9 m -> capped, left (+y) 5 m -> capped, behind 1 m, right 1 m
    np.testing.assert_allclose(obs["proximity"], [2.5, 2.5, 1.0, 1.0], atol=1e-9)
    # the estimate-based wall ranges are the estimate's: 5, 3, 5, 3
    np.testing.assert_allclose(obs["wall_ranges"][[0, 4, 8, 12]], [5.0, 3.0, 5.0, 3.0],
                               atol=1e-9)
    # turned by 90 deg, the ring turns with the true heading
    obs, _ = _call(p, walls, (20, 12), np.array([5.0, 3.0, 0.0]), np.zeros((1, 2)),
                   np.zeros(1, dtype=bool), true_pose=np.array([1.0, 1.0, math.pi / 2]))
    np.testing.assert_allclose(obs["proximity"], [2.5, 1.0, 1.0, 2.5], atol=1e-9)


def test_proximity_ring_changes_nothing_else() -> None:
    """Turning the ring on adds one key; every other key, the reward and the true path are the
    same (the ring draws nothing from the env's generator); off, the space is unchanged."""
    runs = []
    for extra in ({}, {"egocentric": {"n_proximity": 8}}):
        env = gym.make("GRRSlam-v0", world="random", n_particles=10, config={**EGO, **extra})
        obs, _ = env.reset(seed=9)
        keys = sorted(obs)
        seq = [np.concatenate([obs[k] for k in ego.KEYS])]
        ring = [obs.get("proximity")]
        rewards, poses = [], [env.unwrapped.true_pose]  # the ring at reset reads the start
        for i in range(60):
            obs, r, term, trunc, _ = env.step(np.array([0.6, math.sin(i / 7)], dtype=np.float32))
            assert env.observation_space.contains(obs)
            seq.append(np.concatenate([obs[k] for k in ego.KEYS]))
            ring.append(obs.get("proximity"))
            rewards.append(r)
            poses.append(env.unwrapped.true_pose)
            if term or trunc:
                break
        runs.append((keys, np.array(seq), rewards, np.array(poses), ring))
        env.close()
    (k0, s0, r0, p0, _), (k1, s1, r1, p1, ring) = runs
    assert k0 == sorted(ego.KEYS)
    assert k1 == sorted((*ego.KEYS, "proximity"))
    np.testing.assert_array_equal(s0, s1)
    assert r0 == r1
    np.testing.assert_array_equal(p0, p1)
    # the ring is a ray cast from the true pose against the real walls (an independent cast)
    world = gym.make("GRRSlam-v0", world="random", config=EGO).unwrapped
    world.reset(seed=9)
    walls = np.asarray(world.world.walls, dtype=np.float64)
    for pose, r in zip(p1, ring, strict=True):
        phi = pose[2] + 2 * np.pi * np.arange(8) / 8
        np.testing.assert_allclose(r, _cast(walls, pose[:2], phi, 2.0), rtol=1e-5, atol=1e-5)
    assert min(r.min() for r in ring) < 2.0  # the walls came within range


def _cast(walls: np.ndarray, xy: np.ndarray, phi: np.ndarray, rmax: float) -> np.ndarray:
    """Distance from ``xy`` along each bearing ``phi`` to the first wall segment (capped)."""
    d = np.stack([np.cos(phi), np.sin(phi)], axis=1)[:, None, :]  # (R, 1, 2)
    a, e = walls[None, :, :2], (walls[:, 2:] - walls[:, :2])[None]  # (1, W, 2)
    den = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]
    ap = a - xy
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ap[..., 0] * e[..., 1] - ap[..., 1] * e[..., 0]) / den
        u = (ap[..., 0] * d[..., 1] - ap[..., 1] * d[..., 0]) / den
    hit = (np.abs(den) > 1e-12) & (t >= 0) & (u >= 0) & (u <= 1)
    return np.minimum(np.where(hit, t, np.inf).min(axis=1), rmax)


def test_one_seed_one_observation_sequence() -> None:
    runs = []
    for _ in range(2):
        env = gym.make("GRRSlam-v0", world="random", n_particles=10, config=EGO)
        obs, _ = env.reset(seed=7)
        seq = [np.concatenate([obs[k] for k in ego.KEYS])]
        for i in range(40):
            obs, *_ = env.step(np.array([0.2, math.sin(i / 5)], dtype=np.float32))
            seq.append(np.concatenate([obs[k] for k in ego.KEYS]))
        runs.append(np.array(seq))
        env.close()
    np.testing.assert_array_equal(runs[0], runs[1])
