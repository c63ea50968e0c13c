"""The UTIAS MRCLAM datasets (Leung et al., IJRR 2011) as a :class:`~grr_env.replay.log.Log`.

A dataset directory (e.g. ``MRCLAM_Dataset7/``) holds whitespace-separated text files with ``#``
comment lines:

===========================  ==================================================================
``RobotN_Odometry.dat``      time [s], forward velocity v [m/s], angular velocity omega [rad/s]
``RobotN_Measurement.dat``   time [s], barcode #, range [m], bearing [rad]
``RobotN_Groundtruth.dat``   time [s], x [m], y [m], theta [rad] (Vicon)
``Landmark_Groundtruth.dat`` subject # (6-20), x [m], y [m], std-dev x [m], std-dev y [m]
``Barcodes.dat``             subject #, barcode # (subjects 1-5 robots, 6-20 landmarks)
===========================  ==================================================================

Where the data come from: UTIAS Multi-Robot Cooperative Localization and Mapping Dataset,
K. Y. K. Leung, Y. Halpern, T. D. Barfoot, H. H. T. Liu, IJRR 30(8):969-974, 2011, distributed
by the University of Toronto's ASRL (http://asrl.utias.utoronto.ca/datasets/mrclam/); the
project ships no copy. :func:`data_root` finds it: ``--dataset``, else the ``GRR_SLAM_DATA``
environment variable, else ``../shared/data/mrclam`` from the working directory.

What is MRCLAM-specific (:func:`read_log`); the rest is the common path of
:mod:`grr_env.replay.log` (times, physical limits, steps, gaps, sightings, ground truth):

* **Sightings.** A sighting's barcode is mapped to a subject through ``Barcodes.dat``; subjects
  6-20 become landmark ids 0-14 (``meta["landmark_subjects"]`` holds the subject of each id).
  Sightings of other robots (subjects 1-5: the robots carry barcodes too) and of barcodes in no
  row of ``Barcodes.dat`` (misread barcodes) are dropped and counted
  (``meta["sightings_robot"]``, ``meta["sightings_unknown_barcode"]``, the codes in
  ``meta["unknown_barcodes"]``). A misread barcode that happens to be a valid landmark's is
  not detectable here; the replay's innovation gate (:mod:`grr_env.replay.robust`) is what
  catches it.
* **Repeated times.** A few odometry rows repeat the time of the row before (Dataset 7:
  0/4/7/7/11 for robots 1-5, most of them exact duplicates): the last row is kept.
* **Landmarks.** ``trace.landmarks`` is ``(15, 2)`` from ``Landmark_Groundtruth.dat`` (NaN rows
  for subjects missing from it).

Parsing is strict: a row with the wrong number of columns, a non-numeric or non-finite value, a
non-integer subject/barcode, or a time going backwards raises ``ValueError`` naming the file and
the line number (:func:`~grr_env.replay.log.read_table_rows`: also a binary file, text that is
not UTF-8, or a carriage return that does not end a line; a UTF-8 byte-order mark is ignored).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from grr_env.replay.log import (
    DEFAULT_ASSIGNMENT,
    Limits,
    Log,
    Table,
    check_times,
    clean_log,
    log_to_trace,
    read_table_rows,
)
from grr_env.replay.tables import integer_column
from grr_env.trace import Trace

FloatArray = NDArray[np.float64]

#: Subject numbers of the robots and of the landmarks (landmark id = subject - 6).
ROBOT_SUBJECTS: tuple[int, ...] = (1, 2, 3, 4, 5)
LANDMARK_SUBJECTS: tuple[int, ...] = tuple(range(6, 21))
N_LANDMARKS: int = len(LANDMARK_SUBJECTS)
#: Robot numbers of an MRCLAM dataset.
MRCLAM_ROBOTS: tuple[int, ...] = ROBOT_SUBJECTS
#: Environment variable naming the folder that holds the MRCLAM datasets.
DATA_ENV: str = "GRR_SLAM_DATA"
#: Where the data are looked for without ``--dataset`` or ``GRR_SLAM_DATA``.
DEFAULT_DATA_ROOT: str = "../shared/data/mrclam"


def data_root() -> Path:
    """The folder of MRCLAM datasets: ``$GRR_SLAM_DATA``, else ``../shared/data/mrclam``."""
    return Path(os.environ.get(DATA_ENV) or DEFAULT_DATA_ROOT)


def find_dataset(name: str = "MRCLAM_Dataset7") -> Path:
    """``data_root() / name`` (it may not exist: callers check)."""
    return data_root() / name


@dataclass(frozen=True)
class MrclamMap:
    """The dataset-wide files: barcode table and landmark ground truth.

    Attributes:
        barcode_to_subject: barcode # -> subject # (``Barcodes.dat``).
        landmarks: ``(15, 2)`` landmark positions [m] by id (subject - 6); NaN rows where missing.
        landmark_std: ``(15, 2)`` Vicon std-devs [m] of the landmark positions.
    """

    barcode_to_subject: dict[int, int]
    landmarks: FloatArray
    landmark_std: FloatArray

    def subjects(self, barcodes: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Subject # of each barcode (0 where unknown) and the mask of known barcodes."""
        codes = np.array(sorted(self.barcode_to_subject), dtype=np.int64)
        b = np.asarray(barcodes, dtype=np.int64)
        if codes.size == 0:
            return np.zeros(b.shape, dtype=np.int64), np.zeros(b.shape, dtype=bool)
        subj = np.array([self.barcode_to_subject[int(c)] for c in codes], dtype=np.int64)
        pos = np.clip(np.searchsorted(codes, b), 0, codes.size - 1)
        known = codes[pos] == b
        return np.where(known, subj[pos], 0), known


def _integers(table: Table, col: int, name: str) -> NDArray[np.int64]:
    """Column ``col`` as integers; ``ValueError`` at the first non-integer (``file:line``)."""
    values = table.rows[:, col]
    huge = np.flatnonzero(np.abs(values) >= 2.0**31)
    if huge.size:
        i = int(huge[0])
        raise ValueError(
            f"{table.where(i)}: {name} is not a plausible integer: {float(values[i])!r}"
        )
    # the rows are in file order here (index = row), so the file's line numbers apply
    return integer_column(table.path, values, name, table.lines)


def _check_robot(robot: int) -> int:
    if isinstance(robot, bool) or not isinstance(robot, int | np.integer) or robot < 1:
        raise ValueError(f"robot must be a positive integer (1-5 in MRCLAM), got {robot!r}")
    return int(robot)


def read_map(dataset_dir: str | Path) -> MrclamMap:
    """Read ``Barcodes.dat`` and ``Landmark_Groundtruth.dat`` of a dataset directory."""
    root = Path(dataset_dir)
    bpath = root / "Barcodes.dat"
    table = read_table_rows(bpath, 2)
    subjects = _integers(table, 0, "subject #")
    barcodes = _integers(table, 1, "barcode #")
    for values, name in ((subjects, "subject #"), (barcodes, "barcode #")):
        _, first, counts = np.unique(values, return_index=True, return_counts=True)
        if (counts > 1).any():
            dup = int(values[first[counts > 1][0]])
            row = int(np.flatnonzero(values == dup)[1])
            raise ValueError(f"{table.where(row)}: repeated {name} {dup}")
    out_of_range = np.flatnonzero((subjects < 1) | (subjects > LANDMARK_SUBJECTS[-1]))
    if out_of_range.size:
        row = int(out_of_range[0])
        raise ValueError(f"{table.where(row)}: subject # must be in 1..20, got {subjects[row]}")
    barcode_to_subject = {int(b): int(s) for s, b in zip(subjects, barcodes, strict=True)}

    lpath = root / "Landmark_Groundtruth.dat"
    ltable = read_table_rows(lpath, 5)
    lm = ltable.rows
    lsub = _integers(ltable, 0, "subject #")
    bad = np.flatnonzero((lsub < LANDMARK_SUBJECTS[0]) | (lsub > LANDMARK_SUBJECTS[-1]))
    if bad.size:
        row = int(bad[0])
        raise ValueError(
            f"{ltable.where(row)}: landmark subject # must be in 6..20, got {lsub[row]}"
        )
    ids = lsub - LANDMARK_SUBJECTS[0]
    _, first, counts = np.unique(ids, return_index=True, return_counts=True)
    if (counts > 1).any():
        dup = int(ids[first[counts > 1][0]])
        row = int(np.flatnonzero(ids == dup)[1])
        raise ValueError(
            f"{ltable.where(row)}: repeated landmark subject # {dup + LANDMARK_SUBJECTS[0]}"
        )
    landmarks = np.full((N_LANDMARKS, 2), np.nan)
    landmark_std = np.full((N_LANDMARKS, 2), np.nan)
    landmarks[ids] = lm[:, 1:3]
    landmark_std[ids] = lm[:, 3:5]
    return MrclamMap(barcode_to_subject, landmarks, landmark_std)


def read_log(dataset_dir: str | Path, robot: int = 1) -> Log:
    """Read and validate one robot's files as a :class:`Log` (module docstring)."""
    n = _check_robot(robot)
    root = Path(dataset_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"no such dataset directory: {root}")
    mmap = read_map(root)
    opath = root / f"Robot{n}_Odometry.dat"
    mpath = root / f"Robot{n}_Measurement.dat"
    gpath = root / f"Robot{n}_Groundtruth.dat"
    odo = read_table_rows(opath, 3)
    meas = read_table_rows(mpath, 4)
    gt = read_table_rows(gpath, 4)
    for table in (odo, meas, gt):
        check_times(table)
    barcodes = _integers(meas, 1, "barcode #")
    subject, known = mmap.subjects(barcodes)
    is_robot = known & (subject <= ROBOT_SUBJECTS[-1])
    is_landmark = known & (subject >= LANDMARK_SUBJECTS[0])
    sight = meas.take(is_landmark)
    rows = sight.rows.copy()
    rows[:, 1] = (subject[is_landmark] - LANDMARK_SUBJECTS[0]).astype(np.float64)
    sight = replace(sight, rows=rows)
    barcode_of_subject = {s: b for b, s in mmap.barcode_to_subject.items()}
    meta: dict[str, Any] = {
        "source": "mrclam",
        "name": f"{root.name} robot {n}",
        "dataset": root.name,
        "dataset_dir": str(root.resolve()),
        "robot": n,
        "landmark_subjects": list(LANDMARK_SUBJECTS),
        "landmark_barcodes": [barcode_of_subject.get(s) for s in LANDMARK_SUBJECTS],
        "odometry_samples": len(odo),
        "sightings_total": len(meas),
        "sightings_robot": int(np.count_nonzero(is_robot)),
        "sightings_unknown_barcode": int(np.count_nonzero(~known)),
        "unknown_barcodes": sorted({int(b) for b in barcodes[~known]}),
    }
    return Log(odo, sight, gt, mmap.landmarks.copy(), N_LANDMARKS, meta)


def load_mrclam(
    dataset_dir: str | Path,
    robot: int = 1,
    t_start: float | None = None,
    t_end: float | None = None,
    downsample: int = 1,
    control_cov: FloatArray | None = None,
    obs_cov: FloatArray | None = None,
    assign: str = DEFAULT_ASSIGNMENT,
    limits: Limits | None = None,
    gap_factor: float | None = 3.0,
) -> Trace:
    """Load one robot's run of an MRCLAM dataset as a unicycle :class:`Trace`.

    :func:`read_log`, then :func:`~grr_env.replay.log.clean_log` with ``limits`` and
    :func:`~grr_env.replay.log.log_to_trace` with the remaining arguments (see there; the
    default noise is :func:`grr_env.replay.noise.default_model`).
    """
    root = Path(dataset_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"no such dataset directory: {root}")
    robot = _check_robot(robot)
    log = clean_log(read_log(root, robot), limits)
    return log_to_trace(
        log, t_start=t_start, t_end=t_end, downsample=downsample, assign=assign,
        control_cov=control_cov, obs_cov=obs_cov, gap_factor=gap_factor,
    )  # fmt: skip


def estimate_noise(
    dataset_dir: str | Path, robot: int = 1, window: float = 1.0
) -> dict[str, float]:
    """:func:`grr_env.replay.noise.fit_vicon` on one robot of a dataset (an oracle)."""
    from grr_env.replay.noise import fit_vicon

    return {"robot": float(robot), **fit_vicon(clean_log(read_log(dataset_dir, robot)), window)}
