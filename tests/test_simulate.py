"""Simulation: the paper lap, loop closures, determinism, noise statistics, traces."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from grr_env.sensor import true_range_bearing
from grr_env.simulate import (
    RobotSim,
    SimConfig,
    WaypointFollower,
    dead_reckoning,
    simulate,
)
from grr_env.trace import Trace
from grr_env.world import World, load_world


@pytest.fixture(scope="module")
def world() -> World:
    return load_world("paper")


@pytest.fixture(scope="module")
def trace(world: World) -> Trace:
    return simulate(world, route="lap", seed=0)


def _travelled(tr: Trace) -> np.ndarray:
    """``(T,)`` distance travelled [m] at the end of each step."""
    assert tr.true_poses is not None
    return np.cumsum(np.hypot(*np.diff(tr.true_poses[:, :2], axis=0).T))


def _ids(tr: Trace, steps: np.ndarray) -> set[int]:
    if steps.size == 0:
        return set()
    return {int(i) for t in steps for i in tr.observations(int(t))[:, 0]}


# --- the paper lap ---------------------------------------------------------------------------
def test_paper_lap_without_collision_ends_near_start(world: World, trace: Trace) -> None:
    cfg = SimConfig()
    assert trace.meta["collisions"] == 0
    assert trace.true_poses is not None
    # the true path keeps well clear of the walls (robot radius 0.25 m)
    assert world.wall_distance(trace.true_poses[:, :2]).min() > 0.75
    start = world.start_pose("lap")
    np.testing.assert_array_equal(trace.true_poses[0], start)
    assert np.hypot(*(trace.true_poses[-1, :2] - start[:2])) < cfg.at_waypoint + 0.1
    length = _travelled(trace)[-1]
    assert abs(length - world.route_length("lap")) < 5.0
    assert len(trace) == pytest.approx(length / (cfg.speed * cfg.dt), abs=1)
    # all landmarks are seen during the lap, a few at every step
    assert set(np.unique(trace.obs[:, 0]).astype(int)) == set(range(50))
    counts = np.diff(trace.obs_offsets)
    assert counts.min() >= 1
    assert 1.5 < counts.mean() < 4.0


def test_paper_lap_visits_inner_loop_then_outer_loop(world: World, trace: Trace) -> None:
    assert trace.true_poses is not None
    xy = trace.true_poses[1:, :2]
    s = _travelled(trace)
    inner = (xy[:, 0] > 7.5) & (xy[:, 0] < 17.5) & (xy[:, 1] > 9.5) & (xy[:, 1] < 27.5)
    outer = (xy[:, 0] < 2.5) | (xy[:, 0] > 22.5) | (xy[:, 1] < 2.5) | (xy[:, 1] > 34.5)
    first_outer = int(np.flatnonzero(outer)[0])
    # the inner loop (46 m) is driven first, the outer loop (114 m) after it
    assert 40.0 < s[first_outer] < 60.0
    assert inner[:first_outer].mean() > 0.85
    assert s[np.flatnonzero(outer)[-1]] - s[first_outer] > 100.0
    # the inner ring's far corridor (y = 26.25) is reached before the outer loop
    assert (xy[:first_outer, 1] > 25.5).any()
    assert (xy[first_outer:, 1] > 34.5).any()


def test_landmarks_are_reobserved_at_both_loop_closures(world: World, trace: Trace) -> None:
    """Loop closure = a landmark seen early in a loop, then not for >= 20 m, then again at its end.

    Inner loop: the ids seen in the first 5 s of the lap (around A) must be seen again within 3 m
    of B after more than 30 m of travel. Outer loop: the ids seen in the first 5 s after the
    robot enters the outer corridor must be seen again within 3 m of C more than 100 m later.
    At least 3 ids and at least half of each early set must close the loop.
    """
    assert trace.true_poses is not None
    xy = trace.true_poses[1:, :2]
    s = _travelled(trace)
    steps = np.arange(len(trace))
    window = round(5.0 / SimConfig().dt)

    def closes(early_steps: np.ndarray, point: str, after: float) -> tuple[set[int], set[int]]:
        early = _ids(trace, early_steps)
        near = steps[(np.hypot(*(xy - world.points[point]).T) < 3.0) & (s > after)]
        again = early & _ids(trace, near)
        closed = set()
        for i in again:
            seen_at = s[np.repeat(steps, np.diff(trace.obs_offsets))[trace.obs[:, 0] == i]]
            if np.diff(np.sort(seen_at)).max() >= 20.0:  # not seen for >= 20 m in between
                closed.add(i)
        return early, closed

    early_b, closed_b = closes(steps[:window], "B", 30.0)
    assert len(closed_b) >= 3 and len(closed_b) >= len(early_b) / 2, (early_b, closed_b)
    outer = (xy[:, 0] < 2.5) | (xy[:, 0] > 22.5) | (xy[:, 1] < 2.5) | (xy[:, 1] > 34.5)
    enter = int(np.flatnonzero(outer)[0])
    early_c, closed_c = closes(steps[enter : enter + window], "C", s[enter] + 100.0)
    assert len(closed_c) >= 3 and len(closed_c) >= len(early_c) / 2, (early_c, closed_c)
    # the two closures are made with different landmarks: inner-ring ids at B, outer-ring at C
    assert closed_b & set(range(32, 46))
    assert closed_c & set(range(0, 32))


# --- determinism -----------------------------------------------------------------------------
def _assert_traces_equal(a: Trace, b: Trace) -> None:
    for name in ("initial_pose", "controls", "dt", "obs", "obs_offsets", "true_poses", "landmarks"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype, name
        assert x.tobytes() == y.tobytes(), name
    assert a.model == b.model
    assert a.meta == b.meta


def test_seeded_determinism_bit_for_bit(world: World, trace: Trace) -> None:
    _assert_traces_equal(simulate(world, seed=0), trace)
    other = simulate("paper", seed=1)
    assert not np.array_equal(other.controls, trace.controls)
    assert not np.array_equal(other.obs[:, 1:], trace.obs[:, 1:])
    # the noise is in what the filter is told, not in the truth (Bailey's convention): the true
    # path and which landmarks are seen when do not depend on the seed
    assert other.true_poses is not None and trace.true_poses is not None
    np.testing.assert_array_equal(other.true_poses, trace.true_poses)
    np.testing.assert_array_equal(other.obs_offsets, trace.obs_offsets)
    np.testing.assert_array_equal(other.obs[:, 0], trace.obs[:, 0])


def test_trace_metadata(world: World, trace: Trace) -> None:
    cfg = SimConfig()
    assert trace.motion_model == "bicycle"
    assert trace.n_landmarks == 50
    np.testing.assert_array_equal(trace.landmarks, world.landmarks)
    assert trace.model["wheelbase"] == cfg.wheelbase
    np.testing.assert_allclose(trace.model["control_cov"], cfg.control_cov)
    np.testing.assert_allclose(trace.model["obs_cov"], cfg.obs_cov)
    assert trace.meta["world"] == "paper"
    assert trace.meta["route"] == "lap"
    assert trace.meta["seed"] == 0
    assert SimConfig.from_dict(trace.meta["config"]) == cfg
    params = trace.filter_params()
    assert params["motion"] == "bicycle" and params["n_landmarks"] == 50
    np.testing.assert_allclose(trace.dt, cfg.dt)


def test_trace_save_load_round_trip(trace: Trace, tmp_path: Path) -> None:
    path = tmp_path / "lap.npz"
    trace.save(path)
    _assert_traces_equal(Trace.load(path), trace)


# --- noise statistics ------------------------------------------------------------------------
def test_observation_noise_matches_config(trace: Trace) -> None:
    """Residuals of the lap's ~4,000 observations against the truth: std within 5 %, mean
    within 4 standard errors of zero."""
    cfg = SimConfig()
    assert trace.true_poses is not None and trace.landmarks is not None
    steps = np.repeat(np.arange(len(trace)), np.diff(trace.obs_offsets))
    ids = trace.obs[:, 0].astype(int)
    poses = trace.true_poses[steps + 1]
    r = np.hypot(*(trace.landmarks[ids] - poses[:, :2]).T)
    b = np.arctan2(*(trace.landmarks[ids] - poses[:, :2]).T[::-1]) - poses[:, 2]
    er = trace.obs[:, 1] - r
    eb = np.angle(np.exp(1j * (trace.obs[:, 2] - b)))
    n = er.size
    assert n > 3000
    for e, sigma in ((er, cfg.sigma_r), (eb, cfg.sigma_b)):
        assert abs(e.mean()) < 4 * sigma / math.sqrt(n)
        assert e.std() == pytest.approx(sigma, rel=0.05)


def test_control_noise_matches_config(world: World) -> None:
    """10,000 steps of a fixed command: reported - applied has the configured mean and std."""
    cfg = SimConfig()
    sim = RobotSim(world, cfg, np.random.default_rng(5), world.start_pose("lap"))
    n = 10000
    err = np.empty((n, 2))
    for k in range(n):
        s = sim.step(np.array([0.0, 0.0]))  # standing still: no collisions, no drift
        err[k] = s.noisy_control - s.applied_control
    sd = np.sqrt(np.diag(cfg.control_cov))
    assert np.all(np.abs(err.mean(axis=0)) < 4 * sd / math.sqrt(n))
    np.testing.assert_allclose(err.std(axis=0), sd, rtol=0.03)
    assert abs(np.corrcoef(err[:, 0], err[:, 1])[0, 1]) < 0.03


def test_noise_switches_and_dead_reckoning(world: World, trace: Trace) -> None:
    exact = simulate(world, seed=0, config=SimConfig(control_noise=False, sensor_noise=False))
    assert exact.true_poses is not None and trace.true_poses is not None
    np.testing.assert_allclose(dead_reckoning(exact), exact.true_poses, atol=1e-9)
    # exact observations are the true range and bearing
    t = 100
    r, b = true_range_bearing(exact.true_poses[t + 1], world.landmarks)
    z = exact.observations(t)
    ids = z[:, 0].astype(int)
    np.testing.assert_allclose(z[:, 1], r[ids], atol=1e-12)
    np.testing.assert_allclose(z[:, 2], b[ids], atol=1e-12)
    # with control noise, dead reckoning drifts away from the truth
    dr = dead_reckoning(trace)
    assert dr.shape == trace.true_poses.shape
    assert np.hypot(*(dr[-1, :2] - trace.true_poses[-1, :2])) > 0.1


def test_observe_every(world: World) -> None:
    tr = simulate(world, seed=3, config=SimConfig(observe_every=3))
    counts = np.diff(tr.obs_offsets)
    steps = np.arange(len(tr))
    assert (counts[(steps + 1) % 3 != 0] == 0).all()
    assert (counts[(steps + 1) % 3 == 0] > 0).all()


def test_unicycle_lap(world: World) -> None:
    cfg = SimConfig(motion="unicycle")
    tr = simulate(world, seed=0, config=cfg)
    assert tr.motion_model == "unicycle"
    assert tr.meta["collisions"] == 0
    np.testing.assert_allclose(tr.model["control_cov"], np.diag([0.05**2, 0.052**2]))
    assert tr.true_poses is not None
    assert np.hypot(*(tr.true_poses[-1, :2] - tr.true_poses[0, :2])) < 1.0
    exact = simulate(world, seed=0, config=replace(cfg, control_noise=False))
    assert exact.true_poses is not None
    np.testing.assert_allclose(dead_reckoning(exact), exact.true_poses, atol=1e-9)


# --- robot and follower ----------------------------------------------------------------------
def test_robot_clips_commands(world: World) -> None:
    cfg = SimConfig()
    sim = RobotSim(world, cfg, np.random.default_rng(0), world.start_pose("lap"))
    s = sim.step(np.array([5.0, 1.0]))
    assert s.applied_control[0] == cfg.max_speed
    # the steering actuator moves at most max_steer_rate * dt per step, up to max_steer
    assert s.applied_control[1] == pytest.approx(cfg.max_steer_rate * cfg.dt)
    for _ in range(20):
        s = sim.step(np.array([0.0, 1.0]))
    assert s.applied_control[1] == pytest.approx(cfg.max_steer)
    s = sim.step(np.array([-9.0, -1.0]))
    assert s.applied_control[0] == -cfg.max_speed
    with pytest.raises(ValueError, match="finite"):
        sim.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        sim.step(np.zeros(3))
    with pytest.raises(TypeError, match="Generator"):
        RobotSim(world, cfg, 0, world.start_pose("lap"))  # type: ignore[arg-type]


def test_robot_driving_into_a_wall_collides(world: World) -> None:
    # start at A heading south, straight into the inner ring's bottom wall (y = 9.5)
    sim = RobotSim(
        world, SimConfig(), np.random.default_rng(0), np.array([9.0, 10.72, -math.pi / 2])
    )
    hits = [sim.step(np.array([1.0, 0.0])).collided for _ in range(20)]
    first = hits.index(True)
    # after k steps y = 10.72 - 0.1 k; within the 0.25 m radius of the wall (y < 9.75) at k = 10
    assert first == 9
    assert not any(hits[:first])


def test_robot_crossing_a_thin_wall_in_one_step_collides() -> None:
    w = World(
        name="t",
        bounds=(-5.0, 5.0, -5.0, 5.0),
        walls=np.array([[0.5, -1.0, 0.5, 1.0]]),
        landmarks=np.array([[3.0, 0.0]]),
        routes={"r": np.array([[-1.0, 0.0], [-0.5, 0.0]])},
    )
    cfg = SimConfig(dt=1.0, max_speed=2.0, speed=2.0, robot_radius=0.0)
    sim = RobotSim(w, cfg, np.random.default_rng(0), np.array([-0.4, 0.0, 0.0]))
    s = sim.step(np.array([2.0, 0.0]))  # from x = -0.4 to 1.6 through the wall at 0.5
    assert s.collided


def test_follower_reaches_waypoints(world: World) -> None:
    cfg = SimConfig()
    fol = WaypointFollower(np.array([[3.0, 0.0], [3.0, 3.0]]), cfg)
    pose = np.zeros(3)
    from filters.motion import step as motion_step

    for _ in range(200):
        u = fol.command(pose, cfg.dt)
        if fol.done:
            break
        assert abs(u[1]) <= cfg.max_steer + 1e-12
        pose = motion_step("bicycle", pose, u, cfg.dt, cfg.wheelbase)
    assert fol.done
    assert np.hypot(pose[0] - 3.0, pose[1] - 3.0) < cfg.at_waypoint
    np.testing.assert_array_equal(fol.command(pose)[0], 0.0)  # stopped after the last one


def test_simulate_gives_up_when_the_route_cannot_be_finished(world: World) -> None:
    with pytest.raises(RuntimeError, match="did not finish"):
        simulate(world, seed=0, config=SimConfig(max_steps=100))


# --- validation ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"motion": "tank"}, "motion: unknown model 'tank'; valid: bicycle, unicycle"),
        ({"dt": 0.0}, "dt: expected a finite number > 0"),
        ({"sigma_r": -1.0}, "sigma_r: expected a finite number >= 0"),
        ({"fov": 7.0}, "fov"),
        ({"observe_every": 0}, "observe_every"),
        ({"speed": 2.0}, "speed: 2.0 exceeds max_speed"),
        ({"min_range": 7.0}, "min_range"),
        ({"max_steps": 0}, "max_steps"),
        ({"max_speed": True}, "max_speed: expected a finite number > 0, got True"),
        ({"sigma_v": False}, "sigma_v: expected a finite number >= 0, got False"),
        ({"p_detect": True}, "p_detect: expected a probability"),
    ],
)
def test_bad_sim_config(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        SimConfig(**kwargs)


def test_sim_config_from_dict_rejects_unknown_keys() -> None:
    with pytest.raises(ValueError, match="unknown SimConfig field"):
        SimConfig.from_dict({"speeed": 1.0})


def test_simulate_bad_arguments(world: World) -> None:
    with pytest.raises(ValueError, match="unknown route"):
        simulate(world, route="nope")
    with pytest.raises(ValueError, match="seed"):
        simulate(world, seed=-1)
    with pytest.raises(ValueError, match="unknown world"):
        simulate("atlantis")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"motion_model": "car"}, "motion_model"),
        ({"controls": np.full((3, 2), np.nan)}, "controls: NaN"),
        ({"controls": np.zeros((3, 3))}, r"controls: expected shape \(n, 2\)"),
        ({"dt": np.array([0.1, -0.1, 0.1])}, "dt: negative"),
        ({"dt": np.zeros(2)}, "dt: expected 3 entries"),
        ({"obs_offsets": np.array([0, 2, 1, 2])}, "obs_offsets: must be non-decreasing"),
        ({"obs_offsets": np.array([0, 1, 1, 1])}, "obs_offsets: must start at 0 and end"),
        ({"obs_offsets": np.array([0.0, 1, 1, 2])}, "obs_offsets: expected an integer array"),
        (
            {"obs": np.array([[0.0, 1.0, 0.0], [5.0, 1.0, 0.0]])},
            r"obs: landmark ids must be in \[0, 2\)",
        ),
        ({"obs": np.array([[0.5, 1.0, 0.0], [1.0, 1.0, 0.0]])}, "obs: landmark ids .* integers"),
        ({"obs": np.array([[0.0, -1.0, 0.0], [1.0, 1.0, 0.0]])}, "obs: negative range"),
        ({"true_poses": np.zeros((3, 3))}, r"true_poses: expected shape \(4, 3\)"),
        (
            {"landmarks": np.array([[0.0, np.nan], [1.0, 1.0]])},
            "landmarks: infinite value or partly-NaN",
        ),
        ({"n_landmarks": -1}, "n_landmarks"),
        ({"initial_pose": np.zeros(2)}, "initial_pose"),
    ],
)
def test_trace_validation(change: dict, message: str) -> None:
    good: dict[str, Any] = {
        "motion_model": "bicycle",
        "initial_pose": np.zeros(3),
        "controls": np.zeros((3, 2)),
        "dt": np.full(3, 0.1),
        "obs": np.array([[0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]),
        "obs_offsets": np.array([0, 1, 1, 2]),
        "n_landmarks": 2,
        "true_poses": np.zeros((4, 3)),
        "landmarks": np.array([[np.nan, np.nan], [1.0, 1.0]]),  # whole-NaN row: unknown
    }
    Trace(**good)
    with pytest.raises(ValueError, match=message):
        Trace(**{**good, **change})
