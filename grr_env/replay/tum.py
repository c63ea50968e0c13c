"""Planar trajectories in the TUM RGB-D format, for evaluation with ``evo``.

One pose per line, ``timestamp tx ty tz qx qy qz qw`` (space-separated, ``#`` comments allowed):
a planar pose ``(x [m], y [m], theta [rad])`` is written with ``tz = 0`` and the yaw quaternion
``(0, 0, sin(theta / 2), cos(theta / 2))``. Timestamps are written with microsecond resolution
(``%.6f``; with all 17 significant digits when two of them are closer than a microsecond, so two
poses never share a timestamp), positions and quaternion components with 12 decimals
(picometres), so reading a file back reproduces the times to 1e-6 s and the poses to ~1e-12
(not bit for bit). Reading is strict: a malformed row, a quaternion that is not a unit one or a
timestamp that does not increase is a ``ValueError`` naming ``file:line``.

The project's own RMS position error, ``run_rms(position_errors(est, true))`` of
:mod:`grr_env.metrics`, is the same number as evo's APE with ``PoseRelation.translation_part``
(RMSE statistic) on the same trajectory pair; ``tests/test_tum.py`` checks the two agree.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from filters.motion import wrap_angle
from grr_env.replay.log import read_table_rows
from grr_env.trace import Trace

FloatArray = NDArray[np.float64]
#: Largest ``| |q| - 1 |`` of a quaternion read (files with 4 decimals are within ~1e-4).
QUATERNION_TOLERANCE: float = 1e-3


def _check_trajectory(times: FloatArray, poses: FloatArray) -> tuple[FloatArray, FloatArray]:
    t = np.asarray(times, dtype=np.float64)
    p = np.asarray(poses, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError(f"times must be (T,), got shape {t.shape}")
    if p.shape != (t.shape[0], 3):
        raise ValueError(f"poses must be (T, 3) with T = len(times) = {t.shape[0]}, got {p.shape}")
    if not (np.isfinite(t).all() and np.isfinite(p).all()):
        raise ValueError("times and poses must be finite")
    return t, p


def _time_format(t: FloatArray) -> str:
    """``"%.6f"`` (microseconds), or ``"%.17g"`` (exact) if microseconds would merge two times."""
    written = np.array([float(f"{x:.6f}") for x in t], dtype=np.float64)
    return "%.6f" if (np.diff(written) > 0).all() else "%.17g"


def write_tum(path: str | Path, times: FloatArray, poses: FloatArray) -> None:
    """Write planar ``poses (T, 3)`` at ``times (T,)`` [s] to a TUM trajectory file.

    ``times`` must increase strictly. They are written with microsecond resolution unless two of
    them are closer than that, then with all 17 significant digits (never two equal times).
    """
    t, p = _check_trajectory(times, poses)
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise ValueError(
            f"times must increase strictly: times[{i}] = {float(t[i])!r} after "
            f"times[{i - 1}] = {float(t[i - 1])!r}"
        )
    half = 0.5 * p[:, 2]
    zeros = np.zeros_like(half)
    rows = np.column_stack([t, p[:, 0], p[:, 1], zeros, zeros, zeros, np.sin(half), np.cos(half)])
    np.savetxt(
        Path(path),
        rows,
        fmt=[_time_format(t)] + ["%.12f"] * 7,
        delimiter=" ",
        header="timestamp tx ty tz qx qy qz qw",
    )


def read_tum(path: str | Path) -> tuple[FloatArray, FloatArray]:
    """Read a TUM trajectory file as ``(times (T,) [s], poses (T, 3))``.

    The pose's heading is the yaw of the quaternion (``atan2(2 (qw qz + qx qy), 1 - 2 (qy^2 +
    qz^2))``); ``tz`` and roll/pitch are ignored. Malformed rows (wrong column count, a value
    that is not a finite number), a quaternion that is not a unit one (``| |q| - 1 |`` above
    :data:`QUATERNION_TOLERANCE`) and a timestamp that does not increase raise ``ValueError``
    naming the file and line.
    """
    table = read_table_rows(path, 8)
    rows = table.rows
    qx, qy, qz, qw = rows[:, 4], rows[:, 5], rows[:, 6], rows[:, 7]
    norm = np.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    bad = np.flatnonzero(~(np.abs(norm - 1.0) <= QUATERNION_TOLERANCE))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{table.where(i)}: the quaternion (qx qy qz qw) has norm {float(norm[i]):.6g}, "
            "not 1: not a rotation"
        )
    back = np.flatnonzero(np.diff(rows[:, 0]) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise ValueError(
            f"{table.where(i)}: timestamp {float(rows[i, 0])!r} does not increase (the row "
            f"before has {float(rows[i - 1, 0])!r})"
        )
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    poses = np.column_stack([rows[:, 1], rows[:, 2], wrap_angle(yaw)])
    return rows[:, 0].copy(), poses


def trace_timestamps(trace: Trace) -> FloatArray:
    """``(T + 1,)`` timestamps [s] of a trace's poses: ``meta["start_time"]`` (0 if absent) plus
    :attr:`Trace.times` — Unix seconds for an MRCLAM trace, so exports line up with the logs."""
    return float(trace.meta.get("start_time", 0.0)) + trace.times
