"""Log-domain weight helpers: log-sum-exp normalisation, underflow/NaN handling, ESS."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from filters.weights import ess, log_ess, log_sum_exp, normalize_log_weights

# log-weights as a filter produces them: anything from +-1e6 to -inf/+inf/NaN
_logw_values = st.one_of(
    st.floats(-1e6, 1e6, allow_nan=False),
    st.just(-np.inf),
    st.just(np.inf),
    st.just(np.nan),
)
_logw_arrays = hnp.arrays(np.float64, st.integers(1, 40), elements=_logw_values)


def test_matches_plain_softmax_for_moderate_values() -> None:
    rng = np.random.default_rng(1)
    logw = rng.normal(0.0, 3.0, 30)
    lw, w, ok = normalize_log_weights(logw)
    expected = np.exp(logw) / np.exp(logw).sum()
    assert ok
    np.testing.assert_allclose(w, expected, rtol=1e-12)
    np.testing.assert_allclose(lw, np.log(expected), rtol=1e-12, atol=1e-12)
    assert w.sum() == pytest.approx(1.0, abs=1e-15)


def test_large_negative_log_weights_do_not_underflow() -> None:
    """exp(-1e4) is 0.0 in float64; log-sum-exp still recovers the relative weights."""
    logw = np.array([-1e4, -1e4 - np.log(2.0), -1e4 - np.log(4.0)])
    _, w, ok = normalize_log_weights(logw)
    assert ok
    np.testing.assert_allclose(w, np.array([4.0, 2.0, 1.0]) / 7.0, rtol=1e-12)


def test_total_underflow_resets_to_uniform_and_flags() -> None:
    lw, w, ok = normalize_log_weights(np.full(5, -np.inf))
    assert not ok
    np.testing.assert_array_equal(w, np.full(5, 0.2))
    np.testing.assert_allclose(lw, np.log(0.2))


def test_all_nan_resets_to_uniform_and_flags() -> None:
    lw, w, ok = normalize_log_weights(np.array([np.nan, np.nan, -np.inf]))
    assert not ok
    np.testing.assert_allclose(w, 1.0 / 3.0)
    assert np.all(np.isfinite(lw))


def test_nan_entries_count_as_impossible() -> None:
    lw, w, ok = normalize_log_weights(np.array([0.0, np.nan, 0.0]))
    assert ok
    np.testing.assert_allclose(w, [0.5, 0.0, 0.5])
    assert lw[1] == -np.inf


def test_positive_infinity_shares_the_mass() -> None:
    lw, w, ok = normalize_log_weights(np.array([np.inf, 3.0, np.inf, np.nan]))
    assert ok
    np.testing.assert_array_equal(w, [0.5, 0.0, 0.5, 0.0])
    np.testing.assert_allclose(lw[[0, 2]], np.log(0.5))


def test_input_is_not_modified() -> None:
    logw = np.array([np.nan, 1.0, -np.inf])
    before = logw.copy()
    normalize_log_weights(logw)
    np.testing.assert_array_equal(logw, before)


@settings(max_examples=300, deadline=None)
@given(_logw_arrays)
def test_never_nan_always_normalised(logw: np.ndarray) -> None:
    lw, w, ok = normalize_log_weights(logw)
    assert w.shape == logw.shape and lw.shape == logw.shape
    assert not np.any(np.isnan(w)) and not np.any(np.isnan(lw))
    assert np.all(w >= 0)
    assert w.sum() == pytest.approx(1.0, abs=1e-12)
    has_mass = np.any(np.isfinite(logw) | (logw == np.inf))
    assert ok == bool(has_mass)


@pytest.mark.parametrize("bad", [np.zeros((2, 2)), np.zeros(0), 3.0])
def test_wrong_shape_is_a_value_error(bad: object) -> None:
    with pytest.raises(ValueError, match=r"shape \(N,\)"):
        normalize_log_weights(bad)  # type: ignore[arg-type]


def test_non_numeric_is_a_type_error() -> None:
    with pytest.raises(TypeError, match="numeric"):
        normalize_log_weights(["a", "b"])  # type: ignore[list-item]


def test_ess_extremes_and_scale_invariance() -> None:
    assert ess(np.full(8, 1 / 8)) == pytest.approx(8.0)
    assert ess(np.array([0.0, 1.0, 0.0])) == pytest.approx(1.0)
    w = np.array([0.1, 0.2, 0.7])
    assert ess(w) == pytest.approx(1.0 / np.sum(w**2))
    assert ess(5.0 * w) == pytest.approx(ess(w))
    assert ess(np.zeros(3)) == 0.0


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (np.array([0.5, -0.1]), "non-negative"),
        (np.array([np.nan, 1.0]), "finite"),
        (np.zeros((2, 2)), "shape"),
    ],
)
def test_ess_rejects_bad_weights(bad: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ess(bad)


def test_log_ess_agrees_with_ess_and_survives_underflow() -> None:
    rng = np.random.default_rng(2)
    logw = rng.normal(0.0, 2.0, 20)
    _, w, _ = normalize_log_weights(logw)
    assert np.exp(log_ess(logw)) == pytest.approx(ess(w), rel=1e-10)
    # shifting by -1e5 underflows exp() but not the log-domain ESS
    assert log_ess(logw - 1e5) == pytest.approx(log_ess(logw), rel=1e-9)
    assert log_ess(np.full(3, -np.inf)) == -np.inf
    assert log_ess(np.array([np.inf, np.inf, 0.0])) == pytest.approx(np.log(2.0))


def test_log_sum_exp() -> None:
    assert log_sum_exp(np.array([0.0, 0.0])) == pytest.approx(np.log(2.0))
    assert log_sum_exp(np.array([-1e4, -1e4])) == pytest.approx(-1e4 + np.log(2.0))
    assert log_sum_exp(np.array([-np.inf, -np.inf])) == -np.inf


def test_extreme_finite_values_raise_no_warnings() -> None:
    """pytest turns RuntimeWarnings from filters.* into errors (pyproject), so overflow in a
    shift or a square would fail here."""
    _, w, ok = normalize_log_weights(np.array([1e308, -1e308, 0.0]))
    assert ok and w.tolist() == [1.0, 0.0, 0.0]
    assert log_ess(np.array([1e308, 1e308])) == pytest.approx(np.log(2.0))
    assert log_sum_exp(np.array([1e308, -1e308])) == 1e308
