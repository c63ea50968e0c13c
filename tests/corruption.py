"""Shared check: a filter replaces a corrupted particle and refuses a fully corrupted state."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest

import filters


def assert_corrupted_particle_is_replaced(f: Any, steps: Sequence[tuple[Any, Any, float]]) -> None:
    """Run ``f.step(*steps[0])``; make particle 3's pose NaN and run ``steps[1]``: the particle
    gets zero weight and no descendants, the belief is finite and counts it; then make every
    pose NaN: ``steps[2]`` raises :class:`filters.FilterDivergedError`."""
    f.step(*steps[0])
    f._poses[3] = np.nan
    f.step(*steps[1])
    b = f.belief()
    assert b.diagnostics["nonfinite_particles"] == 1.0
    assert b.pre_resample_weights[3] == 0.0
    assert 3 not in b.ancestors
    for field in ("pose_mean", "pose_cov", "weights", "particle_poses"):
        assert np.all(np.isfinite(getattr(b, field))), field
    assert np.all(np.isfinite(b.landmark_means[b.seen]))
    f._poses[:] = np.nan
    with pytest.raises(filters.FilterDivergedError, match="every particle"):
        f.step(*steps[2])
