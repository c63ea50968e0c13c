"""Noise from the log alone (grr_env.replay.noise.calibrate_self) and its pieces."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import grr_env.cli
from filters.motion import unicycle_step, wrap_angle
from grr_env.replay.noise import NoiseModel, calibrate_self, golden_max, log_evidence
from grr_env.trace import Trace
from tests.test_replay import make_replay_dataset

#: The synthetic log's true noise: sigma_v 0.1 m/s sqrt(s), sigma_omega 0.08 rad/s sqrt(s),
#: range 0.05 m, bearing 0.02 rad.
TRUE = NoiseModel(0.1**2, 0.08**2, 0.05, 0.02)


def simulated(
    steps: int, seed: int, true: NoiseModel = TRUE, dt: float = 0.1, fov: float = np.pi
) -> Trace:
    # (a range-proportional ``true`` draws each range's noise with sigma range_sigma * r;
    # ``fov``: sightings only within +-fov of the heading, a camera)
    """A unicycle driving a wobbly circle (radius about 3 m) among 9 landmarks for ``steps``
    steps of ``dt``; the logged controls carry white noise of ``true``'s densities, sightings of
    the landmarks between 0.5 and 5 m carry its range/bearing noise."""
    rng = np.random.default_rng(seed)
    grid = np.array([[x, y] for x in (-4.0, 0.0, 4.0) for y in (-4.0, 0.0, 4.0)])
    lm = grid + rng.normal(0.0, 0.5, grid.shape)
    q = true.control_cov(dt)
    pose = np.array([3.0, 0.0, np.pi / 2])
    poses, ctrl, obs, off = [pose], [], [], [0]
    for t in range(steps):
        u = np.array([0.5, 0.5 / 3.0 + 0.2 * np.sin(0.05 * t)])
        pose = unicycle_step(pose[None], u, dt)[0]
        poses.append(pose)
        ctrl.append(u + rng.multivariate_normal([0.0, 0.0], q))
        for j, point in enumerate(lm):
            d = point - pose[:2]
            r = float(np.hypot(*d))
            b = float(wrap_angle(np.arctan2(d[1], d[0]) - pose[2]))
            if 0.5 < r < 5.0 and abs(b) <= fov:
                b_noisy = float(wrap_angle(b + rng.normal(0.0, true.bearing_sigma)))
                sr = true.range_sigma * (r if true.range_proportional else 1.0)
                obs.append([j, r + rng.normal(0.0, sr), b_noisy])
        off.append(len(obs))
    return Trace(
        motion_model="unicycle", initial_pose=poses[0].copy(), controls=np.array(ctrl),
        dt=np.full(steps, dt), obs=np.array(obs), obs_offsets=np.array(off, dtype=np.intp),
        n_landmarks=lm.shape[0], true_poses=np.array(poses), landmarks=lm,
        model={"control_cov": np.eye(2).tolist(), "obs_cov": np.eye(2).tolist()},
    )  # fmt: skip


def test_self_calibration_recovers_known_noise_within_20_percent() -> None:
    """400 steps (40 s, ~1,800 sightings), the default search (2 sweeps, 81 filter runs of
    32 particles): every standard deviation within 20 % of the truth."""
    trace = simulated(400, seed=2)
    est = calibrate_self(trace, max_steps=400)
    assert est.details is not None and est.details["evaluations"] == 81
    assert est.details["at_bracket_edge"] == []
    for key, true in TRUE.sigmas().items():
        assert est.sigmas()[key] == pytest.approx(true, rel=0.2), key
    # the search never lowered the evidence, and it beats the start and a 3x-off model
    hist = est.details["log_evidence_per_sweep"]
    assert hist == sorted(hist)
    off = NoiseModel.from_sigmas({k: 3.0 * v for k, v in TRUE.sigmas().items()})
    assert est.details["log_evidence"] > log_evidence(trace, off, max_steps=400)


def test_self_calibration_recovers_range_proportional_noise() -> None:
    """Range sigma 3 % of the range, a camera's field of view (+-0.8 rad: one to three sightings
    per step, as MRCLAM's; the filter takes one R per step, at the RMS range of the step's
    sightings): the proportional model recovers it within 20 %, and its evidence beats that of
    a constant sigma (the estimate at the median range) on the same log."""
    true = NoiseModel(TRUE.v_psd, TRUE.omega_psd, 0.03, TRUE.bearing_sigma,
                      range_proportional=True)  # fmt: skip
    trace = simulated(800, seed=4, true=true, fov=0.8)
    est = calibrate_self(trace, max_steps=800, range_proportional=True)
    assert est.range_proportional
    assert est.range_sigma == pytest.approx(0.03, rel=0.2)
    assert est.bearing_sigma == pytest.approx(TRUE.bearing_sigma, rel=0.2)
    assert est.details is not None
    r_med = float(np.median(trace.obs[:, 1]))
    const = NoiseModel(est.v_psd, est.omega_psd, est.range_sigma * r_med, est.bearing_sigma)
    assert est.details["log_evidence"] > log_evidence(trace, const, max_steps=800)


def test_log_evidence_is_deterministic_and_prefers_the_truth() -> None:
    trace = simulated(150, seed=3)
    a = log_evidence(trace, TRUE, particles=16)
    assert a == log_evidence(trace, TRUE, particles=16)  # common random numbers
    for factor in (0.3, 3.0):
        worse = NoiseModel(TRUE.v_psd, TRUE.omega_psd, TRUE.range_sigma * factor,
                           TRUE.bearing_sigma * factor)  # fmt: skip
        assert log_evidence(trace, worse, particles=16) < a


def test_golden_section() -> None:
    calls: list[float] = []

    def f(x: float) -> float:
        calls.append(x)
        return -((x - 1.3) ** 2)

    x, fx, n = golden_max(f, -5.0, 5.0, 1e-3)
    assert fx == pytest.approx(0.0, abs=1e-6)
    assert x == pytest.approx(1.3, abs=1e-3) and n == len(calls)
    # a known better point is kept
    x2, f2, _ = golden_max(lambda x: -((x - 1.3) ** 2), 3.0, 5.0, 1e-3, x0=1.3, f0=0.0)
    assert (x2, f2) == (1.3, 0.0)


def test_noise_model() -> None:
    m = NoiseModel(0.01, 0.04, 0.1, 0.02)
    np.testing.assert_allclose(m.control_cov(0.5), np.diag([0.02, 0.08]))
    np.testing.assert_allclose(m.obs_cov(), np.diag([0.01, 0.0004]))
    assert m.sigmas() == pytest.approx(
        {"v_sigma": 0.1, "omega_sigma": 0.2, "range_sigma": 0.1, "bearing_sigma": 0.02}
    )
    assert NoiseModel.from_sigmas(m.sigmas()).v_psd == pytest.approx(0.01)
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="v_psd must be a positive finite number"):
            NoiseModel(bad, 0.04, 0.1, 0.02)
    with pytest.raises(ValueError, match="dt must be a positive"):
        m.control_cov(0.0)


def test_replay_with_noise_self_caches_the_calibration(tmp_path: Path) -> None:
    """``--noise self`` (the default) calibrates once per robot; a rerun reads the cache."""
    data = make_replay_dataset(tmp_path / "MRCLAM_Synthetic")
    out = tmp_path / "out"
    args = ["replay", "--dataset", str(data), "--out", str(out), "--runs", "1", "--particles",
            "10", "--bootstrap", "200", "--no-plots", "--calib-steps", "60"]  # fmt: skip
    assert grr_env.cli.main(args) == 0
    cached = sorted(out.glob("noise_*.json"))
    assert len(cached) == 1
    details = json.loads(cached[0].read_text())
    assert details["details"]["steps"] == 60 and details["range_sigma"] > 0
    md = (out / "summary.md").read_text()
    assert "`--noise self`: estimated from the log alone" in md and "oracle" not in md.split(
        "## Headline")[0]  # fmt: skip
    stamp = cached[0].stat().st_mtime_ns
    assert grr_env.cli.main(args) == 0
    assert cached[0].stat().st_mtime_ns == stamp
    vicon = tmp_path / "vicon"
    assert grr_env.cli.main([*args[:4], str(vicon), *args[5:], "--noise", "vicon"]) == 0
    assert "**(oracle: fitted to ground truth)**" in (vicon / "summary.md").read_text()


def test_windowed_velocities_see_a_known_odometry_gain() -> None:
    """Ground truth that moves at 0.9 of the logged speed and 0.8 of the logged turn rate (an
    exact unicycle, 50 Hz odometry): the 1-s windows' true velocities are those fractions of
    the commanded ones (the chord of a 0.08-rad arc differs from the arc by < 0.03 %)."""
    from grr_env.replay.log import Log, Table
    from grr_env.replay.noise import windowed_velocities

    dt, n = 0.02, 1500
    t = np.arange(n + 1) * dt
    v = 0.3 + 0.1 * np.sin(0.5 * t)
    w = 0.1 * np.cos(0.3 * t)
    pose = np.zeros(3)
    truth = [pose]
    for i in range(n):
        pose = unicycle_step(pose[None], np.array([0.9 * v[i], 0.8 * w[i]]), dt)[0]
        truth.append(pose)
    gt = np.column_stack([t, np.array(truth)])

    def table(rows: np.ndarray) -> Table:
        return Table(Path("synthetic"), rows, np.arange(rows.shape[0]))

    log = Log(table(np.column_stack([t, v, w])), table(np.zeros((0, 4))), table(gt), None, 0)
    commanded, v_true, w_true = windowed_velocities(log, 1.0)
    assert commanded.shape == (30, 2) and v_true.shape == w_true.shape == (30,)
    np.testing.assert_allclose(v_true, 0.9 * commanded[:, 0], rtol=1e-3)
    np.testing.assert_allclose(w_true, 0.8 * commanded[:, 1], rtol=1e-6, atol=1e-9)
    with pytest.raises(ValueError, match="positive number of seconds"):
        windowed_velocities(log, 0.0)
    with pytest.raises(ValueError, match="ground truth"):
        windowed_velocities(Log(log.odometry, log.sightings, None, None, 0), 1.0)
