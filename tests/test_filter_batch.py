"""``FilterBatch`` against single filters: partial active masks, chunks, the capped GRR path."""

from __future__ import annotations

import numpy as np
import pytest

import filters
from filters.batch import FilterBatch
from filters.registry import get_resampler

K, N, F, M = 6, 12, 10, 4
GRR = {"extra_copies": 6}  # 6 copies per selected particle: often more than N slots, capped


def _single(seed: int, threshold: float | None) -> filters.FastSLAMBase:
    return filters.make(
        "fastslam2", resampler="grr", resampler_params=GRR, n_particles=N, n_landmarks=F,
        seed=seed, resample_threshold=threshold,
    )


@pytest.mark.parametrize("threshold", [None, 0.8])
def test_batch_equals_single_filters_with_masks_chunks_and_capped_grr(
    threshold: float | None,
) -> None:
    """Six envs in chunks of two, about 70% of them active per step, each its own scan: every
    active env equals its single filter bit for bit after every step (poses, log-weights, the
    belief: ESS, resampling, ancestors, distinct count, GRR selection, landmark moments), the
    inactive ones are not touched, and steps occur where capped and uncapped GRR envs (or, by
    threshold, resampled and kept ones) meet in one step."""
    fb = FilterBatch(_single(0, threshold), K, lambda: get_resampler("grr", **GRR))
    fb.chunk = 2
    singles = [_single(50 + k, threshold) for k in range(K)]
    rng = np.random.default_rng(1)
    lms = rng.uniform(-6, 6, (F, 2))
    for k in range(K):
        p0 = rng.normal(size=3) * 0.2
        fb.reset_env(k, 50 + k, p0)
        singles[k].reset(p0)
    mixed = 0
    for t in range(40):
        active = rng.random(K) < 0.7
        u = np.column_stack([rng.uniform(0.2, 1.0, K), rng.uniform(-0.3, 0.3, K)])
        counts = rng.integers(0, M + 1, K).astype(np.intp)
        obs = np.zeros((K, M, 3))
        for k in range(K):
            pose = fb.poses[k].mean(axis=0)
            for o, i in enumerate(rng.choice(F, M, replace=False)):
                dx, dy = lms[i] - pose[:2]
                obs[k, o] = (i, np.hypot(dx, dy) + 0.1 * rng.normal(),
                             np.arctan2(dy, dx) - pose[2] + 0.05 * rng.normal())
        idle = {k: (fb.poses[k].copy(), fb.logw[k].copy(), fb.store.table[k].copy(),
                    int(fb.steps[k])) for k in range(K) if not active[k]}
        fb.step(active, u, obs, counts, 0.1)
        due = fb.resampled & active
        if threshold is None:
            mixed += bool((due & fb._capped).any() and (due & ~fb._capped).any())
        else:
            mixed += bool(due.any() and (active & ~due).any())
        for k in range(K):
            if not active[k]:
                p, lw, table, steps = idle[k]
                np.testing.assert_array_equal(fb.poses[k], p)
                np.testing.assert_array_equal(fb.logw[k], lw)
                np.testing.assert_array_equal(fb.store.table[k], table)
                assert fb.steps[k] == steps
                continue
            singles[k].step(u[k], obs[k, : counts[k]], 0.1)
            b = singles[k].belief()
            msg = f"step {t}, env {k}"
            np.testing.assert_array_equal(fb.poses[k], b.particle_poses, err_msg=msg)
            np.testing.assert_array_equal(fb.logw[k], b.log_weights, err_msg=msg)
            assert fb.ess[k] == b.ess and fb.resampled[k] == b.resampled, msg
            np.testing.assert_array_equal(fb.ancestors[k], b.ancestors, err_msg=msg)
            assert fb.distinct[k] == b.distinct, msg
            np.testing.assert_array_equal(fb.pose_mean[k], b.pose_mean, err_msg=msg)
            np.testing.assert_array_equal(fb.mu[k], b.landmark_means, err_msg=msg)
            g = fb.grr(k)
            assert (g is None) == (b.grr is None), msg
            if g is not None and b.grr is not None:
                np.testing.assert_array_equal(g.selected, b.grr.selected, err_msg=msg)
                assert g.reserved == b.grr.reserved, msg
    assert mixed >= 1


def test_moments_that_overflow_name_the_env() -> None:
    """Particles of env 1 spread 2e200 m apart: the batch's belief moments refuse with
    ``FilterDivergedError`` naming env 1 (the single filter's check), other envs fine."""
    from filters.fastslam import FilterDivergedError

    fb = FilterBatch(_single(0, None), 3, lambda: get_resampler("grr", **GRR))
    for k in range(3):
        fb.reset_env(k, k, np.zeros(3))
    active = np.ones(3, dtype=bool)
    fb.moments(active)
    assert np.isfinite(fb.pose_cov).all()
    fb.poses[1, ::2, :2] = 1e200
    fb.poses[1, 1::2, :2] = -1e200
    with pytest.raises(FilterDivergedError, match=r"env 1, step 0: the belief.s moments"):
        fb.moments(active)
    fb.moments(np.array([True, False, True]))  # without env 1: fine
