"""A plain CSV log format for any robot: reader and writer (``grr-slam replay --format csv DIR``).

A log is a folder of comma-separated text files:

====================== ========== ==============================================================
file                   required   columns
====================== ========== ==============================================================
``odometry.csv``       yes        ``t`` [s], ``v`` forward speed [m/s], ``omega`` turn rate
                                  [rad/s]: the command (or measured velocity) from ``t`` on,
                                  held until the next row (unicycle model)
``observations.csv``   yes        ``t`` [s], ``id`` landmark (integer >= 0), ``range`` [m] (> 0),
                                  ``bearing`` [rad] (counter-clockwise from the heading,
                                  in ``[-pi, pi]``)
``groundtruth.csv``    no         ``t`` [s], ``x`` [m], ``y`` [m], ``theta`` [rad]: needed to
                                  score a replay (pose RMS, NEES)
``landmarks.csv``      no         ``id``, ``x`` [m], ``y`` [m]: true landmark positions
                                  (``nan, nan``: a landmark whose position is unknown)
====================== ========== ==============================================================

Rules: ``#`` starts a comment (a whole line or the rest of one); blank lines are skipped; a
first line holding exactly the column names above (any case) is a header; fields may have spaces
around them. Times are seconds on any common clock (Unix time or from 0). **Rows may come in any
order**: each file is sorted by time (stable), and every message still names the row's own
``file:line``. Of odometry or ground-truth rows with the same time, the one last in the file is
kept (counted). Landmark ids are integers ``0 .. F-1`` with ``F`` = 1 + the largest id in
``landmarks.csv`` (or, without it, in ``observations.csv``), at most :data:`MAX_ID`; with
``landmarks.csv`` a sighting of an id it does not list is dropped, counted
(``meta["sightings_unknown_id"]``) and listed with its ``file:line``. A row with the wrong number
of fields, a value that is not a finite number, a non-integer or negative id, or a repeated
landmark id is a ``ValueError`` naming ``file:line``. Then the common path of
:mod:`grr_env.replay.log` applies (physical limits, steps, timing gaps, sightings to steps).

:func:`write_csv_log` writes a :class:`~grr_env.replay.log.Log` (exactly: 17 significant
digits) or a :class:`~grr_env.trace.Trace` (odometry rows at the step start times plus a final
row, sightings at their step's end time, ground truth at the step times) in this format, so
``read_csv_log(write_csv_log(...))`` gives the data back.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from grr_env.replay.log import MAX_LISTED, Log, Table
from grr_env.replay.tables import integer_column, read_table_lines
from grr_env.trace import Trace

FloatArray = NDArray[np.float64]

#: File names and columns of the format.
FILES: dict[str, tuple[str, ...]] = {
    "odometry.csv": ("t", "v", "omega"),
    "observations.csv": ("t", "id", "range", "bearing"),
    "groundtruth.csv": ("t", "x", "y", "theta"),
    "landmarks.csv": ("id", "x", "y"),
}
#: Largest landmark id accepted.
MAX_ID: int = 100_000


def _read(path: Path, name: str, allow_empty: bool = False) -> Table:
    cols = FILES[name]
    nan_ok = (1, 2) if name == "landmarks.csv" else ()
    try:
        rows, lines = read_table_lines(path, len(cols), ",", header=cols, nan_ok=nan_ok)
    except ValueError as exc:
        if allow_empty and str(exc).endswith("no data rows"):
            return Table.of(path, np.zeros((0, len(cols))), np.zeros(0, dtype=np.intp), ",")
        raise
    return Table.of(path, rows, lines, ",")


def _sorted_by_time(table: Table) -> Table:
    return table.take(np.argsort(table.rows[:, 0], kind="stable"))


def _ids(table: Table, col: int, what: str) -> NDArray[np.int64]:
    lines = table.lines
    ids = integer_column(table.path, table.rows[:, col], what, lines)
    bad = np.flatnonzero((ids < 0) | (ids > MAX_ID))
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"{table.where(i)}: {what} must be in 0..{MAX_ID}, got {ids[i]}")
    return ids


def read_csv_log(log_dir: str | Path) -> Log:
    """Read a CSV log folder (module docstring) as a :class:`Log`."""
    root = Path(log_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"no such log directory: {root}")
    for name in ("odometry.csv", "observations.csv"):
        if not (root / name).is_file():
            raise FileNotFoundError(f"{root}: no {name} (needed; see grr_env.replay.csv)")
    odo = _sorted_by_time(_read(root / "odometry.csv", "odometry.csv"))
    obs = _sorted_by_time(_read(root / "observations.csv", "observations.csv", allow_empty=True))
    gpath = root / "groundtruth.csv"
    gt = _sorted_by_time(_read(gpath, "groundtruth.csv")) if gpath.is_file() else None
    ids = _ids(obs, 1, "landmark id")
    lpath = root / "landmarks.csv"
    landmarks: FloatArray | None = None
    unknown_listed: list[str] = []
    n_unknown = 0
    if lpath.is_file():
        lm = _read(lpath, "landmarks.csv")
        lids = _ids(lm, 0, "landmark id")
        _, first, counts = np.unique(lids, return_index=True, return_counts=True)
        if (counts > 1).any():
            dup = int(lids[first[counts > 1][0]])
            row = int(np.flatnonzero(lids == dup)[1])
            raise ValueError(f"{lm.where(row)}: repeated landmark id {dup}")
        n_landmarks = int(lids.max()) + 1
        landmarks = np.full((n_landmarks, 2), np.nan)
        landmarks[lids] = lm.rows[:, 1:3]
        half = np.isnan(lm.rows[:, 1]) != np.isnan(lm.rows[:, 2])
        if half.any():
            row = int(np.flatnonzero(half)[0])
            raise ValueError(f"{lm.where(row)}: x and y must both be numbers or both nan")
        known = np.isin(ids, lids)
        n_unknown = int(np.count_nonzero(~known))
        unknown_listed = [
            f"{obs.where(int(i))}: landmark id {ids[i]} is not in landmarks.csv"
            for i in np.flatnonzero(~known)[:MAX_LISTED]
        ]
        obs, ids = obs.take(known), ids[known]
    else:
        n_landmarks = int(ids.max()) + 1 if ids.size else 0
    meta: dict[str, Any] = {
        "source": "csv",
        "name": root.name,
        "dataset": root.name,
        "dataset_dir": str(root.resolve()),
        "odometry_samples": len(odo),
        "sightings_total": len(obs) + n_unknown,
        "sightings_unknown_id": n_unknown,
        "unknown_id_rows": unknown_listed,
    }
    return Log(odo, obs, gt, landmarks, max(n_landmarks, 1), meta)


def _write(
    path: Path, cols: tuple[str, ...], rows: FloatArray, int_cols: tuple[int, ...] = ()
) -> None:
    fmt = ["%d" if c in int_cols else "%.17g" for c in range(len(cols))]
    np.savetxt(path, rows, fmt=fmt, delimiter=",", header=",".join(cols), comments="")


def write_csv_log(log_dir: str | Path, data: Log | Trace) -> Path:
    """Write ``data`` to ``log_dir`` in the CSV format (module docstring); returns the folder."""
    root = Path(log_dir)
    root.mkdir(parents=True, exist_ok=True)
    if isinstance(data, Log):
        odo = data.odometry.rows
        obs = data.sightings.rows
        gt = data.groundtruth.rows if data.groundtruth is not None else None
        landmarks = data.landmarks
    else:
        times = float(data.meta.get("start_time", 0.0)) + data.times
        odo = np.column_stack([times, np.vstack([data.controls, np.zeros((1, 2))])])
        step_of = np.repeat(np.arange(len(data)), np.diff(data.obs_offsets))
        obs = np.column_stack([times[step_of + 1], data.obs])
        gt = None if data.true_poses is None else np.column_stack([times, data.true_poses])
        landmarks = data.landmarks
    _write(root / "odometry.csv", FILES["odometry.csv"], odo)
    _write(root / "observations.csv", FILES["observations.csv"], obs, int_cols=(1,))
    if gt is not None:
        _write(root / "groundtruth.csv", FILES["groundtruth.csv"], gt)
    if landmarks is not None:
        ids = np.arange(landmarks.shape[0], dtype=np.float64)
        rows = np.column_stack([ids, landmarks])
        _write(root / "landmarks.csv", FILES["landmarks.csv"], rows, int_cols=(0,))
    return root
