"""grr-slam filters: FastSLAM 1.0/2.0 with pluggable resamplers (RSR, GRR, classic schemes).

Usable without Gymnasium::

    import numpy as np
    import filters

    flt = filters.make("fastslam2", resampler="grr", n_particles=50, seed=0, n_landmarks=50)
    flt.reset(np.zeros(3))
    flt.step(control=[1.0, 0.0], observations=[[3, 4.2, 0.3]], dt=0.1)
    belief = flt.belief()          # pose_mean (3,), pose_cov (3, 3), landmark_means (F, 2), ...

Filters and resamplers are looked up by name; third-party ones register in code
(:func:`register_filter`, :func:`register_resampler`) or through the entry-point groups
``grr_slam.filters`` and ``grr_slam.resamplers``.
"""

from __future__ import annotations

from typing import Any

from filters import association as _association  # noqa: F401  (installs association="ml")
from filters.belief import Belief, GrrSelection
from filters.fastslam import FastSLAM1, FastSLAM2, FastSLAMBase, FilterDivergedError
from filters.registry import (
    available_filters,
    available_resamplers,
    get_filter_factory,
    get_resampler,
    register_filter,
    register_resampler,
    resample,
)
from filters.resampling import Resampler, ResampleResult
from filters.weights import ess, normalize_log_weights

__all__ = [
    "Belief",
    "FastSLAM1",
    "FastSLAM2",
    "FastSLAMBase",
    "FilterDivergedError",
    "GrrSelection",
    "ResampleResult",
    "Resampler",
    "available_filters",
    "available_resamplers",
    "ess",
    "get_filter_factory",
    "get_resampler",
    "make",
    "normalize_log_weights",
    "register_filter",
    "register_resampler",
    "resample",
]


def make(name: str = "fastslam2", **params: Any) -> FastSLAMBase:
    """Build the filter registered as ``name`` (``"fastslam2"``, ``"fastslam1"``, plugins).

    ``params`` go to the filter's constructor; for the built-in filters see
    :class:`filters.fastslam.FastSLAMBase` (``resampler``, ``n_particles``, ``seed``,
    ``n_landmarks``, ``motion``, ``wheelbase``, ``control_cov``, ``obs_cov``,
    ``resample_threshold``, ``resampler_params``, ``pose_floor``, and ``association``:
    ``"known"`` (ids in the observations) or ``"ml"`` (per-particle maximum-likelihood
    association, :mod:`filters.association`, with ``association_params``). FastSLAM 2.0 also
    takes ``proposal``: ``"interval"`` (default: the motion prior is carried between
    observations and the pose sampled once per observation) or ``"per_step"`` (sampled every
    control step); ``"fastslam2_per_step"`` is the latter by name (see
    :class:`filters.fastslam.FastSLAM2`). Unknown names raise ``ValueError`` listing the valid
    ones.
    """
    factory = get_filter_factory(name)
    flt: FastSLAMBase = factory(**params)
    return flt
