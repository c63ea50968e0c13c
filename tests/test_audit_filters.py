"""Integrity of the ``filters`` public API on hostile input (audit): clear errors, no silent
garbage, no memory corruption, and no state change from a rejected call."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import filters
from filters import resampling as rs
from filters.batch import FilterBatch
from filters.belief import Belief
from filters.registry import get_resampler
from filters.resampling import ResampleResult, SystematicResampler

OBS_ROUNDS = [
    [[0, 3.0, 0.2], [1, 5.0, -0.4]],
    [[0, 2.9, 0.21], [2, 4.0, 1.0]],
    [],
    [[1, 4.9, -0.38], [1, 4.95, -0.39], [3, 6.0, 0.1]],
    [[0, 2.8, 0.22], [2, 3.9, 1.02]],
]


class FlakyResampler:
    """A plugin resampler (not a built-in class) that can be told to fail mid-step, after
    drawing from the filter's generator, like a buggy third-party scheme."""

    name = "flaky"
    needs_poses = False

    def __init__(self, mode: str = "ok") -> None:
        self.mode = mode
        self._inner = SystematicResampler()

    def resample(
        self, weights: np.ndarray, rng: np.random.Generator, poses: np.ndarray | None = None
    ) -> ResampleResult:
        if self.mode == "raise":
            rng.random(7)
            raise ValueError("flaky resampler failed")
        if self.mode == "short":
            return ResampleResult(np.zeros(weights.shape[0] - 1, dtype=np.intp))
        return self._inner.resample(weights, rng, poses)


def _state(flt: Any) -> dict[str, Any]:
    out = {
        "poses": flt.poses.copy(),
        "means": flt.landmark_means.copy(),
        "covs": flt.landmark_covs.copy(),
        "logw": flt.log_weights.copy(),
        "seen": np.asarray(flt.seen).copy(),
        "rng": flt.rng.bit_generator.state,
    }
    b = flt.belief()
    for name in Belief.__dataclass_fields__:
        value = getattr(b, name)
        if isinstance(value, np.ndarray | int | float | bool):
            out[f"belief.{name}"] = value
    return out


def _assert_same(a: dict[str, Any], b: dict[str, Any]) -> None:
    assert a.keys() == b.keys()
    for key in a:
        if isinstance(a[key], np.ndarray):
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
        else:
            assert a[key] == b[key], key


def _make(name: str, rsm: FlakyResampler, **kw: Any) -> Any:
    flt = filters.make(name, n_particles=8, n_landmarks=5, seed=3, resampler=rsm, **kw)
    flt.reset([0.0, 0.0, 0.1])
    return flt


@pytest.mark.parametrize(
    ("name", "kw"),
    [
        ("fastslam1", {}),
        ("fastslam2", {}),
        ("fastslam2", {"proposal": "per_step"}),
        ("fastslam2", {"resample_threshold": 0.99}),
        ("fastslam2", {"association": "ml"}),
        ("fastslam1", {"association": "ml"}),
    ],
)
@pytest.mark.parametrize("mode", ["raise", "short"])
def test_resampler_failing_mid_step_leaves_the_filter_as_it_was(
    name: str, kw: dict[str, Any], mode: str
) -> None:
    """A plugin resampler that raises (or returns bad indices) after the step updated poses,
    maps and weights: the error propagates and the filter is exactly as before the call —
    continuing gives the results of a filter that never saw the failed call, bit for bit."""
    ml = kw.get("association") == "ml"

    def obs(rows: list[list[float]]) -> Any:
        return [r[1:] for r in rows] if ml else rows

    a_rs, b_rs = FlakyResampler(), FlakyResampler()
    a, b = _make(name, a_rs, **kw), _make(name, b_rs, **kw)
    for rows in OBS_ROUNDS[:3]:
        a.step([1.0, 0.05], obs(rows), 0.1)
        b.step([1.0, 0.05], obs(rows), 0.1)
    before = _state(a)
    a_rs.mode = mode
    with pytest.raises(ValueError, match=r"flaky|invalid indices|returned"):
        a.step([1.0, 0.05], obs(OBS_ROUNDS[3]), 0.1)
    _assert_same(before, _state(a))
    a_rs.mode = "ok"
    for rows in OBS_ROUNDS[3:] + OBS_ROUNDS:
        a.step([0.8, -0.05], obs(rows), 0.1)
        b.step([0.8, -0.05], obs(rows), 0.1)
        _assert_same(_state(a), _state(b))


@pytest.mark.parametrize("bad", [3, None, object(), SystematicResampler])
def test_resampler_without_the_interface_is_rejected_at_construction(bad: object) -> None:
    with pytest.raises(TypeError, match="resampler must be a scheme name"):
        filters.make("fastslam2", resampler=bad)


def test_reset_with_bad_initial_cov_changes_nothing() -> None:
    flt = filters.make("fastslam2", n_particles=6, n_landmarks=5, seed=0)
    flt.reset(np.zeros(3))
    flt.step([1.0, 0.1], [[0, 3.0, 0.2]], 0.1)
    before = _state(flt)
    with pytest.raises(ValueError, match=r"initial_cov must have shape \(3, 3\)"):
        flt.reset([5.0, 5.0, 0.0], np.eye(2))
    with pytest.raises(ValueError, match="initial_cov is too wide"):
        flt.reset([5.0, 5.0, 0.0], np.eye(3) * 1e300)
    _assert_same(before, _state(flt))


def test_reset_beyond_the_representable_coordinates_is_a_value_error() -> None:
    flt = filters.make("fastslam1", n_particles=4, n_landmarks=3, seed=0)
    with pytest.raises(ValueError, match=r"initial_pose must have \|x\|, \|y\| <= 1e\+09"):
        flt.reset([1e300, 0.0, 0.0])


@pytest.mark.parametrize(
    "value",
    [
        np.array([1.0 + 1.0j, 0.0, 0.0]),
        np.array([True, False, True]),
        ["0", "0", "0"],
        np.array([0.0, 0.0, 0.0], dtype=object),
    ],
)
def test_initial_pose_of_a_non_real_dtype_is_a_type_error(value: Any) -> None:
    flt = filters.make("fastslam2", n_particles=4, n_landmarks=3, seed=0)
    with pytest.raises(TypeError, match=r"initial_pose must be numeric .*dtype"):
        flt.reset(value)


@pytest.mark.parametrize(
    ("control", "obs"),
    [
        ([True, False], []),
        (["1", "0"], []),
        (np.array([1.0 + 0.0j, 0.0]), []),
        ([1.0, 0.0], np.array([[True, True, False]])),
        ([1.0, 0.0], [["0", "3", "0.1"]]),
        ([1.0, 0.0], np.array([[0, 3.0 + 1.0j, 0.1]])),
    ],
)
def test_step_inputs_of_a_non_real_dtype_are_type_errors(control: Any, obs: Any) -> None:
    flt = filters.make("fastslam2", n_particles=4, n_landmarks=3, seed=0)
    flt.reset(np.zeros(3))
    before = _state(flt)
    with pytest.raises(TypeError, match=r"must be numeric .*dtype"):
        flt.step(control, obs, 0.1)
    _assert_same(before, _state(flt))


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"control_cov": np.eye(2, dtype=bool)}, TypeError, "control_cov must be numeric"),
        ({"obs_cov": np.eye(2) * (0.01 + 0j)}, TypeError, "obs_cov must be numeric"),
        ({"obs_cov": [["0.01", "0"], ["0", "0.01"]]}, TypeError, "obs_cov must be numeric"),
        ({"wheelbase": "0.5"}, TypeError, "wheelbase must be a real number"),
        ({"wheelbase": True}, TypeError, "wheelbase must be a real number"),
        ({"resample_threshold": True}, TypeError, "resample_threshold must be None or a real"),
        ({"resample_threshold": "0.5"}, TypeError, "resample_threshold must be None or a real"),
        ({"pose_floor": [1e-4, 1e-4]}, ValueError, r"pose_floor must be a scalar or have shape"),
        ({"pose_floor": 1e-4 + 0j}, TypeError, "pose_floor must be numeric"),
    ],
)
def test_bad_construction_parameters_name_the_problem(
    kwargs: dict[str, Any], exc: type[Exception], match: str
) -> None:
    with pytest.raises(exc, match=match):
        filters.make("fastslam2", **kwargs)


# ---------------------------------------------------------------------------------------------
# resamplers


@pytest.mark.parametrize("name", rs.CLASSIC_SCHEMES)
@pytest.mark.parametrize(
    "weights",
    [
        np.array([True, False]),
        np.array([0.5 + 1.0j, 0.5]),
        np.array(["0.5", "0.5"]),
        np.array([0.5, 0.5], dtype=object),
    ],
)
def test_weights_of_a_non_real_dtype_are_type_errors(name: str, weights: np.ndarray) -> None:
    with pytest.raises(TypeError, match="weights must be a real numeric array"):
        filters.resample(name, weights, np.random.default_rng(0))


def test_grr_poses_of_a_non_real_dtype_are_type_errors() -> None:
    with pytest.raises(TypeError, match="poses must be a real numeric array"):
        filters.resample("grr", np.full(4, 0.25), np.random.default_rng(0), np.zeros((4, 3)) + 1j)


@pytest.mark.parametrize("extra", [2**61, 2**62, 2**63 - 1, 10**30])
def test_grr_huge_extra_copies_reserve_every_slot_without_overflow(extra: int) -> None:
    """extra_copies above N reserves every slot (the capped path) — it used to overflow the
    compiled kernel's int64 product and write past the index buffer (a segfault)."""
    poses = np.array([[0.0, 0, 0], [0.1, 0, 0], [5.0, 0, 0], [5.1, 0, 0]])
    w = np.array([0.26, 0.26, 0.24, 0.24])
    kw = {"extra_copies": extra, "depth": 1, "weight_floor": 0.0}
    got = filters.resample("grr", w, np.random.default_rng(0), poses, **kw)
    want = filters.resample("grr", w, np.random.default_rng(0), poses, **{**kw, "extra_copies": 5})
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(got, [0, 0, 0, 0])
    flt = filters.make(
        "fastslam2", n_particles=6, n_landmarks=3, seed=0, resampler="grr",
        resampler_params={"extra_copies": extra, "min_group_size": 10**30},
    )  # fmt: skip
    flt.reset(np.zeros(3))
    flt.step([1.0, 0.0], [[0, 3.0, 0.1]], 0.1)
    assert flt.belief().grr is not None


@pytest.mark.parametrize(
    ("weights", "want"),
    [([1e200, 1e200], 2.0), ([1e-200, 1e-200, 1e-200], 3.0), ([5e-324, 0.0], 1.0)],
)
def test_ess_of_extreme_weights_is_finite_and_right(weights: list[float], want: float) -> None:
    assert filters.ess(np.array(weights)) == pytest.approx(want)


def test_copy_counts_rejects_indices_outside_or_not_integers() -> None:
    with pytest.raises(ValueError, match=r"indices must lie in \[0, 2\); indices\[0\] = 5"):
        rs.copy_counts([5, 0], 2)
    with pytest.raises(TypeError, match="indices must be integers"):
        rs.copy_counts([0.5, 0.0], 2)


def test_rsr_counts_delta_u_must_be_a_number() -> None:
    with pytest.raises(TypeError, match="delta_u must be a real number"):
        rs.rsr_counts([0.5, 0.5], "0.1")  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# FilterBatch


def _batch() -> tuple[FilterBatch, dict[str, Any]]:
    t = filters.make("fastslam2", n_particles=6, n_landmarks=5, seed=0)
    fb = FilterBatch(t, 2, lambda: get_resampler("rsr"))
    for k in range(2):
        fb.reset_env(k, k, np.zeros(3))
    obs = np.zeros((2, 3, 3))
    obs[:, 0] = [0, 3.0, 0.1]
    args = {
        "active": np.ones(2, dtype=bool),
        "controls": np.array([[1.0, 0.0], [1.0, 0.0]]),
        "obs": obs,
        "counts": np.array([1, 1]),
        "dt": 0.1,
    }
    return fb, args


def _bad_obs(row: list[float]) -> np.ndarray:
    obs = np.zeros((2, 3, 3))
    obs[:, 0] = [0, 3.0, 0.1]
    obs[1, 0] = row
    return obs


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"obs": _bad_obs([10**6, 3.0, 0.1])}, r"obs\[1, 0\].*landmark id outside \[0, 5\)"),
        ({"obs": _bad_obs([-3, 3.0, 0.1])}, r"obs\[1, 0\].*landmark id outside"),
        ({"obs": _bad_obs([0.5, 3.0, 0.1])}, r"obs\[1, 0\].*not an integer"),
        ({"obs": _bad_obs([0, np.nan, 0.1])}, r"obs\[1, 0\].*not finite"),
        ({"obs": _bad_obs([0, 1e-300, 0.1])}, r"obs\[1, 0\].*below the minimum"),
        ({"counts": np.array([100, 1])}, r"counts\[0\] = 100 is outside \[0, 3\]"),
        ({"counts": np.array([-1, 1])}, r"counts\[0\] = -1 is outside"),
        ({"counts": np.array([1.0, 1.0])}, "counts: expected a .* integer array"),
        ({"dt": -0.1}, "dt must be a positive"),
        ({"dt": float("nan")}, "dt must be a positive"),
        ({"active": np.ones(1, dtype=bool)}, r"active: expected a \(2,\) bool array"),
        ({"active": np.array([1, 1])}, r"active: expected a \(2,\) bool array"),
        ({"controls": np.array([[1.0, 0.0]])}, r"controls: expected shape \(2, 2\)"),
        ({"controls": np.array([[1.0, 0.0], [np.inf, 0.0]])}, r"controls\[1\] must be finite"),
        ({"obs": np.zeros((3, 3))}, r"obs: expected shape \(2, M, 3\)"),
    ],
    ids=[
        "id-huge", "id-negative", "id-fraction", "range-nan", "range-tiny", "count-big",
        "count-negative", "count-float", "dt-negative", "dt-nan", "active-short", "active-int",
        "controls-short", "controls-inf", "obs-2d",
    ],
)
def test_batch_step_rejects_bad_input_before_changing_anything(
    change: dict[str, Any], match: str
) -> None:
    """FilterBatch.step indexes its compiled kernels with the ids and counts it is given: an
    id or count out of range read or wrote outside the arrays, silently."""
    fb, args = _batch()
    before = (fb.poses.copy(), fb.logw.copy(), fb.seen.copy(), fb.lm_mean.copy(), fb.steps.copy())
    rng_before = [r.bit_generator.state for r in fb.rngs]
    with pytest.raises(ValueError, match=match):
        fb.step(**{**args, **change})
    after = (fb.poses, fb.logw, fb.seen, fb.lm_mean, fb.steps)
    for a, b in zip(before, after, strict=True):
        np.testing.assert_array_equal(a, b)
    assert rng_before == [r.bit_generator.state for r in fb.rngs]
    fb.step(**args)  # still usable


def test_batch_reset_env_and_size_reject_bad_values() -> None:
    fb, _ = _batch()
    with pytest.raises(ValueError, match="pose must be finite"):
        fb.reset_env(0, 0, np.array([np.nan, 0.0, 0.0]))
    with pytest.raises(TypeError, match="env index must be an int"):
        fb.reset_env(1.5, 0, np.zeros(3))  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="env index must be an int"):
        fb.reset_env(True, 0, np.zeros(3))
    t = filters.make("fastslam2", n_particles=4, n_landmarks=3, seed=0)
    with pytest.raises(TypeError, match="n_envs: expected an int"):
        FilterBatch(t, 2.5, lambda: get_resampler("rsr"))  # type: ignore[arg-type]
