"""The residual policy on the greedy explorer (agents.residual) and the training time limit."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

import grr_env  # noqa: F401
from agents.greedy import GreedyExplorer
from agents.residual import BASE_KEY, GreedyResidual, ResidualCost
from agents.safe_load import safe_load
from agents.train import TrainConfig, check_spaces, resolve_model_path, train

torch.set_num_threads(1)

SHORT = {"observation": "egocentric", "max_steps": 150}


def _greedy_episode(world: str, seed: int) -> tuple[list[np.ndarray], list[float]]:
    env = gym.make("GRRSlam-v0", world=world, n_particles=10, config={"max_steps": 150})
    obs, _ = env.reset(seed=seed)
    explorer = GreedyExplorer.from_env(env)
    actions, rewards = [], []
    start, done = True, False
    while not done:
        a, _ = explorer.predict(obs, episode_start=np.array([start]))
        start = False
        actions.append(np.asarray(a, dtype=np.float32))
        obs, r, term, trunc, _ = env.step(a)
        rewards.append(float(r))
        done = term or trunc
    return actions, rewards


@pytest.mark.parametrize("world", ["paper", "random"])
def test_zero_residual_is_the_greedy_explorer(world: str) -> None:
    """With a zero residual the wrapped env drives exactly as the greedy explorer (same actions
    and rewards, step for step), and the observation carries the explorer's next action."""
    want_actions, want_rewards = _greedy_episode(world, seed=7)
    env = GreedyResidual(
        gym.make("GRRSlam-v0", world=world, n_particles=10, config=SHORT)
    )
    obs, _ = env.reset(seed=7)
    assert env.observation_space.contains(obs)
    got_rewards = []
    for want in want_actions:
        np.testing.assert_array_equal(obs[BASE_KEY], want)
        obs, r, term, trunc, info = env.step(np.zeros(2, dtype=np.float32))
        np.testing.assert_array_equal(info["applied_action"], want)
        got_rewards.append(float(r))
        if term or trunc:
            break
    assert got_rewards == want_rewards


def test_residual_is_added_and_clipped() -> None:
    env = GreedyResidual(gym.make("GRRSlam-v0", n_particles=5, config=SHORT), scale=0.5)
    obs, _ = env.reset(seed=0)
    base = obs[BASE_KEY]
    np.testing.assert_allclose(
        env.applied([0.2, -0.4]), np.clip(base + 0.5 * np.array([0.2, -0.4]), -1, 1), atol=1e-7
    )
    # the residual itself is clipped to the action space before scaling
    want = np.clip(base + np.array([0.5, 0.0]), -1, 1)
    np.testing.assert_allclose(env.applied([10.0, 0.0]), want)
    assert np.all(np.abs(env.applied([2.0, -2.0])) <= 1.0)
    with pytest.raises(ValueError, match="finite"):
        env.applied([np.nan, 0.0])
    with pytest.raises(ValueError, match="shape"):
        env.applied([0.0, 0.0, 0.0])


def test_residual_wrapper_refuses_bad_arguments() -> None:
    env = gym.make("GRRSlam-v0", n_particles=5)
    with pytest.raises(ValueError, match="scale"):
        GreedyResidual(env, scale=0.0)
    with pytest.raises(RuntimeError, match="reset"):
        GreedyResidual(env).step(np.zeros(2))
    with pytest.raises(ValueError, match="base_policy"):
        TrainConfig(base_policy="oracle").validate()
    with pytest.raises(ValueError, match="native"):
        TrainConfig(base_policy="greedy", vec_env="native").validate()
    with pytest.raises(ValueError, match="residual_scale"):
        TrainConfig(base_policy="greedy", residual_scale=-1.0).validate()
    with pytest.raises(ValueError, match="max_minutes"):
        TrainConfig(max_minutes=0).validate()


def test_residual_run_saves_loads_safely_and_stops_on_its_time_limit(tmp_path: Path) -> None:
    """A residual run with a wall-clock limit far below its budget stops early, records the
    timesteps it did, and its model loads through the safe loader on an env with the base."""
    cfg = TrainConfig(
        timesteps=1_000_000,
        n_envs=1,
        vec_env="dummy",
        env_kwargs={"world": "random", "n_particles": 5, "config": SHORT},
        reward="explorer",
        wall_rays=0,
        base_policy="greedy",
        max_minutes=0.05,  # 3 s
        algo_kwargs={"n_steps": 64, "batch_size": 64, "n_epochs": 1},
    )
    res = train(cfg, tmp_path)
    assert res.model.num_timesteps < cfg.timesteps
    doc = (tmp_path / "config.json").read_text()
    assert '"stopped_by_time_limit": true' in doc
    model = safe_load(resolve_model_path(tmp_path), cfg)
    env = cfg.make_single_env()
    assert isinstance(env, GreedyResidual)
    check_spaces(model, env)
    obs, _ = env.reset(seed=3)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(np.asarray(action, dtype=np.float32))


def _validated_run(**overrides: Any) -> TrainConfig:
    """A tiny residual run on short random-world episodes, validated every 128 timesteps."""
    kw: dict[str, Any] = {
        "n_envs": 1,
        "vec_env": "dummy",
        "env_kwargs": {"world": "random", "n_particles": 5, "config": {**SHORT, "max_steps": 40}},
        "reward": "explorer",
        "wall_rays": 0,
        "base_policy": "greedy",
        "validate_every": 128,
        "algo_kwargs": {"n_steps": 128, "batch_size": 64, "n_epochs": 2, "learning_rate": 3e-3},
        **overrides,
    }
    return TrainConfig(**kw)


def test_validation_ships_the_best_validated_model(tmp_path: Path) -> None:
    """With ``validate_every`` the run validates during training and at the end, writes every
    score to validation.csv, and ships as model.zip the model with the best validation return
    (the final one is kept in final/model.zip)."""
    import csv
    import json
    import zipfile

    cfg = _validated_run(timesteps=384, validation_episodes=2, validation_seed=7)
    train(cfg, tmp_path)
    with (tmp_path / "validation.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) >= 3  # at 128, 256, 384 timesteps and the final model
    returns = [float(r["return"]) for r in rows]
    best = int(np.argmax(returns))  # first maximum: ties go to the earlier model
    selected = json.loads((tmp_path / "config.json").read_text())["selected"]
    assert selected["validation_return"] == pytest.approx(returns[best])
    assert selected["timesteps"] == int(rows[best]["timesteps"])

    def weights(path: Path) -> bytes:
        with zipfile.ZipFile(path) as z:
            return z.read("policy.pth")

    assert weights(tmp_path / "model.zip") == weights(tmp_path / "best" / "model.zip")
    assert (tmp_path / "final" / "model.zip").is_file()
    if best != len(rows) - 1:
        assert weights(tmp_path / "model.zip") != weights(tmp_path / "final" / "model.zip")


def test_goals_selection_ranks_eligible_models_by_equal_time_error() -> None:
    """``select="goals"``: a model meeting the other goals beats every one that does not, even
    with a far lower return; eligible models rank by the equal-time pose error difference
    (lower first); ineligible ones by return; ``"return"`` ignores eligibility."""
    from agents.validation import ValidationScore

    def s(ret: float, et: float, ok: bool) -> ValidationScore:
        return ValidationScore(0, ret, 30.0, 5, 0.4, equal_time_vs_greedy=et, eligible=ok)

    lax, strict, rich = s(100.0, 0.05, True), s(90.0, -0.02, True), s(500.0, -0.5, False)
    poor = s(50.0, -0.9, False)
    ranked = sorted([lax, strict, rich, poor], key=lambda v: v.rank("goals"), reverse=True)
    assert ranked == [strict, lax, rich, poor]
    by_return = sorted([lax, strict, rich, poor], key=lambda v: v.rank("return"), reverse=True)
    assert by_return == [rich, lax, strict, poor]


def test_goals_validation_scores_against_greedy_on_the_same_episodes(tmp_path: Path) -> None:
    """With ``validation_select="goals"`` greedy runs once on the validation seeds; every row's
    equal-time difference is the paired one recomputed from the two evaluations, eligibility
    follows the goals, and the shipped model is the best under that rule."""
    import csv
    import json

    from agents.evaluate import baseline, baseline_env_kwargs, equal_time_pose_rms, evaluate
    from agents.validation import POSE_RATIO_GOAL

    cfg = _validated_run(
        timesteps=256, validation_episodes=3, validation_seed=11, validation_select="goals"
    )
    res = train(cfg, tmp_path)
    with (tmp_path / "validation.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) >= 3
    g = json.loads((tmp_path / "validation_greedy.json").read_text())
    greedy = evaluate(baseline("greedy"), episodes=3, seed=11,
                      env_kwargs=baseline_env_kwargs(cfg.resolved_env_kwargs()))
    assert g["landmarks"] == pytest.approx(np.mean(greedy.values("landmarks")))
    assert g["collisions"] == int(np.sum(greedy.values("collided")))
    # the shipped model's own validation, recomputed from scratch
    from agents.evaluate import model_policy

    mine = evaluate(model_policy(res.model_path), episodes=3, seed=11)
    ra, rb, _ = equal_time_pose_rms(mine, greedy)
    selected = json.loads((tmp_path / "config.json").read_text())["selected"]
    assert selected["validation_select"] == "goals"
    assert selected["validation_equal_time_vs_greedy"] == pytest.approx(float(np.mean(ra - rb)))
    for r in rows:
        ok = (
            float(r["landmarks"]) >= g["landmarks"]
            and int(r["collisions"]) <= g["collisions"]
            and float(r["pose_rms"]) <= POSE_RATIO_GOAL * g["pose_rms"]
        )
        assert int(r["eligible"]) == int(ok)

    def key(r: dict[str, str]) -> tuple[float, float]:
        if int(r["eligible"]):
            return (1.0, -float(r["equal_time_vs_greedy"]))
        return (0.0, float(r["return"]))

    best = max(range(len(rows)), key=lambda i: (key(rows[i]), -i))  # ties: the earlier
    assert selected["timesteps"] == int(rows[best]["timesteps"])


def test_unknown_validation_select_is_refused() -> None:
    from agents.validation import SELECT_RULES

    assert SELECT_RULES == ("return", "goals")  # the CLI's choices
    with pytest.raises(ValueError, match="validation_select: unknown 'best'"):
        TrainConfig(validation_select="best").validate()


def test_final_validation_reuses_the_last_when_no_update_happened(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A run stopped right after a validation (no gradient update since) does not validate the
    same weights twice; after an update the final model is validated anew."""
    from types import SimpleNamespace

    from agents.validation import ValidationCallback, ValidationScore

    cb = ValidationCallback(TrainConfig(), tmp_path, every=1, episodes=1, seed=0)
    last = ValidationScore(10, 1.0, 2.0, 0, 0.3)
    fresh = ValidationScore(12, 5.0, 2.0, 0, 0.3)
    calls: list[int] = []

    def fake_validate() -> ValidationScore:
        calls.append(1)
        return fresh

    monkeypatch.setattr(cb, "validate_now", fake_validate)
    cb.model = SimpleNamespace(_n_updates=7)
    cb.scores.append(last)
    cb._updates_at_last = 7
    assert cb.validate_final() is last and not calls
    cb.model = SimpleNamespace(_n_updates=8)
    assert cb.validate_final() is fresh and calls == [1]


def test_residual_cost_subtracts_the_weighted_mean_square_residual() -> None:
    """The shaping term is -mean(clip(a, -1, 1)^2) of the residual, times its weight, on top
    of the wrapped env's reward (same seed, same actions), and reported unweighted."""
    actions = [np.array([0.6, -0.2]), np.array([3.0, 0.0]), np.array([0.0, 0.0])]

    def rollout(weight: float | None) -> tuple[list[float], list[dict[str, Any]]]:
        env: gym.Env[Any, Any] = GreedyResidual(
            gym.make("GRRSlam-v0", n_particles=5, config=SHORT), scale=0.5
        )
        if weight is not None:
            env = ResidualCost(env, weight=weight)
        env.reset(seed=3)
        out, infos = [], []
        for a in actions:
            _, r, _, _, info = env.step(a.astype(np.float32))
            out.append(float(r))
            infos.append(info)
        return out, infos

    plain, _ = rollout(None)
    shaped, infos = rollout(0.5)
    want_terms = [-(0.36 + 0.04) / 2, -1.0 / 2, 0.0]  # the 3.0 is clipped to 1 first
    for p, s, info, t in zip(plain, shaped, infos, want_terms, strict=True):
        assert info["reward_terms"]["residual"] == pytest.approx(t, rel=1e-6)
        assert s == pytest.approx(p + 0.5 * t, rel=1e-6, abs=1e-9)
    assert shaped[0] < plain[0] and shaped[2] == plain[2]


def test_residual_cost_and_shaping_config_refuse_bad_arguments() -> None:
    with pytest.raises(ValueError, match="base_action"):
        ResidualCost(gym.make("GRRSlam-v0", n_particles=5, config=SHORT), weight=0.1)
    env = GreedyResidual(gym.make("GRRSlam-v0", n_particles=5, config=SHORT))
    for bad in (-0.1, float("nan"), True):
        with pytest.raises(ValueError, match="weight"):
            ResidualCost(env, weight=bad)  # type: ignore[arg-type]
    ego = {"config": {"observation": "egocentric"}}
    with pytest.raises(ValueError, match="needs base_policy"):
        TrainConfig(shaping={"residual": 0.5}, wall_rays=0, env_kwargs=ego).validate()
    with pytest.raises(ValueError, match="unknown term 'nope'"):
        TrainConfig(shaping={"nope": 1.0}).validate()
    with pytest.raises(ValueError, match="finite number"):
        TrainConfig(shaping={"residual": -1.0}, base_policy="greedy").validate()


def test_residual_cost_is_applied_in_training_only() -> None:
    """``train_wrapper`` adds the residual cost, ``wrapper`` (evaluation) does not, and the
    term survives the config's JSON round trip."""
    cfg = TrainConfig(
        base_policy="greedy", residual_scale=0.5, wall_rays=0, shaping={"residual": 0.25},
        env_kwargs={"n_particles": 5, "config": SHORT},
    )  # fmt: skip
    cfg.validate()
    train_wrap, eval_wrap = cfg.train_wrapper(), cfg.wrapper()
    assert train_wrap is not None and eval_wrap is not None
    trained = train_wrap(gym.make("GRRSlam-v0", **cfg.resolved_env_kwargs()))
    evaluated = eval_wrap(gym.make("GRRSlam-v0", **cfg.resolved_env_kwargs()))
    assert isinstance(trained, ResidualCost) and trained.weight == 0.25
    assert not isinstance(evaluated, ResidualCost) and isinstance(evaluated, GreedyResidual)
    assert TrainConfig.from_dict(cfg.to_dict()).shaping == {"residual": 0.25}


def test_train_cli_passes_shaping_to_the_config(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``grr-slam train --shaping`` reaches TrainConfig: a residual cost without a residual
    policy is refused before anything is trained."""
    from grr_env.cli import main as cli_main

    with pytest.raises(SystemExit) as exc:
        cli_main(["train", "--shaping", '{"residual": 0.5}', "--timesteps", "10",
                  "--out", str(tmp_path)])  # fmt: skip
    assert exc.value.code == 2
    assert "needs base_policy" in capsys.readouterr().err
    assert not (tmp_path / "model.zip").exists()


def test_cruise_scales_the_explorers_speed_and_nothing_else() -> None:
    """``cruise=c`` commands ``c`` times the default explorer's speed from the same belief, with
    the same steering geometry (pure pursuit: the unicycle turn rate scales with the speed, the
    bicycle's steering angle does not)."""
    env = gym.make("GRRSlam-v0", n_particles=5, config={"max_steps": 60})
    obs, _ = env.reset(seed=3)
    spec = env.unwrapped.drive_spec()
    default, slow = GreedyExplorer.from_env(env), GreedyExplorer.from_env(env, cruise=0.6)
    for step in range(40):
        start = np.array([step == 0])
        a, _ = default.predict(obs, episode_start=start)
        b, _ = slow.predict(obs, episode_start=start)
        ca, cb = spec.action_to_command(a), spec.action_to_command(b)
        np.testing.assert_allclose(cb[0], 0.6 * ca[0], rtol=1e-5, atol=1e-6)
        if spec.sim.motion == "bicycle":
            np.testing.assert_allclose(cb[1], ca[1], rtol=1e-5, atol=1e-6)
        obs, *_ = env.step(a)


def test_base_cruise_reaches_the_explorer_and_is_validated(tmp_path: Path) -> None:
    """``TrainConfig.base_cruise`` is the wrapper's explorer's ``cruise`` (so evaluation and
    the safe loader rebuild the run's base), survives ``config.json``, defaults to 1 in configs
    written before it, and is refused outside (0, 1] or without a base policy."""
    cfg = TrainConfig(base_policy="greedy", base_cruise=0.8, wall_rays=0,
                      env_kwargs={"config": SHORT, "n_particles": 5})  # fmt: skip
    cfg.validate()
    env = cfg.make_single_env()
    env.reset(seed=0)
    assert isinstance(env, GreedyResidual)
    assert env._explorer is not None and env._explorer.cruise == 0.8
    again = TrainConfig.from_dict(cfg.to_dict())
    assert again.base_cruise == 0.8
    # training: the wrapper crosses to SubprocVecEnv workers pickled, and make_env applies it
    import pickle

    from agents.train import make_env

    wrap = pickle.loads(pickle.dumps(cfg.train_wrapper()))
    assert wrap is not None and wrap.keywords["base_cruise"] == 0.8
    venv = make_env(cfg.resolved_env_kwargs(), 1, 0, "dummy", None, 0, cfg.shaping_weights(),
                    cfg.base_policy, cfg.residual_scale, cfg.base_cruise)  # fmt: skip
    venv.reset()
    layer = venv.envs[0]
    while not isinstance(layer, GreedyResidual):
        layer = layer.env
    assert layer._explorer is not None and layer._explorer.cruise == 0.8
    venv.close()
    old = cfg.to_dict()
    del old["base_cruise"]
    assert TrainConfig.from_dict(old).base_cruise == 1.0
    for bad in (0.0, 1.5, float("nan"), True):
        with pytest.raises(ValueError, match="base_cruise"):
            TrainConfig(base_policy="greedy", base_cruise=bad).validate()
    with pytest.raises(ValueError, match="needs base_policy"):
        TrainConfig(base_cruise=0.8).validate()
    with pytest.raises(ValueError, match="cruise"):
        GreedyExplorer.from_env(gym.make("GRRSlam-v0", n_particles=5), cruise=0.0)


def test_max_speedup_bounds_only_the_speed_the_residual_adds() -> None:
    """``max_speedup=0``: any residual leaves the applied speed at most the explorer's, slowing
    down and steering stay free; ``max_speedup=None`` is the plain clip; bad bounds and a bound
    without a base policy are refused; the bound survives config.json."""
    kw = {"n_particles": 5, "config": SHORT}
    free = GreedyResidual(gym.make("GRRSlam-v0", **kw), scale=0.5)
    capped = GreedyResidual(gym.make("GRRSlam-v0", **kw), scale=0.5, max_speedup=0.0)
    free.reset(seed=1)
    obs, _ = capped.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(25):
        base = obs[BASE_KEY]
        r = rng.uniform(-1, 1, 2).astype(np.float32)
        a, want = capped.applied(r), np.clip(base + np.float32(0.5) * r, -1, 1)
        assert a[0] <= base[0]
        assert a[0] == min(want[0], base[0])
        assert a[1] == want[1]
        obs, *_ = capped.step(np.array([1.0, r[1]], dtype=np.float32))  # full throttle asked
    np.testing.assert_array_equal(free.applied([1.0, 0.0]),
                                  np.clip(free.base_action + np.float32(0.5) * np.array(
                                      [1.0, 0.0], dtype=np.float32), -1, 1))  # fmt: skip
    for bad in (-0.1, float("nan"), True):
        with pytest.raises(ValueError, match="max_speedup"):
            GreedyResidual(gym.make("GRRSlam-v0", n_particles=5), max_speedup=bad)
    with pytest.raises(ValueError, match="needs base_policy"):
        TrainConfig(residual_max_speedup=0.0).validate()
    cfg = TrainConfig(base_policy="greedy", residual_max_speedup=0.0, wall_rays=0,
                      env_kwargs={"config": SHORT, "n_particles": 5})  # fmt: skip
    env = TrainConfig.from_dict(cfg.to_dict()).make_single_env()
    assert isinstance(env, GreedyResidual) and env.max_speedup == 0.0
