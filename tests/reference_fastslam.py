"""A straightforward one-particle-at-a-time FastSLAM (plain numpy and filterpy), for tests only.

Deliberately written the slow, obvious way — Python loops over particles and observations,
scalar Jacobians, filterpy's ExtendedKalmanFilter for the landmark update — so that the batched
implementation in :mod:`filters.fastslam` can be checked against it.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def bicycle(pose: np.ndarray, u: np.ndarray, dt: float, wb: float) -> np.ndarray:
    x, y, th = pose
    v, g = u
    return np.array(
        [x + v * dt * math.cos(g + th), y + v * dt * math.sin(g + th),
         wrap(th + v * dt * math.sin(g) / wb)]
    )


def bicycle_gu(pose: np.ndarray, u: np.ndarray, dt: float, wb: float) -> np.ndarray:
    th = pose[2]
    v, g = u
    return np.array(
        [
            [dt * math.cos(g + th), -v * dt * math.sin(g + th)],
            [dt * math.sin(g + th), v * dt * math.cos(g + th)],
            [dt * math.sin(g) / wb, v * dt * math.cos(g) / wb],
        ]
    )


def observe(pose: np.ndarray, lm: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    dx, dy = lm[0] - pose[0], lm[1] - pose[1]
    d2 = dx * dx + dy * dy
    d = math.sqrt(d2)
    zp = np.array([d, wrap(math.atan2(dy, dx) - pose[2])])
    hv = np.array([[-dx / d, -dy / d, 0.0], [dy / d2, -dx / d2, -1.0]])
    hf = np.array([[dx / d, dy / d], [-dy / d2, dx / d2]])
    return zp, hv, hf


def gauss_logpdf(d: np.ndarray, cov: np.ndarray) -> float:
    k = d.shape[0]
    return float(
        -0.5 * d @ np.linalg.solve(cov, d) - 0.5 * np.log(np.linalg.det(cov))
        - 0.5 * k * np.log(2 * np.pi)
    )


def proposal(pose, u, dt, wb, q, r, floor_cov, lms, covs, zs):
    """FastSLAM 2.0 proposal for one particle, information form at the predicted pose."""
    x_pred = bicycle(pose, u, dt, wb)
    gu = bicycle_gu(pose, u, dt, wb)
    pv0 = gu @ q @ gu.T + floor_cov
    info = np.linalg.inv(pv0)
    eta = np.zeros(3)
    for lm, p, z in zip(lms, covs, zs, strict=True):
        zp, hv, hf = observe(x_pred, lm)
        v = z - zp
        v[1] = wrap(v[1])
        sf = hf @ p @ hf.T + r
        si = np.linalg.inv(sf)
        info += hv.T @ si @ hv
        eta += hv.T @ si @ v
    pv = np.linalg.inv(info)
    xv = x_pred + pv @ eta
    xv[2] = wrap(xv[2])
    return x_pred, pv0, xv, pv


def ekf_update_filterpy(mean, cov, z, pose, r):
    """One landmark EKF update with filterpy's ExtendedKalmanFilter."""
    ekf = ExtendedKalmanFilter(dim_x=2, dim_z=2)
    ekf.x = mean.astype(float).copy()
    ekf.P = cov.astype(float).copy()
    ekf.R = r
    ekf.Q = np.zeros((2, 2))

    def hjac(x):
        return observe(pose, x)[2]

    def hx(x):
        return observe(pose, x)[0]

    def residual(a, b):
        d = a - b
        d[1] = wrap(d[1])
        return d

    zp = hx(ekf.x)
    p = ekf.P
    hf = hjac(ekf.x)
    s = hf @ p @ hf.T + r
    v = residual(np.asarray(z, float), zp)
    loglik = gauss_logpdf(v, s)
    ekf.update(np.asarray(z, float), HJacobian=hjac, Hx=hx, residual=residual)
    return ekf.x.copy(), ekf.P.copy(), loglik
