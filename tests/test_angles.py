"""``filters.angles.atan2`` (the kernels' vectorisable arctangent) against the C library's, and
the kernels' branch-free ``_wrap`` against Python's modulo (round 19, issue 12)."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from filters import kernels
from filters.angles import atan2, sincos


@numba.njit(error_model="numpy")
def _atan2_loop(y: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    for i in range(y.shape[0]):  # vectorised by LLVM: the lanes must give the scalar's bits
        out[i] = atan2(y[i], x[i])


def _ulps(got: np.ndarray, want: np.ndarray) -> np.ndarray:
    return np.abs(got - want) / np.spacing(np.abs(want))


def _arguments(seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` argument pairs with every sign and magnitudes over twelve orders."""
    rng = np.random.default_rng(seed)
    scale = 10.0 ** rng.uniform(-6, 6, size=(2, n))
    y, x = rng.normal(size=(2, n)) * scale
    return y, x


def test_within_one_ulp_of_the_c_library() -> None:
    y, x = _arguments(0, 400_000)
    got = np.empty_like(y)
    _atan2_loop(y, x, got)
    want = np.arctan2(y, x)
    err = _ulps(got, want)
    assert err.max() <= 1.0, f"max {err.max()} ulp"
    assert (got == want).mean() > 0.6  # mostly the same double, not just close


def test_the_filters_range_of_arguments() -> None:
    """Bearings of landmarks 1 cm to 100 m away in every direction: within 1 ulp as well."""
    rng = np.random.default_rng(1)
    r = rng.uniform(0.01, 100.0, 100_000)
    a = rng.uniform(-np.pi, np.pi, 100_000)
    y, x = r * np.sin(a), r * np.cos(a)
    got = np.empty_like(y)
    _atan2_loop(y, x, got)
    assert _ulps(got, np.arctan2(y, x)).max() <= 1.0


def test_vectorised_lanes_equal_the_scalar_function() -> None:
    y, x = _arguments(2, 1_003)  # not a multiple of the vector width: remainder lanes too
    got = np.empty_like(y)
    _atan2_loop(y, x, got)
    scalar = np.array([atan2(float(a), float(b)) for a, b in zip(y, x, strict=True)])
    assert np.array_equal(got.view(np.int64), scalar.view(np.int64))


@pytest.mark.parametrize(
    ("y", "x", "want"),
    [
        (0.0, 1.0, 0.0), (-0.0, 1.0, -0.0), (1.0, 0.0, math.pi / 2), (-1.0, 0.0, -math.pi / 2),
        (1.0, -0.0, math.pi / 2), (0.0, -1.0, math.pi), (-0.0, -1.0, -math.pi),
        (1.0, 1.0, math.pi / 4), (1.0, -1.0, 3 * math.pi / 4), (-1.0, -1.0, -3 * math.pi / 4),
        (1e-300, 1.0, 1e-300), (1.0, 1e300, 1e-300),
    ],
)  # fmt: skip
def test_special_values(y: float, x: float, want: float) -> None:
    got = atan2(y, x)
    assert got == want and math.copysign(1.0, got) == math.copysign(1.0, want)


@pytest.mark.parametrize(("y", "x"), [(math.nan, 1.0), (1.0, math.nan), (math.nan, math.nan)])
def test_nan_in_nan_out(y: float, x: float) -> None:
    assert math.isnan(atan2(y, x))


def test_wrap_equals_python_modulo_on_the_kernels_range() -> None:
    """``_wrap`` (branch-free, so its loops vectorise) gives ``(a + pi) % 2 pi - pi`` bit for
    bit for |a| < 5 pi, including exact multiples of pi and the points next to them."""
    rng = np.random.default_rng(3)
    a = list(rng.uniform(-5 * np.pi, 5 * np.pi, 20_000))
    for k in range(-4, 5):
        c = k * math.pi
        a += [c, math.nextafter(c, math.inf), math.nextafter(c, -math.inf)]
    for v in a:
        want = (v + math.pi) % (2.0 * math.pi) - math.pi
        got = kernels._wrap(v)
        assert got == want, (v, got, want)


@numba.njit(error_model="numpy")
def _sincos_loop(x: np.ndarray, s: np.ndarray, c: np.ndarray) -> None:
    for i in range(x.shape[0]):
        s[i], c[i] = sincos(x[i])


@numba.njit
def _libm_sincos(x: np.ndarray, s: np.ndarray, c: np.ndarray) -> None:
    for i in range(x.shape[0]):  # numba's math.sin / math.cos are the C library's
        s[i] = math.sin(x[i])
        c[i] = math.cos(x[i])


@pytest.mark.parametrize("half_width", [2 * math.pi, 100.0, 1e4])
def test_sincos_within_two_ulp_of_the_c_library(half_width: float) -> None:
    x = np.random.default_rng(4).uniform(-half_width, half_width, 200_000)
    s, c, s0, c0 = (np.empty_like(x) for _ in range(4))
    _sincos_loop(x, s, c)
    _libm_sincos(x, s0, c0)
    assert _ulps(s, s0).max() <= 2.0 and _ulps(c, c0).max() <= 2.0
    assert (s == s0).mean() > 0.6 and (c == c0).mean() > 0.6


def test_sincos_special_values() -> None:
    assert sincos(0.0) == (0.0, 1.0)
    assert sincos(math.pi / 2) == pytest.approx((1.0, 0.0), abs=1e-16)
    assert all(math.isnan(v) for v in sincos(math.nan))
    s, c = sincos(-1.0)
    assert s == pytest.approx(-math.sin(1.0), rel=1e-15) and c == pytest.approx(math.cos(1.0))
