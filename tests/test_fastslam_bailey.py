"""``fastslam2`` against an independent implementation of Bailey's FastSLAM 2.0, run in lock step.

``benchmarks/sparse_bailey.py`` is a plain-numpy FastSLAM 2.0 written from Tim Bailey's simulator
(issue 16's reference). It draws from its generator in the order ``fastslam2`` does, so with
Bailey's two choices (no pose floor, the proposal refined one observation at a time) and the
same seed both run the same filter: any difference in the arithmetic (prior, proposal, weight,
map update, resampling rule) would be amplified by the resampling decisions into a different
run. Over 1,500 control steps of the ``webmap`` scenario (about 160 weighing steps, 40-odd
stratified resamplings) the two position RMSEs must agree to rounding.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import filters
from grr_env.simulate import preset_config, simulate
from grr_env.trace import Trace

sparse_bailey = pytest.importorskip("benchmarks.sparse_bailey")

STEPS = 1500


def _ours(trace: Trace, seed: int, steps: int, **variant: Any) -> float:
    """Position RMSE [m] of ``fastslam2`` over the first ``steps`` control steps."""
    flt = filters.make("fastslam2", resampler="stratified", n_particles=100, seed=seed,
                       resample_threshold=0.75, **{**trace.filter_params(), **variant})
    flt.reset(trace.initial_pose)
    assert trace.true_poses is not None
    truth = trace.true_poses[1:]
    err2 = np.empty(steps)
    for t in range(steps):
        flt.step(trace.controls[t], trace.observations(t), float(trace.dt[t]))
        m = flt.belief().pose_mean
        err2[t] = (m[0] - truth[t, 0]) ** 2 + (m[1] - truth[t, 1]) ** 2
    return float(np.sqrt(err2.mean()))


@pytest.mark.parametrize("trace_seed", [46, 49])
def test_fastslam2_with_baileys_choices_runs_his_filter(trace_seed: int) -> None:
    trace = simulate("webmap", "loop", seed=trace_seed, config=preset_config("webmap"))
    seed = 30_000 + trace_seed
    ref = sparse_bailey.run_bailey(trace, 100, seed, steps=STEPS)
    ours = _ours(trace, seed, STEPS, pose_floor=0.0, refine="sequential")
    assert ref > 0.01  # a real run, not a degenerate one
    assert ours == pytest.approx(ref, rel=1e-9, abs=1e-12)


def test_the_lock_step_check_sees_a_tiny_change() -> None:
    """The check's power: the project's defaults differ from Bailey's by a pose floor of 1e-8
    per step on the prior's diagonal (micrometres at one step), and by refining all
    observations at once; over the same steps each alone gives a different run."""
    trace = simulate("webmap", "loop", seed=46, config=preset_config("webmap"))
    ref = sparse_bailey.run_bailey(trace, 100, 30_046, steps=STEPS)
    floor_only = _ours(trace, 30_046, STEPS, refine="sequential")  # pose_floor 1e-4 (default)
    batch_only = _ours(trace, 30_046, STEPS, pose_floor=0.0)  # refine "batch" (default)
    assert abs(floor_only - ref) > 1e-6 * ref
    assert abs(batch_only - ref) > 1e-6 * ref
