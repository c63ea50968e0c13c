"""Resampling schemes: valid output, floor/ceil counts, unbiasedness, residual vs filterpy, errors.

Statistical tests use fixed seeds. Unbiasedness: over ``R`` repetitions the mean copy count of
particle ``i`` must satisfy ``|mean - N w_i| <= Z_MAX * sqrt(N w_i (1 - w_i) / R)``. The
multinomial variance ``N w (1 - w)`` bounds the count variance of every scheme tested
(systematic/RSR: ``f (1 - f)`` with ``f = frac(N w)``; stratified and residual are dominated by
multinomial, Douc & Cappé 2005), so the bound is conservative; ``Z_MAX = 4.5`` keeps a true
scheme's family-wise false-alarm rate below 1e-3 over all particles tested while a bias of
``0.1`` copies at ``N w (1 - w) ~ 1`` is about 6 standard errors.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import filters.resampling as rs
from filters.registry import get_resampler, resample
from filters.resampling import (
    CLASSIC_SCHEMES,
    Resampler,
    ResampleResult,
    copy_counts,
    rsr_counts,
)
from filters.weights import normalize_log_weights

UNBIASED = CLASSIC_SCHEMES  # rsr, systematic, stratified, multinomial, residual
FLOOR_CEIL = ("rsr", "systematic")
Z_MAX = 4.5
REPS = 4000


@st.composite
def weight_vectors(draw: st.DrawFn, max_n: int = 60) -> np.ndarray:
    """Normalised weights: smooth, wide log-range (near-degenerate, underflowing to exact zeros),
    one dominant particle, and exact rationals ``c_i / sum(c)`` (``N w`` often an integer)."""
    n = draw(st.integers(1, max_n))
    kind = draw(st.sampled_from(["smooth", "wide", "dominant", "rational", "uniform"]))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    if kind == "smooth":
        logw = rng.normal(0.0, 1.0, n)
    elif kind == "wide":
        logw = rng.uniform(-800.0, 0.0, n)
        logw[rng.random(n) < 0.2] = -np.inf
    elif kind == "dominant":
        logw = rng.normal(-40.0, 5.0, n)
        logw[rng.integers(n)] = 0.0
    elif kind == "uniform":
        logw = np.zeros(n)
    else:
        c = rng.integers(0, 5, n).astype(float)
        c[rng.integers(n)] += 1.0
        return c / c.sum()
    return normalize_log_weights(logw).weights


def _bolic_rsr_loop(w: np.ndarray, m: int, delta_u: float) -> np.ndarray:
    """Bolić, Djurić & Hong's RSR, literally: one pass, one running ΔU (reference only)."""
    counts = np.zeros(w.shape[0], dtype=int)
    du = delta_u
    for i, wi in enumerate(w):
        counts[i] = int(np.floor(m * (wi - du))) + 1
        du = du + counts[i] / m - wi
    return counts


# ---------------------------------------------------------------------------------------------
# output contract


@settings(max_examples=200, deadline=None)
@given(weight_vectors(), st.sampled_from(CLASSIC_SCHEMES), st.integers(0, 2**32 - 1))
def test_every_scheme_returns_n_valid_sorted_indices(w: np.ndarray, name: str, seed: int) -> None:
    idx = resample(name, w, np.random.default_rng(seed))
    n = w.shape[0]
    assert idx.shape == (n,)
    assert idx.dtype == np.intp
    assert np.all((idx >= 0) & (idx < n))
    assert np.all(np.diff(idx) >= 0)
    assert np.all(w[idx] > 0), "a particle of weight zero was copied"


@settings(max_examples=300, deadline=None)
@given(weight_vectors(), st.sampled_from(FLOOR_CEIL), st.integers(0, 2**32 - 1))
def test_rsr_and_systematic_copy_floor_or_ceil(w: np.ndarray, name: str, seed: int) -> None:
    n = w.shape[0]
    counts = copy_counts(resample(name, w, np.random.default_rng(seed)), n)
    nw = n * w
    assert counts.sum() == n
    assert np.all((counts == np.floor(nw)) | (counts == np.ceil(nw))), (counts, nw)


@settings(max_examples=200, deadline=None)
@given(weight_vectors(), st.integers(0, 200), st.integers(0, 2**32 - 1))
def test_output_size_m_other_than_n(w: np.ndarray, m: int, seed: int) -> None:
    """GRR needs RSR with M = N - reserved: counts floor/ceil(M w), total M (also M = 0)."""
    for fn in (rs.rsr, rs.systematic):
        counts = copy_counts(fn(w, np.random.default_rng(seed), n_out=m), w.shape[0])
        assert counts.sum() == m
        assert np.all((counts == np.floor(m * w)) | (counts == np.ceil(m * w)))
    for fn in (rs.stratified, rs.multinomial, rs.residual):
        idx = fn(w, np.random.default_rng(seed), n_out=m)
        assert idx.shape == (m,) and np.all(w[idx] > 0)


@settings(max_examples=200, deadline=None)
@given(weight_vectors(max_n=30), st.floats(1e-12, 1.0))
def test_rsr_cumulative_form_equals_bolic_loop(w: np.ndarray, frac: float) -> None:
    """The vectorised counts equal Bolić's one-pass loop for ΔU = frac / N in (0, 1/N]."""
    n = w.shape[0]
    delta_u = frac / n
    expected = _bolic_rsr_loop(w, n, delta_u)
    got = rsr_counts(w, delta_u)
    # the loop accumulates rounding in ΔU; away from integer boundaries both agree exactly
    x = n * np.cumsum(w) - frac
    if np.min(np.abs(x - np.round(x))) > 1e-9:
        np.testing.assert_array_equal(got, expected)
    assert got.sum() == n


def test_delta_u_zero_is_the_edge_bolic_gets_wrong() -> None:
    """With ΔU = 0 Bolić's loop copies a zero-weight first particle and makes N + 1 copies."""
    w = np.array([0.0, 0.5, 0.5])
    loop = _bolic_rsr_loop(w, 3, 0.0)
    assert loop[0] == 1 and loop.sum() == 4
    with pytest.raises(ValueError, match="delta_u"):
        rsr_counts(w, 0.0)
    # the closed end ΔU = 1/N is fine and keeps the total
    assert rsr_counts(w, 1.0 / 3.0).tolist() == [0, 1, 2]


@settings(max_examples=200, deadline=None)
@given(weight_vectors(), st.floats(0.0, 1.0, exclude_max=True))
def test_rsr_is_systematic_with_the_same_offset(w: np.ndarray, u: float) -> None:
    """RSR with N ΔU = V gives the counts of systematic points (k + V) / N (derivation in the
    module docstring), except where N C_m - V is an integer (a null set)."""
    n = w.shape[0]
    v = 1.0 - u
    x = n * np.cumsum(w) - v
    if np.min(np.abs(x - np.round(x))) < 1e-9 or v == 1.0:
        return
    sys_counts = copy_counts(rs._inverse_cdf(w, (np.arange(n) + v) / n), n)
    np.testing.assert_array_equal(rsr_counts(w, v / n), sys_counts)


def test_rsr_and_systematic_consume_one_uniform() -> None:
    w = np.array([0.2, 0.3, 0.5])
    for name in ("rsr", "systematic"):
        rng, ref = np.random.default_rng(5), np.random.default_rng(5)
        resample(name, w, rng)
        ref.random()
        assert rng.random() == ref.random()


# ---------------------------------------------------------------------------------------------
# unbiasedness


def _mean_counts(name: str, w: np.ndarray, seed: int, reps: int = REPS) -> np.ndarray:
    rng = np.random.default_rng(seed)
    scheme = get_resampler(name)
    n = w.shape[0]
    total = np.zeros(n)
    for _ in range(reps):
        total += np.bincount(scheme.resample(w, rng).indices, minlength=n)
    return total / reps


_BIAS_CASES = {
    "dirichlet": np.random.default_rng(11).dirichlet(np.ones(12)),
    "near_degenerate": normalize_log_weights(np.r_[0.0, np.full(9, -4.0), -50.0, -np.inf])[1],
    "fractions": np.array([0.5, 0.3, 0.15, 0.05]),
}


@pytest.mark.parametrize("case", list(_BIAS_CASES))
@pytest.mark.parametrize("name", UNBIASED)
def test_expected_copies_equal_n_w(name: str, case: str) -> None:
    """E[copies] = N w: |mean - N w| <= 4.5 sqrt(N w (1 - w) / R), R = 4000 (module docstring)."""
    w = _BIAS_CASES[case]
    n = w.shape[0]
    mean = _mean_counts(name, w, seed=2024)
    bound = Z_MAX * np.sqrt(n * w * (1 - w) / REPS)
    assert np.all(np.abs(mean - n * w) <= bound + 1e-12), (mean, n * w, bound)


@settings(max_examples=20, deadline=None, derandomize=True)
@given(weight_vectors(max_n=25), st.sampled_from(UNBIASED))
def test_expected_copies_equal_n_w_over_generated_weights(w: np.ndarray, name: str) -> None:
    """The same property over hypothesis-generated weights (near-degenerate ones included):
    R = 1000, |mean - N w| <= 5 sqrt(N w (1 - w) / R). ``derandomize`` fixes the examples, so
    the test is a fixed-seed statistical test (no flakiness)."""
    n = w.shape[0]
    reps = 1000
    mean = _mean_counts(name, w, seed=99, reps=reps)
    bound = 5.0 * np.sqrt(n * w * (1 - w) / reps)
    assert np.all(np.abs(mean - n * w) <= bound + 1e-12), (mean, n * w, bound)


# ---------------------------------------------------------------------------------------------
# residual: the definition, and filterpy's biased variant


def test_residual_matches_its_definition_in_distribution() -> None:
    """floor(N w) copies always; the extras are Multinomial(R, res / R), res = N w - floor(N w):
    mean extras = res and Var extras = R p (1 - p) (p = res / R) within the stated bounds."""
    w = np.array([0.31, 0.22, 0.17, 0.12, 0.09, 0.05, 0.04])
    n = w.shape[0]
    base = np.floor(n * w)
    res = n * w - base
    r = int(n - base.sum())
    rng = np.random.default_rng(7)
    extras = np.array([copy_counts(rs.residual(w, rng), n) - base for _ in range(REPS)])
    assert np.all(extras >= 0), "fewer than floor(N w) copies"
    assert np.all(extras.sum(axis=1) == r)
    p = res / r
    var = r * p * (1 - p)
    np.testing.assert_array_less(np.abs(extras.mean(axis=0) - res), Z_MAX * np.sqrt(var / REPS))
    # sample variance of REPS draws: relative standard error ~ sqrt(2 / REPS) ~ 2.2 %
    np.testing.assert_allclose(extras.var(axis=0), var, rtol=0.12)


def test_filterpy_residual_is_biased() -> None:
    """filterpy subtracts the copies from w instead of from N w: with w = (.5, .3, .15, .05),
    N = 4, particle 2 (N w = 0.6) never gets a copy and particle 0 gets 2.75 on average."""
    monte_carlo = pytest.importorskip("filterpy.monte_carlo")
    w = _BIAS_CASES["fractions"]
    n = w.shape[0]
    state = np.random.get_state()  # noqa: NPY002 (filterpy uses the global state)
    try:
        np.random.seed(3)  # noqa: NPY002 (filterpy draws from numpy's global state)
        fp = np.mean(
            [np.bincount(monte_carlo.residual_resample(w), minlength=n) for _ in range(1000)],
            axis=0,
        )
    finally:
        np.random.set_state(state)  # noqa: NPY002
    ours = _mean_counts("residual", w, seed=3, reps=1000)
    assert fp[2] == 0.0 and fp[3] == 0.0
    assert fp[0] == pytest.approx(2.75, abs=0.1)
    bound = Z_MAX * np.sqrt(n * w * (1 - w) / 1000)
    assert np.any(np.abs(fp - n * w) > bound)  # the z test above would reject filterpy
    assert np.all(np.abs(ours - n * w) <= bound)


# ---------------------------------------------------------------------------------------------
# determinism and interface


@pytest.mark.parametrize("name", CLASSIC_SCHEMES)
def test_one_seed_one_result(name: str) -> None:
    w = np.random.default_rng(0).dirichlet(np.ones(50))
    a = resample(name, w, np.random.default_rng(42))
    b = resample(name, w, np.random.default_rng(42))
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", CLASSIC_SCHEMES)
def test_resampler_objects_keep_the_contract(name: str) -> None:
    scheme = get_resampler(name)
    assert isinstance(scheme, Resampler)
    assert scheme.name == name and scheme.needs_poses is False
    w = np.array([0.25, 0.25, 0.5])
    result = scheme.resample(w, np.random.default_rng(0), poses=np.zeros((3, 3)))
    assert isinstance(result, ResampleResult) and result.grr is None
    assert result.indices.shape == (3,)


def test_degenerate_weights_copy_the_one_particle() -> None:
    w = np.array([0.0, 0.0, 1.0, 0.0])
    for name in CLASSIC_SCHEMES:
        np.testing.assert_array_equal(resample(name, w, np.random.default_rng(1)), [2, 2, 2, 2])


def test_weights_are_not_modified_and_lists_work() -> None:
    w = np.array([0.2, 0.8])
    before = w.copy()
    for name in CLASSIC_SCHEMES:
        resample(name, w, np.random.default_rng(0))
        assert resample(name, [0.5, 0.5], np.random.default_rng(0)).shape == (2,)
    np.testing.assert_array_equal(w, before)


# ---------------------------------------------------------------------------------------------
# bad input


@pytest.mark.parametrize(
    ("weights", "match"),
    [
        (np.ones((2, 2)) / 4, r"shape \(N,\)"),
        (np.zeros(0), r"shape \(N,\)"),
        (np.array([0.5, np.nan, 0.5]), r"finite; weights\[1\]"),
        (np.array([0.5, np.inf]), "finite"),
        (np.array([1.2, -0.2]), r"non-negative; weights\[1\]"),
        (np.array([0.5, 0.4]), "sum to 1"),
        (np.zeros(3), "sum to 1"),
        (np.array([np.inf, -np.inf]), "finite"),
        (np.array([1e308, 1e308]), "sum to 1"),
    ],
)
@pytest.mark.parametrize("name", CLASSIC_SCHEMES)
def test_bad_weights_are_value_errors(name: str, weights: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        resample(name, weights, np.random.default_rng(0))


def test_non_numeric_weights_are_type_errors() -> None:
    with pytest.raises(TypeError, match="numeric"):
        resample("rsr", ["x", "y"], np.random.default_rng(0))  # type: ignore[arg-type]


@pytest.mark.parametrize("bad_rng", [0, None, np.random.RandomState(0), np.random])
def test_rng_must_be_a_generator(bad_rng: object) -> None:
    with pytest.raises(TypeError, match=r"numpy.random.Generator"):
        resample("rsr", np.array([0.5, 0.5]), bad_rng)  # type: ignore[arg-type]


def test_unknown_name_lists_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="unknown resampler 'sytematic'") as info:
        get_resampler("sytematic")
    for name in (*CLASSIC_SCHEMES, "grr"):
        assert name in str(info.value)


def test_parameters_of_classic_schemes_are_rejected() -> None:
    with pytest.raises(ValueError, match=r"unexpected parameter.*accepted: none"):
        get_resampler("rsr", evenness=0.3)


def test_name_must_be_a_string() -> None:
    with pytest.raises(TypeError, match="str"):
        get_resampler(3)  # type: ignore[arg-type]


@pytest.mark.parametrize(("n_out", "exc"), [(-1, ValueError), (2.5, TypeError), (True, TypeError)])
def test_bad_output_size(n_out: object, exc: type[Exception]) -> None:
    with pytest.raises(exc, match="n_out"):
        rs.rsr(np.array([0.5, 0.5]), np.random.default_rng(0), n_out=n_out)  # type: ignore[arg-type]
