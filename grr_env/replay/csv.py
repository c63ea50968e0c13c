"""A plain CSV log format for any robot: reader and writer (``grr-slam replay --format csv DIR``).

A log is a folder of comma-separated text files:

====================== ========== ==============================================================
file                   required   columns
====================== ========== ==============================================================
``odometry.csv``       yes        ``t`` [s], ``v`` forward speed [m/s], ``omega`` turn rate
                                  [rad/s]: the command (or measured velocity) from ``t`` on,
                                  held until the next row (unicycle model)
``observations.csv``   yes        ``t`` [s], ``id`` landmark (integer >= 0), ``range`` [m] (> 0),
                                  ``bearing`` [rad] (counter-clockwise from the heading;
                                  wrapped to ``[-pi, pi)``, beyond ``±2 pi`` a rejected row)
``groundtruth.csv``    no         ``t`` [s], ``x`` [m], ``y`` [m], ``theta`` [rad]: needed to
                                  score a replay (pose RMS, NEES)
``landmarks.csv``      no         ``id``, ``x`` [m], ``y`` [m]: true landmark positions
                                  (``nan, nan``: a landmark whose position is unknown)
====================== ========== ==============================================================

Rules: ``#`` starts a comment (a whole line or the rest of one); blank lines are skipped; a first
line holding exactly the column names above (any case) is a header; fields may have spaces around
them; a leading UTF-8 byte-order mark (as Excel writes) is ignored; lines end with ``\\n`` or
``\\r\\n``. Numbers are plain ASCII decimals (``1_000``, hex or non-ASCII digits are errors). Times
are seconds on any common clock (Unix time or from 0). **Rows may come in any order**: each file is
sorted by time (stable), the rows the sort moved are counted per file (``meta["rows_reordered"]``),
and every message still names the row's own ``file:line``. A directory or broken link in place of a
file, or a file name differing only in case (``GroundTruth.csv``), is an error, not a missing
optional file. Of odometry or ground-truth rows with the same time, the one last in the file is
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

from grr_env.replay.log import MAX_LISTED, Log, Table, check_file, read_rows
from grr_env.replay.tables import integer_column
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
        rows, lines = read_rows(path, len(cols), ",", header=cols, nan_ok=nan_ok)
    except ValueError as exc:
        if allow_empty and str(exc).endswith("no data rows"):
            return Table.of(path, np.zeros((0, len(cols))), np.zeros(0, dtype=np.intp), ",")
        raise
    return Table.of(path, rows, lines, ",")


def _sorted_by_time(table: Table) -> tuple[Table, int]:
    """The table sorted by time (stable) and the number of rows the sort moved."""
    order = np.argsort(table.rows[:, 0], kind="stable")
    return table.take(order), int(np.count_nonzero(order != np.arange(order.size)))


def _optional(root: Path, name: str) -> Path | None:
    """``root / name`` if it is a file, ``None`` if nothing of that name (in any case) is there;
    ``FileNotFoundError`` for a directory or a broken link of that name, ``ValueError`` for a
    name differing only in case (``GroundTruth.csv``: it would be silently ignored)."""
    path = root / name
    if path.exists() or path.is_symlink():
        check_file(path)
        return path
    _no_case_variant(root, name)
    return None


def _no_case_variant(root: Path, name: str) -> None:
    near = sorted(p.name for p in root.iterdir() if p.name.lower() == name and p.name != name)
    if near:
        raise ValueError(f"{root / near[0]}: the file must be named {name} (lower case)")


def _ids(table: Table, col: int, what: str) -> NDArray[np.int64]:
    values = table.rows[:, col]
    huge = np.flatnonzero(np.abs(values) > MAX_ID)
    if huge.size:
        i = int(huge[0])
        raise ValueError(
            f"{table.where(i)}: {what} must be in 0..{MAX_ID}, got {float(values[i])!r}"
        )
    # the lines of the rows in the table's (time-sorted) order, not in file order
    ids = integer_column(table.path, values, what, table.row_lines())
    bad = np.flatnonzero((ids < 0) | (ids > MAX_ID))
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"{table.where(i)}: {what} must be in 0..{MAX_ID}, got {ids[i]}")
    return ids


def read_csv_log(log_dir: str | Path) -> Log:
    """Read a CSV log folder (module docstring) as a :class:`Log`."""
    root = Path(log_dir)
    if not root.is_dir():
        if root.exists():
            raise FileNotFoundError(f"{root}: not a directory (a CSV log is a folder of files)")
        raise FileNotFoundError(f"no such log directory: {root}")
    for name in ("odometry.csv", "observations.csv"):
        path = root / name
        if not (path.exists() or path.is_symlink()):
            _no_case_variant(root, name)
            raise FileNotFoundError(f"{root}: no {name} (needed; see grr_env.replay.csv)")
        check_file(path)
    odo, odo_moved = _sorted_by_time(_read(root / "odometry.csv", "odometry.csv"))
    obs, obs_moved = _sorted_by_time(
        _read(root / "observations.csv", "observations.csv", allow_empty=True)
    )
    reordered = {"odometry.csv": odo_moved, "observations.csv": obs_moved}
    gpath = _optional(root, "groundtruth.csv")
    gt: Table | None = None
    if gpath is not None:
        gt, reordered["groundtruth.csv"] = _sorted_by_time(_read(gpath, "groundtruth.csv"))
    ids = _ids(obs, 1, "landmark id")
    lpath = _optional(root, "landmarks.csv")
    landmarks: FloatArray | None = None
    unknown_listed: list[str] = []
    n_unknown = 0
    if lpath is not None:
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
        "rows_reordered": reordered,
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
