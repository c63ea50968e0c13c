"""Fuzz of ``SlamFilter.step``: any input gives a clean error or a finite belief.

For random sequences of steps (controls, observation rows with extreme ids, ranges and
bearings, step lengths), on both filters and several resamplers, each step must either

* raise ``ValueError`` / ``TypeError`` (bad input) and leave the filter's state untouched, or
* raise :class:`~filters.fastslam.FilterDivergedError` (the filter is then reset), or
* leave a belief whose float arrays are all finite (landmark moments may be NaN only where a
  landmark is unseen; a log-weight may be ``-inf``, a zero weight).

Bounded and reproducible in CI (``derandomize=True``, fixed example count). By hand, a longer
random search::

    GRR_FUZZ_EXAMPLES=20000 GRR_FUZZ_RANDOM=1 python -m pytest tests/test_fuzz_filters.py -q -s

(``-s`` shows the count of step outcomes at the end.)
"""

from __future__ import annotations

import math
import os
import traceback
from collections import Counter
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from filters.belief import Belief
from filters.fastslam import FastSLAM1, FastSLAM2, FilterDivergedError

N_LANDMARKS = 5
N_PARTICLES = 8
EXAMPLES = int(os.environ.get("GRR_FUZZ_EXAMPLES", "150"))
RANDOM = bool(os.environ.get("GRR_FUZZ_RANDOM"))

#: Extreme and ordinary values a float argument may take.
EXTREMES = [
    0.0, -0.0, 1e-300, -1e-300, 5e-324, 1e-7, 1e-6, 1.0, -1.0, math.pi, -math.pi, 2 * math.pi,
    1e6, -1e6, 1e100, 1e154, 1e155, 1e160, -1e160, 1e200, 1e300, -1e300, 1.7976931348623157e308,
    math.inf, -math.inf, math.nan,
]
FINITE_EXTREMES = [v for v in EXTREMES if math.isfinite(v)]
#: Finite values (they pass validation and stress the numerics), often extreme.
FINITE = st.one_of(
    st.sampled_from(FINITE_EXTREMES),
    st.floats(-10.0, 10.0),
    st.floats(allow_nan=False, allow_infinity=False),
)
#: Any float, non-finite ones included.
FLOAT = st.one_of(FINITE, st.sampled_from([math.inf, -math.inf, math.nan]))
KNOWN_ID = st.integers(0, N_LANDMARKS - 1).map(float)
LANDMARK_ID = st.one_of(
    KNOWN_ID,
    st.integers(-2, N_LANDMARKS + 1).map(float),
    st.sampled_from([0.5, 1e300, -0.0, math.nan]),
)
ORDINARY_ROW = st.tuples(KNOWN_ID, st.floats(0.5, 20.0), st.floats(-3.2, 3.2))
OBS = st.one_of(
    st.lists(ORDINARY_ROW, max_size=4),
    st.lists(st.tuples(KNOWN_ID, st.one_of(st.floats(0.1, 30.0), FINITE), FINITE), max_size=4),
    st.lists(st.tuples(LANDMARK_ID, FLOAT, FLOAT), max_size=4),
    st.sampled_from([[], [[0.0, 1.0]], [[[0.0, 1.0, 0.0]]], "abc", None, [["a", 1, 0]]]),
)
CONTROL = st.one_of(
    st.tuples(st.floats(-2.0, 2.0), st.floats(-0.5, 0.5)),
    st.tuples(FINITE, FINITE),
    st.tuples(FLOAT, FLOAT),
    st.sampled_from([[1.0], [1.0, 0.0, 0.0], "ab", None, [[1.0, 0.0]]]),
)
DT = st.one_of(
    st.floats(0.01, 1.0),
    FINITE.map(abs),
    FLOAT,
    st.sampled_from([0, 1, True, "0.1", None, np.float32(0.1), np.int64(1)]),
)
STEP = st.tuples(CONTROL, OBS, DT)

#: Known, not yet fixed, errors of FastSLAM 2.0 (none since issue 16: a singular proposal now
#: drops the particle, and FastSLAM 2.0 marks far poses diverged like FastSLAM 1.0; both cases
#: are pinned by the tests below).
FS2_KNOWN: tuple[type[BaseException], ...] = ()


#: Step outcomes over the module's fuzz run (printed at the end with ``pytest -s``).
OUTCOMES: Counter[str] = Counter()


@pytest.fixture(scope="module", autouse=True)
def _report_outcomes() -> Iterator[None]:
    yield
    if OUTCOMES:
        print("\nfuzz step outcomes:", dict(sorted(OUTCOMES.items())))


def _where(exc: BaseException) -> str:
    return " ".join(traceback.format_tb(exc.__traceback__))


FILTERS = {"fastslam1": FastSLAM1, "fastslam2": FastSLAM2}
RESAMPLERS = ["rsr", "grr", "systematic"]


def _assert_finite_belief(b: Belief) -> None:
    seen = b.seen
    arrays: dict[str, Any] = {
        "pose_mean": b.pose_mean,
        "pose_cov": b.pose_cov,
        "landmark_means[seen]": b.landmark_means[seen],
        "landmark_covs[seen]": b.landmark_covs[seen],
        "weights": b.weights,
        "particle_poses": b.particle_poses,
        "pre_resample_weights": b.pre_resample_weights,
        "pre_resample_poses": b.pre_resample_poses,
        "ess": np.asarray(b.ess),
    }
    for name, a in arrays.items():
        assert np.isfinite(a).all(), f"{name} not finite: {a}"
    assert not np.isnan(b.log_weights).any() and not (b.log_weights == np.inf).any()
    assert np.isclose(b.weights.sum(), 1.0)
    for k, v in b.diagnostics.items():
        assert not math.isnan(v) and v != math.inf, f"diagnostics[{k!r}] = {v}"


@settings(
    max_examples=EXAMPLES,
    derandomize=not RANDOM,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    name=st.sampled_from(sorted(FILTERS)),
    resampler=st.sampled_from(RESAMPLERS),
    threshold=st.sampled_from([None, 0.5]),
    steps=st.lists(STEP, min_size=1, max_size=5),
)
def test_step_gives_a_clean_error_or_a_finite_belief(
    name: str, resampler: str, threshold: float | None, steps: list[Any]
) -> None:
    flt = FILTERS[name](
        n_particles=N_PARTICLES,
        n_landmarks=N_LANDMARKS,
        resampler=resampler,
        resample_threshold=threshold,
        seed=0,
    )
    flt.reset([1.0, 2.0, 0.3])
    # a mapped landmark or two, so the fuzzed rows also hit the EKF update / FS2 proposal
    flt.step([1.0, 0.0], [[0.0, 4.0, 0.2], [1.0, 6.0, -0.4]], 0.1)
    for control, obs, dt in steps:
        before = (flt.poses.copy(), flt.landmark_means.copy(), flt.log_weights.copy())
        try:
            flt.step(control, obs, dt)
        except (ValueError, TypeError) as exc:
            OUTCOMES[type(exc).__name__] += 1
            after = (flt.poses, flt.landmark_means, flt.log_weights)
            for a, b in zip(before, after, strict=True):
                np.testing.assert_array_equal(a, b)  # bad input changes nothing
            continue
        except FilterDivergedError:
            OUTCOMES[f"FilterDivergedError ({name})"] += 1
            flt.reset([1.0, 2.0, 0.3])
            continue
        except FS2_KNOWN as exc:  # see FS2_KNOWN; reported, owned by the FastSLAM2 rewrite
            assert name == "fastslam2" and "FastSLAM2" not in str(exc), _where(exc)
            OUTCOMES[f"known FS2 {type(exc).__name__}"] += 1
            flt.reset([1.0, 2.0, 0.3])
            continue
        _assert_finite_belief(flt.belief())
        OUTCOMES[f"finite belief ({name})"] += 1


def test_fs2_singular_proposal_is_a_clean_error_or_finite() -> None:
    flt = FastSLAM2(n_particles=N_PARTICLES, n_landmarks=N_LANDMARKS, seed=0)
    flt.reset([1.0, 2.0, 0.3])
    flt.step([1.0, 0.0], [[0.0, 4.0, 0.2]], 0.1)
    try:
        flt.step([0.0, 0.0], [[0.0, 1.0, 0.0]], 201169.0)
    except (ValueError, FilterDivergedError):
        return
    _assert_finite_belief(flt.belief())


def test_fs2_far_pose_is_a_clean_error_or_finite() -> None:
    flt = FastSLAM2(n_particles=N_PARTICLES, n_landmarks=N_LANDMARKS, seed=0)
    flt.reset([1.0, 2.0, 0.3])
    flt.step([1.0, 0.0], [[0.0, 4.0, 0.2], [1.0, 6.0, -0.4]], 0.1)
    flt.step([0.0, 0.0], [], 1.0)
    flt.step([0.0, 0.0], [], 1.0)
    try:
        flt.step([0.0, 0.0], [[3.0, 1.0, 0.0], [3.0, 1.0, 0.0]], 2.2052595470977382e17)
    except (ValueError, FilterDivergedError):
        return
    _assert_finite_belief(flt.belief())


def test_fs1_far_pose_is_a_divergence() -> None:
    flt = FastSLAM1(n_particles=N_PARTICLES, n_landmarks=N_LANDMARKS, seed=0)
    flt.reset([1.0, 2.0, 0.3])
    with pytest.raises(FilterDivergedError, match="left"):
        flt.step([1e100, 0.0], [[2.0, 1.0, 0.0], [2.0, 1.0, 0.0]], 1.0)


def test_near_zero_range_and_huge_control_are_clean_errors() -> None:
    for cls in (FastSLAM1, FastSLAM2):
        flt = cls(n_particles=N_PARTICLES, n_landmarks=N_LANDMARKS, seed=0)
        flt.reset([0.0, 0.0, 0.0])
        with pytest.raises(ValueError, match=r"row 0: range 1e-300 m is below the minimum"):
            flt.step([1.0, 0.0], [[0.0, 1e-300, 0.0], [0.0, 1.0, 0.0]], 0.1)
        for u in (1e11, 1e160, 1e300):
            flt.reset([0.0, 0.0, 0.0])
            with pytest.raises(FilterDivergedError):
                flt.step([u, 0.0], [[0.0, 5.0, 0.1]], 0.1)
