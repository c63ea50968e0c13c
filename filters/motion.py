"""Vehicle motion models, batched over particles.

Two models, both mapping a pose ``(x [m], y [m], theta [rad])`` and a control over a time step
``dt [s]`` to the next pose. Every function accepts poses of shape ``(N, 3)`` (or ``(3,)``) and a
control of shape ``(2,)`` shared by all rows or ``(N, 2)`` one per row; the result has the shape of
the poses. Headings are wrapped to ``[-pi, pi)``.

* **bicycle** (Tim Bailey's FastSLAM simulator): control ``(V [m/s], G [rad])`` — speed and
  steering angle of the front wheel, ``wheelbase`` in metres::

      x' = x + V dt cos(G + theta)
      y' = y + V dt sin(G + theta)
      theta' = theta + V dt sin(G) / wheelbase

* **unicycle** (differential drive, e.g. the MRCLAM robots): control ``(v [m/s], omega [rad/s])``,
  integrated at the mid-point heading (second order, exact for straight lines)::

      x' = x + v dt cos(theta + omega dt / 2)
      y' = y + v dt sin(theta + omega dt / 2)
      theta' = theta + omega dt

``*_jacobians`` return ``(Gx, Gu)``: the derivative of the next pose with respect to the pose,
``(N, 3, 3)``, and with respect to the control, ``(N, 3, 2)``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

MotionModel = Literal["bicycle", "unicycle"]
MOTION_MODELS: tuple[str, ...] = ("bicycle", "unicycle")

FloatArray = NDArray[np.float64]


def wrap_angle(a: FloatArray | float) -> FloatArray:
    """Wrap angles [rad] to ``[-pi, pi)``; any shape."""
    return np.asarray((np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi, dtype=np.float64)


def bicycle_step(poses: FloatArray, control: FloatArray, dt: float, wheelbase: float) -> FloatArray:
    """Advance poses ``(..., 3)`` by the bicycle model; ``control`` is ``(V, G)`` or ``(N, 2)``."""
    p = np.asarray(poses, dtype=np.float64)
    u = np.asarray(control, dtype=np.float64)
    v = u[..., 0]
    g = u[..., 1]
    th = p[..., 2]
    out = np.empty(np.broadcast_shapes(p.shape, (*u.shape[:-1], 3)), dtype=np.float64)
    out[..., 0] = p[..., 0] + v * dt * np.cos(g + th)
    out[..., 1] = p[..., 1] + v * dt * np.sin(g + th)
    out[..., 2] = wrap_angle(th + v * dt * np.sin(g) / wheelbase)
    return out


def bicycle_jacobians(
    poses: FloatArray, control: FloatArray, dt: float, wheelbase: float
) -> tuple[FloatArray, FloatArray]:
    """``(Gx (N,3,3), Gu (N,3,2))`` of :func:`bicycle_step` at ``poses (N,3)``."""
    p = np.atleast_2d(np.asarray(poses, dtype=np.float64))
    u = np.asarray(control, dtype=np.float64)
    n = p.shape[0]
    v = np.broadcast_to(u[..., 0], (n,))
    g = np.broadcast_to(u[..., 1], (n,))
    a = g + p[:, 2]
    ca, sa = np.cos(a), np.sin(a)
    gx = np.zeros((n, 3, 3))
    gx[:, 0, 0] = 1.0
    gx[:, 1, 1] = 1.0
    gx[:, 2, 2] = 1.0
    gx[:, 0, 2] = -v * dt * sa
    gx[:, 1, 2] = v * dt * ca
    gu = np.empty((n, 3, 2))
    gu[:, 0, 0] = dt * ca
    gu[:, 0, 1] = -v * dt * sa
    gu[:, 1, 0] = dt * sa
    gu[:, 1, 1] = v * dt * ca
    gu[:, 2, 0] = dt * np.sin(g) / wheelbase
    gu[:, 2, 1] = v * dt * np.cos(g) / wheelbase
    return gx, gu


def unicycle_step(poses: FloatArray, control: FloatArray, dt: float) -> FloatArray:
    """Advance poses ``(..., 3)`` by the unicycle model; control ``(v, omega)`` or ``(N, 2)``."""
    p = np.asarray(poses, dtype=np.float64)
    u = np.asarray(control, dtype=np.float64)
    v = u[..., 0]
    w = u[..., 1]
    th = p[..., 2]
    mid = th + 0.5 * w * dt
    out = np.empty(np.broadcast_shapes(p.shape, (*u.shape[:-1], 3)), dtype=np.float64)
    out[..., 0] = p[..., 0] + v * dt * np.cos(mid)
    out[..., 1] = p[..., 1] + v * dt * np.sin(mid)
    out[..., 2] = wrap_angle(th + w * dt)
    return out


def unicycle_jacobians(
    poses: FloatArray, control: FloatArray, dt: float
) -> tuple[FloatArray, FloatArray]:
    """``(Gx (N,3,3), Gu (N,3,2))`` of :func:`unicycle_step` at ``poses (N,3)``."""
    p = np.atleast_2d(np.asarray(poses, dtype=np.float64))
    u = np.asarray(control, dtype=np.float64)
    n = p.shape[0]
    v = np.broadcast_to(u[..., 0], (n,))
    w = np.broadcast_to(u[..., 1], (n,))
    mid = p[:, 2] + 0.5 * w * dt
    cm, sm = np.cos(mid), np.sin(mid)
    gx = np.zeros((n, 3, 3))
    gx[:, 0, 0] = 1.0
    gx[:, 1, 1] = 1.0
    gx[:, 2, 2] = 1.0
    gx[:, 0, 2] = -v * dt * sm
    gx[:, 1, 2] = v * dt * cm
    gu = np.zeros((n, 3, 2))
    gu[:, 0, 0] = dt * cm
    gu[:, 0, 1] = -0.5 * v * dt * dt * sm
    gu[:, 1, 0] = dt * sm
    gu[:, 1, 1] = 0.5 * v * dt * dt * cm
    gu[:, 2, 1] = dt
    return gx, gu


def step(
    model: str, poses: FloatArray, control: FloatArray, dt: float, wheelbase: float = 1.0
) -> FloatArray:
    """Dispatch to :func:`bicycle_step` or :func:`unicycle_step` by name."""
    if model == "bicycle":
        return bicycle_step(poses, control, dt, wheelbase)
    if model == "unicycle":
        return unicycle_step(poses, control, dt)
    raise ValueError(f"unknown motion model {model!r}; valid: {', '.join(MOTION_MODELS)}")


def jacobians(
    model: str, poses: FloatArray, control: FloatArray, dt: float, wheelbase: float = 1.0
) -> tuple[FloatArray, FloatArray]:
    """Dispatch to the Jacobians of the named model."""
    if model == "bicycle":
        return bicycle_jacobians(poses, control, dt, wheelbase)
    if model == "unicycle":
        return unicycle_jacobians(poses, control, dt)
    raise ValueError(f"unknown motion model {model!r}; valid: {', '.join(MOTION_MODELS)}")
