"""GRR's mechanism, step by step: the paper's own diagnostics and the per-condition group shares.

Computed in every run of a study, whatever its resampler (:class:`StepDiagnostics`, called from
:func:`grr_env.study.runner.replay`), on what the resampler saw at step ``t``: the normalised
pre-resampling weights ``w (N,)`` and poses ``(N, 3)`` (:attr:`filters.belief.Belief.
pre_resample_weights` / ``pre_resample_poses``) and the true pose after the step.

Per-step record arrays ``(T,)`` (NaN where undefined, and after a divergence):

``rejection_ratio``
    share of the ``N`` particles with no copy in the step's resampling,
    ``1 - distinct ancestors / N``; NaN on steps that did not resample. The paper: 23.94 %.
``weight_cv``
    ``std(w) / mean(w)`` of the normalised weights at resampling (population std, so
    ``= N std(w)``); NaN on steps that did not resample. The paper: 28.41 %.
``groups_all_above_mean`` / ``groups_even`` / ``groups_qualifying``
    share of the KD groups (the non-empty cells at GRR's depth) in which every member's weight
    is above ``weight_floor`` x the mean / whose weights are even, ``(max - min) / max <
    evenness`` / that pass all of GRR's conditions (those two and ``min_group_size``). The
    grouping and the tests are GRR's own (:meth:`filters.grr.GrrResampler.group_conditions`,
    one compiled implementation) with the study's GRR parameters, and need no resampling, so
    they are computed at every step of every resampler's runs.
``weight_position_corr``
    Spearman rank correlation between a particle's weight and its xy distance to the true pose
    (negative: the heavier particles are the nearer ones); NaN when the weights or the
    distances are all equal (e.g. a step with no observation).

A run's summary value (:mod:`grr_env.study.aggregate`) is the mean over the steps where the
per-step value is defined.

Why the paper's first two numbers are a pair to check: a scheme that gives each particle
``floor(N w)`` or ``ceil(N w)`` copies (RSR, systematic) rejects particle ``i`` exactly when
``N w_i < 1`` happens to round down, with expected rejection ratio ``mean (1 - N w)_+`` = half
the mean absolute deviation of ``N w``; std >= mean absolute deviation gives
``weight_cv >= 2 x rejection_ratio`` on the same weights (:func:`floor_ceil_rejection_bound`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from filters.grr import GroupConditions, GrrResampler

FloatArray = NDArray[np.float64]

#: The record keys this module adds, in order.
DIAGNOSTIC_KEYS: tuple[str, ...] = (
    "rejection_ratio",
    "weight_cv",
    "groups_all_above_mean",
    "groups_even",
    "groups_qualifying",
    "weight_position_corr",
)


def rejection_ratio(ancestors: ArrayLike, n_particles: int) -> float:
    """Share of the ``n_particles`` particles with no copy among the ``(N,)`` ``ancestors``."""
    a = np.asarray(ancestors)
    if a.ndim != 1 or n_particles < 1 or (a.size and (a.min() < 0 or a.max() >= n_particles)):
        raise ValueError(f"ancestors must be a (N,) array of indices in [0, {n_particles})")
    return 1.0 - np.unique(a).size / n_particles


def weight_cv(weights: ArrayLike) -> float:
    """``std / mean`` (population std) of ``(N,)`` non-negative weights, normalised here."""
    w = np.asarray(weights, dtype=np.float64)
    s = float(w.sum()) if w.ndim == 1 else float("nan")
    if w.ndim != 1 or w.size == 0 or not np.isfinite(s) or s <= 0 or (w < 0).any():
        raise ValueError("weights must be a (N,) non-negative array with a positive finite sum")
    w = w / s
    return float(np.std(w) * w.size)


def floor_ceil_rejection_bound(weights: ArrayLike) -> float:
    """Expected rejection ratio ``mean (1 - N w)_+`` of a floor/ceil scheme (RSR, systematic)
    on ``(N,)`` weights; never more than half of :func:`weight_cv` (module docstring)."""
    w = np.asarray(weights, dtype=np.float64)
    nw = w / w.sum() * w.size
    return float(np.mean(np.maximum(1.0 - nw, 0.0)))


def group_shares(conditions: GroupConditions) -> tuple[float, float, float]:
    """``(all above the mean, even, qualifying)``: shares of the groups passing each condition."""
    g = conditions.ids.shape[0]
    if g == 0:
        return float("nan"), float("nan"), float("nan")
    return (
        float(np.count_nonzero(conditions.all_above_mean)) / g,
        float(np.count_nonzero(conditions.even)) / g,
        float(np.count_nonzero(conditions.qualifying)) / g,
    )


def average_ranks(a: FloatArray) -> FloatArray:
    """Ranks ``1 .. N`` of a ``(N,)`` series, ties sharing their average rank (as
    ``scipy.stats.rankdata``; numpy only, several times faster on small series)."""
    n = a.shape[0]
    order = np.argsort(a, kind="mergesort")
    sa = a[order]
    edges = np.flatnonzero(np.concatenate(([True], sa[1:] != sa[:-1], [True])))
    ranks_sorted = np.repeat((edges[:-1] + edges[1:] + 1) / 2.0, np.diff(edges))
    out = np.empty(n)
    out[order] = ranks_sorted
    return out


def spearman(x: ArrayLike, y: ArrayLike) -> float:
    """Spearman rank correlation of two ``(N,)`` series (ties: average ranks); NaN when either
    is constant or ``N < 2``."""
    a = np.asarray(x, dtype=np.float64)
    b = np.asarray(y, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"x and y must be (N,) series of one length, got {a.shape}, {b.shape}")
    if a.size < 2:
        return float("nan")
    ra = average_ranks(a) - (a.size + 1) / 2.0
    rb = average_ranks(b) - (b.size + 1) / 2.0
    den = float(np.sqrt(np.dot(ra, ra) * np.dot(rb, rb)))
    return float(np.dot(ra, rb) / den) if den > 0 else float("nan")


def weight_position_corr(weights: ArrayLike, poses: ArrayLike, true_pose: ArrayLike) -> float:
    """Spearman correlation of ``(N,)`` weights with the particles' xy distance [m] to
    ``true_pose`` (``poses (N, 2+)``, ``true_pose (2+,)``)."""
    p = np.asarray(poses, dtype=np.float64)
    t = np.asarray(true_pose, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 2 or t.shape[0] < 2:
        raise ValueError(f"poses must be (N, 2+) and true_pose (2+,), got {p.shape}, {t.shape}")
    d = np.hypot(p[:, 0] - t[0], p[:, 1] - t[1])
    return spearman(weights, d)


def grouping_for(config: Any) -> GrrResampler:
    """The GRR whose grouping and conditions a study's diagnostics use: the study's own GRR
    parameters (``config.params_for("grr")``), the paper's where none are given."""
    return GrrResampler(**config.params_for("grr"))


class StepDiagnostics:
    """Collects the per-step diagnostics of one run (module docstring).

    Args:
        t_steps: ``T``, the steps of the run.
        grouping: the GRR whose grouping and conditions are evaluated (:func:`grouping_for`).
    """

    def __init__(self, t_steps: int, grouping: GrrResampler) -> None:
        self.grouping = grouping
        self._arrays: dict[str, FloatArray] = {k: np.full(t_steps, np.nan) for k in DIAGNOSTIC_KEYS}

    def record(self, t: int, belief: Any, true_pose: ArrayLike) -> None:
        """Step ``t``'s values from a :class:`filters.belief.Belief` and the true pose after it."""
        w = np.asarray(belief.pre_resample_weights, dtype=np.float64)
        poses = np.asarray(belief.pre_resample_poses, dtype=np.float64)
        a = self._arrays
        if belief.resampled:
            a["rejection_ratio"][t] = rejection_ratio(belief.ancestors, w.shape[0])
            a["weight_cv"][t] = weight_cv(w)
        cond = self.grouping.group_conditions_unchecked(w, np.ascontiguousarray(poses))
        shares = group_shares(cond)
        a["groups_all_above_mean"][t], a["groups_even"][t], a["groups_qualifying"][t] = shares
        a["weight_position_corr"][t] = weight_position_corr(w, poses, true_pose)

    def arrays(self) -> dict[str, FloatArray]:
        """The ``(T,)`` arrays, keyed as :data:`DIAGNOSTIC_KEYS`."""
        return dict(self._arrays)
