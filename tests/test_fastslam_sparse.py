"""Sparse observations: the simulation presets, and the carried prior against the per-step
proposal on them (statistical, fixed seeds)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import filters
from grr_env import metrics
from grr_env.simulate import SIM_PRESETS, SimConfig, preset_config, simulate
from grr_env.trace import Trace
from grr_env.world import load_world


def test_sparse_preset_observes_every_8th_control_at_the_default_noise_intensity() -> None:
    cfg = preset_config("sparse")
    base = SimConfig()
    assert cfg.dt == 0.025 and cfg.observe_every == 8
    # variance per second (std^2 x dt per step / dt) is the default's
    for name in ("sigma_v", "sigma_g", "sigma_omega"):
        assert getattr(cfg, name) ** 2 / base.dt == pytest.approx(
            getattr(base, name) ** 2 / cfg.dt, rel=1e-3
        ), name
    tr = simulate("paper", "lap", seed=1, config=preset_config("sparse", max_steps=None))
    counts = np.diff(tr.obs_offsets)
    steps = np.arange(len(tr))
    assert np.all(counts[(steps + 1) % 8 != 0] == 0)
    assert np.mean(counts[(steps + 1) % 8 == 0] > 0) > 0.95


def test_webmap_preset_and_world_are_baileys_scenario() -> None:
    w = load_world("webmap")
    assert w.n_landmarks == 35 and w.walls.shape[0] == 0
    assert w.route("loops").shape == (34, 2)
    cfg = preset_config("webmap")
    assert (cfg.speed, cfg.wheelbase, cfg.dt, cfg.max_range) == (3.0, 4.0, 0.025, 30.0)
    assert cfg.control_cov == pytest.approx(np.diag([0.3**2, math.radians(3.0) ** 2]))
    assert cfg.obs_cov == pytest.approx(np.diag([0.1**2, math.radians(1.0) ** 2]))
    assert cfg.observe_every == 9 and cfg.fov == pytest.approx(math.pi)
    with pytest.raises(ValueError, match="unknown simulation preset 'nope'; valid: sparse"):
        preset_config("nope")
    assert set(SIM_PRESETS) == {"sparse", "webmap"}


def _run(trace: Trace, proposal: str, seed: int) -> tuple[float, float, int, float]:
    """``(position RMSE [m], mean ESS at weighing steps, resamplings, median NEES there)``."""
    flt = filters.make("fastslam2", proposal=proposal, resampler="rsr", n_particles=30,
                       seed=seed, resample_threshold=0.5, **trace.filter_params())
    flt.reset(trace.initial_pose)
    assert trace.true_poses is not None
    seen = np.zeros(trace.n_landmarks, dtype=bool)
    sq, ess, nees, resampled = [], [], [], 0
    for t in range(len(trace)):
        obs = trace.observations(t)
        ids = obs[:, 0].astype(int)
        weighs = bool(seen[ids].any())
        flt.step(trace.controls[t], obs, float(trace.dt[t]))
        seen[ids] = True
        if obs.shape[0] == 0:
            continue  # every 8th step: the error at the observation steps
        b = flt.belief()
        truth = trace.true_poses[t + 1]
        sq.append(float(np.sum((b.pose_mean[:2] - truth[:2]) ** 2)))
        resampled += int(b.resampled)
        if weighs:
            ess.append(b.ess)
            nees.append(float(metrics.pose_nees(b.pose_mean, b.pose_cov, truth)))
    return math.sqrt(np.mean(sq)), float(np.mean(ess)), resampled, float(np.nanmedian(nees))


def test_carried_prior_raises_ess_and_consistency_without_losing_accuracy() -> None:
    """Paper lap, preset ``sparse`` (observations every 8th of 40 Hz controls), 30 particles,
    RSR at ESS < 0.5 N, seeds 0-4, both proposals on the same trace and filter seed.

    Measured when written, interval vs per-step, seeds 0-4: mean ESS at the weighing steps
    18.3-18.9 vs 12.1-12.9, resamplings 227-262 vs 559-589, median NEES lower in 5 of 5
    (36-875 vs 299-14,600), position RMSE median 0.34 vs 0.56 m (better in 3 of 5; over 8 seeds
    with 50 particles, benchmarks/sparse_proposals.py, the RMSE difference is not significant,
    p = 0.55).
    Asserted per seed: higher mean ESS and at least 30 % fewer resamplings with the carried
    prior; over the seeds: median NEES lower in at least 4 of 5, and median position RMSE
    (at the observation steps) no more than 1.3 x the per-step proposal's."""
    rows = []
    for seed in range(5):
        tr = simulate("paper", "lap", seed=seed, config=preset_config("sparse"))
        rows.append((_run(tr, "interval", 100 + seed), _run(tr, "per_step", 100 + seed)))
    for (_, ess_i, res_i, _), (_, ess_p, res_p, _) in rows:
        assert ess_i > ess_p, rows
        assert res_i < 0.7 * res_p, rows
    assert sum(i[3] < p[3] for i, p in rows) >= 4, rows
    assert np.median([i[0] for i, _ in rows]) <= 1.3 * np.median([p[0] for _, p in rows]), rows
