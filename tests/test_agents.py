"""agents: training and saving SB3 models, baselines, evaluation metrics, the train/evaluate CLI.

Kept short for two shared cores: tiny envs (10 particles, 40-step episodes) and a few hundred
timesteps. Whether a trained policy beats the random one needs about 60,000 steps (150 s here),
well over this file's budget, so that claim lives in ``examples/train_exploration.py`` (figures
in its docstring), not here.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

import grr_env  # noqa: F401
from agents.evaluate import (
    METRICS,
    baseline,
    evaluate,
    evaluate_paired,
    merge_env_kwargs,
    resolve_policy,
    run_episode,
)
from agents.greedy import FrontierGrid, GreedyExplorer
from agents.observations import WallRanges, ray_ranges
from agents.policies import RandomPolicy
from agents.train import (
    BoxScaler,
    TrainConfig,
    check_spaces,
    load_model,
    read_run_config,
    resolve_model_path,
    train,
)
from grr_env.cli import main as cli_main
from grr_env.world import load_world

#: A small, fast env: 10 particles, 40-step episodes.
SMALL: dict[str, Any] = {"n_particles": 10, "config": {"max_steps": 40}}
#: A tiny PPO: one rollout of 64 steps per env, one epoch.
TINY_PPO: dict[str, Any] = {"n_steps": 64, "batch_size": 64, "n_epochs": 1}


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A PPO run trained for 128 steps in-process (DummyVecEnv)."""
    out = tmp_path_factory.mktemp("ppo")
    cfg = TrainConfig(
        algo="ppo",
        timesteps=128,
        n_envs=1,
        seed=3,
        env_kwargs=dict(SMALL),
        algo_kwargs=dict(TINY_PPO),
        net_arch=[16],
        checkpoint_every=64,
        tensorboard=True,
    )
    train(cfg, out)
    return out


def _observations(n: int, seed: int = 0, rays: int = 16) -> list[dict[str, np.ndarray]]:
    """``n`` observations of a random drive (with the default ``WallRanges`` wrapper)."""
    env: gym.Env[Any, Any] = gym.make("GRRSlam-v0", **SMALL)
    if rays:
        env = WallRanges(env, n_rays=rays)
    obs, _ = env.reset(seed=seed)
    pol = RandomPolicy(env, seed=seed)
    out = [obs]
    for _ in range(n - 1):
        obs, _, term, trunc, _ = env.step(pol.predict(obs)[0])
        out.append(obs)
        if term or trunc:
            obs, _ = env.reset()
    return out


# ---------------------------------------------------------------------------------- training


def test_run_directory_layout(trained: Path) -> None:
    assert (trained / "model.zip").is_file()
    doc = json.loads((trained / "config.json").read_text())
    assert doc["env_id"] == "GRRSlam-v0"
    assert doc["status"] == "done"
    assert doc["timesteps_done"] >= 128
    assert doc["train"]["env_kwargs"] == SMALL
    assert "stable_baselines3" in doc["versions"]
    assert list((trained / "tb").rglob("events.out.tfevents.*")), "no TensorBoard log"
    ckpts = sorted((trained / "checkpoints").glob("model_*_steps.zip"))
    assert ckpts, "no checkpoint written"
    cfg = read_run_config(ckpts[0])  # a checkpoint finds the run's config one level up
    assert cfg is not None and cfg.algo == "ppo" and cfg.seed == 3


def test_save_load_round_trip_gives_identical_actions(trained: Path) -> None:
    from stable_baselines3 import PPO

    model, cfg = load_model(trained)
    assert isinstance(model, PPO) and cfg is not None
    check_spaces(model, cfg.make_single_env())
    again = PPO.load(resolve_model_path(trained), device="cpu")
    for obs in _observations(12, seed=5):
        a1, _ = model.predict(obs, deterministic=True)
        a2, _ = again.predict(obs, deterministic=True)
        np.testing.assert_array_equal(a1, a2)
    # the parameters round-trip exactly
    for p, q in zip(model.policy.parameters(), again.policy.parameters(), strict=True):
        assert torch.equal(p, q)


def test_training_is_reproducible_for_one_seed(tmp_path: Path, trained: Path) -> None:
    cfg = TrainConfig.from_dict(json.loads((trained / "config.json").read_text())["train"])
    cfg.checkpoint_every = None
    res = train(cfg, tmp_path / "again")
    model, _ = load_model(trained)
    for obs in _observations(5, seed=7):
        np.testing.assert_array_equal(
            model.predict(obs, deterministic=True)[0], res.model.predict(obs, deterministic=True)[0]
        )


def test_training_with_subproc_vec_env(tmp_path: Path) -> None:
    cfg = TrainConfig(
        algo="ppo",
        timesteps=64,
        n_envs=2,
        seed=0,
        env_kwargs=dict(SMALL),
        algo_kwargs={"n_steps": 32, "batch_size": 64, "n_epochs": 1},
        net_arch=[16],
        vec_env="subproc",
        start_method="forkserver",
    )
    res = train(cfg, tmp_path)
    assert res.model.num_timesteps >= 64
    assert type(res.model.get_env()).__name__ == "SubprocVecEnv"
    assert res.model_path.is_file()


@pytest.mark.filterwarnings("ignore::tqdm.TqdmExperimentalWarning")
def test_sac_trains_and_loads(tmp_path: Path) -> None:
    from stable_baselines3 import SAC

    cfg = TrainConfig(
        algo="sac",
        timesteps=40,
        n_envs=1,
        env_kwargs=dict(SMALL),
        algo_kwargs={"learning_starts": 20, "batch_size": 16, "buffer_size": 200},
        net_arch=[16],
        progress_bar=True,
    )
    train(cfg, tmp_path)
    model, loaded = load_model(tmp_path)
    assert isinstance(model, SAC) and loaded is not None and loaded.algo == "sac"


def test_box_scaler_maps_bounds_to_unit_interval() -> None:
    env = gym.make("GRRSlam-v0", **SMALL)
    space = env.observation_space
    ext = BoxScaler(space)
    low = {k: torch.as_tensor(s.low[None]) for k, s in space.spaces.items()}
    high = {k: torch.as_tensor(s.high[None]) for k, s in space.spaces.items()}
    f_low, f_high = ext(low), ext(high)
    assert f_low.shape == (1, ext.features_dim)
    n = ext.features_dim - 2  # minus cos/sin of the heading
    np.testing.assert_allclose(f_low[0, :n].numpy(), -1.0, atol=1e-5)
    np.testing.assert_allclose(f_high[0, :n].numpy(), 1.0, atol=1e-5)
    np.testing.assert_allclose(f_low[0, n:].numpy(), [math.cos(-math.pi), 0.0], atol=1e-5)


# ---------------------------------------------------------------------------------- errors


def test_unknown_algorithm_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(ValueError, match=r"unknown algorithm 'dqn'; valid: ppo, sac"):
        TrainConfig(algo="dqn").validate()
    with pytest.raises(SystemExit) as exc:
        cli_main(["train", "--algo", "dqn", "--timesteps", "10", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "unknown algorithm 'dqn'; valid: ppo, sac" in capsys.readouterr().err
    assert not (tmp_path / "model.zip").exists()


def test_bad_train_config_fields_are_named() -> None:
    with pytest.raises(ValueError, match="timesteps"):
        TrainConfig(timesteps=0).validate()
    with pytest.raises(ValueError, match="start_method"):
        TrainConfig(start_method="fork").validate()
    with pytest.raises(ValueError, match="env_kwargs: unknown key"):
        TrainConfig(env_kwargs={"n_landmarks": 3}).validate()
    with pytest.raises(ValueError, match="train config: unknown key"):
        TrainConfig.from_dict({"algorithm": "ppo"})


def test_tensorboard_missing_is_a_clear_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import agents.train

    monkeypatch.setattr(agents.train, "tensorboard_available", lambda: False)
    with pytest.raises(ValueError, match="'tensorboard' package is not installed"):
        train(TrainConfig(timesteps=8, n_envs=1, tensorboard=True), tmp_path)
    assert not (tmp_path / "config.json").exists()  # fails before writing anything


def test_missing_model_file_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "nope"
    with pytest.raises(FileNotFoundError, match="model file not found"):
        load_model(missing)
    with pytest.raises(FileNotFoundError, match="neither a baseline"):
        resolve_policy(str(missing))
    with pytest.raises(SystemExit) as exc:
        cli_main(["evaluate", str(missing), "--episodes", "1"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "neither a baseline (autopilot, random, greedy)" in err and str(missing) in err


def test_model_without_config_needs_the_algorithm(tmp_path: Path, trained: Path) -> None:
    lone = tmp_path / "lone.zip"
    lone.write_bytes((trained / "model.zip").read_bytes())
    with pytest.raises(ValueError, match=r"no config\.json beside it"):
        load_model(lone)
    # rebuilt from the TrainConfig defaults for ppo, which this net_arch [16] model does not fit
    with pytest.raises(ValueError, match="do not fit the network rebuilt from its config"):
        load_model(lone, algo="ppo")


def test_observation_space_mismatch_is_a_clear_error(
    trained: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    other = {
        "world": "random",
        "config": {"max_steps": 5, "random_world": {"n_landmarks_range": (10, 20)}},
        "n_particles": 5,
    }
    env = gym.make("GRRSlam-v0", **other)
    with pytest.raises(ValueError, match=r"observation space does not match.*'landmarks'"):
        load_model(trained, env=env)
    model, _ = load_model(trained)
    with pytest.raises(ValueError, match="'landmark_seen': model \\(50,\\) vs env \\(20,\\)"):
        check_spaces(model, env)
    with pytest.raises(ValueError, match="observation space does not match"):
        evaluate(str(trained), episodes=1, env_kwargs=other)
    with pytest.raises(SystemExit) as exc:
        cli_main(["evaluate", str(trained), "--episodes", "1", "--world", "random"])
    assert exc.value.code == 2
    assert "observation space does not match" in capsys.readouterr().err


# ---------------------------------------------------------------------------------- evaluation


@pytest.mark.parametrize("name", ["autopilot", "random", "greedy"])
def test_baseline_metrics_are_complete_and_reproducible(name: str) -> None:
    rep = evaluate(name, episodes=2, seed=11, env_kwargs=SMALL)
    assert [e.seed for e in rep.episodes] == [11, 12]
    for e in rep.episodes:
        assert 1 <= e.steps <= 40
        assert e.truncated or e.collided  # an episode ends on one or the other
        assert not (e.truncated and e.collided)
        assert e.landmarks >= 1  # the start sees landmarks within a few steps
        assert math.isfinite(e.pose_rms) and e.pose_rms >= 0
        assert math.isfinite(e.map_error) and e.map_error >= 0
        assert math.isfinite(e.ret)
    s = rep.summary
    assert set(METRICS) <= set(s) and "collisions" in s
    assert s["landmarks"]["mean"] == np.mean([e.landmarks for e in rep.episodes])
    again = evaluate(name, episodes=2, seed=11, env_kwargs=SMALL)
    assert again.episodes == rep.episodes  # one seed, one result


def test_scripted_drivers_outlast_random() -> None:
    """Over 150 steps the autopilot and the greedy explorer drive without collision (the
    random policy's episodes end on a wall much sooner), and find more landmarks."""
    kw = {"n_particles": 20, "config": {"max_steps": 150}}
    rand = evaluate("random", episodes=3, seed=0, env_kwargs=kw)
    for name in ("autopilot", "greedy"):
        rep = evaluate(name, episodes=3, seed=0, env_kwargs=kw)
        assert not any(e.collided for e in rep.episodes), name
        assert all(e.steps == 150 for e in rep.episodes), name
        assert rep.values("landmarks").mean() > rand.values("landmarks").mean(), name
    assert rand.values("steps").mean() < 150


def test_random_policy_pairs_filters_on_identical_trajectories() -> None:
    """The random policy's actions depend on the seed only, so RSR and GRR see the same world:
    same steps, same collisions, same landmarks found; the estimates differ."""
    paired = evaluate_paired("random", ("rsr", "grr"), episodes=3, seed=4, env_kwargs=SMALL)
    rsr, grr = paired.reports["rsr"], paired.reports["grr"]
    np.testing.assert_array_equal(rsr.values("steps"), grr.values("steps"))
    np.testing.assert_array_equal(rsr.values("collided"), grr.values("collided"))
    np.testing.assert_array_equal(rsr.values("landmarks"), grr.values("landmarks"))
    assert not np.array_equal(rsr.values("pose_rms"), grr.values("pose_rms"))
    d = paired.differences["grr"]
    assert d["steps"].diff == 0 and d["steps"].p == 1.0
    np.testing.assert_allclose(
        d["pose_rms"].diff, grr.values("pose_rms").mean() - rsr.values("pose_rms").mean()
    )
    assert rsr.env_kwargs["resampler"] == "rsr" and grr.env_kwargs["resampler"] == "grr"


def test_trained_model_evaluates_with_both_filters(trained: Path) -> None:
    paired = evaluate_paired(str(trained), ("rsr", "grr"), episodes=1, seed=0)
    for name, rep in paired.reports.items():
        assert rep.env_kwargs["n_particles"] == 10  # the run's env, from config.json
        assert rep.env_kwargs["resampler"] == name
        assert rep.episodes[0].steps <= 40


def test_merge_env_kwargs_merges_configs() -> None:
    base = {"n_particles": 10, "config": {"max_steps": 40, "reward": {"discovery": 2.0}}}
    out = merge_env_kwargs(base, {"config": {"reward": {"step": -0.1}}, "resampler": "rsr"})
    assert out == {
        "n_particles": 10,
        "resampler": "rsr",
        "config": {"max_steps": 40, "reward": {"discovery": 2.0, "step": -0.1}},
    }
    assert base["config"]["reward"] == {"discovery": 2.0}  # not mutated


def test_bad_evaluation_arguments() -> None:
    with pytest.raises(ValueError, match="unknown baseline 'walk'; valid: autopilot, random"):
        baseline("walk")
    with pytest.raises(ValueError, match="episodes"):
        evaluate("random", episodes=0)
    with pytest.raises(ValueError, match="resamplers"):
        evaluate_paired("random", ("rsr", "rsr"), episodes=1)


def test_cli_evaluate_writes_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.json"
    code = cli_main(
        [
            "evaluate",
            "random",
            "--episodes",
            "2",
            "--max-steps",
            "20",
            "--n-particles",
            "10",
            "--resampler",
            "rsr,grr",
            "--json",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert "grr − rsr" in text and "landmarks discovered" in text
    doc = json.loads(out.read_text())
    assert set(doc["reports"]) == {"rsr", "grr"}
    assert doc["reports"]["grr"]["env_kwargs"]["config"]["max_steps"] == 20
    assert "pose_rms" in doc["differences"]["grr"]


def test_cli_train_then_evaluate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    code = cli_main(
        ["train", "--algo", "ppo", "--timesteps", "64", "--n-envs", "1", "--seed", "2",
         "--out", str(out), "--n-particles", "10", "--max-steps", "40", "--wall-rays", "0",
         "--no-progress", "--algo-kwargs", json.dumps(TINY_PPO)]
    )  # fmt: skip
    assert code == 0 and (out / "model.zip").is_file()
    cfg = read_run_config(out / "model.zip")
    assert cfg is not None and cfg.wall_rays == 0 and cfg.seed == 2
    assert cfg.env_kwargs == {"n_particles": 10, "config": {"max_steps": 40}}
    code = cli_main(["evaluate", str(out), "--episodes", "1", "--quiet"])
    assert code == 0
    assert "landmarks discovered" in capsys.readouterr().out


# ---------------------------------------------------------------------------------- greedy


def test_greedy_uses_the_belief_not_the_truth() -> None:
    """Same observations -> same actions, whatever the true pose: the explorer is a function of
    the observation history (and the floor plan) only."""
    env = gym.make("GRRSlam-v0", **SMALL)
    obs = _observations(20, seed=2, rays=0)
    a = GreedyExplorer.from_env(env)
    b = GreedyExplorer.from_env(env)
    for o in obs:
        np.testing.assert_array_equal(a.predict(o)[0], b.predict(o)[0])
    batch = {k: np.stack([o[k], o[k]]) for k in obs[0]}
    acts, state = GreedyExplorer.from_env(env).predict(batch, episode_start=np.array([1, 1]))
    assert acts.shape == (2, 2) and state is None
    np.testing.assert_array_equal(acts[0], acts[1])


def test_greedy_drives_a_vector_env() -> None:
    from agents.train import make_env

    venv = make_env(SMALL, n_envs=2, seed=0, vec_env="dummy")
    pol = GreedyExplorer.from_env(venv)
    obs = venv.reset()
    starts = np.ones(2, dtype=bool)
    for _ in range(5):
        actions, _ = pol.predict(obs, episode_start=starts)
        assert actions.shape == (2, 2) and np.all(np.abs(actions) <= 1.0)
        obs, _, dones, _ = venv.step(actions)
        starts = dones
    venv.close()


def test_frontier_grid_blocks_walls() -> None:
    world = load_world("paper")
    grid = FrontierGrid(world, cell=0.5, clearance=0.6)
    start = grid.cell_of(np.array([10.0, 10.75]))
    assert grid.free[start]
    assert not grid.free[grid.cell_of(np.array([12.5, 12.1]))]  # 0.1 m from the core's wall
    from scipy.sparse.csgraph import dijkstra

    d = dijkstra(grid.graph, indices=start)
    assert not np.isfinite(d[grid.cell_of(np.array([12.5, 18.0]))])  # inside the solid core
    assert np.isfinite(d[grid.cell_of(np.array([1.25, 20.0]))])  # outer loop: reachable
    assert not np.isfinite(d[grid.cell_of(np.array([5.0, 20.0]))])  # a closed room


def test_greedy_rejects_bad_observations() -> None:
    env = gym.make("GRRSlam-v0", **SMALL)
    pol = GreedyExplorer.from_env(env)
    with pytest.raises(ValueError, match="observation dict with keys"):
        pol.predict({"pose": np.zeros(3)})
    with pytest.raises(TypeError, match="not a GRRSlam-v0 env"):
        GreedyExplorer.from_env(gym.make("CartPole-v1"))


def test_run_episode_counts_steps() -> None:
    env = gym.make("GRRSlam-v0", **SMALL)
    r = run_episode(env, baseline("autopilot"), seed=0)
    assert r.steps == 40 and r.truncated and not r.collided


# ---------------------------------------------------------------------------------- rewards, rays


def test_reward_presets() -> None:
    from agents.rewards import EXPLORATION, reward_preset, with_reward
    from grr_env.env import REWARD_TERMS

    assert set(EXPLORATION) == set(REWARD_TERMS)
    assert EXPLORATION["accuracy"] == 0.0 and EXPLORATION["step"] == 0.0  # no per-step term
    assert reward_preset("env") is None
    with pytest.raises(
        ValueError, match="unknown reward preset 'fast'; valid: env, exploration, explorer"
    ):
        reward_preset("fast")
    explorer = reward_preset("explorer")
    assert explorer is not None and explorer == {**EXPLORATION, "collision": -5.0}
    kw = with_reward({"config": {"max_steps": 5, "reward": {"discovery": 2.0}}}, "exploration")
    assert kw["config"]["max_steps"] == 5
    assert kw["config"]["reward"] == {**EXPLORATION, "discovery": 2.0}  # given weights win
    env = gym.make("GRRSlam-v0", **with_reward(SMALL, "exploration"))
    assert env.unwrapped.config["reward"] == EXPLORATION  # type: ignore[attr-defined]


def test_ray_ranges_against_a_box() -> None:
    walls = np.array([[0, 0, 4, 0], [4, 0, 4, 2], [4, 2, 0, 2], [0, 2, 0, 0]], dtype=float)
    angles = np.array([0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi, 0.25 * np.pi])
    r = ray_ranges(np.array([1.0, 0.5, 0.0]), walls, angles, max_range=10.0)
    np.testing.assert_allclose(r, [3.0, 1.5, 1.0, 0.5, 1.5 * np.sqrt(2)])
    r = ray_ranges(np.array([1.0, 0.5, 0.5 * np.pi]), walls, angles[:1], max_range=1.0)
    np.testing.assert_allclose(r, [1.0])  # capped
    assert ray_ranges(np.zeros(3), np.zeros((0, 4)), angles, 7.0).tolist() == [7.0] * 5


def test_wall_ranges_wrapper_follows_the_estimate() -> None:
    env = WallRanges(gym.make("GRRSlam-v0", **SMALL), n_rays=4)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    # paper world start A = (10, 10.75) heading east in a corridor y in [9.5, 12], x up to 17.5
    np.testing.assert_allclose(obs["wall_ranges"], [7.5, 1.25, 2.5, 1.25], atol=1e-5)
    with pytest.raises(ValueError, match="n_rays"):
        WallRanges(gym.make("GRRSlam-v0", **SMALL), n_rays=0)
