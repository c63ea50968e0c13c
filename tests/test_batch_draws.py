"""The batched filter's compiled random draws give every env its own generator's numpy stream."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from filters.batch_kernels import (
    FS1,
    FS2,
    draw_pose_noise_batch,
    draw_resampling_uniforms,
    draws_pose_noise,
)

SEEDS = (3, 4, 5, 6)


@pytest.mark.parametrize(("kind", "carry"), [(FS1, False), (FS2, False), (FS2, True)])
def test_pose_noise_is_each_generators_standard_normal_stream(kind: int, carry: bool) -> None:
    n, d = 7, 2 if kind == FS1 else 3
    active = np.array([True, False, True, True])
    counts = np.array([2, 5, 0, 1], dtype=np.intp)
    gens = numba.typed.List([np.random.default_rng(s) for s in SEEDS])
    refs = [np.random.default_rng(s) for s in SEEDS]
    eps = np.full((len(SEEDS), n, d), -99.0)
    for _ in range(3):  # the streams continue across calls
        eps[:] = -99.0
        draw_pose_noise_batch(gens, active, kind, carry, counts, eps)
        for k, ref in enumerate(refs):
            if active[k] and draws_pose_noise(kind, carry, int(counts[k])):
                np.testing.assert_array_equal(eps[k], ref.standard_normal((n, d)))
            else:
                assert np.all(eps[k] == -99.0)  # no draw, nothing written
    # the generators' state advanced exactly as the references' (shared with numba)
    assert [g.random() for g in gens] == [r.random() for r in refs]
    # FastSLAM 2.0 with a carried prior skips the env without observations
    assert draws_pose_noise(kind, carry, 0) == (not (kind == FS2 and carry))


def test_resampling_uniform_is_one_minus_each_generators_random() -> None:
    gens = numba.typed.List([np.random.default_rng(s) for s in SEEDS])
    refs = [np.random.default_rng(s) for s in SEEDS]
    due = np.array([True, True, False, True])
    v = np.full(len(SEEDS), 7.0)
    draw_resampling_uniforms(gens, due, v)
    for k, ref in enumerate(refs):
        assert v[k] == (1.0 - ref.random() if due[k] else 7.0)
    assert [g.standard_normal() for g in gens] == [r.standard_normal() for r in refs]
