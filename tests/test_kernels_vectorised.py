"""The loops over particles that LLVM vectorises (round 19, issue 12): blocks of
``kernels._BLOCK`` particles padded to whole vectors must give every particle the bits of the
scalar helpers run one particle at a time — for any particle count (one, a remainder, exactly a
block, more than one block), the batch and sequential refinements, a NaN particle among them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from filters import kernels
from tests.test_kernels_scalar import DT, FLOOR, WB, Q, R, _same
from tests.test_kernels_scalar import _state as scalar_state

COUNTS = [1, 7, 50, kernels._BLOCK, kernels._BLOCK + 1, 2 * kernels._BLOCK + 3]


def _refine_one(prior: np.ndarray, lms, covs, ids, z, sequential: bool) -> np.ndarray:
    """One particle's refinement by the scalar helpers, observation after observation (the
    loop structure before round 19)."""
    r00, r01, r11 = R[0, 0], 0.5 * (R[0, 1] + R[1, 0]), R[1, 1]
    x0, x1, x2 = prior[0], prior[1], prior[2]
    n = prior[3:12]
    p = (n[0], n[1], n[2], n[4], n[5], n[8])
    i00, i01, i02, i11, i12, i22 = kernels._inv3s(*n)
    a = [i00, i01, i02, i01, i11, i12, i02, i12, i22]
    e = [0.0, 0.0, 0.0]
    for o, lid in enumerate(ids):
        pb = 0.5 * (covs[lid, 0, 1] + covs[lid, 1, 0])
        t = kernels._terms_s(
            lms[lid, 0], lms[lid, 1], covs[lid, 0, 0], pb, covs[lid, 1, 1], x0, x1, x2, z[o, 0],
            z[o, 1], r00, r01, r11,
        )
        d = kernels._information_s(t[0], t[1], t[2], t[3], t[4], t[5], t[10], t[11], t[12])
        a = [a[i] + d[i] for i in range(9)]
        e = [e[i] + d[9 + i] for i in range(3)]
        if sequential:
            s = kernels._solve_s(*a, *e, x0, x1, x2)
            p, (x0, x1, x2) = s[:6], s[6:]
            if o + 1 < len(ids):
                i00, i01, i02, i11, i12, i22 = kernels._inv3s(
                    p[0], p[1], p[2], p[1], p[3], p[4], p[2], p[4], p[5]
                )
                a = [i00, i01, i02, i01, i11, i12, i02, i12, i22]
                e = [0.0, 0.0, 0.0]
    if not sequential:
        s = kernels._solve_s(*a, *e, x0, x1, x2)
        p, (x0, x1, x2) = s[:6], s[6:]
    return np.array([*p, x0, x1, x2])


def _fuse_one(pose, lms, covs, ids, z, known):
    """One particle's map update by the scalar helpers: its log-likelihood, maps in place."""
    r00, r01, r11 = R[0, 0], 0.5 * (R[0, 1] + R[1, 0]), R[1, 1]
    acc = 0.0
    for o, lid in enumerate(ids):
        if known[o]:
            mx, my = lms[lid]
            pa, pc = covs[lid, 0, 0], covs[lid, 1, 1]
            pb = 0.5 * (covs[lid, 0, 1] + covs[lid, 1, 0])
            t = kernels._terms_s(mx, my, pa, pb, pc, *pose, z[o, 0], z[o, 1], r00, r01, r11)
            out = kernels._ekf_s(mx, my, pa, pb, pc, t[0], t[1], *t[6:13])
            acc += out[5]
        else:
            out = kernels._init_s(*pose, z[o, 0], z[o, 1], r00, r01, r11)
        lms[lid] = out[0], out[1]
        covs[lid] = [[out[2], out[3]], [out[3], out[4]]]
    return acc


def _priors(poses: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The priors ``(N, 12)``, one row per particle (``kernels._priors`` gives ``(12, N)``)."""
    return kernels._priors(poses, False, np.empty((0, 3, 3)), u, DT, WB, 1, Q, FLOOR).T.copy()


@pytest.mark.parametrize("n", COUNTS)
@pytest.mark.parametrize("sequential", [False, True])
def test_refinement_equals_one_particle_at_a_time(n: int, sequential: bool) -> None:
    poses, lms, covs, _, ids, z, u, _ = scalar_state(n, n, 4)
    poses[n // 2, 0] = math.nan  # a broken particle stays its own
    prior = _priors(poses, u)
    got = kernels._refine(prior.T.copy(), lms, covs, ids, z, R, sequential).T
    want = np.array([_refine_one(prior[p], lms[p], covs[p], ids, z, sequential)
                     for p in range(n)])  # fmt: skip
    assert _same(got, want)
    ok = np.ones(n, bool)
    ok[n // 2] = False
    assert np.isfinite(got[ok]).all() and np.isnan(got[n // 2, 6:]).all()


@pytest.mark.parametrize("n", COUNTS)
def test_map_update_equals_one_particle_at_a_time(n: int) -> None:
    poses, lms, covs, _, ids, z, _, _ = scalar_state(n + 1, n, 4)
    known = np.array([True, False, True, True])
    poses[n // 2, 2] = math.nan
    lm_a, cov_a = lms.copy(), covs.copy()
    got = kernels.fuse(poses, lm_a, cov_a, ids, z, known, R)
    lm_b, cov_b = lms.copy(), covs.copy()
    want = np.array([_fuse_one(poses[p], lm_b[p], cov_b[p], ids, z, known) for p in range(n)])
    assert _same(lm_a, lm_b) and _same(cov_a, cov_b)  # the maps: bit for bit
    # the log-likelihood: one logarithm of the determinants' product, not one per observation
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-12, equal_nan=True)
    assert np.array_equal(np.isnan(got), np.isnan(want))


def test_log_likelihood_of_many_observations_neither_underflows_nor_overflows() -> None:
    """300 observations of landmarks with tiny innovation covariances (|S| ~ 1e-14 each, a
    product of 1e-4200): the log-likelihood still equals the sum of the per-observation
    terms, through the product's exact power-of-two rescaling."""
    n, f = 5, 300
    rng = np.random.default_rng(9)
    poses = np.zeros((n, 3))
    ang = rng.uniform(-np.pi, np.pi, f)
    rad = rng.uniform(2.0, 8.0, f)
    lms = np.broadcast_to(np.column_stack([rad * np.cos(ang), rad * np.sin(ang)]),
                          (n, f, 2)).copy()  # fmt: skip
    covs = np.broadcast_to(np.eye(2) * 1e-8, (n, f, 2, 2)).copy()
    r = np.diag([1e-7, 1e-7])
    z = np.column_stack([rad + 1e-4, ang - 1e-4])
    ids = np.arange(f, dtype=np.intp)
    known = np.ones(f, bool)
    got = kernels.fuse(poses, lms.copy(), covs.copy(), ids, z, known, r)
    terms = []
    for o in range(f):
        t = kernels._terms_s(lms[0, o, 0], lms[0, o, 1], 1e-8, 0.0, 1e-8, 0.0, 0.0, 0.0,
                             z[o, 0], z[o, 1], 1e-7, 0.0, 1e-7)  # fmt: skip
        terms.append(kernels._ekf_s(lms[0, o, 0], lms[0, o, 1], 1e-8, 0.0, 1e-8, t[0], t[1],
                                    *t[6:13])[5])  # fmt: skip
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got, np.full(n, math.fsum(terms)), rtol=1e-12)


def test_scaled_product_of_a_non_positive_determinant() -> None:
    """As ``log`` of the determinant would be: negative or NaN gives a NaN product, zero a
    zero one (``log`` = -inf: the log-likelihood is +inf and the particle is dropped as
    non-finite); infinite or beyond 2^+-768 gives NaN (reported, not a silent zero weight)."""
    for det in (-1e-6, math.nan, math.inf, 1e240, 1e-240):
        assert math.isnan(kernels._scaled_product(1.0, 0.0, det)[0]), det
    assert kernels._scaled_product(1.0, 0.0, 0.0) == (0.0, 0.0)


@pytest.mark.parametrize(
    ("prod", "det"),
    [(2.0**-255, 2.0**-10), (2.0**255, 2.0**10), (3e75, 1e158), (4e-76, 1e-175), (1.0, 1e200),
     (2.0**250, 2.0**-700), (1.5, 0.7)],
)  # fmt: skip
def test_scaled_product_is_exact_and_stays_in_range(prod: float, det: float) -> None:
    """``prod' 2^ex' = prod det`` exactly (power-of-two steps), ``prod'`` within 2^+-256."""
    p, ex = kernels._scaled_product(prod, 3.0, det)
    assert 2.0**-256 <= p <= 2.0**256
    assert math.log2(p) + ex - 3.0 == pytest.approx(math.log2(prod) + math.log2(det), abs=1e-12)


@pytest.mark.parametrize("n", COUNTS)
@pytest.mark.parametrize(("carry", "sequential"), [(False, False), (True, False), (True, True)])
def test_sampling_equals_one_particle_at_a_time(n: int, carry: bool, sequential: bool) -> None:
    """``fs2_propose_sample``'s vectorised priors (with a carried covariance too), sampling
    and weight correction = the scalar ``_prior_s``, ``_sample_s`` and ``_log_ratio_s`` per
    particle."""
    poses, lms, covs, carried, ids, z, u, eps = scalar_state(n + 2, n, 3)
    pv = carried if carry else np.empty((0, 3, 3))
    prior = kernels._priors(poses, carry, pv, u, DT, WB, 1, Q, FLOOR).T.copy()
    qt, ft = (Q[0, 0], Q[0, 1], Q[1, 0], Q[1, 1]), tuple(FLOOR.ravel())
    zero = (0.0,) * 9
    for p in range(n):  # the priors against the scalar helper
        pvp = tuple(carried[p].ravel()) if carry else zero
        one = kernels._prior_s(*poses[p], carry, pvp, u[0], u[1], DT, WB, 1, qt, ft,
                               math.sin(u[1]), math.cos(u[1]))  # fmt: skip
        assert _same(prior[p], np.array(one))
    ref = kernels._refine(prior.T.copy(), lms, covs, ids, z, R, sequential).T
    got, corr = poses.copy(), np.zeros(n)
    kernels.fs2_propose_sample(got, pv, carry, u, DT, WB, 1, Q, FLOOR, lms, covs, ids, z, R,
                               sequential, eps, corr)  # fmt: skip
    for p in range(n):
        s = kernels._sample_s(*ref[p, 6:9], *ref[p, :6], *eps[p])
        lr = kernels._log_ratio_s(*s[:3], *prior[p, :3], *prior[p, [3, 4, 5, 7, 8, 11]],
                                  *ref[p, 6:9], *s[3:])  # fmt: skip
        assert _same(got[p], np.array(s[:3])) and _same(corr[p : p + 1], np.array([lr]))
