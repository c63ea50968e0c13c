"""``fastslam2`` against an independent implementation of Bailey's FastSLAM 2.0, run in lock step.

``benchmarks/sparse_bailey.py`` is a plain-numpy FastSLAM 2.0 written from Tim Bailey's simulator
(issue 16's reference). It draws from its generator in the order ``fastslam2`` does, so with
Bailey's two choices (no pose floor, the proposal refined one observation at a time) and the
same seed both run the same filter: any difference in the arithmetic (prior, proposal, weight,
map update, resampling rule) would be amplified by the resampling decisions into a different
run. Over 1,500 control steps of the ``webmap`` scenario (about 160 weighing steps, 40-odd
stratified resamplings) the two position RMSEs must agree to rounding. The project's side is
the benchmarks' own runner (:func:`benchmarks.sparse_proposals.replay`).
"""

from __future__ import annotations

from functools import cache

import pytest

from benchmarks.sparse_bailey import run_bailey
from benchmarks.sparse_proposals import replay
from grr_env.simulate import preset_config, simulate
from grr_env.trace import Trace

STEPS = 1500


@cache
def _trace(seed: int) -> Trace:
    return simulate("webmap", "loop", seed=seed, config=preset_config("webmap"))


def _ours(trace_seed: int, seed: int, variant: str) -> float:
    """Position RMSE [m] of ``fastslam2`` (variant spec of ``replay``) over ``STEPS`` steps."""
    return replay(_trace(trace_seed), variant, 100, "stratified", 0.75, seed, steps=STEPS)[
        "rmse_pos"
    ]


@pytest.mark.parametrize("trace_seed", [46, 49])
def test_fastslam2_with_baileys_choices_runs_his_filter(trace_seed: int) -> None:
    seed = 30_000 + trace_seed
    ref = run_bailey(_trace(trace_seed), 100, seed, steps=STEPS)
    ours = _ours(trace_seed, seed, "interval/sequential/floor=0")
    assert ref > 0.01  # a real run, not a degenerate one
    assert ours == pytest.approx(ref, rel=1e-9, abs=1e-12)


def test_the_lock_step_check_sees_a_tiny_change() -> None:
    """The check's power: the project's defaults differ from Bailey's by a pose floor of 1e-8
    per step on the prior's diagonal (micrometres at one step), and by refining all
    observations at once; over the same steps each alone gives a different run."""
    ref = run_bailey(_trace(46), 100, 30_046, steps=STEPS)
    floor_only = _ours(46, 30_046, "interval/sequential")  # pose_floor 1e-4 (default)
    batch_only = _ours(46, 30_046, "interval/floor=0")  # refine "batch" (default)
    assert abs(floor_only - ref) > 1e-6 * ref
    assert abs(batch_only - ref) > 1e-6 * ref
