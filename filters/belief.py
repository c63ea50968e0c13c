"""The filter's belief: a read-only snapshot of a FastSLAM particle set after one step."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class GrrSelection:
    """What geometric relation resampling selected in one resampling.

    Attributes:
        selected: ``(N,)`` bool, particles in qualifying groups (given extra copies).
        cells: ``(N,)`` int, the KD cell (group) each particle fell in, ``0 .. 2**depth - 1``.
        depth: KD depth whose cells are the groups.
        qualifying_cells: ids of the cells that met the weight and evenness conditions.
        reserved: slots reserved for the selected particles (``extra_copies`` each, capped at N).
    """

    selected: BoolArray
    cells: IntArray
    depth: int
    qualifying_cells: IntArray
    reserved: int

    @property
    def n_selected(self) -> int:
        """Number of particles selected for extra copies."""
        return int(np.count_nonzero(self.selected))


@dataclass(frozen=True)
class Belief:
    """Snapshot of the posterior after a :meth:`SlamFilter.step` (arrays are copies).

    Poses are ``(x [m], y [m], theta [rad])``; landmark positions are ``(x [m], y [m])`` in the
    world frame; ``N`` particles, ``F`` landmark slots (landmark ids ``0 .. F-1``).

    Attributes:
        step: steps taken since :meth:`reset`.
        pose_mean: ``(3,)`` weighted mean pose (circular mean for theta).
        pose_cov: ``(3, 3)`` weighted pose covariance (heading differences wrapped).
        landmark_means: ``(F, 2)`` weighted mean of the particles' landmark means
            (NaN where unseen).
        landmark_covs: ``(F, 2, 2)`` mixture covariance of the landmark estimates
            (NaN where unseen).
        seen: ``(F,)`` bool, landmark has been initialised (in any particle).
        weights: ``(N,)`` normalised importance weights (after resampling: uniform).
        log_weights: ``(N,)`` normalised log weights.
        particle_poses: ``(N, 3)`` particle poses.
        ess: effective sample size ``1 / sum(w**2)`` of the weights *before* resampling.
        resampled: whether this step resampled.
        ancestors: ``(N,)`` ancestor index of each particle in the last resampling
            (``arange(N)`` when the step did not resample).
        distinct: distinct ancestors in this step's resampling (``N`` when not resampled).
        pre_resample_weights: ``(N,)`` normalised weights the resampler saw.
        pre_resample_poses: ``(N, 3)`` particle poses the resampler saw.
        grr: what GRR selected this step, or ``None`` for other schemes / no resampling.
        weights_reset: the step's weights all underflowed (every particle impossible); the
            filter reset them to uniform instead of producing NaN.
        diagnostics: further scalar diagnostics (scheme specific).
    """

    step: int
    pose_mean: FloatArray
    pose_cov: FloatArray
    landmark_means: FloatArray
    landmark_covs: FloatArray
    seen: BoolArray
    weights: FloatArray
    log_weights: FloatArray
    particle_poses: FloatArray
    ess: float
    resampled: bool
    ancestors: IntArray
    distinct: int
    pre_resample_weights: FloatArray
    pre_resample_poses: FloatArray
    grr: GrrSelection | None = None
    weights_reset: bool = False
    diagnostics: dict[str, float] = field(default_factory=dict)

    @property
    def n_particles(self) -> int:
        """Number of particles ``N``."""
        return int(self.weights.shape[0])

    @property
    def n_landmarks(self) -> int:
        """Number of landmark slots ``F``."""
        return int(self.seen.shape[0])
