"""GRRSlam-v0: API conformance, seeding, paired worlds, input validation, spaces, vector envs."""

from __future__ import annotations

import copy
import functools
import json
import math
import warnings
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.utils.env_checker import data_equivalence
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import filters
import grr_env
from agents.policies import RandomPolicy
from grr_env.env import OBS_KEYS, REWARD_TERMS, GRRSlamEnv, default_config
from grr_env.sensor import visible

ENV_ID = "GRRSlam-v0"
FILTERS = ("fastslam1", "fastslam2")
RESAMPLERS = tuple(filters.available_resamplers())


def make(**kwargs: Any) -> gym.Env[Any, Any]:
    return gym.make(ENV_ID, **kwargs)


def rollout(
    env: gym.Env[Any, Any], seed: int, actions: np.ndarray
) -> list[tuple[Any, float, bool, bool, dict[str, Any]]]:
    """Reset with ``seed`` and apply ``actions`` until the episode ends."""
    obs, info = env.reset(seed=seed)
    out: list[tuple[Any, float, bool, bool, dict[str, Any]]] = [(obs, 0.0, False, False, info)]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, float(r), term, trunc, info))
        if term or trunc:
            break
    return out


# ------------------------------------------------------------------------------ registration
def test_registered_on_import_and_by_module_prefix() -> None:
    assert ENV_ID in gym.registry
    grr_env.register_envs()  # idempotent
    env = gym.make("grr_env:GRRSlam-v0")
    assert isinstance(env.unwrapped, GRRSlamEnv)
    assert env.spec is not None and env.spec.id == ENV_ID
    env.close()


def test_lazy_reexports() -> None:
    assert grr_env.GRRSlamEnv is GRRSlamEnv
    assert callable(grr_env.load_world) and callable(grr_env.simulate.simulate)
    assert grr_env.Trace.__name__ == "Trace"
    with pytest.raises(AttributeError):
        _ = grr_env.no_such_name


# ------------------------------------------------------------------------------ checkers
@pytest.mark.parametrize("filter_name", FILTERS)
@pytest.mark.parametrize("resampler", RESAMPLERS)
def test_gymnasium_check_env_without_warnings(filter_name: str, resampler: str) -> None:
    env = make(filter=filter_name, resampler=resampler, n_particles=20)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)  # renders both modes too (human is headless: a no-op)
    env.close()


@pytest.mark.parametrize("filter_name", FILTERS)
@pytest.mark.parametrize("resampler", RESAMPLERS)
def test_sb3_check_env_without_warnings(filter_name: str, resampler: str) -> None:
    env = GRRSlamEnv(filter=filter_name, resampler=resampler, n_particles=20)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env, warn=True)


# ------------------------------------------------------------------------------ seeding
def test_one_seed_one_episode_bit_for_bit() -> None:
    actions = RandomPolicy(gym.spaces.Box(-1, 1, (2,), np.float32), seed=3)
    acts = np.stack([actions.predict({"pose": np.zeros(3)})[0] for _ in range(400)])
    acts[:, 0] = 0.2  # slow: a long episode before any collision
    env_a, env_b = make(), make()
    run_a = rollout(env_a, 11, acts)
    run_b = rollout(env_b, 11, acts)
    run_c = rollout(env_a, 11, acts)  # the same env reset again with the seed
    assert len(run_a) > 100
    for run in (run_b, run_c):
        assert len(run) == len(run_a)
        for x, y in zip(run_a, run, strict=True):
            assert data_equivalence(x, y, exact=True)
    # another seed: other noise, so another belief (the true path follows the actions alone:
    # the robot executes the applied control exactly, Bailey's convention)
    run_d = rollout(env_b, 12, acts)
    assert not np.array_equal(run_d[50][0]["pose"], run_a[50][0]["pose"])


@pytest.mark.parametrize(
    ("first", "second"),
    [(("fastslam2", "rsr"), ("fastslam2", "grr")), (("fastslam2", "grr"), ("fastslam1", "rsr"))],
)
def test_filters_see_identical_worlds(first: tuple[str, str], second: tuple[str, str]) -> None:
    """Same seed + same actions: identical true trajectory, noisy controls and measurements."""
    rng = np.random.default_rng(5)
    acts = np.column_stack([np.full(300, 0.0), rng.uniform(-0.3, 0.3, 300)]).astype(np.float32)
    env_a = GRRSlamEnv(filter=first[0], resampler=first[1])
    env_b = GRRSlamEnv(filter=second[0], resampler=second[1])
    env_a.reset(seed=21)
    env_b.reset(seed=21)
    beliefs_differ = False
    n_obs = 0
    for a in acts:
        _, _, term_a, _, info_a = env_a.step(a)
        _, _, term_b, _, info_b = env_b.step(a)
        sa, sb = env_a.last_sim_step, env_b.last_sim_step
        assert sa is not None and sb is not None
        np.testing.assert_array_equal(info_a["true_pose"], info_b["true_pose"])
        np.testing.assert_array_equal(sa.noisy_control, sb.noisy_control)
        np.testing.assert_array_equal(sa.observations, sb.observations)
        assert term_a == term_b
        n_obs += sa.observations.shape[0]
        beliefs_differ |= not np.array_equal(env_a.belief.pose_mean, env_b.belief.pose_mean)
        if term_a:
            break
    assert n_obs > 100
    if first[0] != second[0]:
        # FastSLAM 1.0 and 2.0 draw differently: the world stayed the same regardless (RSR and
        # GRR may coincide: GRR *is* RSR on steps where no group qualifies)
        assert beliefs_differ


def test_filter_seed_comes_from_the_reset_seed() -> None:
    env = GRRSlamEnv()
    env.reset(seed=1)
    s1 = env.filter.rng.bit_generator.state
    env.reset(seed=1)
    assert env.filter.rng.bit_generator.state == s1
    env.reset(seed=2)
    assert env.filter.rng.bit_generator.state != s1


# ------------------------------------------------------------------------------ spaces
def test_spaces_and_keys() -> None:
    env = GRRSlamEnv()
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert set(env.observation_space.spaces) == set(OBS_KEYS)
    f = env.world.n_landmarks
    shapes = {k: s.shape for k, s in env.observation_space.spaces.items()}
    assert shapes == {
        "pose": (3,),
        "pose_std": (3,),
        "pose_corr": (3,),
        "landmarks": (2 * f,),
        "landmark_std": (2 * f,),
        "landmark_corr": (f,),
        "landmark_seen": (f,),
        "ess": (1,),
    }
    for space in env.observation_space.spaces.values():
        assert space.dtype == np.float32
        assert np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))


def test_observation_is_the_belief_in_the_robot_frame() -> None:
    env = GRRSlamEnv()
    env.reset(seed=0)
    for _ in range(40):
        obs, *_ = env.step(np.array([1.0, 0.0], dtype=np.float32))
    b = env.belief
    np.testing.assert_allclose(obs["pose"], b.pose_mean, rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(obs["pose_std"], np.sqrt(np.diag(b.pose_cov)), rtol=1e-5, atol=1e-8)
    seen = b.seen
    assert seen.any() and not seen.all()
    np.testing.assert_array_equal(obs["landmark_seen"], seen.astype(np.float32))
    th = b.pose_mean[2]
    rot = np.array([[np.cos(th), np.sin(th)], [-np.sin(th), np.cos(th)]])  # world -> robot
    rel = (b.landmark_means[seen] - b.pose_mean[:2]) @ rot.T
    got = obs["landmarks"].reshape(-1, 2)
    np.testing.assert_allclose(got[seen], rel, rtol=1e-5, atol=1e-4)
    assert np.all(got[~seen] == 0)
    cov_r = rot @ b.landmark_covs[seen] @ rot.T
    std = obs["landmark_std"].reshape(-1, 2)[seen]
    np.testing.assert_allclose(std[:, 0] ** 2, cov_r[:, 0, 0], rtol=1e-4, atol=1e-9)
    np.testing.assert_allclose(std[:, 1] ** 2, cov_r[:, 1, 1], rtol=1e-4, atol=1e-9)
    corr = cov_r[:, 0, 1] / np.sqrt(cov_r[:, 0, 0] * cov_r[:, 1, 1])
    np.testing.assert_allclose(obs["landmark_corr"][seen], corr, atol=1e-4)
    assert obs["ess"][0] == pytest.approx(b.ess / b.n_particles, rel=1e-6)


def test_observation_is_a_function_of_the_filter_inputs_alone() -> None:
    """Replaying the noisy controls and measurements into a copy of the filter (same generator
    state) reproduces the observation: nothing else — no ground truth — enters it."""
    env = GRRSlamEnv()
    env.reset(seed=2)
    pristine = copy.deepcopy(env.filter)
    obs = None
    for t in range(120):
        obs, _, terminated, truncated, _ = env.step(
            np.array([1.0, 0.2 * math.sin(t / 15)], np.float32)
        )
        s = env.last_sim_step
        assert s is not None
        pristine.step(s.noisy_control, s.observations, env.sim_config.dt)
        if terminated or truncated:
            break
    assert obs is not None and t > 20
    replayed = env.belief_observation(pristine.belief())
    assert data_equivalence(obs, replayed, exact=True)


# ------------------------------------------------------------------------------ reward and info
def test_reward_is_the_weighted_sum_of_reported_terms() -> None:
    weights = {
        "discovery": 2.0,
        "map_information": 0.5,
        "pose_information": 0.25,
        "accuracy": 0.1,
        "collision": -3.0,
        "step": -0.01,
    }
    env = GRRSlamEnv(config={"reward": weights})
    env.reset(seed=4)
    discovered = 0.0
    for t in range(300):
        _, r, term, trunc, info = env.step(np.array([1.0, 0.3 * math.sin(t / 20)], np.float32))
        terms = info["reward_terms"]
        assert set(terms) == set(REWARD_TERMS)
        assert r == pytest.approx(sum(weights[k] * terms[k] for k in REWARD_TERMS), abs=1e-12)
        discovered += terms["discovery"]
        assert terms["step"] == 1.0
        assert 0.0 < terms["accuracy"] <= 1.0
        assert terms["accuracy"] == pytest.approx(math.exp(-info["pose_error"] / 0.5))
        if term or trunc:
            break
    assert discovered == info["n_seen"]


def test_info_contents() -> None:
    env = GRRSlamEnv(resampler="grr")
    _, info0 = env.reset(seed=0)
    keys = {
        "true_pose",
        "pose_error",
        "heading_error",
        "map_error",
        "n_seen",
        "n_observed",
        "ess",
        "distinct",
        "resampled",
        "grr_selected",
        "eep",
        "weights_reset",
        "collided",
        "command",
        "step",
        "reward_terms",
    }
    assert set(info0) == keys
    assert info0["step"] == 0 and info0["n_seen"] == 0 and info0["map_error"] == 0.0
    selected = 0
    policy = RandomPolicy(env, seed=0)
    obs = None
    for t in range(300):
        obs, _, term, _, info = env.step(
            np.array([1.0, 0.4 * math.sin(t / 10)], np.float32)
            if t < 40
            else policy.predict(obs)[0]
        )
        assert set(info) == keys
        assert info["true_pose"].shape == (3,)
        assert 1 <= info["distinct"] <= 50
        assert info["eep"] >= 0.0
        if t == 39:
            assert info["map_error"] > 0.0 and info["n_seen"] > 0
        selected += info["grr_selected"]
        if term:
            obs, _ = env.reset()
    assert selected > 0  # GRR selected particles at some steps
    rsr = GRRSlamEnv(resampler="rsr")
    rsr.reset(seed=0)
    for _ in range(50):
        _, _, _, _, info = rsr.step(np.array([1.0, 0.0], np.float32))
        assert info["grr_selected"] == 0


def test_collision_terminates_and_max_steps_truncates() -> None:
    env = GRRSlamEnv(config={"max_steps": 1000})
    env.reset(seed=0)
    for _ in range(1000):  # full left lock: the robot turns into the corridor wall
        _, r, term, trunc, info = env.step(np.array([1.0, 1.0], np.float32))
        if term or trunc:
            break
    assert term and not trunc and info["collided"]
    assert info["reward_terms"]["collision"] == 1.0 and r < -5

    env = GRRSlamEnv(config={"max_steps": 7})
    env.reset(seed=0)
    flags = [env.step(np.array([-1.0, 0.0], np.float32))[2:4] for _ in range(7)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])


def test_default_max_steps_is_about_one_lap() -> None:
    env = GRRSlamEnv()
    sim = env.sim_config
    lap_steps = env.world.route_length("lap") / (sim.speed * sim.dt)
    assert lap_steps < env.max_steps <= 1.2 * lap_steps


def test_out_of_bounds_actions_are_clipped() -> None:
    env_a, env_b = GRRSlamEnv(), GRRSlamEnv()
    env_a.reset(seed=9)
    env_b.reset(seed=9)
    for big, unit in (([5.0, -7.0], [1.0, -1.0]), ([-3.0, 2.0], [-1.0, 1.0])):
        out_a = env_a.step(np.array(big))
        out_b = env_b.step(np.array(unit, dtype=np.float32))
        assert data_equivalence(out_a, out_b, exact=True)


def test_landmark_behind_a_wall_is_not_observed() -> None:
    env = GRRSlamEnv(config={"sim": {"observe_every": 1}})
    world = env.world
    # facing north from the inner ring's bottom corridor: landmarks in the room beyond the
    # corridor's north wall are in range and field of view but occluded
    start = np.array([12.5, 10.75, math.pi / 2])
    env.reset(seed=0, options={"start_pose": start})
    _, _, _, _, info = env.step(np.array([-1.0, 0.0], np.float32))
    step = env.last_sim_step
    assert step is not None
    seen_ids = set(step.observations[:, 0].astype(int).tolist())
    cfg = env.sim_config
    d = world.landmarks - info["true_pose"][:2]
    rng_ = np.hypot(d[:, 0], d[:, 1])
    bearing = np.arctan2(d[:, 1], d[:, 0]) - info["true_pose"][2]
    bearing = (bearing + np.pi) % (2 * np.pi) - np.pi
    in_cone = (rng_ <= cfg.max_range) & (rng_ >= cfg.min_range) & (np.abs(bearing) <= cfg.fov / 2)
    occluded = in_cone & ~visible(info["true_pose"], world, cfg)
    assert occluded.any()
    assert not (set(np.flatnonzero(occluded).tolist()) & seen_ids)
    assert seen_ids == set(np.flatnonzero(in_cone & ~occluded).tolist())


# ------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize(
    "action",
    [[np.nan, 0.0], [0.0, np.inf], [1.0, -np.inf]],
)
def test_non_finite_action_raises(action: list[float]) -> None:
    env = GRRSlamEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array(action, dtype=np.float32))


@pytest.mark.parametrize("action", [[0.0], [0.0, 0.0, 0.0], [[0.0, 0.0]], 0.5])
def test_wrongly_shaped_action_raises(action: Any) -> None:
    env = GRRSlamEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        env.step(np.asarray(action, dtype=np.float32))


def test_step_before_reset_raises() -> None:
    with pytest.raises(RuntimeError, match="reset"):
        GRRSlamEnv().step(np.zeros(2, np.float32))


def test_unknown_names_list_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="fastslam2"):
        make(filter="fastslam3")
    with pytest.raises(ValueError, match=r"rsr.*|grr"):
        make(resampler="no-such-scheme")
    with pytest.raises(ValueError, match="paper"):
        make(world="no_such_world")
    with pytest.raises(ValueError, match="lap"):
        make(route="no_such_route")
    with pytest.raises(ValueError, match="rgb_array"):
        GRRSlamEnv(render_mode="video")


def test_unknown_resampler_message_lists_every_scheme() -> None:
    with pytest.raises(ValueError) as exc:
        GRRSlamEnv(resampler="no-such-scheme")
    for name in RESAMPLERS:
        assert name in str(exc.value)


def test_malformed_world_file_names_the_field(tmp_path: Path) -> None:
    data = GRRSlamEnv().world.to_dict()
    data["walls"][3] = [1.0, 2.0, 3.0]
    path = tmp_path / "broken.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=r"walls\[3\]"):
        GRRSlamEnv(world=str(path))
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="JSON"):
        GRRSlamEnv(world=str(bad))


def test_world_file_loads(tmp_path: Path) -> None:
    path = tmp_path / "copy.json"
    GRRSlamEnv().world.to_json(path)
    env = GRRSlamEnv(world=str(path))
    obs, _ = env.reset(seed=0)
    assert obs in env.observation_space


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="no_such_key"):
        GRRSlamEnv(config={"no_such_key": 1})
    with pytest.raises(ValueError, match="sparkle"):
        GRRSlamEnv(config={"reward": {"sparkle": 1.0}})
    with pytest.raises(ValueError, match="max_speeed"):
        GRRSlamEnv(config={"sim": {"max_speeed": 2.0}})
    with pytest.raises(ValueError, match="n_particles"):
        GRRSlamEnv(config={"filter_params": {"n_particles": 3}})
    with pytest.raises(ValueError, match="max_steps"):
        GRRSlamEnv(config={"max_steps": 0})
    with pytest.raises(ValueError, match="accuracy"):
        GRRSlamEnv(config={"reward": {"accuracy": float("nan")}})
    with pytest.raises(ValueError, match="start_pose"):
        GRRSlamEnv().reset(options={"start_pose": [1.0, 2.0]})
    with pytest.raises(ValueError, match="teleport"):
        GRRSlamEnv().reset(options={"teleport": True})


def test_default_config_is_fresh_and_merged_key_by_key() -> None:
    a = default_config()
    a["reward"]["discovery"] = 99.0
    assert default_config()["reward"]["discovery"] == 1.0
    env = GRRSlamEnv(config={"reward": {"accuracy": 0.5}, "sim": {"max_range": 4.0}})
    assert env.config["reward"]["accuracy"] == 0.5
    assert env.config["reward"]["discovery"] == 1.0
    assert env.sim_config.max_range == 4.0 and env.sim_config.dt == 0.1


def test_random_world_resets_draw_new_worlds() -> None:
    env = GRRSlamEnv(world="random", n_particles=10)
    obs_a, _ = env.reset(seed=0)
    world_a = env.world
    assert obs_a in env.observation_space
    env.reset(seed=1)
    assert env.world != world_a
    env.reset(seed=0)
    assert env.world == world_a
    for _ in range(30):
        obs, *_ = env.step(env.action_space.sample())
        assert obs in env.observation_space


# ------------------------------------------------------------------------------ long random run
def _psd(cov: np.ndarray, tol: float = 1e-9) -> bool:
    sym = np.allclose(cov, np.swapaxes(cov, -1, -2), rtol=0, atol=1e-12)
    eig = np.linalg.eigvalsh(0.5 * (cov + np.swapaxes(cov, -1, -2)))
    scale = np.maximum(np.abs(eig).max(axis=-1, keepdims=True), 1e-300)
    return bool(sym and np.all(eig >= -tol * scale))


def test_ten_thousand_random_steps_stay_in_the_spaces() -> None:
    """10,000 random actions over several seeds and both main resamplers (N = 8)."""
    total = 0
    envs = [GRRSlamEnv(resampler=r, n_particles=8) for r in ("rsr", "grr")]
    seed = 0
    while total < 10_000:
        env = envs[seed % 2]
        policy = RandomPolicy(env, seed=seed)
        obs, _ = env.reset(seed=seed)
        assert obs in env.observation_space
        done = False
        while not done and total < 10_000:
            obs, r, term, trunc, _ = env.step(policy.predict(obs)[0])
            total += 1
            done = term or trunc
            assert math.isfinite(float(r))
            for key, space in env.observation_space.spaces.items():
                assert np.all(np.isfinite(obs[key])), key
                assert space.contains(obs[key]), key
            b = env.belief
            assert _psd(b.pose_cov)
            if b.seen.any():
                assert _psd(b.landmark_covs[b.seen])
        seed += 1
    assert seed > 2  # several episodes (random driving crashes)


# ------------------------------------------------------------------------------ vector envs
def test_make_vec_async() -> None:
    envs = gym.make_vec(
        ENV_ID,
        num_envs=2,
        vectorization_mode="async",
        vector_kwargs={"context": "forkserver"},
        n_particles=10,
    )
    try:
        obs, info = envs.reset(seed=[3, 4])
        assert obs in envs.observation_space
        single = GRRSlamEnv(n_particles=10)
        obs3, _ = single.reset(seed=3)
        for key in OBS_KEYS:
            np.testing.assert_array_equal(obs[key][0], obs3[key])
        acts = np.array([[1.0, 0.1], [0.5, -0.1]], dtype=np.float32)
        for _ in range(5):
            obs, rew, _, _, info = envs.step(acts)
            single_out = single.step(acts[0])
        assert obs in envs.observation_space and rew.shape == (2,)
        np.testing.assert_array_equal(info["true_pose"][0], single_out[4]["true_pose"])
    finally:
        envs.close()


def test_sb3_subproc_vec_env() -> None:
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # a partial of gym.make pickles by reference: the workers import gymnasium and grr_env,
    # not this test module
    make_env = functools.partial(gym.make, "grr_env:GRRSlam-v0", n_particles=10)
    vec = SubprocVecEnv([make_env, make_env], start_method="forkserver")
    try:
        vec.seed(7)
        obs = vec.reset()
        assert set(obs) == set(OBS_KEYS) and obs["pose"].shape == (2, 3)
        for _ in range(5):
            obs, rew, _, infos = vec.step(np.zeros((2, 2), dtype=np.float32))
        assert rew.shape == (2,) and len(infos) == 2 and "true_pose" in infos[0]
        specs = vec.env_method("drive_spec")
        assert len(specs) == 2
    finally:
        vec.close()


# ---------------------------------------------------------------------------------- episode rules


def test_step_after_the_episode_ended_raises_until_reset() -> None:
    env = GRRSlamEnv(config={"max_steps": 3})
    env.reset(seed=0)
    for _ in range(3):
        _, _, terminated, truncated, _ = env.step(np.zeros(2, np.float32))
    assert truncated and not terminated
    with pytest.raises(RuntimeError, match=r"ended \(truncated at max_steps = 3\).*reset\(\)"):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))  # running again

    # terminated: drive at full speed into the wall the start faces
    env = GRRSlamEnv()
    env.reset(seed=0, options={"start_pose": [12.5, 10.75, math.pi / 2]})
    for _ in range(200):
        _, reward, terminated, truncated, _ = env.step(np.array([1.0, 0.0], np.float32))
        if terminated or truncated:
            break
    assert terminated and reward < 0
    for _ in range(2):  # stays refused, the reward is not paid again
        with pytest.raises(RuntimeError, match=r"terminated at step \d+: collision"):
            env.step(np.array([1.0, 0.0], np.float32))
    env.reset(seed=1)
    _, _, terminated, _, _ = env.step(np.zeros(2, np.float32))
    assert not terminated


def test_start_pose_outside_the_world_or_at_a_wall_is_refused() -> None:
    env = GRRSlamEnv()
    _, xmax, ymin, _ = env.world.bounds
    for pose in ([xmax + 1.0, 10.0, 0.0], [10.0, ymin - 0.01, 0.0], [1e6, 1e6, 0.0]):
        with pytest.raises(ValueError, match="lies outside world 'paper'"):
            env.reset(seed=0, options={"start_pose": pose})
    wall = env.world.walls[0]
    on_wall = [0.5 * (wall[0] + wall[2]), 0.5 * (wall[1] + wall[3]), 0.0]
    with pytest.raises(ValueError, match="m from a wall of world 'paper', within the robot"):
        env.reset(seed=0, options={"start_pose": on_wall})
    with pytest.raises(RuntimeError, match="reset"):  # a failed reset leaves no episode
        env.step(np.zeros(2, np.float32))
    obs, _ = env.reset(seed=0, options={"start_pose": [12.5, 10.75, 0.0]})  # a free spot
    np.testing.assert_allclose(obs["pose"], [12.5, 10.75, 0.0], atol=1e-5)


def test_reset_options_must_be_a_mapping() -> None:
    env = GRRSlamEnv()
    for bad in ("start_pose", ["start_pose"], 3):
        with pytest.raises(TypeError, match="reset options: expected a mapping"):
            env.reset(seed=0, options=bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"expected 3 finite numbers, got 'abc'"):
        env.reset(seed=0, options={"start_pose": "abc"})
    env.reset(seed=0, options={})
    env.reset(seed=0, options={"start_pose": None})
