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


@numba.njit
def _libm_atan2(y: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    for i in range(y.shape[0]):  # numba's math.atan2 is the C library's
        out[i] = math.atan2(y[i], x[i])


def _ulps(got: np.ndarray, want: np.ndarray) -> np.ndarray:
    return np.abs(got - want) / np.spacing(np.abs(want))


def _arguments(seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` argument pairs with every sign and magnitudes over twelve orders."""
    rng = np.random.default_rng(seed)
    scale = 10.0 ** rng.uniform(-6, 6, size=(2, n))
    y, x = rng.normal(size=(2, n)) * scale
    return y, x


def _both(y: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    got, want = np.empty_like(y), np.empty_like(y)
    _atan2_loop(y, x, got)
    _libm_atan2(y, x, want)
    return got, want


def test_within_one_ulp_of_the_c_library_over_twelve_orders_of_magnitude() -> None:
    got, want = _both(*_arguments(0, 400_000))
    err = _ulps(got, want)
    assert err.max() <= 1.0, f"max {err.max()} ulp"
    assert (got == want).mean() > 0.6  # mostly the same double, not just close


def test_within_two_ulp_of_the_c_library_in_every_direction() -> None:
    """Bearings of landmarks 1 cm to 100 m away in every direction (here ``|y| ~ |x|``
    happens, the worst case: about 1.5 ulp)."""
    rng = np.random.default_rng(1)
    r = rng.uniform(0.01, 100.0, 1_000_000)
    a = rng.uniform(-np.pi, np.pi, 1_000_000)
    got, want = _both(r * np.sin(a), r * np.cos(a))
    assert _ulps(got, want).max() <= 2.0


def test_huge_arguments_do_not_overflow() -> None:
    for y, x in [(1.2e308, 1.7e308), (-1.7e308, 1.2e308), (1e308, -1e308), (3e307, 1e-300)]:
        assert atan2(y, x) == pytest.approx(math.atan2(y, x), rel=1e-15)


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


def test_sincos_against_the_c_library() -> None:
    """|x| <= 2 pi, plus the multiples of pi/2 and their neighbours: absolute error at most
    one ulp of 1, within 2 ulp where the value exceeds 1e-3, below 1e-18 next to a zero."""
    rng = np.random.default_rng(4)
    ks = np.arange(-4, 5) * np.pi / 2
    near = [ks, np.nextafter(ks, np.inf), np.nextafter(ks, -np.inf), ks + 1e-9]
    x = np.concatenate([rng.uniform(-2 * np.pi, 2 * np.pi, 2_000_000), *near])
    s, c, s0, c0 = (np.empty_like(x) for _ in range(4))
    _sincos_loop(x, s, c)
    _libm_sincos(x, s0, c0)
    for got, want in ((s, s0), (c, c0)):
        assert np.abs(got - want).max() <= 2.3e-16
        big = np.abs(want) > 1e-3
        assert _ulps(got[big], want[big]).max() <= 2.0
        assert np.abs(got[~big] - want[~big]).max() < 1e-18
        assert (got == want).mean() > 0.6


def test_sincos_is_nan_where_the_reduction_fails() -> None:
    for v in (math.inf, -math.inf, 2e9, -1e17):
        assert all(math.isnan(t) for t in sincos(v))
    s, c = sincos(1e4)  # still an angle, if a less accurate one
    assert s * s + c * c == pytest.approx(1.0, abs=1e-9)


def test_sincos_special_values() -> None:
    assert sincos(0.0) == (0.0, 1.0)
    assert sincos(math.pi / 2) == pytest.approx((1.0, 0.0), abs=1e-16)
    assert all(math.isnan(v) for v in sincos(math.nan))
    s, c = sincos(-1.0)
    assert s == pytest.approx(-math.sin(1.0), rel=1e-15) and c == pytest.approx(math.cos(1.0))


def test_wrap_of_huge_or_infinite_angles_is_nan_not_out_of_range() -> None:
    """Python's modulo gives NaN for inf and so does ``_wrap``; for angles so large that
    ``2 pi k`` has lost them the wrap is NaN (reported by the filters as a non-finite
    particle) or at least in range, never a finite value far outside [-pi, pi]."""
    for v in (math.inf, -math.inf, math.nan):
        assert math.isnan(kernels._wrap(v))
    for v in (1e20, -3e19, 1e300):  # the angle is lost: NaN or at least in range
        got = kernels._wrap(v)
        assert math.isnan(got) or abs(got) <= 4.0
    for v in (1e6, -1e9, 1e12):
        got = kernels._wrap(v)
        assert abs(got) <= math.pi + 1e-3
        assert math.isclose(math.cos(got), math.cos(v), abs_tol=1e-3)
