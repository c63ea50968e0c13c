"""Range–bearing observation model, vectorised over any batch (particles × observations).

The filter's own hot path is compiled (:mod:`filters.kernels`); these numpy versions serve
everything else that needs the model (association gating, metrics, tests).

A landmark ``l = (lx, ly)`` seen from pose ``p = (x, y, theta)`` gives ::

    range   r = sqrt(dx**2 + dy**2),                 dx = lx - x, dy = ly - y
    bearing b = wrap(atan2(dy, dx) - theta)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from filters.motion import wrap_angle

FloatArray = NDArray[np.float64]


def predict_observation(poses: FloatArray, lm: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Expected observation and its Jacobian with respect to the landmark.

    Args:
        poses: ``(..., 3)`` robot poses (broadcast against ``lm``).
        lm: ``(..., 2)`` landmark positions [m].

    Returns:
        ``(zp (..., 2), Hf (..., 2, 2))``: predicted ``(range, bearing)`` and ``d z / d lm``.
        The Jacobian with respect to the pose is ``pose_jacobian(Hf)``.
    """
    dx = lm[..., 0] - poses[..., 0]
    dy = lm[..., 1] - poses[..., 1]
    d2 = dx * dx + dy * dy
    d = np.sqrt(d2)
    shape = dx.shape
    zp = np.empty((*shape, 2))
    zp[..., 0] = d
    zp[..., 1] = wrap_angle(np.arctan2(dy, dx) - poses[..., 2])
    hf = np.empty((*shape, 2, 2))
    hf[..., 0, 0] = dx / d
    hf[..., 0, 1] = dy / d
    hf[..., 1, 0] = -dy / d2
    hf[..., 1, 1] = dx / d2
    return zp, hf


def pose_jacobian(hf: FloatArray) -> FloatArray:
    """``d z / d pose`` ``(..., 2, 3)`` from ``Hf``: ``[-Hf | (0, -1)^T]``."""
    hv = np.zeros((*hf.shape[:-2], 2, 3))
    hv[..., :, :2] = -hf
    hv[..., 1, 2] = -1.0
    return hv


def innovation(z: FloatArray, zp: FloatArray) -> FloatArray:
    """``z - zp`` with the bearing component wrapped; ``(..., 2)``."""
    v = z - zp
    v[..., 1] = wrap_angle(v[..., 1])
    return v


def inverse_observation(poses: FloatArray, z: FloatArray, obs_cov: FloatArray) -> tuple[
    FloatArray, FloatArray
]:
    """Initialise landmarks from first sightings.

    Args:
        poses: ``(..., 3)`` poses the landmarks were seen from.
        z: ``(..., 2)`` observations ``(range [m], bearing [rad])``.
        obs_cov: ``(2, 2)`` observation covariance R.

    Returns:
        ``(mean (..., 2), cov (..., 2, 2))`` with ``cov = Gz R Gz^T``.
    """
    r = z[..., 0]
    a = poses[..., 2] + z[..., 1]
    ca, sa = np.cos(a), np.sin(a)
    mean = np.empty((*np.broadcast_shapes(poses.shape[:-1], z.shape[:-1]), 2))
    mean[..., 0] = poses[..., 0] + r * ca
    mean[..., 1] = poses[..., 1] + r * sa
    gz = np.empty((*mean.shape[:-1], 2, 2))
    gz[..., 0, 0] = ca
    gz[..., 0, 1] = -r * sa
    gz[..., 1, 0] = sa
    gz[..., 1, 1] = r * ca
    cov = gz @ obs_cov @ np.swapaxes(gz, -1, -2)
    return mean, symmetrize(cov)


def symmetrize(m: FloatArray) -> FloatArray:
    """``(M + M^T) / 2`` over the last two axes."""
    return 0.5 * (m + np.swapaxes(m, -1, -2))
