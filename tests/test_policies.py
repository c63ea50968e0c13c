"""Scripted policies: SB3 predict signature, batching, the autopilot's lap of the paper world."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import grr_env  # noqa: F401  (registers GRRSlam-v0)
from agents.policies import RandomPolicy, WaypointAutopilot
from grr_env.env import GRRSlamEnv
from grr_env.simulate import WaypointFollower

ENV_ID = "GRRSlam-v0"


def batched(obs: dict[str, np.ndarray], n: int) -> dict[str, np.ndarray]:
    return {k: np.stack([v] * n) for k, v in obs.items()}


# ------------------------------------------------------------------------------ random policy
def test_random_policy_single_and_batched() -> None:
    env = GRRSlamEnv(n_particles=5)
    obs, _ = env.reset(seed=0)
    policy = RandomPolicy(env, seed=1)
    a, state = policy.predict(obs)
    assert state is None
    assert a.shape == (2,) and a.dtype == np.float32 and a in env.action_space
    b, _ = policy.predict(batched(obs, 4), episode_start=np.ones(4, bool))
    assert b.shape == (4, 2) and np.all(np.abs(b) <= 1)
    # its own generator: one seed, one action sequence
    a1 = [RandomPolicy(env, seed=3).predict(obs)[0] for _ in range(2)]
    np.testing.assert_array_equal(a1[0], a1[1])
    seq = RandomPolicy(env, seed=3)
    assert not np.array_equal(seq.predict(obs)[0], seq.predict(obs)[0])


def test_random_policy_from_a_space_and_bad_input() -> None:
    policy = RandomPolicy(gym.spaces.Box(-1, 1, (2,), np.float32), seed=0)
    assert policy.predict({"pose": np.zeros((3, 3))})[0].shape == (3, 2)
    with pytest.raises(TypeError, match="Box"):
        RandomPolicy(gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="dimensions"):
        policy.predict({"pose": np.zeros((2, 2, 3))})


# ------------------------------------------------------------------------------ autopilot
def test_autopilot_steers_like_the_follower_from_the_estimate() -> None:
    env = GRRSlamEnv()
    obs, _ = env.reset(seed=0)
    pilot = WaypointAutopilot.from_env(env)
    spec = env.drive_spec()
    follower = WaypointFollower(spec.waypoints, spec.sim)
    for _ in range(60):
        action, state = pilot.predict(obs)
        assert state is None and action.shape == (2,) and action in env.action_space
        cmd = follower.command(obs["pose"].astype(np.float64), spec.sim.dt)
        np.testing.assert_allclose(spec.action_to_command(action), cmd, atol=1e-6)
        obs, *_ = env.step(action)


def test_action_command_round_trip() -> None:
    spec = GRRSlamEnv().drive_spec()
    a = np.array([[-1.0, -1.0], [0.0, 0.5], [1.0, 1.0]], dtype=np.float32)
    cmd = spec.action_to_command(a)
    np.testing.assert_allclose(cmd[:, 0], [0.0, 0.5, 1.0])  # [0, max_speed]
    np.testing.assert_allclose(cmd[:, 1], a[:, 1] * spec.sim.max_steer)
    np.testing.assert_allclose(spec.command_to_action(cmd), a, atol=1e-6)
    rev = GRRSlamEnv(config={"reverse": True}).drive_spec()
    np.testing.assert_allclose(rev.action_to_command(a)[:, 0], [-1.0, 0.0, 1.0])


def test_autopilot_batches_and_restarts_per_env() -> None:
    env = GRRSlamEnv()
    obs, _ = env.reset(seed=0)
    pilot = WaypointAutopilot.from_env(env)
    single = WaypointAutopilot.from_env(env)
    for _ in range(30):
        a, _ = single.predict(obs)
        obs, *_ = env.step(a)
    both = batched(obs, 2)
    fresh = WaypointAutopilot.from_env(env).predict(obs)[0]
    # env 0 continues its route, env 1 starts over: same as a fresh single autopilot
    pilot.predict(batched(obs, 2))  # creates two followers
    for _ in range(29):
        pilot.predict(both)
    out, _ = pilot.predict(both, episode_start=np.array([False, True]))
    np.testing.assert_array_equal(out[1], fresh)
    pilot.reset()
    np.testing.assert_array_equal(pilot.predict(obs)[0], fresh)


def test_autopilot_bad_input() -> None:
    env = GRRSlamEnv()
    pilot = WaypointAutopilot.from_env(env)
    with pytest.raises(ValueError, match="pose"):
        pilot.predict(np.zeros(3))
    with pytest.raises(ValueError, match="pose"):
        pilot.predict({"pose": np.zeros(4)})
    with pytest.raises(ValueError, match="pose_source"):
        WaypointAutopilot.from_env(env, pose_source="oracle")
    with pytest.raises(TypeError, match="GRRSlam"):
        WaypointAutopilot.from_env(gym.make("CartPole-v1"))

    class FakeAsync:  # a sub-process vector env: no local envs to read the truth from
        num_envs = 2

        def call(self, name: str) -> tuple[Any, ...]:
            return (env.drive_spec(), env.drive_spec())

    WaypointAutopilot.from_env(FakeAsync())  # belief: fine
    with pytest.raises(ValueError, match="in-process"):
        WaypointAutopilot.from_env(FakeAsync(), pose_source="truth")


def test_autopilot_from_vector_envs() -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    envs = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync", n_particles=5)
    pilot = WaypointAutopilot.from_env(envs, pose_source="truth")
    obs, _ = envs.reset(seed=0)
    actions, _ = pilot.predict(obs)
    assert actions.shape == (2, 2)
    envs.close()
    vec = DummyVecEnv([lambda: gym.make(ENV_ID, n_particles=5)] * 2)
    pilot = WaypointAutopilot.from_env(vec)
    actions, _ = pilot.predict(vec.reset())
    assert actions.shape == (2, 2)


def test_sb3_evaluate_policy_accepts_the_scripted_policies() -> None:
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import DummyVecEnv

    vec = DummyVecEnv([lambda: gym.make(ENV_ID, n_particles=5, config={"max_steps": 40})])
    for policy in (WaypointAutopilot.from_env(vec), RandomPolicy(vec, seed=0)):
        mean, std = evaluate_policy(policy, vec, n_eval_episodes=2, warn=False)  # type: ignore[arg-type]
        assert np.isfinite(mean) and np.isfinite(std)


# ------------------------------------------------------------------------------ the lap
def _lap(
    env: GRRSlamEnv, pilot: WaypointAutopilot, seed: int
) -> tuple[list[dict[str, Any]], list[set[int]]]:
    obs, info = env.reset(seed=seed)
    pilot.reset()
    infos, observed = [info], [set()]
    while True:
        obs, _, term, trunc, info = env.step(pilot.predict(obs)[0])
        step = env.last_sim_step
        assert step is not None
        infos.append(info)
        observed.append(set(step.observations[:, 0].astype(int).tolist()))
        if term or trunc:
            return infos, observed


def test_truth_driven_autopilot_laps_the_paper_world_and_closes_both_loops() -> None:
    env = GRRSlamEnv(resampler="grr")
    pilot = WaypointAutopilot.from_env(env, pose_source="truth")
    infos, observed = _lap(env, pilot, seed=0)
    assert not any(i["collided"] for i in infos)
    assert infos[-1]["step"] == env.max_steps  # truncated, never terminated
    assert infos[-1]["n_seen"] == env.world.n_landmarks
    assert pilot._followers[0].done  # reached the route's end before the step limit
    # loop closures: near B (inner loop) and near C (outer loop) the robot re-observes
    # landmarks it first observed long before
    poses = np.array([i["true_pose"] for i in infos])
    first_seen: dict[int, int] = {}
    for t, ids in enumerate(observed):
        for j in ids:
            first_seen.setdefault(j, t)
    for name in ("B", "C"):
        point = env.world.points[name]
        near = np.flatnonzero(np.hypot(*(poses[:, :2] - point).T) < 2.0)
        late = near[near > 400]  # the closing pass, not the first one
        assert late.size, name
        reobserved = {j for t in late for j in observed[t] if t - first_seen[j] > 300}
        assert len(reobserved) >= 2, name


def test_belief_driven_autopilot_laps_the_paper_world_with_exact_sensing() -> None:
    """The honest autopilot steers from the estimate; with exact odometry and measurements
    (the filter still assumes its noise model) the estimate stays within its 1 m clearance
    of the corridor walls, and the autopilot completes the lap. With the default noise the
    estimate's error can exceed that clearance: the autopilot is as good as the belief."""
    env = GRRSlamEnv(config={"sim": {"control_noise": False, "sensor_noise": False}})
    pilot = WaypointAutopilot.from_env(env)
    infos, _ = _lap(env, pilot, seed=0)
    assert not any(i["collided"] for i in infos)
    assert infos[-1]["n_seen"] == env.world.n_landmarks
    assert pilot._followers[0].done


def test_autopilot_built_from_a_wrapped_env_drives_like_from_env() -> None:
    from agents.observations import WallRanges

    wrapped = WallRanges(gym.make(ENV_ID, n_particles=5), n_rays=4)
    obs, _ = wrapped.reset(seed=0)
    direct = WaypointAutopilot(wrapped)
    reference = WaypointAutopilot.from_env(wrapped)
    truth = WaypointAutopilot(wrapped, pose_source="truth")
    assert truth._envs == [wrapped.unwrapped]
    for _ in range(30):
        a, _ = direct.predict(obs)
        np.testing.assert_array_equal(a, reference.predict(obs)[0])
        obs, *_ = wrapped.step(a)
    with pytest.raises(TypeError, match="or a GRRSlam-v0 env"):
        WaypointAutopilot(42)
    with pytest.raises(TypeError, match="not a GRRSlam-v0 env"):
        WaypointAutopilot(gym.make("CartPole-v1"))
