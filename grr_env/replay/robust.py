"""Robust updates for replays: a χ² innovation gate, an outlier-inflating (clipped) update and
range-proportional observation noise, around any filter of the registry.

Known data association trusts every sighting's identity; on real logs a misread barcode that is
another valid landmark's, a reflection or a sighting taken during a timing glitch is fused as if
it were right. :class:`RobustFilter` wraps any filter of the registry and, before each step,
tests each sighting of an already-mapped landmark against the filter's own belief — nothing in
:mod:`filters` changes:

* predicted pose ``m' = f(m, u, dt)`` from the belief's mean ``m``, with covariance
  ``P' = Gx P Gx^T + Gu Q Gu^T`` (belief pose covariance ``P``, control covariance ``Q``);
* predicted sighting ``h(m', l_j)`` of the belief's landmark mean ``l_j`` and innovation
  ``v = z - h`` (bearing wrapped), with covariance ``S = Hx P' Hx^T + Hl C_j Hl^T + R``
  (``C_j`` the belief's landmark covariance, ``R`` the observation noise; pose-landmark
  cross-covariance ignored);
* ``d^2 = v^T S^-1 v`` against the χ²(2) quantile of probability ``gate``
  (``-2 ln(1 - gate)``; 13.8 for 0.999).

A sighting beyond the gate is dropped (``outlier_inflation=False``), or — the heavy-tailed
option — fused with its innovation shrunk onto the gate boundary, ``z' = h + v sqrt(g / d^2)``:
the update a Huber-type M-estimator makes (equivalently, the sighting's noise inflated by
``d^2 / g``), so a gross error moves the estimate by at most a bounded amount. First sightings
(no estimate yet) are never gated. Per run the tests and rejections are counted
(:class:`GateStats`, record keys ``gate_tested``, ``gate_rejected``).
"""

from __future__ import annotations

import contextlib
import itertools
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from filters.motion import jacobians, wrap_angle
from filters.motion import step as motion_step

FloatArray = NDArray[np.float64]


def chi2_2_quantile(p: float) -> float:
    """The χ²(2) quantile of probability ``p``: ``-2 ln(1 - p)``."""
    return -2.0 * math.log1p(-p)


@dataclass
class GateStats:
    """Counts of one run: sightings tested, rejected (beyond the gate)."""

    enabled: bool = False
    tested: int = 0
    rejected: int = 0

    def record(self) -> dict[str, Any]:
        """Record keys (none when the gate is off)."""
        if not self.enabled:
            return {}
        return {"gate_tested": np.asarray(self.tested), "gate_rejected": np.asarray(self.rejected)}


def innovations(
    belief: Any, control: FloatArray, dt: float, obs: FloatArray, q: FloatArray, r: FloatArray,
    motion: str, wheelbase: float,
) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:  # fmt: skip
    """Innovations of ``obs (k, 3)`` against a belief propagated by ``control`` over ``dt``.

    ``r``: the observation covariance ``(2, 2)``, or one per row ``(k, 2, 2)``.

    Returns ``(v (k, 2), S (k, 2, 2), predicted (k, 2), mapped (k,))``; rows of unmapped
    landmarks have NaN ``v`` and ``mapped`` False.
    """
    k = obs.shape[0]
    v = np.full((k, 2), np.nan)
    s = np.full((k, 2, 2), np.nan)
    pred = np.full((k, 2), np.nan)
    ids = obs[:, 0].astype(np.intp)
    mapped = np.asarray(belief.seen, dtype=bool)[ids] if k else np.zeros(0, dtype=bool)
    if not mapped.any():
        return v, s, pred, mapped
    m = np.asarray(belief.pose_mean, dtype=np.float64)[None, :]
    gx, gu = jacobians(motion, m, control, dt, wheelbase)
    m2 = motion_step(motion, m, control, dt, wheelbase)[0]
    p = gx[0] @ np.asarray(belief.pose_cov) @ gx[0].T + gu[0] @ q @ gu[0].T
    j = ids[mapped]
    lm = np.asarray(belief.landmark_means)[j]
    c = np.asarray(belief.landmark_covs)[j]
    dx, dy = lm[:, 0] - m2[0], lm[:, 1] - m2[1]
    d2 = np.maximum(dx * dx + dy * dy, 1e-12)
    d = np.sqrt(d2)
    zero = np.zeros_like(d)
    hx = np.stack([np.stack([-dx / d, -dy / d, zero], -1),
                   np.stack([dy / d2, -dx / d2, -np.ones_like(d)], -1)], 1)  # fmt: skip
    hl = np.stack([np.stack([dx / d, dy / d], -1), np.stack([-dy / d2, dx / d2], -1)], 1)
    r_rows = r if r.ndim == 2 else r[mapped]
    sm = hx @ p @ hx.transpose(0, 2, 1) + hl @ c @ hl.transpose(0, 2, 1) + r_rows
    zp = np.column_stack([d, wrap_angle(np.arctan2(dy, dx) - m2[2])])
    z = obs[mapped, 1:3]
    v[mapped] = np.column_stack([z[:, 0] - zp[:, 0], wrap_angle(z[:, 1] - zp[:, 1])])
    s[mapped] = sm
    pred[mapped] = zp
    return v, s, pred, mapped


def mahalanobis2(v: FloatArray, s: FloatArray) -> FloatArray:
    """``v_i^T S_i^-1 v_i`` for ``v (k, 2)``, ``S (k, 2, 2)`` (NaN rows stay NaN)."""
    det = s[:, 0, 0] * s[:, 1, 1] - s[:, 0, 1] * s[:, 1, 0]
    a = s[:, 1, 1] * v[:, 0] ** 2 - 2.0 * s[:, 0, 1] * v[:, 0] * v[:, 1] + s[:, 0, 0] * v[:, 1] ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        out: FloatArray = a / det
    return out


class RobustFilter:
    """``inner`` with range-proportional noise and/or the χ² gate of the module docstring.

    Args:
        inner: a filter of the registry (``step``, ``belief``, ``reset``, ``obs_cov``,
            ``control_cov``, ``motion``).
        gate: χ² probability of the gate, ``None``: no gate.
        outlier_inflation: clip sightings beyond the gate onto it instead of dropping them.
        stats: where the gate's counts go.
        range_per_metre: range sigma per metre of range: before each step ``inner.obs_cov`` is
            set to ``diag((range_per_metre * r)^2, bearing var)`` with ``r`` the RMS range of the
            step's sightings (the filter takes one R per step), and the gate uses each
            sighting's own range. ``None``: the filter's R throughout.
        control_psd: ``(v_psd [(m/s)^2 s], omega_psd [(rad/s)^2 s])`` white-noise densities of
            the odometry: before each step ``inner.control_cov`` is set to ``diag(psd) / dt``,
            so steps of any length (timing gaps, cuts at sighting times) get the variance of
            their own duration. ``None``: the filter's Q throughout.
    """

    def __init__(
        self, inner: Any, gate: float | None = None, outlier_inflation: bool = False,
        stats: GateStats | None = None, range_per_metre: float | None = None,
        control_psd: tuple[float, float] | None = None,
    ) -> None:  # fmt: skip
        self.inner = inner
        self.threshold = chi2_2_quantile(gate) if gate is not None else math.inf
        self.inflate = bool(outlier_inflation)
        self.stats = stats if stats is not None else GateStats(enabled=gate is not None)
        self.range_per_metre = range_per_metre
        self._bearing_var = float(np.asarray(inner.obs_cov)[1, 1])
        self._psd = None if control_psd is None else np.asarray(control_psd, dtype=np.float64)
        if self._psd is not None and not (
            self._psd.shape == (2,) and np.all(np.isfinite(self._psd)) and np.all(self._psd >= 0)
        ):
            raise ValueError(
                f"control_psd must be two finite non-negative densities, got {control_psd!r}"
            )
        self._belief: Any = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def reset(self, initial_pose: ArrayLike, initial_cov: ArrayLike | None = None) -> None:
        """Reset the wrapped filter."""
        self.inner.reset(initial_pose, initial_cov)
        self._belief = None

    def belief(self) -> Any:
        """The wrapped filter's belief (kept for the next step's gate)."""
        self._belief = self.inner.belief()
        return self._belief

    def step(self, control: ArrayLike, observations: ArrayLike, dt: float) -> None:
        """Set the step's Q and R, gate ``observations`` against the belief, step the wrapped
        filter."""
        obs = np.asarray(observations, dtype=np.float64).reshape(-1, 3)
        if self._psd is not None:
            if not (math.isfinite(dt) and dt > 0):
                raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
            self.inner.control_cov = np.diag(self._psd / float(dt))
        k = self.range_per_metre
        if obs.shape[0] and k is not None:
            rms = float(np.sqrt(np.mean(obs[:, 1] ** 2)))
            self.inner.obs_cov = np.diag([(k * max(rms, 1e-3)) ** 2, self._bearing_var])
        if obs.shape[0] and math.isfinite(self.threshold):
            if k is None:
                r: FloatArray = np.asarray(self.inner.obs_cov, dtype=np.float64)
            else:
                r = np.zeros((obs.shape[0], 2, 2))
                r[:, 0, 0] = (k * np.maximum(obs[:, 1], 1e-3)) ** 2
                r[:, 1, 1] = self._bearing_var
            b = self._belief if self._belief is not None else self.inner.belief()
            v, s, pred, mapped = innovations(
                b, np.asarray(control, dtype=np.float64), float(dt), obs,
                self.inner.control_cov, r, self.inner.motion,
                float(getattr(self.inner, "wheelbase", 1.0)),
            )  # fmt: skip
            d2 = mahalanobis2(v, s)
            out = mapped & ~(d2 <= self.threshold)  # NaN (degenerate S) counts as outside
            self.stats.tested += int(np.count_nonzero(mapped))
            self.stats.rejected += int(np.count_nonzero(out))
            if out.any():
                if self.inflate:
                    obs = obs.copy()
                    scale = np.sqrt(self.threshold / d2[out])
                    scale = np.where(np.isfinite(scale), scale, 0.0)
                    obs[out, 1] = pred[out, 0] + v[out, 0] * scale
                    obs[out, 2] = wrap_angle(pred[out, 1] + v[out, 1] * scale)
                else:
                    obs = obs[~out]
        self._belief = None
        self.inner.step(control, obs, dt)


_COUNTER = itertools.count()


def filter_factory(config: Any, trace: Any) -> tuple[Callable[..., Any], GateStats]:
    """``(make, stats)``: a ``filters.make``-like factory applying ``config``'s gate and range
    noise, and ``trace``'s per-step control covariance when its steps are cut at the sighting
    times (:func:`trace_control_psd`)."""
    import filters

    stats = GateStats(enabled=config.gate is not None)
    per_metre = _range_per_metre(config)
    psd = trace_control_psd(trace)
    if config.gate is None and per_metre is None and psd is None:
        return filters.make, stats

    def make(name: str, **params: Any) -> Any:
        return RobustFilter(filters.make(name, **params), config.gate,
                            bool(config.outlier_inflation), stats, per_metre, psd)  # fmt: skip

    return make, stats


def trace_control_psd(trace: Any) -> tuple[float, float] | None:
    """The odometry densities ``model["control_psd"]`` of a trace cut at its sighting times
    (``meta["obs_assignment"] == "exact"``: steps of uneven length, each to get
    ``diag(psd) / dt``); ``None`` for other traces (their steps share one Q)."""
    if trace.meta.get("obs_assignment") != "exact":
        return None
    psd = trace.model.get("control_psd")
    if psd is None:
        raise ValueError("a trace cut at its sighting times needs model['control_psd']")
    return float(psd[0]), float(psd[1])


def _range_per_metre(config: Any) -> float | None:
    """The range sigma per metre of a range-proportional ``config`` (else ``None``)."""
    if getattr(config, "effective_range_noise", "constant") != "proportional":
        return None
    if config.noise_model is None:
        raise ValueError("the noise model is not resolved yet (resolve_noise)")
    return float(config.noise_model[2])


@contextlib.contextmanager
def registered_filter(
    filter_name: str, config: Any, trace: Any
) -> Iterator[tuple[str, GateStats]]:
    """A registry name building ``filter_name`` for replaying ``trace`` with ``config``'s gate
    (:func:`filter_factory`), while in the block.

    Yields ``(name, stats)``: pass ``name`` to code that builds filters by name (the harness's
    :func:`grr_env.study.runner.replay`); ``stats`` counts that filter's gate decisions. When
    nothing needs wrapping (no gate, constant range noise, a trace of even steps), ``name`` is
    ``filter_name`` itself.
    """
    import filters

    make, stats = filter_factory(config, trace)
    if make is filters.make:  # nothing to wrap
        yield filter_name, stats
        return
    from filters.registry import register_filter, unregister_filter

    name = f"{filter_name}+robust{next(_COUNTER)}"
    register_filter(name, lambda **params: make(filter_name, **params))
    try:
        yield name, stats
    finally:
        unregister_filter(name)
