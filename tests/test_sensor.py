"""Range-bearing sensor: occlusion, field of view, range limits, noise statistics."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from grr_env.geometry import segments_intersect
from grr_env.sensor import observe, true_range_bearing, visible
from grr_env.simulate import SimConfig, simulate
from grr_env.world import World, load_world


@dataclass(frozen=True)
class Params:
    max_range: float = 6.0
    min_range: float = 0.2
    fov: float = math.pi
    sigma_r: float = 0.05
    sigma_b: float = math.radians(0.5)


def _world(landmarks: list[tuple[float, float]], walls: list[tuple[float, ...]]) -> World:
    return World(
        name="t",
        bounds=(-20.0, 20.0, -20.0, 20.0),
        walls=np.asarray(walls, dtype=float).reshape(-1, 4),
        landmarks=np.asarray(landmarks, dtype=float),
        routes={"r": np.array([[0.0, 0.0], [1.0, 0.0]])},
    )


def test_landmark_behind_a_wall_is_not_observed() -> None:
    # wall at x = 2 between the robot (origin, facing +x) and landmark 0; landmark 1 is clear
    w = _world([(4.0, 0.0), (4.0, 3.0), (1.0, 0.0)], [(2.0, -1.0, 2.0, 1.0)])
    z = observe(np.zeros(3), w, Params(), None)
    assert z[:, 0].tolist() == [1.0, 2.0]
    # without the wall, all three
    w2 = _world([(4.0, 0.0), (4.0, 3.0), (1.0, 0.0)], [])
    assert observe(np.zeros(3), w2, Params(), None)[:, 0].tolist() == [0.0, 1.0, 2.0]
    # a ray grazing the wall's end is blocked too (closed test)
    w3 = _world([(4.0, 2.0)], [(2.0, -1.0, 2.0, 1.0)])
    assert observe(np.zeros(3), w3, Params(), None).shape == (0, 3)


def test_field_of_view_and_range_limits() -> None:
    eps = 1e-6
    half = math.pi / 2
    pts = [
        (3 * math.cos(half - eps), 3 * math.sin(half - eps)),  # 0: just inside the left edge
        (3 * math.cos(half + 1e-3), 3 * math.sin(half + 1e-3)),  # 1: just outside
        (3 * math.cos(-half + eps), 3 * math.sin(-half + eps)),  # 2: right edge, inside
        (-3.0, 0.0),  # 3: behind
        (5.999, 0.0),  # 4: inside max range
        (6.001, 0.0),  # 5: beyond
        (0.1, 0.0),  # 6: inside the blind zone
    ]
    w = _world(pts, [])
    ids = observe(np.zeros(3), w, Params(), None)[:, 0].astype(int).tolist()
    assert ids == [0, 2, 4]
    # a 360 degree sensor sees behind as well
    ids360 = visible(np.zeros(3), w, Params(fov=2 * math.pi)).nonzero()[0].tolist()
    assert ids360 == [0, 1, 2, 3, 4]
    # the field of view turns with the robot: facing +y, landmark 3 at (-3, 0) is at +90 deg
    ids_up = observe(np.array([0.0, 0.0, math.pi / 2 + 1e-3]), w, Params(), None)[:, 0]
    assert 3 in ids_up.astype(int).tolist()


def test_noise_free_values_and_output_format() -> None:
    w = _world([(3.0, 4.0), (1.0, -1.0)], [])
    pose = np.array([0.0, 0.0, 0.25])
    z = observe(pose, w, Params(fov=2 * math.pi), None)
    assert z.dtype == np.float64 and z.shape == (2, 3)
    np.testing.assert_allclose(z[:, 0], [0, 1])
    np.testing.assert_allclose(z[:, 1], [5.0, math.sqrt(2)])
    np.testing.assert_allclose(z[:, 2], [math.atan2(4, 3) - 0.25, -math.pi / 4 - 0.25])
    r, b = true_range_bearing(pose, w.landmarks)
    np.testing.assert_allclose(r, z[:, 1])
    np.testing.assert_allclose(b, z[:, 2])


def test_bearings_are_wrapped() -> None:
    w = _world([(-3.0, 0.001), (-3.0, -0.001)], [])
    rng = np.random.default_rng(0)
    z = observe(np.zeros(3), w, Params(fov=2 * math.pi, sigma_b=0.2), rng)
    assert ((z[:, 2] >= -math.pi) & (z[:, 2] < math.pi)).all()


def test_bad_pose_is_rejected() -> None:
    w = _world([(1.0, 0.0)], [])
    with pytest.raises(ValueError, match="true_pose"):
        observe(np.array([0.0, np.nan, 0.0]), w, Params(), None)
    with pytest.raises(ValueError, match="true_pose"):
        observe(np.zeros(2), w, Params(), None)


def test_observation_noise_statistics() -> None:
    """Residuals over 20,000 draws: mean within 4 standard errors of 0, std within 3 %."""
    w = _world([(3.0, 1.0), (2.0, -2.0), (5.0, 0.0)], [])
    p = Params()
    pose = np.array([0.0, 0.0, 0.1])
    r0, b0 = true_range_bearing(pose, w.landmarks)
    rng = np.random.default_rng(12345)
    n = 20000
    z = np.stack([observe(pose, w, p, rng) for _ in range(n)])  # (n, 3, 3)
    er = z[:, :, 1] - r0
    eb = np.angle(np.exp(1j * (z[:, :, 2] - b0)))
    for e, sigma in ((er, p.sigma_r), (eb, p.sigma_b)):
        assert np.abs(e.mean(axis=0)).max() < 4 * sigma / math.sqrt(n)
        np.testing.assert_allclose(e.std(axis=0), sigma, rtol=0.03)
    # range and bearing noise independent
    assert abs(np.corrcoef(er.ravel(), eb.ravel())[0, 1]) < 0.02


def test_paper_lap_observations_respect_walls_range_and_fov() -> None:
    """Every observation of a simulated lap has line of sight, range and bearing in limits."""
    cfg = SimConfig(sensor_noise=False)
    tr = simulate("paper", seed=0, config=cfg)
    w = load_world("paper")
    assert tr.true_poses is not None
    steps = np.repeat(np.arange(len(tr)), np.diff(tr.obs_offsets))
    poses = tr.true_poses[steps + 1]
    ids = tr.obs[:, 0].astype(int)
    blocked = segments_intersect(poses[:, :2], w.landmarks[ids], w.walls).any(axis=1)
    assert not blocked.any()
    assert (tr.obs[:, 1] <= cfg.max_range + 1e-9).all()
    assert (tr.obs[:, 1] >= cfg.min_range - 1e-9).all()
    assert (np.abs(tr.obs[:, 2]) <= cfg.fov / 2 + 1e-9).all()
    # and the sensor misses nothing it should see (sample of steps)
    for t in range(0, len(tr), 97):
        want = np.flatnonzero(visible(tr.true_poses[t + 1], w, cfg))
        np.testing.assert_array_equal(tr.observations(t)[:, 0], want)


def test_compiled_occlusion_equals_the_vectorised_segment_test() -> None:
    """rays_blocked (the sensor's compiled occlusion test) equals
    segments_intersect(...).any(axis=1) on random rays and walls, including rays that end on a
    wall, touch an endpoint or run along a wall (integer coordinates make those cases common)."""
    from grr_env.geometry import rays_blocked, segments_intersect

    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(400):
        origin = rng.integers(0, 6, 2).astype(float)
        targets = rng.integers(0, 6, (int(rng.integers(1, 12)), 2)).astype(float)
        walls = rng.integers(0, 6, (int(rng.integers(0, 8)), 4)).astype(float)
        want = segments_intersect(np.broadcast_to(origin, targets.shape), targets, walls)
        got = rays_blocked(origin, targets, walls)
        np.testing.assert_array_equal(got, want.any(axis=1))
        checked += int(want.any())
    assert checked > 100
