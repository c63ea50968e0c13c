"""Angles for the compiled FastSLAM kernels: a two-argument arctangent that vectorises.

The FastSLAM 2.0 step computes one bearing, ``atan2(dy, dx)``, per particle and observed
landmark twice (the proposal's refinement and the map update): 383 calls per env-step of the
vector env's benchmark. The C library's ``atan2`` is an opaque call, about 11–24 ns each on
this project's machines, and a call inside a loop keeps LLVM from vectorising that loop, so the
loops over particles ran one particle at a time (``docs/vector_env.md``, rounds 10–16). Before
round 19 ``atan2`` alone was 17–19% of the vector env's step.

:func:`atan2` here is plain arithmetic that LLVM inlines and vectorises across particles
(8 lanes with AVX-512): about 1 ns per call in a vectorised loop against 24 ns for the C
library's. The method is Cephes' ``atan`` (S. L. Moshier, *Methods and Programs for
Mathematical Functions*, 1989; the rational approximation ``atan(x) = x + x z P(z)/Q(z)``,
``z = x^2``, degree 4/5, on ``|x| <= 0.66``), reached by the usual reductions:

1. the octant: ``t = min(|x|, |y|) / max(|x|, |y|)`` in ``[0, 1]``;
2. for ``t > 0.66``, ``atan(t) = pi/4 + atan((n - d) / (n + d))`` (computed from the numerator
   ``n`` and denominator ``d`` directly, one rounding);
3. back to the quadrant: ``pi/2 - r`` when ``|y| > |x|``, ``pi - r`` when ``x < 0``, the sign
   of ``y``. The constants ``pi/4``, ``pi/2`` and ``pi`` enter as a high and a low double.

Accuracy: within 2 ulp of the C library's ``atan2`` (about 1.5 ulp at worst, where
``|y| ~ |x|``; 1 ulp on 400,000 random arguments spread over twelve orders of magnitude, 81%
identical; ``tests/test_angles.py`` checks both against the C library itself). Arguments above
``2^1000`` are scaled down by an exact power of two first, so ``n + d`` cannot overflow.
Special values follow
the C library where a filter can meet them: ``atan2(±0, x > 0) = ±0``, ``atan2(y, 0) = ±pi/2``,
NaN in gives NaN out. Where they differ, the inputs are already a broken particle: an infinite
argument pair (``atan2(inf, inf)``) gives NaN instead of ``pi/4``, and ``atan2(±0, -0)`` gives
``±0`` instead of ``±pi`` (a landmark exactly at the particle, whose Jacobian divides by zero
anyway); the kernels drop such particles as non-finite.

:func:`sincos` is the same idea for the heading's sine and cosine (Cephes' ``sin``/``cos``).

Both are plain IEEE arithmetic, so the filters' results stay reproducible bit for bit (one
seed, one result, on any machine with IEEE doubles), but they are not the bits the C library's
functions gave in rounds 1–18. The recorded references of ``tests/data`` still reproduce to
their tolerance (``tests/reproduce.py``: 1e-9 relative, every resampling decision the same),
and the paper study's summary is unchanged to its printed digits.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_jit = numba.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")

# Cephes atan.c: atan(x) = x + x z P(z) / Q(z), z = x^2, |x| <= 0.66 (Q monic)
_P0 = -8.750608600031904122785e-1
_P1 = -1.615753718733365076637e1
_P2 = -7.500855792314704667340e1
_P3 = -1.228866684490136173410e2
_P4 = -6.485021904942025371773e1
_Q0 = 2.485846490142306297962e1
_Q1 = 1.650270098316988542046e2
_Q2 = 4.328810604912902668951e2
_Q3 = 4.853903996359136964868e2
_Q4 = 1.945506571482613964425e2
# pi/4, pi/2 and pi as the nearest double plus the remainder
_PIO4_HI = 0.7853981633974483
_PIO4_LO = 3.061616997868383e-17
_PIO2_HI = 1.5707963267948966
_PIO2_LO = 6.123233995736766e-17
_PI_HI = 3.141592653589793
_PI_LO = 1.2246467991473532e-16
_HUGE = 2.0**1000


@_jit
def atan2(y: float, x: float) -> float:
    """The angle [rad] in ``[-pi, pi]`` of the vector ``(x, y)``, like ``math.atan2(y, x)``
    within 2 ulp (module docstring), as branch-free arithmetic that vectorises."""
    ax = abs(x)
    ay = abs(y)
    if (ax > _HUGE) | (ay > _HUGE):  # exact scaling: n + d below must not overflow
        ax *= 1.0 / _HUGE
        ay *= 1.0 / _HUGE
    swap = ay > ax
    num = ax if swap else ay
    den = ay if swap else ax
    big = num > 0.66 * den
    if big:
        xr = (num - den) / (num + den)
    else:
        xr = num / den if den != 0.0 else 0.0
    z = xr * xr
    p = (((_P0 * z + _P1) * z + _P2) * z + _P3) * z + _P4
    q = ((((z + _Q0) * z + _Q1) * z + _Q2) * z + _Q3) * z + _Q4
    w = xr * (z * p / q)
    r = (_PIO4_HI + (xr + (w + _PIO4_LO))) if big else (xr + w)
    if swap:
        r = _PIO2_HI - (r - _PIO2_LO)
    if x < 0.0:
        r = _PI_HI - (r - _PI_LO)
    return math.copysign(r, y)


# Cephes sin.c: sin(z) = z + z^3 S(z^2), cos(z) = 1 - z^2/2 + z^4 C(z^2) on |z| <= pi/4
_S0 = 1.58962301576546568060e-10
_S1 = -2.50507477628578072866e-8
_S2 = 2.75573136213857245213e-6
_S3 = -1.98412698295895385996e-4
_S4 = 8.33333333332211858878e-3
_S5 = -1.66666666666666307295e-1
_C0 = -1.13585365213876817300e-11
_C1 = 2.08757008419747316778e-9
_C2 = -2.75573141792967388112e-7
_C3 = 2.48015872888517045348e-5
_C4 = -1.38888888888730564116e-3
_C5 = 4.16666666666665929218e-2
_FOPI = 1.27323954473516268615  # 4 / pi
# pi/4 in three parts (Cody-Waite): DP1 + DP2 + DP3
_DP1 = 7.85398125648498535156e-1
_DP2 = 3.77489470793079817668e-8
_DP3 = 2.69515142907905952645e-15
#: Beyond this |x| [rad] the three-part reduction is no longer accurate (Cephes' ``lossth``):
#: :func:`sincos` gives NaN there, so a broken heading is reported, not used.
_SINCOS_MAX = 1.073741824e9


@_jit
def sincos(x: float) -> tuple[float, float]:
    """``(sin x, cos x)`` for an angle ``x`` [rad], as branch-free arithmetic that vectorises:
    Cephes' ``sin``/``cos`` (the octant of ``|x|`` by ``pi/4`` in three parts, then the
    degree-6 polynomials on ``|z| <= pi/4``). Against the C library's ``sin`` and ``cos``
    for ``|x| <= 2 pi`` (the kernels pass headings plus a step's turn; 2 million arguments,
    ``tests/test_angles.py``): absolute error at most ``2.2e-16``, within 2 ulp where the
    value exceeds ``1e-3`` in magnitude (75% identical), up to 10 ulp near a zero, where the
    ulp is tiny (absolute error below ``1e-18`` there). Larger ``|x|`` lose accuracy with the
    reduction; beyond ``_SINCOS_MAX`` (``2^30``) the result is NaN, as for NaN or infinite
    ``x``."""
    ax = abs(x)
    y = float(np.floor(ax * _FOPI))  # np.floor: a float (math.floor is an int64 in numba)
    y = y + (y - 2.0 * float(np.floor(0.5 * y)))  # an odd octant moves up by one
    j = y - 8.0 * float(np.floor(0.125 * y))  # 0, 2, 4 or 6
    z = ((ax - y * _DP1) - y * _DP2) - y * _DP3
    zz = z * z
    ps = z + z * (zz * (((((_S0 * zz + _S1) * zz + _S2) * zz + _S3) * zz + _S4) * zz + _S5))
    pc = 1.0 - 0.5 * zz + zz * zz * (((((_C0 * zz + _C1) * zz + _C2) * zz + _C3) * zz + _C4)
                                     * zz + _C5)  # fmt: skip
    swap = (j == 2.0) | (j == 6.0)
    s = pc if swap else ps
    c = ps if swap else pc
    if j >= 4.0:
        s = -s
    if (j == 2.0) | (j == 4.0):
        c = -c
    if x < 0.0:
        s = -s
    if not ax <= _SINCOS_MAX:  # the reduction has lost the angle (or x is NaN / inf)
        s = math.nan
        c = math.nan
    return s, c
