"""FastSLAM 2.0 with the motion prior carried between observations (``proposal="interval"``).

Closed forms computed here in plain numpy, particle by particle, against the compiled filter.
"""

from __future__ import annotations

import numpy as np
import pytest

import filters
from filters.association import FastSLAM2ML
from filters.fastslam import FastSLAM2
from filters.motion import jacobians, step, wrap_angle
from tests import reference_fastslam as ref

Q = np.diag([0.1**2, np.deg2rad(3.0) ** 2])
R = np.diag([0.05**2, np.deg2rad(1.0) ** 2])
WB = 0.5


def _filter(n: int, motion: str = "bicycle", seed: int = 3, **kw) -> FastSLAM2:
    """A filter whose particles differ in pose and map, landmarks 0-4 mapped."""
    rng = np.random.default_rng(seed)
    flt = FastSLAM2(
        n_particles=n, n_landmarks=10, seed=seed, control_cov=Q, obs_cov=R, wheelbase=WB,
        motion=motion, **{"resample_threshold": 1e-9, **kw},
    )
    flt.reset(np.zeros(3))
    flt._poses = np.column_stack(
        [rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-np.pi, np.pi, n)]
    )
    flt._lm_mean = rng.uniform(-6, 6, (n, 10, 2)) + np.array([8.0, 0.0])
    a = rng.normal(size=(n, 10, 2, 2)) * 0.2
    flt._lm_cov = a @ np.swapaxes(a, -1, -2) + 0.01 * np.eye(2)
    flt._seen[:5] = True
    return flt


def _carried_prior(motion: str, pose, controls, dt: float, floor):
    """Mean and covariance of the linearised motion prior after ``controls``, by hand."""
    x = np.asarray(pose, dtype=float).copy()
    p = np.zeros((3, 3))
    for u in controls:
        gx, gu = jacobians(motion, x[None], u, dt, WB)
        p = gx[0] @ p @ gx[0].T + gu[0] @ Q @ gu[0].T + floor
        x = step(motion, x, u, dt, WB)
    return x, p


def _logpdf(d, cov) -> float:
    d = np.array(d, dtype=float)
    d[2] = wrap_angle(d[2])
    return ref.gauss_logpdf(d, cov)


@pytest.mark.parametrize("motion", ["bicycle", "unicycle"])
@pytest.mark.parametrize("k", [1, 4])
def test_one_observation_after_k_silent_steps_equals_the_closed_form(motion: str, k: int) -> None:
    """k silent steps carry mean and covariance (no random draw); the next step samples from
    N(xv, Pv) with Pv = (Pv0^-1 + sum Hv^T S^-1 Hv)^-1 against the accumulated prior Pv0 and
    weighs by likelihood x N(xs; x_pred, Pv0) / N(xs; xv, Pv)."""
    n = 6
    flt = _filter(n, motion)
    rng = np.random.default_rng(8)
    controls = [np.array([1.0, 0.15]) + rng.normal(0, 0.05, 2) for _ in range(k + 1)]
    dt = 0.1
    obs = np.array([[0, 6.0, 0.3], [2, 8.0, -0.2], [4, 7.5, 1.0]])
    pose0 = flt._poses.copy()
    lm0, cov0 = flt._lm_mean.copy(), flt._lm_cov.copy()
    state = flt.rng.bit_generator.state
    for t in range(k):
        flt.step(controls[t], np.empty((0, 3)), dt)
        assert flt.rng.bit_generator.state == state  # nothing sampled
        for i in range(n):
            x, p = _carried_prior(motion, pose0[i], controls[: t + 1], dt, flt._floor_cov)
            np.testing.assert_allclose(flt.poses[i], x, rtol=0, atol=1e-12)
            np.testing.assert_allclose(flt.carried_covariances[i], p, rtol=0, atol=1e-14)
    flt.step(controls[k], obs, dt)
    assert not flt.carried_covariances.any()
    replay = np.random.default_rng()
    replay.bit_generator.state = state
    eps = replay.standard_normal((n, 3))
    logw = np.empty(n)
    for i in range(n):
        x_pred, pv0 = _carried_prior(motion, pose0[i], controls, dt, flt._floor_cov)
        info = np.linalg.inv(pv0)
        eta = np.zeros(3)
        for lid, z in zip(obs[:, 0].astype(int), obs[:, 1:], strict=True):
            zp, hv, hf = ref.observe(x_pred, lm0[i, lid])
            v = z - zp
            v[1] = ref.wrap(v[1])
            si = np.linalg.inv(hf @ cov0[i, lid] @ hf.T + R)
            info += hv.T @ si @ hv
            eta += hv.T @ si @ v
        pv = np.linalg.inv(info)
        xv = x_pred + pv @ eta
        xs = xv + np.linalg.cholesky(pv) @ eps[i]
        xs[2] = ref.wrap(xs[2])
        np.testing.assert_allclose(flt.poses[i], xs, rtol=0, atol=1e-9)
        lw = _logpdf(xs - x_pred, pv0) - _logpdf(xs - xv, pv)
        for lid, z in zip(obs[:, 0].astype(int), obs[:, 1:], strict=True):
            m, p, ll = ref.ekf_update_filterpy(lm0[i, lid], cov0[i, lid], z, xs, R)
            lw += ll
            np.testing.assert_allclose(flt.landmark_means[i, lid], m, rtol=0, atol=1e-9)
            np.testing.assert_allclose(flt.landmark_covs[i, lid], p, rtol=0, atol=1e-9)
        logw[i] = lw
    logw -= np.logaddexp.reduce(logw)
    np.testing.assert_allclose(flt.log_weights, logw, rtol=0, atol=1e-9)


def test_only_new_landmarks_sample_the_accumulated_prior_without_weighing() -> None:
    """After silent steps, a step that observes only unmapped landmarks samples the pose from
    the accumulated prior N(x_pred, Pv0), leaves the weights alone and maps from the sample."""
    n = 5
    flt = _filter(n)
    controls = [np.array([1.0, 0.1])] * 3
    dt = 0.1
    pose0 = flt._poses.copy()
    state = flt.rng.bit_generator.state
    flt.step(controls[0], [], dt)
    flt.step(controls[1], [], dt)
    flt.step(controls[2], [[7, 5.0, 0.4]], dt)
    replay = np.random.default_rng()
    replay.bit_generator.state = state
    eps = replay.standard_normal((n, 3))
    for i in range(n):
        x_pred, pv0 = _carried_prior("bicycle", pose0[i], controls, dt, flt._floor_cov)
        xs = x_pred + np.linalg.cholesky(pv0) @ eps[i]
        xs[2] = ref.wrap(xs[2])
        np.testing.assert_allclose(flt.poses[i], xs, rtol=0, atol=1e-12)
        new = xs[:2] + 5.0 * np.array([np.cos(xs[2] + 0.4), np.sin(xs[2] + 0.4)])
        np.testing.assert_allclose(flt.landmark_means[i, 7], new, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(flt.log_weights, np.full(n, -np.log(n)))
    assert not flt.carried_covariances.any()


def test_belief_between_observations_includes_the_carried_covariance() -> None:
    flt = _filter(8)
    flt._logw = np.log(np.linspace(1.0, 2.0, 8) / np.linspace(1.0, 2.0, 8).sum())
    flt.step([1.0, 0.2], [], 0.1)
    flt.step([1.0, 0.2], [], 0.1)
    b = flt.belief()
    w, x, pv = b.weights, flt.poses, flt.carried_covariances
    np.testing.assert_array_equal(b.particle_poses, x)
    mean = np.array([w @ x[:, 0], w @ x[:, 1], np.arctan2(w @ np.sin(x[:, 2]),
                                                          w @ np.cos(x[:, 2]))])
    d = x - mean
    d[:, 2] = wrap_angle(d[:, 2])
    want = np.einsum("n,ni,nj->ij", w, d, d) + np.einsum("n,nij->ij", w, pv)
    np.testing.assert_allclose(b.pose_mean, mean, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.pose_cov, want, rtol=1e-12, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(b.pose_cov - np.einsum("n,ni,nj->ij", w, d, d)) > 0)


def test_resampling_between_observations_carries_each_particles_prior_along() -> None:
    """Multinomial resampling every step duplicates particles on silent steps: each copy gets
    its ancestor's predicted mean and accumulated covariance."""
    n = 12
    flt = _filter(n, resampler="multinomial", resample_threshold=None)
    pose0 = flt._poses.copy()
    flt.step([1.0, 0.1], [], 0.1)
    b = flt.belief()
    assert b.resampled and np.unique(b.ancestors).size < n
    for i, a in enumerate(b.ancestors):
        x, p = _carried_prior("bicycle", pose0[a], [np.array([1.0, 0.1])], 0.1, flt._floor_cov)
        np.testing.assert_allclose(flt.poses[i], x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(flt.carried_covariances[i], p, rtol=0, atol=1e-15)


def test_proposal_option_is_validated_and_the_ml_filter_samples_every_step() -> None:
    assert filters.make("fastslam2").proposal == "interval"
    assert filters.make("fastslam2", proposal="per_step").proposal == "per_step"
    assert filters.make("fastslam2_per_step").proposal == "per_step"
    with pytest.raises(ValueError, match=r"unknown proposal 'sometimes'.*'interval', 'per_step'"):
        filters.make("fastslam2", proposal="sometimes")
    with pytest.raises(ValueError, match="fixes proposal"):
        filters.make("fastslam2_per_step", proposal="interval")
    ml = filters.make("fastslam2", association="ml")
    assert isinstance(ml, FastSLAM2ML) and ml.proposal == "per_step"
    with pytest.raises(ValueError, match="unknown proposal 'interval' for FastSLAM2ML"):
        filters.make("fastslam2", association="ml", proposal="interval")


def test_nonfinite_carried_covariance_drops_the_particle() -> None:
    flt = _filter(6)
    flt.step([1.0, 0.1], [], 0.1)
    flt._pv[2, 0, 0] = np.inf
    flt.step([1.0, 0.1], [[0, 6.0, 0.3]], 0.1)
    b = flt.belief()
    assert b.diagnostics["nonfinite_particles"] == 1.0
    assert b.pre_resample_weights[2] == 0.0
    assert np.all(np.isfinite(b.pose_cov)) and np.all(np.isfinite(flt.carried_covariances))
