"""Resampling schemes for particle filters (INTERFACE DRAFT — to be completed).

Contract every scheme keeps (one signature, see :class:`Resampler`)::

    result = scheme.resample(weights, rng, poses=None)   # -> ResampleResult
    result.indices   # (N,) intp ancestor indices, each in [0, N)

``weights`` is ``(N,)`` float64, normalised (non-negative, sums to 1); ``rng`` a
``numpy.random.Generator`` (the only randomness a scheme may use); ``poses`` ``(N, 3)`` particle
poses, needed only by geometric schemes (``grr``). Schemes are looked up by name in a registry:
``get_resampler(name, **params)``; ``resample(name, weights, rng, poses=None, **params)`` is the
one-call form returning only the indices.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from filters.belief import GrrSelection

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class ResampleResult:
    """Output of one resampling: ``indices (N,)`` and, for GRR, what it selected."""

    indices: IntArray
    grr: GrrSelection | None = None


@runtime_checkable
class Resampler(Protocol):
    """A resampling scheme: ``name`` and ``resample(weights, rng, poses=None)``."""

    name: str
    needs_poses: bool

    def resample(
        self, weights: FloatArray, rng: np.random.Generator, poses: FloatArray | None = None
    ) -> ResampleResult:
        """Map normalised ``weights (N,)`` to ``N`` ancestor indices."""
        ...


ResamplerFactory = Callable[..., Resampler]


def get_resampler(name: str, **params: Any) -> Resampler:
    """Build the scheme registered as ``name`` with ``params``; unknown names list valid ones."""
    raise NotImplementedError


def resample(
    name: str,
    weights: FloatArray,
    rng: np.random.Generator,
    poses: FloatArray | None = None,
    **params: Any,
) -> IntArray:
    """One-call form: ``(N,)`` ancestor indices from the scheme ``name``."""
    return get_resampler(name, **params).resample(weights, rng, poses).indices
