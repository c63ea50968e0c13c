"""The scalar-form FastSLAM 2.0 kernels (issue 12): the fused step equals its parts bit for bit,
the silent-step carry is the carried proposal's prior, and proposal and weight match a plain
matrix formulation with finite-difference Jacobians (unicycle and bicycle motion)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from filters import kernels
from filters.motion import step as motion_step
from filters.motion import wrap_angle
from tests.test_fastslam_refine import _state as refine_state

DT, WB = 0.1, 0.5
Q = np.array([[0.04, 0.002], [0.002, 0.003]])
FLOOR = np.diag([1e-6, 1e-6, 1e-7])
R = np.diag([0.05**2, np.deg2rad(2.0) ** 2])
MODELS = {0: "bicycle", 1: "unicycle"}


def _state(seed: int, n: int, k: int, f: int = 6):
    """:func:`tests.test_fastslam_refine._state` (poses, maps, carried priors) plus ``k``
    observations of distinct landmarks, a control and the pose noise."""
    poses, lms, covs, carried = refine_state(seed, n, f)
    rng = np.random.default_rng(seed + 1000)
    ids = rng.permutation(f)[:k].astype(np.intp)
    z = np.column_stack([rng.uniform(1, 9, k), rng.uniform(-np.pi, np.pi, k)])
    u = np.array([rng.uniform(0.2, 1.5), rng.uniform(-0.4, 0.4)])
    eps = rng.normal(size=(n, 3))
    return poses, lms, covs, carried, ids, z, u, eps


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal bit for bit, NaNs equal where both are NaN (their payload bits are not compared)."""
    na, nb = np.isnan(a), np.isnan(b)
    return bool(
        np.array_equal(na, nb)
        and np.array_equal(np.where(na, 0.0, a).view(np.int64), np.where(nb, 0.0, b).view(np.int64))
    )


@pytest.mark.parametrize("model", [0, 1])
@pytest.mark.parametrize("carry", [False, True])
@pytest.mark.parametrize("sequential", [False, True])
@pytest.mark.parametrize("k", [0, 1, 3])
def test_fused_step_equals_proposal_then_sample_bit_for_bit(
    model: int, carry: bool, sequential: bool, k: int
) -> None:
    """``fs2_propose_sample`` (the filters' hot path) = ``fs2_proposal`` or
    ``fs2_carry_proposal``, then ``fs2_sample``: same poses and log-weight corrections, bit for
    bit, including a particle whose pose is NaN."""
    poses, lms, covs, carried, ids, z, u, eps = _state(10 * k + model, 9, k)
    poses[4, 0] = np.nan
    args = (u, DT, WB, model, Q, FLOOR, lms, covs, ids, z, R, sequential)
    if carry:
        parts = kernels.fs2_carry_proposal(poses, carried, *args)
    else:
        parts = kernels.fs2_proposal(poses, *args)
    xs, corr = kernels.fs2_sample(*parts, eps, k > 0)
    fused, corr_f = poses.copy(), np.zeros(len(poses))
    kernels.fs2_propose_sample(
        fused, carried, carry, u, DT, WB, model, Q, FLOOR, lms, covs, ids, z, R, sequential,
        eps, corr_f,
    )
    assert _same(fused, xs)
    assert _same(corr_f, corr)
    assert np.isnan(fused[4]).any() and np.isfinite(np.delete(fused, 4, axis=0)).all()


@pytest.mark.parametrize("model", [0, 1])
def test_silent_carry_is_the_carried_proposals_prior(model: int) -> None:
    """``fs2_carry`` (steps without an observation) moves the means and accumulates the
    covariance exactly as the carried proposal's prior ``(x_pred, Pv0)``."""
    poses, lms, covs, carried, _, _, u, _ = _state(3 + model, 8, 0)
    no_ids, no_z = np.empty(0, dtype=np.intp), np.empty((0, 2))
    x_pred, pv0, _, _ = kernels.fs2_carry_proposal(
        poses, carried, u, DT, WB, model, Q, FLOOR, lms, covs, no_ids, no_z, R
    )
    p, c = poses.copy(), carried.copy()
    kernels.fs2_carry(p, c, u, DT, WB, model, Q, FLOOR)
    assert _same(p, x_pred) and _same(c, pv0)


def _jacobian(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = h
        diff = f(x + d) - f(x - d)
        if diff.size == 3:
            diff[2] = wrap_angle(diff[2])
        elif diff.size == 2:
            diff[1] = wrap_angle(diff[1])
        cols.append(diff / (2 * h))
    return np.column_stack(cols)


def _observe(pose: np.ndarray, lm: np.ndarray) -> np.ndarray:
    d = lm - pose[:2]
    return np.array([np.hypot(*d), wrap_angle(np.arctan2(d[1], d[0]) - pose[2])])


@pytest.mark.parametrize("model", [0, 1])
@pytest.mark.parametrize("carry", [False, True])
def test_proposal_and_weight_match_a_matrix_formulation(model: int, carry: bool) -> None:
    """Per particle: ``Pv0 = [Gx P Gx^T] + Gu Q Gu^T + floor``, ``Pv = (Pv0^-1 + sum Hv^T
    S^-1 Hv)^-1``, ``xv = x_pred + Pv sum Hv^T S^-1 v`` with Jacobians by central differences of
    :func:`filters.motion.step` and the range-bearing model, and the weight correction
    ``log N(xs; x_pred, Pv0) - log N(xs; xv, Pv)`` from scipy, to 1e-6."""
    poses, lms, covs, carried, ids, z, u, eps = _state(7 + model, 5, 3)
    motion = MODELS[model]
    x_pred, pv0, xv, pv = (
        kernels.fs2_carry_proposal(poses, carried, u, DT, WB, model, Q, FLOOR, lms, covs, ids, z, R)
        if carry
        else kernels.fs2_proposal(poses, u, DT, WB, model, Q, FLOOR, lms, covs, ids, z, R)
    )
    xs, corr = kernels.fs2_sample(x_pred, pv0, xv, pv, eps, True)

    def move(x: np.ndarray, uu: np.ndarray) -> np.ndarray:
        return motion_step(motion, x[None], uu[None], DT, WB)[0]

    for p in range(len(poses)):
        xp = move(poses[p], u)
        gu = _jacobian(lambda uu, x0=poses[p]: move(x0, uu), u)
        gx = _jacobian(lambda x: move(x, u), poses[p])
        prior = gu @ Q @ gu.T + FLOOR + (gx @ carried[p] @ gx.T if carry else 0.0)
        info, eta = np.linalg.inv(prior), np.zeros(3)
        for o, lid in enumerate(ids):
            hv = _jacobian(lambda x, lm=lms[p, lid]: _observe(x, lm), xp)
            hf = _jacobian(lambda m, x0=xp: _observe(x0, m), lms[p, lid])
            s = hf @ covs[p, lid] @ hf.T + R
            v = z[o] - _observe(xp, lms[p, lid])
            v[1] = wrap_angle(v[1])
            info += hv.T @ np.linalg.solve(s, hv)
            eta += hv.T @ np.linalg.solve(s, v)
        cov = np.linalg.inv(info)
        mean = xp + cov @ eta
        mean[2] = wrap_angle(mean[2])
        np.testing.assert_allclose(x_pred[p], xp, atol=1e-9)
        np.testing.assert_allclose(pv0[p], prior, rtol=1e-6, atol=1e-10)
        np.testing.assert_allclose(pv[p], cov, rtol=1e-5, atol=1e-10)
        np.testing.assert_allclose(xv[p], mean, rtol=1e-6, atol=1e-8)
        d_prior, d_prop = xs[p] - x_pred[p], xs[p] - xv[p]
        d_prior[2], d_prop[2] = wrap_angle(d_prior[2]), wrap_angle(d_prop[2])
        want = multivariate_normal(np.zeros(3), prior).logpdf(d_prior) - multivariate_normal(
            np.zeros(3), cov
        ).logpdf(d_prop)
        assert corr[p] == pytest.approx(want, abs=1e-5)
