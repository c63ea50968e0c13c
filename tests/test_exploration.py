"""The learned explorer: the shipped policy, learning curves, and that a short run learns."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

import grr_env  # noqa: F401
from agents.curve import CSV_FILE, PNG_FILE, read_csv, running_mean
from agents.evaluate import baseline, evaluate, model_policy, paired_differences
from agents.train import TrainConfig, check_spaces, load_model, resolve_model_path, train

torch.set_num_threads(1)

PRETRAINED = Path(__file__).resolve().parents[1] / "agents" / "pretrained" / "exploration"

#: A quick training task: egocentric observation, random worlds, 5 particles, 300-step episodes.
SMALL_ENV = {
    "world": "random",
    "n_particles": 5,
    "config": {"observation": "egocentric", "max_steps": 300},
}


def test_shipped_policy_loads_safely_and_acts_inside_the_action_space() -> None:
    safe = pytest.importorskip("agents.safe_load")
    model, cfg = load_model(PRETRAINED)
    assert cfg is not None and cfg.observation == "egocentric"
    rebuilt = safe.safe_load(resolve_model_path(PRETRAINED), cfg)
    for world in ("random", "paper"):  # one policy for both: the space is world-independent
        env = cfg.make_single_env(world=world)
        check_spaces(model, env)
        obs, _ = env.reset(seed=1000)
        for _ in range(40):
            action, _ = model.predict(obs, deterministic=True)
            assert env.action_space.contains(np.asarray(action, dtype=np.float32))
            again, _ = rebuilt.predict(obs, deterministic=True)
            np.testing.assert_array_equal(action, again)
            obs, _, term, trunc, _ = env.step(action)
            if term or trunc:
                break
        env.close()


def test_shipped_policy_one_seed_one_evaluation() -> None:
    spec = model_policy(PRETRAINED)
    short = {"config": {"max_steps": 120}}
    a = evaluate(spec, episodes=2, seed=1000, env_kwargs=short)
    b = evaluate(spec, episodes=2, seed=1000, env_kwargs=short)
    assert [e.as_dict() for e in a.episodes] == [e.as_dict() for e in b.episodes]
    assert [e.pose_errors for e in a.episodes] == [e.pose_errors for e in b.episodes]
    assert all(e.steps > 0 for e in a.episodes)


def test_running_mean() -> None:
    v = np.array([1.0, 3.0, 5.0, 7.0])
    np.testing.assert_allclose(running_mean(v, 2), [1.0, 2.0, 4.0, 6.0])
    np.testing.assert_allclose(running_mean(v, 10), [1.0, 2.0, 3.0, 4.0])
    with pytest.raises(ValueError, match="window"):
        running_mean(v, 0)


@pytest.mark.slow
def test_short_training_learns_and_writes_its_curve(tmp_path: Path) -> None:
    """16k PPO steps on random worlds already find more landmarks than the random policy on
    fresh seeds (paired over 8 episodes, seeds 5000-5007: the bootstrap 95% interval of the
    difference lies above 0; measured +4.1 [+1.8, +6.6] landmarks, 9.3 against 5.1, the trained
    policy surviving to the 300-step limit in 6 of 8 episodes), and the run writes its learning
    curve."""
    cfg = TrainConfig(
        timesteps=16384,
        n_envs=1,
        vec_env="dummy",
        seed=0,
        env_kwargs=SMALL_ENV,
        reward="explorer",
        wall_rays=0,
        algo_kwargs={"n_steps": 512, "batch_size": 128, "n_epochs": 10, "learning_rate": 1e-3},
    )
    train(cfg, tmp_path)
    rec = read_csv(tmp_path / CSV_FILE)
    assert rec["timesteps"].size >= 5
    assert np.all(np.diff(rec["timesteps"]) >= 0)
    assert set(np.unique(rec["collided"])) <= {0.0, 1.0}
    assert (tmp_path / PNG_FILE).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    trained = evaluate(model_policy(tmp_path), episodes=8, seed=5000)
    # the random policy on the same envs (its own, belief observation; same worlds and noise)
    rand = evaluate(
        baseline("random"), episodes=8, seed=5000,
        env_kwargs={"world": "random", "n_particles": 5, "config": {"max_steps": 300}},
    )
    d = paired_differences(trained, rand)["landmarks"]
    assert d.diff_low > 0, d


def test_egocentric_runs_refuse_wall_rays() -> None:
    cfg = TrainConfig(env_kwargs={"config": {"observation": "egocentric"}}, wall_rays=16)
    with pytest.raises(ValueError, match="wall_rays"):
        cfg.validate()
