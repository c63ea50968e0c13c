"""FastSLAM 2.0 ``refine="sequential"``: the proposal refined one observation at a time (Bailey's
``sample_proposal``), against the default information-form batch and a plain numpy reference."""

from __future__ import annotations

import numpy as np
import pytest

from filters import kernels
from filters.batch import FilterBatch
from filters.fastslam import FastSLAM2
from filters.registry import get_resampler
from tests import reference_fastslam as ref

Q = np.diag([0.1**2, np.deg2rad(3.0) ** 2])
R = np.diag([0.05**2, np.deg2rad(1.0) ** 2])
WB = 0.5
FLOOR = np.diag(np.full(3, 1e-4**2))


def _state(seed: int, n: int = 6, f: int = 6):
    rng = np.random.default_rng(seed)
    poses = np.column_stack(
        [rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-np.pi, np.pi, n)]
    )
    lms = rng.uniform(-6, 6, (n, f, 2)) + np.array([8.0, 0.0])
    a = rng.normal(size=(n, f, 2, 2)) * 0.2
    covs = a @ np.swapaxes(a, -1, -2) + 0.01 * np.eye(2)
    b = rng.normal(size=(n, 3, 3)) * 0.05
    pv_acc = b @ np.swapaxes(b, -1, -2) + 1e-4 * np.eye(3)
    return poses, lms, covs, pv_acc


def _sequential_reference(x_pred, pv0, lms, covs, zs):
    """Bailey's ``sample_proposal`` loop in plain numpy: each observation linearised at the
    mean the previous ones refined."""
    xv, pv = x_pred.copy(), pv0.copy()
    for lm, p, z in zip(lms, covs, zs, strict=True):
        zp, hv, hf = ref.observe(xv, lm)
        v = z - zp
        v[1] = ref.wrap(v[1])
        si = np.linalg.inv(hf @ p @ hf.T + R)
        pv = np.linalg.inv(hv.T @ si @ hv + np.linalg.inv(pv))
        xv = xv + pv @ hv.T @ si @ v
        xv[2] = ref.wrap(xv[2])
    return xv, pv


@pytest.mark.parametrize("carried", [False, True])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_one_observation_sequential_equals_batch_bit_for_bit(carried: bool, seed: int) -> None:
    poses, lms, covs, pv_acc = _state(seed)
    u, dt = np.array([1.1, 0.15]), 0.1
    ids = np.array([seed % 6], dtype=np.intp)
    z = np.array([[7.0, 0.2]])
    if carried:
        def run(seq: bool):
            return kernels.fs2_carry_proposal(
                poses, pv_acc, u, dt, WB, 0, Q, FLOOR, lms, covs, ids, z, R, seq)
    else:
        def run(seq: bool):
            return kernels.fs2_proposal(poses, u, dt, WB, 0, Q, FLOOR, lms, covs, ids, z, R, seq)
    for a, b in zip(run(False), run(True), strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("carried", [False, True])
def test_two_observations_match_the_numpy_sequential_reference(carried: bool) -> None:
    poses, lms, covs, pv_acc = _state(5)
    u, dt = np.array([1.1, -0.2]), 0.1
    ids = np.array([1, 4], dtype=np.intp)
    z = np.array([[6.0, 0.3], [9.0, -0.5]])
    if carried:
        x_pred, pv0, xv, pv = kernels.fs2_carry_proposal(
            poses, pv_acc, u, dt, WB, 0, Q, FLOOR, lms, covs, ids, z, R, True)
        _, _, xb, _ = kernels.fs2_carry_proposal(
            poses, pv_acc, u, dt, WB, 0, Q, FLOOR, lms, covs, ids, z, R, False)
    else:
        x_pred, pv0, xv, pv = kernels.fs2_proposal(
            poses, u, dt, WB, 0, Q, FLOOR, lms, covs, ids, z, R, True)
        _, _, xb, _ = kernels.fs2_proposal(
            poses, u, dt, WB, 0, Q, FLOOR, lms, covs, ids, z, R, False)
    differs = False
    for i in range(poses.shape[0]):
        want_x, want_p = _sequential_reference(x_pred[i], pv0[i], lms[i, ids], covs[i, ids], z)
        np.testing.assert_allclose(xv[i], want_x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(pv[i], want_p, rtol=1e-9, atol=1e-12)
        differs |= not np.allclose(xb[i], want_x, rtol=0, atol=1e-9)
    # the batch form linearises both at x_pred: a genuinely different (first-order equal) answer
    assert differs


def test_refine_option_is_validated() -> None:
    with pytest.raises(ValueError, match="refine"):
        FastSLAM2(refine="iterated")
    with pytest.raises(ValueError, match="association='known'"):
        FastSLAM2(refine="sequential", association="ml")
    assert FastSLAM2().refine == "batch"


def _trace(seed: int, steps: int):
    """Controls and observations of several mapped landmarks every 3rd step."""
    rng = np.random.default_rng(seed)
    lms = np.array([[4.0, 1.0], [5.0, -2.0], [3.0, 3.0], [6.0, 0.5]])
    x = np.zeros(3)
    out = []
    for t in range(steps):
        u = np.array([0.8, 0.1])
        x = ref.bicycle(x, u, 0.1, WB)
        obs = np.zeros((0, 3))
        if t % 3 == 2:
            d = lms - x[:2]
            rb = np.column_stack([np.hypot(d[:, 0], d[:, 1]),
                                  np.arctan2(d[:, 1], d[:, 0]) - x[2]])
            rb += rng.normal(size=rb.shape) * np.sqrt(np.diag(R))
            obs = np.column_stack([np.arange(4), rb])
        out.append((u + rng.normal(size=2) * np.sqrt(np.diag(Q)), obs))
    return out


def test_sequential_single_filter_equals_filter_batch_and_differs_from_batch_refine() -> None:
    """The single filter and the batched filter run the same compiled kernels with
    ``refine="sequential"`` (bit for bit); with several observations per step the result is
    not the batch refinement's."""
    kw = dict(n_particles=12, n_landmarks=4, control_cov=Q, obs_cov=R, wheelbase=WB,
              resampler="systematic", resample_threshold=0.5)
    seq = FastSLAM2(seed=4, refine="sequential", **kw)
    bat = FastSLAM2(seed=4, **kw)
    fb = FilterBatch(FastSLAM2(seed=0, refine="sequential", **kw), 2,
                     lambda: get_resampler("systematic"))
    for k in range(2):
        fb.reset_env(k, 4, np.zeros(3))
    seq.reset(np.zeros(3))
    bat.reset(np.zeros(3))
    active = np.ones(2, dtype=bool)
    for u, obs in _trace(1, 30):
        seq.step(u, obs, 0.1)
        bat.step(u, obs, 0.1)
        m = obs.shape[0]
        o = np.zeros((2, 4, 3))
        o[:, :m] = obs
        fb.step(active, np.tile(u, (2, 1)), o, np.full(2, m, dtype=np.intp), 0.1)
        for k in range(2):
            np.testing.assert_array_equal(fb.poses[k], seq.poses)
            np.testing.assert_array_equal(fb.logw[k], seq.log_weights)
            np.testing.assert_array_equal(fb.lm_mean[k], seq.landmark_means)
    assert not np.array_equal(seq.poses, bat.poses)
