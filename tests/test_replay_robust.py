"""The χ² innovation gate and the clipped (outlier-inflating) update (grr_env.replay.robust)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import filters
from filters.motion import wrap_angle
from grr_env.metrics import run_rms
from grr_env.replay.robust import (
    GateStats,
    RobustFilter,
    chi2_2_quantile,
    innovations,
    mahalanobis2,
    registered_filter,
)
from grr_env.replay.runner import ReplayConfig, load_trace, resolve_noise
from grr_env.study.runner import replay
from grr_env.trace import Trace
from tests.test_replay import make_replay_dataset


def test_chi2_quantile() -> None:
    assert chi2_2_quantile(0.95) == pytest.approx(5.991464547107979)
    assert chi2_2_quantile(0.999) == pytest.approx(13.815510557964274)


def test_innovation_by_hand() -> None:
    """Pose (0, 0, 0) moving 1 m along x, no pose or landmark uncertainty: S = R, and the
    innovation of a landmark at (4, 3) is the sighting minus range 3 / bearing 45 degrees."""
    b = SimpleNamespace(
        pose_mean=np.zeros(3), pose_cov=np.zeros((3, 3)), seen=np.array([True, False]),
        landmark_means=np.array([[4.0, 3.0], [0.0, 0.0]]), landmark_covs=np.zeros((2, 2, 2)),
    )  # fmt: skip
    r = np.diag([0.01, 0.0004])
    obs = np.array([[0.0, 3.0 * np.sqrt(2) + 0.1, np.pi / 4 - 0.02], [1.0, 2.0, 0.0]])
    v, s, pred, mapped = innovations(b, np.array([1.0, 0.0]), 1.0, obs, np.zeros((2, 2)), r,
                                     "unicycle", 1.0)  # fmt: skip
    np.testing.assert_array_equal(mapped, [True, False])
    np.testing.assert_allclose(pred[0], [3.0 * np.sqrt(2), np.pi / 4])
    np.testing.assert_allclose(v[0], [0.1, -0.02], atol=1e-12)
    np.testing.assert_allclose(s[0], r, atol=1e-15)
    assert np.isnan(v[1]).all()
    np.testing.assert_allclose(mahalanobis2(v, s)[0], 0.1**2 / 0.01 + 0.02**2 / 0.0004)


def _corrupted(tmp_path: Path) -> tuple[Trace, np.ndarray]:
    """The synthetic replay trace with every 10th sighting (after the first 60) turned into a
    gross outlier: the range 1.5 m too long or the identity of another landmark (misread)."""
    data = make_replay_dataset(tmp_path / "MRCLAM_Synthetic")
    cfg = resolve_noise(ReplayConfig(dataset=str(data), noise="default", particles=30))
    tr = load_trace(cfg)
    obs = tr.obs.copy()
    bad = np.arange(60, obs.shape[0], 10)
    obs[bad[::2], 1] += 1.5
    obs[bad[1::2], 0] = (obs[bad[1::2], 0] + 3) % 6
    return dataclasses.replace(tr, obs=obs), bad


def test_gate_rejects_gross_outliers_and_restores_accuracy(tmp_path: Path) -> None:
    tr, bad = _corrupted(tmp_path)
    clean_tr = load_trace(resolve_noise(ReplayConfig(
        dataset=str(tmp_path / "MRCLAM_Synthetic"), noise="default", particles=30)))  # fmt: skip
    base = ReplayConfig(dataset=str(tmp_path / "MRCLAM_Synthetic"), noise="default",
                        particles=30, noise_model=(1.0, 1.0, 1.0, 1.0))  # fmt: skip
    rms: dict[str, list[float]] = {"clean": [], "plain": [], "gate": [], "clip": []}
    rejected = []
    for seed in range(3):
        rms["clean"].append(run_rms(replay(clean_tr, base, "fastslam2", "rsr", seed)["pose_error"]))
        rms["plain"].append(run_rms(replay(tr, base, "fastslam2", "rsr", seed)["pose_error"]))
        for key, clip in (("gate", False), ("clip", True)):
            cfg = dataclasses.replace(base, gate=0.999, outlier_inflation=clip)
            with registered_filter("fastslam2", cfg, tr) as (name, stats):
                rec = replay(tr, cfg, name, "rsr", seed)
            rms[key].append(run_rms(rec["pose_error"]))
            if not clip:
                rejected.append(stats.rejected)
                tested = stats.tested
    med = {k: float(np.median(v)) for k, v in rms.items()}
    # the outliers hurt the plain filter; the gate brings it back near the clean data's accuracy
    assert med["plain"] > 1.5 * med["clean"], med
    assert med["gate"] < 0.6 * med["plain"] and med["gate"] < 2.0 * med["clean"], med
    assert med["clip"] < 0.6 * med["plain"], med
    # about every outlier is rejected, and few of the ~300 good sightings
    assert min(rejected) >= 0.8 * bad.size, (rejected, bad.size)
    assert max(rejected) <= bad.size + 0.1 * tested, (rejected, bad.size, tested)


def test_gate_counts_go_into_the_record_and_the_name_is_released() -> None:
    trace = Trace(
        motion_model="unicycle", initial_pose=np.zeros(3), controls=np.tile([1.0, 0.0], (3, 1)),
        dt=np.ones(3), obs=np.array([[0, 5.0, 0.0], [0, 4.0, 0.0], [0, 9.0, 1.0]]),
        obs_offsets=np.array([0, 1, 2, 3], dtype=np.intp), n_landmarks=1,
        true_poses=np.column_stack([np.arange(4.0), np.zeros(4), np.zeros(4)]),
        landmarks=np.array([[6.0, 0.0]]),
        model={"control_cov": (np.eye(2) * 1e-4).tolist(),
               "obs_cov": np.diag([0.01, 1e-4]).tolist()},
    )  # fmt: skip
    cfg = ReplayConfig(dataset=".", gate=0.999, particles=10, noise_model=(1.0, 1.0, 1.0, 1.0))
    with registered_filter("fastslam2", cfg, trace) as (name, stats):
        assert name in filters.available_filters()
        flt = filters.make(name, n_particles=10, seed=0, **trace.filter_params())
        assert isinstance(flt, RobustFilter)
        flt.reset(np.zeros(3))
        for t in range(3):
            flt.step(trace.controls[t], trace.observations(t), 1.0)
            flt.belief()
    assert name not in filters.available_filters()
    # step 0 maps the landmark, step 1 agrees (4 m ahead), step 2 is 3 m / 1 rad off
    assert stats == GateStats(enabled=True, tested=2, rejected=1)
    assert stats.record() == {"gate_tested": 2, "gate_rejected": 1}
    assert GateStats().record() == {}
    assert float(wrap_angle(0.0)) == 0.0
