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


def test_reset_env_restarts_an_env_as_a_fresh_batch_does() -> None:
    """After steps (maps, weights, resampling, a carried state), ``reset_env`` leaves env ``k``
    exactly as a freshly built batch's ``reset_env``: every state array, the generator's stream
    (``default_rng(seed)``'s, also inside the compiled draws) and the other envs untouched."""
    import filters
    from filters.batch import FilterBatch
    from filters.resampling import RsrResampler

    template = filters.make("fastslam2", resampler="rsr", n_particles=6, n_landmarks=5, seed=0)
    used, fresh = (FilterBatch(template, 3, RsrResampler) for _ in range(2))
    pose0 = np.array([0.5, -1.0, 0.2])
    for b in (used, fresh):
        for k in range(3):
            b.reset_env(k, 10 + k, pose0)
    obs = np.zeros((3, 2, 3))
    obs[:, 0] = (1.0, 2.0, 0.1)
    obs[:, 1] = (3.0, 1.5, -0.4)
    counts = np.array([2, 2, 2], dtype=np.intp)
    for _ in range(4):
        used.step(np.ones(3, dtype=bool), np.tile([0.5, 0.05], (3, 1)), obs, counts, 0.1)
    other = (used.poses[0].copy(), used.logw[0].copy(), used.store.table[0].copy())
    pose = np.array([2.0, 3.0, -1.0], dtype=np.float32)  # any float dtype is taken
    used.reset_env(1, 99, pose)
    fresh.reset_env(1, 99, pose)
    for name in ("poses", "pre_poses", "logw", "pre_w", "seen", "pv", "pending", "ess",
                 "weights_reset", "resampled", "ancestors", "distinct", "grr_selected", "steps"):
        np.testing.assert_array_equal(getattr(used, name)[1], getattr(fresh, name)[1], err_msg=name)
    np.testing.assert_array_equal(used.poses[1], np.tile(pose.astype(np.float64), (6, 1)))
    assert np.all(used.store.table[1] == -1)
    # fresh lineages: no block of the old maps is owned by the restarted particles
    assert not np.isin(used.store.lineage[1], used.store.owner).any()
    assert len(set(used.store.lineage[1].tolist())) == 6
    np.testing.assert_array_equal(used.poses[0], other[0])
    np.testing.assert_array_equal(used.logw[0], other[1])
    np.testing.assert_array_equal(used.store.table[0], other[2])
    ref = np.random.default_rng(99)
    assert used.rngs[1].standard_normal() == ref.standard_normal()
    eps = np.zeros((3, 6, 3))
    draw_pose_noise_batch(used._rng_list, np.array([False, True, False]), FS2, False, counts, eps)
    np.testing.assert_array_equal(eps[1], ref.standard_normal((6, 3)))
    # the compiled reset writes unchecked: bad arguments are refused before it
    with pytest.raises(ValueError, match=r"pose: expected shape \(3,\)"):
        used.reset_env(0, 1, np.zeros(2))
    with pytest.raises(IndexError, match="out of range"):
        used.reset_env(3, 1, pose)
    np.testing.assert_array_equal(used.poses[0], other[0])


@pytest.mark.parametrize("name", ["fastslam1", "fastslam2"])
def test_an_env_whose_particles_all_diverge_is_named(name: str) -> None:
    """One env of three driven beyond the coordinate bound: the batch refuses the step with
    ``FilterDivergedError`` naming that env and its step, as the single filter does."""
    import filters
    from filters.batch import FilterBatch
    from filters.fastslam import FilterDivergedError
    from filters.resampling import RsrResampler

    template = filters.make(name, resampler="rsr", n_particles=5, n_landmarks=4, seed=0)
    batch = FilterBatch(template, 3, RsrResampler)
    for k in range(3):
        batch.reset_env(k, k, np.zeros(3))
    obs = np.zeros((3, 1, 3))
    obs[:, 0] = (1.0, 2.0, 0.1)
    counts = np.ones(3, dtype=np.intp)
    u = np.tile([0.5, 0.0], (3, 1))
    batch.step(np.ones(3, dtype=bool), u, obs, counts, 0.1)
    u[2, 0] = 1e100
    with pytest.raises(FilterDivergedError, match=r"env 2, step 2: every particle"):
        batch.step(np.ones(3, dtype=bool), u, obs, counts, 0.1)
    assert np.isfinite(batch.poses[:2]).all()  # the other envs' particles stay finite
