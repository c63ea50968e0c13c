"""The native vector env equals K single envs (observations, rewards, flags, info, frames)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import filters
import grr_env  # noqa: F401  (registers GRRSlam-v0)
from grr_env.env import GRRSlamEnv
from grr_env.vector_env import GRRSlamVectorEnv

TOL = 1e-6
INFO_SCALARS = (
    "pose_error", "heading_error", "map_error", "n_seen", "n_observed", "ess", "distinct",
    "resampled", "grr_selected", "eep", "weights_reset", "collided", "step",
)


def _actions(rng: np.random.Generator, k: int) -> np.ndarray:
    """Forward at 60-100% speed with random steering: collisions and truncations both occur."""
    a = rng.uniform(-1.0, 1.0, (k, 2)).astype(np.float32)
    a[:, 0] = rng.uniform(0.2, 1.0, k)
    return a


def _compare_info(single: dict[str, Any], batch: dict[str, Any], k: int, where: str) -> None:
    for key in INFO_SCALARS:
        assert batch["_" + key][k], f"{where}: mask _{key}"
        assert abs(float(single[key]) - float(batch[key][k])) <= TOL, (
            f"{where}: info[{key!r}] {single[key]} != {batch[key][k]}"
        )
    for key in ("true_pose", "command"):
        np.testing.assert_allclose(batch[key][k], single[key], atol=TOL, err_msg=where)
    for term, v in single["reward_terms"].items():
        assert abs(v - batch["reward_terms"][term][k]) <= TOL, f"{where}: term {term}"


def run_lockstep(n_envs: int, steps: int, seed: int, **kw: Any) -> dict[str, int]:
    """Step a vector env and ``n_envs`` single envs with the same actions; assert equality.

    Returns counts of terminations, truncations and autoresets seen (so callers can check
    the episodes really ended)."""
    venv = gym.make_vec(
        "GRRSlam-v0", num_envs=n_envs, vectorization_mode="vector_entry_point", **kw
    )
    assert isinstance(venv.unwrapped, GRRSlamVectorEnv)
    singles = [gym.make("GRRSlam-v0", **kw) for _ in range(n_envs)]
    obs, info = venv.reset(seed=seed)
    for k, env in enumerate(singles):
        o, i = env.reset(seed=seed + k)
        for key in o:
            np.testing.assert_allclose(obs[key][k], o[key], atol=TOL, err_msg=f"reset {key}")
        _compare_info(i, info, k, "reset")
    rng = np.random.default_rng(seed)
    done = [False] * n_envs
    counts = {"terminated": 0, "truncated": 0, "autoreset": 0}
    for t in range(steps):
        a = _actions(rng, n_envs)
        obs, rew, term, trunc, info = venv.step(a)
        for k, env in enumerate(singles):
            where = f"step {t}, env {k}"
            if done[k]:
                o, i = env.reset()
                r, te, tr = 0.0, False, False
                counts["autoreset"] += 1
            else:
                o, r, te, tr, i = env.step(a[k])
            done[k] = te or tr
            counts["terminated"] += int(te)
            counts["truncated"] += int(tr)
            for key in o:
                np.testing.assert_allclose(obs[key][k], o[key], atol=TOL, err_msg=where + key)
            assert abs(float(r) - float(rew[k])) <= TOL, where
            assert (bool(term[k]), bool(trunc[k])) == (te, tr), where
            _compare_info(i, info, k, where)
    venv.close()
    return counts


@pytest.mark.parametrize("filter_name", ["fastslam1", "fastslam2"])
@pytest.mark.parametrize("resampler", filters.available_resamplers())
def test_equals_single_envs_paper_world(filter_name: str, resampler: str) -> None:
    counts = run_lockstep(
        3, 70, seed=11, filter=filter_name, resampler=resampler, n_particles=8,
        config={"max_steps": 30},
    )
    assert counts["autoreset"] >= 3 and counts["terminated"] + counts["truncated"] >= 3


@pytest.mark.parametrize("filter_name", ["fastslam1", "fastslam2"])
def test_equals_single_envs_random_worlds(filter_name: str) -> None:
    counts = run_lockstep(
        3, 60, seed=5, filter=filter_name, resampler="grr", n_particles=8, world="random",
        config={"max_steps": 25},
    )
    assert counts["autoreset"] >= 3


@pytest.mark.parametrize(
    "params", [{"extra_copies": 6}, {"base": "systematic"}], ids=["grr-capped", "grr-systematic"]
)
def test_equals_single_envs_grr_variants(params: dict[str, Any]) -> None:
    """GRR's capped path (more reserved slots than particles) and a non-RSR base."""
    run_lockstep(
        2, 40, seed=4, filter="fastslam2", resampler="grr", n_particles=8,
        config={"max_steps": 30, "filter_params": {"resampler_params": params}},
    )


def test_equals_single_envs_threshold_and_detection() -> None:
    """Resampling by ESS threshold (some steps do not resample) and p_detect < 1 (extra
    uniform draws in the world stream) keep the streams aligned."""
    run_lockstep(
        2, 50, seed=2, filter="fastslam2", resampler="systematic", n_particles=8,
        config={"max_steps": 30, "filter_params": {"resample_threshold": 0.5},
                "sim": {"p_detect": 0.7}},
    )


@pytest.mark.parametrize("proposal", ["interval", "per_step"])
def test_equals_single_envs_sparse_observations(proposal: str) -> None:
    """Observations every 3rd step: FastSLAM 2.0 carries the motion prior between them
    (``proposal="interval"``) or samples every step."""
    run_lockstep(
        3, 50, seed=8, filter="fastslam2", resampler="grr", n_particles=8,
        config={"max_steps": 30, "sim": {"observe_every": 3},
                "filter_params": {"proposal": proposal}},
    )


def test_seed_list_and_unseeded_continuation() -> None:
    v = GRRSlamVectorEnv(num_envs=2, n_particles=4, config={"max_steps": 5})
    o1, _ = v.reset(seed=[7, 3])
    single = gym.make("GRRSlam-v0", n_particles=4, config={"max_steps": 5})
    o2, _ = single.reset(seed=3)
    np.testing.assert_array_equal(o1["pose"][1], o2["pose"])
    with pytest.raises(ValueError, match="seed"):
        v.reset(seed=[1, 2, 3])


def test_same_step_autoreset_reports_final_obs() -> None:
    kw: dict[str, Any] = {"n_particles": 6, "config": {"max_steps": 4}}
    v = GRRSlamVectorEnv(num_envs=2, autoreset_mode="SameStep", **kw)
    assert v.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    single = gym.make("GRRSlam-v0", **kw)
    v.reset(seed=0)
    single.reset(seed=0)
    a = np.zeros((2, 2), dtype=np.float32)
    for _ in range(3):
        v.step(a)
        single.step(a[0])
    obs, _, _, trunc, info = v.step(a)
    o_final, _, _, s_trunc, _ = single.step(a[0])
    assert trunc.all() and s_trunc
    assert info["_final_obs"].all()
    np.testing.assert_allclose(info["final_obs"][0]["landmarks"], o_final["landmarks"], atol=TOL)
    assert info["final_info"][0]["step"] == 4
    o_reset, _ = single.reset()
    np.testing.assert_allclose(obs["pose"][0], o_reset["pose"], atol=TOL)
    assert info["step"][0] == 0


def test_disabled_autoreset_needs_reset_mask() -> None:
    v = GRRSlamVectorEnv(num_envs=2, n_particles=4, autoreset_mode="Disabled",
                         config={"max_steps": 2})
    v.reset(seed=0)
    a = np.zeros((2, 2), dtype=np.float32)
    v.step(a)
    _, _, _, trunc, _ = v.step(a)
    assert trunc.all()
    with pytest.raises(RuntimeError, match="reset"):
        v.step(a)
    _, info = v.reset(options={"reset_mask": np.array([True, False])})
    assert info["step"].tolist() == [0, 2]
    with pytest.raises(RuntimeError, match="reset"):
        v.step(a)


def test_bad_input_raises() -> None:
    v = GRRSlamVectorEnv(num_envs=2, n_particles=4)
    with pytest.raises(RuntimeError, match="reset"):
        v.step(np.zeros((2, 2)))
    v.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        v.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="finite"):
        v.step(np.array([[0.0, np.nan], [0.0, 0.0]]))
    with pytest.raises(ValueError, match="reset options"):
        v.reset(options={"bogus": 1})
    with pytest.raises(ValueError, match="report_ids"):
        GRRSlamVectorEnv(num_envs=2, config={"sim": {"report_ids": False}})
    with pytest.raises(ValueError, match="num_envs"):
        GRRSlamVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        GRRSlamVectorEnv(num_envs=1, autoreset_mode="sometimes")


def test_render_frames_equal_single_env_frames() -> None:
    kw: dict[str, Any] = {"n_particles": 6, "render_mode": "rgb_array",
                          "config": {"render_height": 240}}
    v = gym.make_vec("GRRSlam-v0", num_envs=2, vectorization_mode="vector_entry_point", **kw)
    singles = [gym.make("GRRSlam-v0", **kw) for _ in range(2)]
    v.reset(seed=4)
    for k, e in enumerate(singles):
        e.reset(seed=4 + k)
    a = np.array([[0.5, 0.2], [0.3, -0.4]], dtype=np.float32)
    for _ in range(5):
        v.step(a)
        for k, e in enumerate(singles):
            e.step(a[k])
    frames = v.render()
    assert frames is not None and len(frames) == 2
    for k, e in enumerate(singles):
        np.testing.assert_array_equal(frames[k], e.render())


def test_spaces_and_info_masks() -> None:
    v = GRRSlamVectorEnv(num_envs=3, n_particles=4)
    single = gym.make("GRRSlam-v0", n_particles=4)
    assert v.single_observation_space == single.observation_space
    one = single.observation_space["landmarks"].shape
    assert v.observation_space["landmarks"].shape == (3, *one)
    obs, info = v.reset(seed=1)
    assert v.observation_space.contains(obs)
    _, rew, term, trunc, info = v.step(np.zeros((3, 2), dtype=np.float32))
    assert rew.shape == term.shape == trunc.shape == (3,)
    assert info["_pose_error"].all() and info["reward_terms"]["_discovery"].all()


def test_sb3_adapter_matches_single_envs_with_same_step_reset() -> None:
    pytest.importorskip("stable_baselines3")
    from agents.native_vec import make_native_vec_env
    from agents.observations import WallRanges

    kw: dict[str, Any] = {"n_particles": 6, "config": {"max_steps": 5}, "world": "random"}
    venv = make_native_vec_env(
        2, seed=9, info_keywords=("n_seen", "map_error"), wall_rays=6, **kw
    )
    singles = [WallRanges(gym.make("GRRSlam-v0", **kw), n_rays=6) for _ in range(2)]
    obs = venv.reset()
    single_obs = [e.reset(seed=9 + k)[0] for k, e in enumerate(singles)]
    a = np.array([[0.2, 0.1], [0.4, -0.3]], dtype=np.float32)
    episodes = 0
    for _ in range(12):
        for k in range(2):
            for key in ("landmarks", "wall_ranges"):
                np.testing.assert_allclose(obs[key][k], single_obs[k][key], atol=TOL)
        obs, rew, dones, infos = venv.step(a)
        for k, e in enumerate(singles):
            o, r, te, tr, i = e.step(a[k])
            assert abs(float(r) - float(rew[k])) <= 1e-5 and bool(dones[k]) == (te or tr)
            if te or tr:
                episodes += 1
                term_obs = infos[k]["terminal_observation"]
                for key in ("pose", "wall_ranges"):
                    np.testing.assert_allclose(term_obs[key], o[key], atol=TOL)
                assert infos[k]["TimeLimit.truncated"] == (tr and not te)
                assert infos[k]["n_seen"] == i["n_seen"] and "episode" in infos[k]
                o, _ = e.reset()
            single_obs[k] = o
    assert episodes >= 4


def test_start_pose_option_matches_single_env_and_is_checked() -> None:
    v = GRRSlamVectorEnv(num_envs=2, n_particles=4)
    single = gym.make("GRRSlam-v0", n_particles=4)
    pose = np.array([10.5, 10.75, 0.3])
    obs, _ = v.reset(seed=1, options={"start_pose": pose})
    o, _ = single.reset(seed=2, options={"start_pose": pose})
    np.testing.assert_allclose(obs["pose"][1], o["pose"], atol=TOL)
    with pytest.raises(ValueError, match="start_pose"):
        v.reset(seed=1, options={"start_pose": np.array([-100.0, 0.0, 0.0])})


EGO: dict[str, Any] = {"observation": "egocentric"}


@pytest.mark.parametrize("world", ["paper", "random"])
def test_egocentric_equals_single_envs(world: str) -> None:
    """The egocentric observation (explored grid, wall rays, frontier cues, per sub-env state
    across autoresets) equals the single env's over whole episodes."""
    counts = run_lockstep(
        3, 70, seed=11 if world == "paper" else 5, filter="fastslam2", resampler="grr",
        n_particles=8, world=world, config={"max_steps": 30, **EGO},
    )
    assert counts["autoreset"] >= 3


def test_proximity_ring_equals_single_envs() -> None:
    """With the proximity ring on, the sub-envs' rings (read from their true poses) and every
    other key equal the single env's, across autoresets."""
    cfg = {"max_steps": 40, **EGO, "egocentric": {"n_proximity": 12}}
    counts = run_lockstep(
        3, 90, seed=4, filter="fastslam2", resampler="grr", n_particles=8, world="random",
        config=cfg,
    )
    assert counts["autoreset"] >= 3
    v = GRRSlamVectorEnv(num_envs=2, n_particles=4, world="random", config=cfg)
    obs, _ = v.reset(seed=4)
    assert obs["proximity"].shape == (2, 12)
    assert (obs["proximity"] <= 2.0).all() and (obs["proximity"] > 0.25).all()


def test_egocentric_same_step_explored_grid_and_final_obs() -> None:
    """SAME_STEP: the final observation is the episode's last, the reset observation a fresh
    grid's; the explored grids equal the single envs' (cell for cell) throughout."""
    kw: dict[str, Any] = {"n_particles": 6, "world": "random", "config": {"max_steps": 6, **EGO}}
    v = GRRSlamVectorEnv(num_envs=2, autoreset_mode="SameStep", **kw)
    singles = [gym.make("GRRSlam-v0", **kw) for _ in range(2)]
    v.reset(seed=3)
    for k, e in enumerate(singles):
        e.reset(seed=3 + k)
    rng = np.random.default_rng(0)
    ended = 0
    grew = False
    for t in range(14):
        a = _actions(rng, 2)
        obs, _, term, trunc, info = v.step(a)
        for k, e in enumerate(singles):
            o, _, te, tr, _ = e.step(a[k])
            grid = e.unwrapped.explored_cells()  # type: ignore[attr-defined]
            grew |= int(grid.sum()) > 0
            if te or tr:
                ended += 1
                for key in o:
                    np.testing.assert_allclose(info["final_obs"][k][key], o[key], atol=TOL)
                o, _ = e.reset()
                grid = e.unwrapped.explored_cells()  # type: ignore[attr-defined]
            np.testing.assert_array_equal(v.explored_cells(k), grid, err_msg=f"t {t} env {k}")
            for key in o:
                np.testing.assert_allclose(obs[key][k], o[key], atol=TOL, err_msg=key)
        ended_now = term | trunc
        assert ended_now.any() == ("final_obs" in info)
        if ended_now.any():
            np.testing.assert_array_equal(info["_final_obs"], ended_now)
    assert ended >= 2 and grew


def test_sb3_adapter_egocentric() -> None:
    """The SB3 adapter serves the egocentric observation (its own Dict space) unchanged."""
    pytest.importorskip("stable_baselines3")
    from agents.native_vec import make_native_vec_env

    kw: dict[str, Any] = {"n_particles": 6, "config": {"max_steps": 5, **EGO}}
    venv = make_native_vec_env(2, seed=4, **kw)
    single = gym.make("GRRSlam-v0", **kw)
    assert venv.observation_space == single.observation_space
    obs = venv.reset()
    o, _ = single.reset(seed=4)
    a = np.array([[0.5, 0.2], [0.3, -0.1]], dtype=np.float32)
    for _ in range(7):
        for key in o:
            np.testing.assert_allclose(obs[key][0], o[key], atol=TOL, err_msg=key)
        obs, _, dones, infos = venv.step(a)
        o, _, te, tr, _ = single.step(a[0])
        assert bool(dones[0]) == (te or tr)
        if te or tr:
            for key in o:
                np.testing.assert_allclose(infos[0]["terminal_observation"][key], o[key],
                                           atol=TOL)
            o, _ = single.reset()


@pytest.mark.parametrize("filter_name", ["fastslam1", "fastslam2"])
def test_filter_state_bit_identical_to_single_envs(filter_name: str) -> None:
    """The batched filter's particle state (poses, landmark means and covariances, log-weights)
    equals each single env's filter bit for bit through resampling and autoresets."""
    kw: dict[str, Any] = {"filter": filter_name, "resampler": "grr", "n_particles": 16,
                          "world": "random", "config": {"max_steps": 20}}
    v = GRRSlamVectorEnv(num_envs=2, **kw)
    singles = [GRRSlamEnv(**kw) for _ in range(2)]
    v.reset(seed=21)
    for k, e in enumerate(singles):
        e.reset(seed=21 + k)
    rng = np.random.default_rng(1)
    fb = v.filter_batch
    done = [False, False]
    resampled = 0
    for _ in range(45):
        a = _actions(rng, 2)
        v.step(a)
        for k, e in enumerate(singles):
            if done[k]:
                e.reset()
                done[k] = False
            else:
                _, _, te, tr, _ = e.step(a[k])
                done[k] = te or tr
            flt = e.filter
            np.testing.assert_array_equal(fb.poses[k], flt._poses)
            np.testing.assert_array_equal(fb.lm_mean[k], flt._lm_mean)
            np.testing.assert_array_equal(fb.lm_cov[k], flt._lm_cov)
            np.testing.assert_array_equal(fb.logw[k], flt._logw)
            np.testing.assert_array_equal(fb.pose_mean[k], e.belief.pose_mean)
            np.testing.assert_array_equal(fb.mu[k], e.belief.landmark_means)
            resampled += int(fb.resampled[k])
    assert resampled >= 10


@pytest.mark.parametrize(
    ("wall_rays", "config"), [(16, {}), (0, EGO)], ids=["default-belief+rays", "egocentric"]
)
def test_train_on_native_vector_env(tmp_path: Any, wall_rays: int, config: dict[str, Any]) -> None:
    """``grr-slam train --vec-env native`` trains with the default observation (belief + 16 wall
    rays) and with the egocentric one; the policy sees the single env's observation space."""
    pytest.importorskip("stable_baselines3")
    from agents.native_vec import NativeVecEnv
    from agents.train import TrainConfig, train

    cfg = TrainConfig(
        timesteps=64, n_envs=2, vec_env="native", wall_rays=wall_rays,
        env_kwargs={"n_particles": 6, "config": {"max_steps": 20, **config}},
        algo_kwargs={"n_steps": 32, "batch_size": 32, "n_epochs": 1},
    )
    res = train(cfg, tmp_path)
    assert res.model.num_timesteps >= 64 and res.model_path.exists()
    venv = res.model.get_env()
    assert venv is not None and isinstance(venv.unwrapped, NativeVecEnv)
    assert res.model.observation_space == cfg.make_single_env().observation_space
