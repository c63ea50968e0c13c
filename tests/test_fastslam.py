"""FastSLAM 1.0/2.0: equivalence with a one-particle-at-a-time reference, accuracy, robustness."""

from __future__ import annotations

import numpy as np
import pytest

import filters
from filters import kernels
from filters.fastslam import FastSLAM2
from filters.motion import bicycle_step, wrap_angle
from tests import reference_fastslam as ref
from tests.corruption import assert_corrupted_particle_is_replaced

Q = np.diag([0.1**2, np.deg2rad(3.0) ** 2])
R = np.diag([0.05**2, np.deg2rad(1.0) ** 2])
WB = 0.5


def _random_map_state(rng: np.random.Generator, n: int, k: int):
    poses = np.column_stack(
        [rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-np.pi, np.pi, n)]
    )
    lms = rng.uniform(-6, 6, (n, k, 2)) + np.array([8.0, 0.0])
    a = rng.normal(size=(n, k, 2, 2)) * 0.2
    covs = a @ np.swapaxes(a, -1, -2) + 0.01 * np.eye(2)
    return poses, lms, covs


def test_batched_map_update_matches_filterpy_per_particle() -> None:
    """The compiled update over all particles × observations equals filterpy's
    ExtendedKalmanFilter run particle by particle, landmark by landmark (mapped landmarks), and
    the inverse observation (first sightings)."""
    rng = np.random.default_rng(1)
    n, k = 7, 5
    poses, lms, covs = _random_map_state(rng, n, k)
    z = np.column_stack([rng.uniform(1, 9, k), rng.uniform(-np.pi, np.pi, k)])
    ids = np.arange(k, dtype=np.intp)
    known = np.array([True, True, False, True, False])
    mean, cov = lms.copy(), covs.copy()
    loglik = kernels.fuse(poses, mean, cov, ids, z, known, R)
    for i in range(n):
        ll_ref = 0.0
        for j in range(k):
            if known[j]:
                m_ref, p_ref, ll = ref.ekf_update_filterpy(lms[i, j], covs[i, j], z[j], poses[i], R)
                ll_ref += ll
            else:
                a = poses[i, 2] + z[j, 1]
                m_ref = poses[i, :2] + z[j, 0] * np.array([np.cos(a), np.sin(a)])
                gz = np.array([[np.cos(a), -z[j, 0] * np.sin(a)], [np.sin(a), z[j, 0] * np.cos(a)]])
                p_ref = gz @ R @ gz.T
            np.testing.assert_allclose(mean[i, j], m_ref, rtol=0, atol=1e-9)
            np.testing.assert_allclose(cov[i, j], p_ref, rtol=0, atol=1e-9)
        assert loglik[i] == pytest.approx(ll_ref, abs=1e-9)


def _filter_with_map(n: int, k_known: int, seed: int = 3) -> FastSLAM2:
    rng = np.random.default_rng(seed)
    flt = FastSLAM2(
        n_particles=n, n_landmarks=10, seed=seed, control_cov=Q, obs_cov=R, wheelbase=WB,
        resample_threshold=1e-9,
    )
    flt.reset(np.zeros(3))
    poses, lms, covs = _random_map_state(rng, n, 10)
    flt._poses = poses
    flt._lm_mean = lms
    flt._lm_cov = covs
    flt._seen[:k_known] = True
    return flt


def test_fastslam2_proposal_matches_reference() -> None:
    flt = _filter_with_map(n=6, k_known=5)
    u = np.array([1.2, 0.2])
    dt = 0.1
    ids = np.array([0, 2, 4])
    z = np.array([[6.0, 0.3], [9.0, -0.4], [7.5, 1.0]])
    x_pred, pv0, xv, pv = flt._proposal(u, dt, ids, z)
    np.testing.assert_allclose(x_pred, bicycle_step(flt.poses, u, dt, WB), rtol=0, atol=1e-12)
    for i in range(flt.n_particles):
        r = ref.proposal(
            flt._poses[i], u, dt, WB, Q, R, flt._floor_cov, flt._lm_mean[i, ids],
            flt._lm_cov[i, ids], z,
        )
        for got, want in zip((x_pred[i], pv0[i], xv[i], pv[i]), r, strict=True):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)


def test_fastslam2_step_matches_reference_without_resampling() -> None:
    """Sampled poses, importance weights and map after one step equal the per-particle
    reference driven by the same standard-normal draws."""
    flt = _filter_with_map(n=5, k_known=3)
    u = np.array([1.0, -0.1])
    dt = 0.1
    obs = np.array([[0, 6.0, 0.3], [2, 8.0, -0.2], [7, 5.0, 0.4]])  # id 7 is new
    before = (flt._poses.copy(), flt._lm_mean.copy(), flt._lm_cov.copy())
    state = flt.rng.bit_generator.state
    flt.step(u, obs, dt)
    replay = np.random.default_rng()
    replay.bit_generator.state = state
    eps = replay.standard_normal((flt.n_particles, 3))
    logw_ref = np.empty(flt.n_particles)
    for i in range(flt.n_particles):
        pose0, lm0, cov0 = before[0][i], before[1][i], before[2][i]
        known = [0, 2]
        zk = obs[:2, 1:]
        x_pred, pv0, xv, pv = ref.proposal(
            pose0, u, dt, WB, Q, R, flt._floor_cov, lm0[known], cov0[known], zk
        )
        xs = xv + np.linalg.cholesky(pv) @ eps[i]
        xs[2] = ref.wrap(xs[2])
        np.testing.assert_allclose(flt.poses[i], xs, atol=1e-9)
        d_prior = xs - x_pred
        d_prior[2] = ref.wrap(d_prior[2])
        d_prop = xs - xv
        d_prop[2] = ref.wrap(d_prop[2])
        lw = ref.gauss_logpdf(d_prior, pv0) - ref.gauss_logpdf(d_prop, pv)
        for j, lid in enumerate(known):
            m, p, ll = ref.ekf_update_filterpy(lm0[lid], cov0[lid], zk[j], xs, R)
            lw += ll
            np.testing.assert_allclose(flt.landmark_means[i, lid], m, atol=1e-9)
            np.testing.assert_allclose(flt.landmark_covs[i, lid], p, atol=1e-9)
        r, b = obs[2, 1:]
        new = xs[:2] + r * np.array([np.cos(xs[2] + b), np.sin(xs[2] + b)])
        np.testing.assert_allclose(flt.landmark_means[i, 7], new, atol=1e-9)
        logw_ref[i] = lw
    logw_ref -= np.logaddexp.reduce(logw_ref)
    np.testing.assert_allclose(flt.log_weights, logw_ref, atol=1e-9)
    assert flt.seen[7] and not flt.seen[8]


# --------------------------------------------------------------------------- small simulation
def _circle_run(seed: int, steps: int = 400):
    """Robot on a circle (radius ~4.8 m) among 16 landmarks; noisy controls go to the filter."""
    rng = np.random.default_rng(seed)
    ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    rad = np.where(np.arange(16) % 2 == 0, 3.0, 7.0)
    lms = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    u_true = np.array([1.0, np.arcsin(WB / 5.0)])
    pose = np.array([5.0, 0.0, np.pi / 2])
    dt = 0.1
    truth, controls, observations = [pose], [], []
    for _ in range(steps):
        pose = bicycle_step(pose, u_true, dt, WB)
        truth.append(pose)
        controls.append(u_true + rng.normal(size=2) * np.sqrt(np.diag(Q)))
        d = lms - pose[:2]
        r = np.hypot(d[:, 0], d[:, 1])
        b = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - pose[2])
        vis = (r < 5.0) & (np.abs(b) < np.pi / 2)
        ids = np.flatnonzero(vis)
        zr = r[ids] + rng.normal(size=ids.size) * np.sqrt(R[0, 0])
        zb = wrap_angle(b[ids] + rng.normal(size=ids.size) * np.sqrt(R[1, 1]))
        observations.append(np.column_stack([ids, zr, zb]))
    return np.array(truth), np.array(controls), observations, dt


def _dead_reckoning(truth, controls, dt):
    pose = truth[0]
    out = [pose]
    for u in controls:
        pose = bicycle_step(pose, u, dt, WB)
        out.append(pose)
    return np.array(out)


@pytest.mark.parametrize("name", ["fastslam1", "fastslam2"])
@pytest.mark.parametrize("scheme", ["rsr", "grr"])
def test_small_run_keeps_pose_error_far_below_dead_reckoning(name: str, scheme: str) -> None:
    """Seeds 0-3 of a 60 s drive on a circle among 16 landmarks (noise 0.1 m/s, 3 deg steering;
    0.05 m, 1 deg; about 2.6 landmarks seen per step). Dead reckoning's RMS position error is
    1.46, 1.61, 0.49, 0.51 m (mean 1.02 m). Measured when the test was written, 50 particles:
    mean RMS 0.12-0.21 m over the four filter/resampler pairs, worst single run 0.40 m.
    Asserted: the mean over seeds is below a third of dead reckoning's, every run below 0.6 m."""
    rms_f, rms_dr = [], []
    for seed in range(4):
        truth, controls, observations, dt = _circle_run(seed, steps=600)
        flt = filters.make(
            name, resampler=scheme, n_particles=50, seed=seed, n_landmarks=16,
            control_cov=Q, obs_cov=R, wheelbase=WB,
        )
        flt.reset(truth[0])
        est = [truth[0]]
        for u, z in zip(controls, observations, strict=True):
            flt.step(u, z, dt)
            est.append(flt.belief().pose_mean)
        est = np.array(est)
        dr = _dead_reckoning(truth, controls, dt)
        rms_f.append(np.sqrt(np.mean(np.sum((est[:, :2] - truth[:, :2]) ** 2, axis=1))))
        rms_dr.append(np.sqrt(np.mean(np.sum((dr[:, :2] - truth[:, :2]) ** 2, axis=1))))
    assert np.mean(rms_f) < np.mean(rms_dr) / 3, (rms_f, rms_dr)
    assert max(rms_f) < 0.6, rms_f


@pytest.mark.parametrize("name", ["fastslam1", "fastslam2"])
def test_one_seed_gives_bit_identical_beliefs(name: str) -> None:
    truth, controls, observations, dt = _circle_run(7, steps=80)

    def run() -> list[filters.Belief]:
        flt = filters.make(name, resampler="grr", n_particles=30, seed=11, n_landmarks=16,
                           control_cov=Q, obs_cov=R, wheelbase=WB)
        flt.reset(truth[0])
        out = []
        for u, z in zip(controls, observations, strict=True):
            flt.step(u, z, dt)
            out.append(flt.belief())
        return out

    a, b = run(), run()
    for x, y in zip(a, b, strict=True):
        for field in ("pose_mean", "pose_cov", "weights", "particle_poses", "ancestors"):
            assert np.array_equal(getattr(x, field), getattr(y, field))
        assert np.array_equal(x.landmark_means, y.landmark_means, equal_nan=True)


def test_log_domain_weights_survive_what_would_underflow_linear_weights() -> None:
    """A bearing 180 degrees off with 1 degree noise gives log-likelihoods near -16,000 for
    every particle: exp() of that is 0.0 in float64, so linear-domain weights would be 0/0.
    In the log domain the weights stay finite, normalised and not reset."""
    flt = filters.make("fastslam2", n_particles=20, seed=0, n_landmarks=4, obs_cov=R,
                       control_cov=Q, wheelbase=WB)
    flt.reset(np.zeros(3))
    flt.step([0.5, 0.0], [[0, 3.0, 0.0]], 0.1)
    assert not flt.belief().weights_reset
    flt.step([0.5, 0.0], [[0, 3.0, np.pi * 0.999]], 0.1)
    # Bearing off by ~180 degrees with 1 degree noise: exp(-0.5 * (pi/0.017)^2) underflows.
    b = flt.belief()
    assert not b.weights_reset
    assert b.diagnostics["log_evidence"] < -745.0  # exp() would underflow to 0.0
    for field in ("pose_mean", "pose_cov", "weights", "log_weights", "particle_poses",
                  "pre_resample_weights"):
        assert np.all(np.isfinite(getattr(b, field))), field
    assert np.all(np.isfinite(b.landmark_means[b.seen]))
    np.testing.assert_allclose(b.pre_resample_weights.sum(), 1.0)


def test_every_particle_impossible_resets_weights_and_flags_it() -> None:
    """A range of 1e154 m against a landmark 3 m away: the Mahalanobis distance overflows to inf,
    every particle's likelihood is exactly zero. The weights go back to uniform, the belief says
    so, and nothing is NaN. (At 1e160 m the landmark's moments overflow too: that step raises
    FilterDivergedError, see tests/test_fuzz_filters.py.)"""
    flt = filters.make("fastslam1", n_particles=20, seed=0, n_landmarks=4, obs_cov=R,
                       control_cov=Q, wheelbase=WB)
    flt.reset(np.zeros(3))
    flt.step([0.5, 0.0], [[0, 3.0, 0.0]], 0.1)
    flt.step([0.5, 0.0], [[0, 1e154, 0.0]], 0.1)
    b = flt.belief()
    assert b.weights_reset
    assert np.all(np.isfinite(b.landmark_means[0])) and np.all(np.isfinite(b.landmark_covs[0]))
    np.testing.assert_allclose(b.weights, 1 / 20)
    assert np.all(np.isfinite(b.pose_mean)) and np.all(np.isfinite(b.pose_cov))
    assert np.all(np.isfinite(b.log_weights))


def test_landmark_seen_twice_in_one_step_is_updated_twice() -> None:
    def cov_after(obs: list[list[float]]) -> float:
        flt = filters.make("fastslam2", n_particles=10, seed=0, n_landmarks=3, obs_cov=R,
                           control_cov=Q, wheelbase=WB)
        flt.reset(np.zeros(3))
        flt.step([0.0, 0.0], obs, 0.1)
        return float(np.trace(flt.belief().landmark_covs[1]))

    assert cov_after([[1, 4.0, 0.2], [1, 4.01, 0.2]]) < 0.75 * cov_after([[1, 4.0, 0.2]])


# --------------------------------------------------------------------------- bad input
@pytest.fixture
def flt() -> filters.FastSLAMBase:
    f = filters.make("fastslam2", n_particles=5, seed=0, n_landmarks=4)
    f.reset(np.zeros(3))
    return f


@pytest.mark.parametrize(
    ("control", "obs", "dt", "match"),
    [
        ([1.0], [], 0.1, r"control must have shape \(2,\)"),
        ([np.nan, 0.0], [], 0.1, "control must be finite"),
        ([1.0, np.inf], [], 0.1, "control must be finite"),
        ([1.0, 0.0], [[0, 1.0]], 0.1, r"observations must have shape \(k, 3\)"),
        ([1.0, 0.0], [[0, np.nan, 0.0]], 0.1, "row 0 is not finite"),
        ([1.0, 0.0], [[0, 1.0, 0.0], [4, 1.0, 0.0]], 0.1, r"row 1: landmark id 4 out of range"),
        ([1.0, 0.0], [[-1, 1.0, 0.0]], 0.1, "out of range"),
        ([1.0, 0.0], [[0.5, 1.0, 0.0]], 0.1, "not an integer"),
        ([1.0, 0.0], [[0, -1.0, 0.0]], 0.1, "range must be > 0"),
        ([1.0, 0.0], [], 0.0, "dt must be a positive"),
        ([1.0, 0.0], [], float("nan"), "dt must be a positive"),
    ],
)
def test_bad_step_input_is_rejected(flt, control, obs, dt, match) -> None:
    with pytest.raises(ValueError, match=match):
        flt.step(control, obs, dt)


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"n_particles": 0}, ValueError, "n_particles must be positive"),
        ({"n_particles": -3}, ValueError, "n_particles must be positive"),
        ({"n_particles": 2.5}, TypeError, "n_particles must be an integer"),
        ({"n_landmarks": 0}, ValueError, "n_landmarks must be positive"),
        ({"resampler": "nope"}, ValueError, "rsr"),
        ({"motion": "tank"}, ValueError, "bicycle, unicycle"),
        ({"obs_cov": np.zeros((2, 2))}, ValueError, "obs_cov must be positive definite"),
        ({"control_cov": np.eye(3)}, ValueError, r"control_cov must have shape \(2, 2\)"),
        ({"control_cov": [[1, 2], [0, 1]]}, ValueError, "control_cov must be symmetric"),
        ({"resample_threshold": 1.5}, ValueError, "resample_threshold"),
        ({"wheelbase": -1.0}, ValueError, "wheelbase"),
    ],
)
def test_bad_construction_is_rejected(kwargs, exc, match) -> None:
    with pytest.raises(exc, match=match):
        filters.make("fastslam2", **kwargs)


def test_unknown_filter_lists_valid_names() -> None:
    with pytest.raises(ValueError, match=r"fastslam1.*fastslam2"):
        filters.make("fastslam3")


def test_step_before_reset_and_bad_pose() -> None:
    f = filters.make("fastslam1", n_particles=3)
    with pytest.raises(RuntimeError, match="reset"):
        f.step([0.0, 0.0], [], 0.1)
    with pytest.raises(ValueError, match=r"initial_pose must have shape \(3,\)"):
        f.reset([0.0, 0.0])
    with pytest.raises(ValueError, match="initial_pose must be finite"):
        f.reset([0.0, np.nan, 0.0])


def test_resample_threshold_skips_resampling_when_ess_is_high() -> None:
    f = filters.make("fastslam2", n_particles=20, seed=0, n_landmarks=4, resample_threshold=0.5)
    f.reset(np.zeros(3))
    f.step([0.5, 0.0], [], 0.1)
    b = f.belief()
    assert not b.resampled and np.array_equal(b.ancestors, np.arange(20)) and b.ess == 20


def test_corrupted_particle_is_dropped_and_counted_and_all_corrupted_raises() -> None:
    """A particle whose state went NaN (injected here) gets zero weight and a healthy copy of
    state, so the belief stays finite and says how many; if every particle is corrupted the step
    raises FilterDivergedError rather than returning NaN."""
    f = filters.make("fastslam2", n_particles=10, seed=0, n_landmarks=4, resampler="systematic")
    f.reset(np.zeros(3))
    u = [0.5, 0.0]
    assert_corrupted_particle_is_replaced(
        f, [(u, [[0, 3.0, 0.1]], 0.1), (u, [[0, 2.9, 0.1]], 0.1), (u, [[0, 2.8, 0.1]], 0.1)]
    )
