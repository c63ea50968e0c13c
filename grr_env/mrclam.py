"""Loader for the UTIAS MRCLAM datasets (Leung et al., IJRR 2011) producing a :class:`Trace`.

A dataset directory (e.g. ``MRCLAM_Dataset7/``) holds whitespace-separated text files with ``#``
comment lines:

===========================  ==================================================================
``RobotN_Odometry.dat``      time [s], forward velocity v [m/s], angular velocity omega [rad/s]
``RobotN_Measurement.dat``   time [s], barcode #, range [m], bearing [rad]
``RobotN_Groundtruth.dat``   time [s], x [m], y [m], theta [rad] (Vicon)
``Landmark_Groundtruth.dat`` subject # (6-20), x [m], y [m], std-dev x [m], std-dev y [m]
``Barcodes.dat``             subject #, barcode # (subjects 1-5 robots, 6-20 landmarks)
===========================  ==================================================================

How a log becomes a trace (:func:`load_mrclam`):

* **Steps.** One filter step per odometry interval: with odometry times ``t_0 < t_1 < ...``, step
  ``i`` applies the command logged at ``t_i`` (zero-order hold, unicycle ``(v, omega)``) over
  ``dt_i = t_{i+1} - t_i``. ``downsample=k`` merges ``k`` consecutive intervals into one step whose
  control is the time average of the merged commands (``sum(u dt) / sum(dt)``, so the distance and
  turn commanded are preserved); a shorter final group is kept. Only odometry samples inside the
  ground-truth time span (and the requested window) are used, so every step time has ground truth.
* **Repeated times.** The logs contain a few odometry rows with the same timestamp as the row
  before (Dataset 7: 0/4/7/7/11 for robots 1-5, most of them exact duplicates). A repeated time is
  a zero-length interval, so the earlier row of each run is dropped and the last one kept; the
  count is ``meta["odometry_repeated_times"]`` (the same rule, and a count, for ground truth, which
  has none in Dataset 7). A time that goes *backwards* is an error.
  Equal measurement times are normal (several barcodes in one frame).
* **Observations.** A sighting's barcode is mapped to a subject through ``Barcodes.dat``; subjects
  6-20 become landmark ids 0-14 (``meta["landmark_subjects"]`` holds the subject of each id).
  Sightings of robots (subjects 1-5) and of barcodes in no row of ``Barcodes.dat`` are dropped and
  counted. By default (``assign="interval"``) a sighting at time ``s`` is attached to the step whose
  interval contains it, ``t_i < s <= t_{i+1}``: the filter takes it after moving to ``t_{i+1}``, at
  most one step late; ``assign="nearest"`` attaches it to the step ending nearest to ``s``. The
  mean and largest absolute time offsets are ``meta["obs_lag_mean"]``, ``meta["obs_lag_max"]``
  [s] (Dataset 7 robot 1, interval: 23 ms / 1.0 s — a few odometry gaps last a second).
  Sightings outside the steps are dropped (``meta["sightings_outside_window"]``).
* **Ground truth.** Robot poses are interpolated linearly at the step times, the heading on the
  circle (unwrapped, interpolated, wrapped); the start pose is the interpolated pose at the first
  step time. ``trace.landmarks`` is ``(15, 2)`` from ``Landmark_Groundtruth.dat`` (NaN rows for
  subjects missing from it).

Parsing is strict: a row with the wrong number of columns, a non-numeric or non-finite value, a
non-integer subject/barcode, or a time going backwards raises ``ValueError`` naming the file and
the line number. Files are parsed with :func:`numpy.loadtxt` (vectorised); lines are only scanned
one by one to locate an error.

The noise model (:func:`estimate_noise`, constants below) was measured on robot 1 of Dataset 7 and
is applied to all robots by default.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from filters.motion import wrap_angle
from grr_env.trace import Trace

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Subject numbers of the robots and of the landmarks (landmark id = subject - 6).
ROBOT_SUBJECTS: tuple[int, ...] = (1, 2, 3, 4, 5)
LANDMARK_SUBJECTS: tuple[int, ...] = tuple(range(6, 21))
N_LANDMARKS: int = len(LANDMARK_SUBJECTS)

# --- Noise model (measured with estimate_noise(MRCLAM_Dataset7, robot=1)) -------------------------
#: Window [s] over which commanded and Vicon-derived velocities are compared. Below ~0.3 s the
#: differentiated Vicon poses dominate the residual. Robot 1's white-noise-equivalent densities
#: ``sigma^2 * window`` at windows of 0.5 / 1 / 2 s: v 3.9e-5 / 9.3e-5 / 1.5e-4 (m/s)^2 s (the v
#: error is a slowly varying bias more than white noise), omega 3.5e-4 / 4.1e-4 / 5.0e-4
#: (rad/s)^2 s (close to white). 1 s is about the time between landmark sightings.
NOISE_WINDOW_S: float = 1.0
#: Robot 1, 1-s windows (893 of them): median residual (command - Vicon) and 1.4826 * MAD.
#: The omega residual is heavy-tailed (3.8% beyond 5 robust sigmas, turning transients).
ODOMETRY_V_BIAS: float = 0.00235  # m/s
ODOMETRY_V_SIGMA: float = 0.00966  # m/s
ODOMETRY_OMEGA_BIAS: float = 0.00242  # rad/s
ODOMETRY_OMEGA_SIGMA: float = 0.02033  # rad/s
#: White-noise spectral densities ``sigma**2 * window``: (m/s)^2 s and (rad/s)^2 s. A filter step of
#: ``dt`` seconds gets control covariance ``diag(psd) / dt`` (see :func:`control_cov_for_step`).
ODOMETRY_V_PSD: float = ODOMETRY_V_SIGMA**2 * NOISE_WINDOW_S
ODOMETRY_OMEGA_PSD: float = ODOMETRY_OMEGA_SIGMA**2 * NOISE_WINDOW_S
#: Robot 1 landmark sightings (2,578) against Vicon: median residual and 1.4826 * MAD; 4.0% of
#: the range residuals lie beyond 5 robust sigmas. The other robots of Dataset 7 measure range
#: sigmas of 0.18 / 0.11 / 0.18 / 0.13 m and bearing sigmas of 0.008 / 0.007 / 0.011 / 0.006 rad
#: (robots 2-5): robot 1's camera ranges best, so these defaults are optimistic in range elsewhere.
RANGE_BIAS: float = 0.04441  # m
RANGE_SIGMA: float = 0.06674  # m
BEARING_BIAS: float = -0.00089  # rad
BEARING_SIGMA: float = 0.01842  # rad
#: Default observation covariance ``diag(range_sigma^2 [m^2], bearing_sigma^2 [rad^2])``.
DEFAULT_OBS_COV: FloatArray = np.diag([RANGE_SIGMA**2, BEARING_SIGMA**2])

#: Residuals farther than this many robust sigmas from the median count as outliers.
OUTLIER_SIGMAS: float = 5.0
_MAD_TO_SIGMA: float = 1.4826
#: Ways of attaching a sighting to a step (see :func:`load_mrclam`).
OBS_ASSIGNMENTS: tuple[str, ...] = ("interval", "nearest")


# --- strict whitespace tables ---------------------------------------------------------------------


def _data_lines(path: Path) -> tuple[list[int], list[list[str]]]:
    """Line numbers (1-based) and fields of the data lines (not blank, ``#`` comments removed)."""
    numbers: list[int] = []
    fields: list[list[str]] = []
    with open(path, "rb") as fh:
        for lineno, raw in enumerate(fh, start=1):
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError as exc:
                raise ValueError(f"{path}:{lineno}: not UTF-8 text ({exc})") from None
            parts = text.split("#", 1)[0].split()
            if parts:
                numbers.append(lineno)
                fields.append(parts)
    return numbers, fields


def _locate_bad_row(path: Path, n_columns: int) -> None:
    """Raise ``ValueError`` at the first data line that is not ``n_columns`` finite numbers."""
    numbers, fields = _data_lines(path)
    for lineno, parts in zip(numbers, fields, strict=True):
        if len(parts) != n_columns:
            raise ValueError(
                f"{path}:{lineno}: expected {n_columns} columns, found {len(parts)}: "
                f"{' '.join(parts)!r}"
            )
        for col, token in enumerate(parts, start=1):
            try:
                value = float(token)
            except ValueError:
                raise ValueError(
                    f"{path}:{lineno}: column {col} is not a number: {token!r}"
                ) from None
            if not np.isfinite(value):
                raise ValueError(f"{path}:{lineno}: column {col} is not finite: {token!r}")


def data_line_number(path: str | Path, row: int) -> int:
    """The 1-based line number in ``path`` of data row ``row`` (0-based, comments skipped)."""
    numbers, _ = _data_lines(Path(path))
    return numbers[row]


def read_table(path: str | Path, n_columns: int) -> FloatArray:
    """Read a whitespace-separated numeric table with ``#`` comments, strictly.

    Returns ``(rows, n_columns)`` float64. Raises ``FileNotFoundError`` for a missing file and
    ``ValueError`` naming the file and line for a row with the wrong column count, a non-numeric
    or non-finite value, or a file without data rows.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no such file: {p}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
            data = np.loadtxt(p, comments="#", ndmin=2, dtype=np.float64)
    except ValueError:
        _locate_bad_row(p, n_columns)
        raise  # pragma: no cover - loadtxt failed on something the scan accepts
    if data.shape[0] == 0:
        raise ValueError(f"{p}: no data rows")
    if data.shape[1] != n_columns or not np.isfinite(data).all():
        _locate_bad_row(p, n_columns)
    return data


def _check_times(path: Path, t: FloatArray) -> None:
    """``ValueError`` at the first row whose time is earlier than the row before."""
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        row = int(back[0]) + 1
        raise ValueError(
            f"{path}:{data_line_number(path, row)}: time {t[row]!r} is earlier than the previous "
            f"row's {t[row - 1]!r} (times must not decrease)"
        )


def _keep_last_of_repeated_times(rows: FloatArray) -> tuple[FloatArray, int]:
    """Drop each row whose time equals the next row's; return the rows and the number dropped."""
    keep = np.ones(rows.shape[0], dtype=bool)
    keep[:-1] = np.diff(rows[:, 0]) > 0
    return rows[keep], int(rows.shape[0] - np.count_nonzero(keep))


def _integer_column(path: Path, column: FloatArray, name: str) -> NDArray[np.int64]:
    bad = np.flatnonzero(column != np.round(column))
    if bad.size:
        row = int(bad[0])
        raise ValueError(
            f"{path}:{data_line_number(path, row)}: {name} must be an integer, got {column[row]!r}"
        )
    return column.astype(np.int64)


# --- raw logs -------------------------------------------------------------------------------------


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


@dataclass(frozen=True)
class RobotLog:
    """One robot's files, validated, repeated times removed (see the module docstring).

    Attributes:
        odometry: ``(n, 3)`` time [s], v [m/s], omega [rad/s]; strictly increasing times.
        measurements: ``(m, 4)`` time [s], barcode, range [m], bearing [rad]; non-decreasing.
        groundtruth: ``(g, 4)`` time [s], x [m], y [m], theta [rad]; strictly increasing times.
        odometry_repeated_times: odometry rows dropped for a repeated timestamp.
        groundtruth_repeated_times: ground-truth rows dropped for a repeated timestamp.
    """

    odometry: FloatArray
    measurements: FloatArray
    groundtruth: FloatArray
    odometry_repeated_times: int
    groundtruth_repeated_times: int


def _check_robot(robot: int) -> int:
    if isinstance(robot, bool) or not isinstance(robot, int | np.integer) or robot < 1:
        raise ValueError(f"robot must be a positive integer (1-5 in MRCLAM), got {robot!r}")
    return int(robot)


def read_map(dataset_dir: str | Path) -> MrclamMap:
    """Read ``Barcodes.dat`` and ``Landmark_Groundtruth.dat`` of a dataset directory."""
    root = Path(dataset_dir)
    bpath = root / "Barcodes.dat"
    table = read_table(bpath, 2)
    subjects = _integer_column(bpath, table[:, 0], "subject #")
    barcodes = _integer_column(bpath, table[:, 1], "barcode #")
    for values, name in ((subjects, "subject #"), (barcodes, "barcode #")):
        _, first, counts = np.unique(values, return_index=True, return_counts=True)
        if (counts > 1).any():
            dup = int(values[first[counts > 1][0]])
            row = int(np.flatnonzero(values == dup)[1])
            raise ValueError(f"{bpath}:{data_line_number(bpath, row)}: repeated {name} {dup}")
    out_of_range = np.flatnonzero((subjects < 1) | (subjects > LANDMARK_SUBJECTS[-1]))
    if out_of_range.size:
        row = int(out_of_range[0])
        raise ValueError(
            f"{bpath}:{data_line_number(bpath, row)}: subject # must be in 1..20, "
            f"got {subjects[row]}"
        )
    barcode_to_subject = {int(b): int(s) for s, b in zip(subjects, barcodes, strict=True)}

    lpath = root / "Landmark_Groundtruth.dat"
    lm = read_table(lpath, 5)
    lsub = _integer_column(lpath, lm[:, 0], "subject #")
    bad = np.flatnonzero((lsub < LANDMARK_SUBJECTS[0]) | (lsub > LANDMARK_SUBJECTS[-1]))
    if bad.size:
        row = int(bad[0])
        raise ValueError(
            f"{lpath}:{data_line_number(lpath, row)}: landmark subject # must be in 6..20, "
            f"got {lsub[row]}"
        )
    ids = lsub - LANDMARK_SUBJECTS[0]
    _, first, counts = np.unique(ids, return_index=True, return_counts=True)
    if (counts > 1).any():
        dup = int(ids[first[counts > 1][0]])
        row = int(np.flatnonzero(ids == dup)[1])
        raise ValueError(
            f"{lpath}:{data_line_number(lpath, row)}: repeated landmark subject # "
            f"{dup + LANDMARK_SUBJECTS[0]}"
        )
    landmarks = np.full((N_LANDMARKS, 2), np.nan)
    landmark_std = np.full((N_LANDMARKS, 2), np.nan)
    landmarks[ids] = lm[:, 1:3]
    landmark_std[ids] = lm[:, 3:5]
    return MrclamMap(barcode_to_subject, landmarks, landmark_std)


def read_robot(dataset_dir: str | Path, robot: int = 1) -> RobotLog:
    """Read and validate ``RobotN_{Odometry,Measurement,Groundtruth}.dat``."""
    n = _check_robot(robot)
    root = Path(dataset_dir)
    opath = root / f"Robot{n}_Odometry.dat"
    mpath = root / f"Robot{n}_Measurement.dat"
    gpath = root / f"Robot{n}_Groundtruth.dat"
    odo = read_table(opath, 3)
    meas = read_table(mpath, 4)
    gt = read_table(gpath, 4)
    for path, rows in ((opath, odo), (mpath, meas), (gpath, gt)):
        _check_times(path, rows[:, 0])
    _integer_column(mpath, meas[:, 1], "barcode #")
    odo, odo_rep = _keep_last_of_repeated_times(odo)
    gt, gt_rep = _keep_last_of_repeated_times(gt)
    return RobotLog(odo, meas, gt, odo_rep, gt_rep)


def interpolate_poses(groundtruth: FloatArray, times: FloatArray) -> FloatArray:
    """Ground-truth poses ``(len(times), 3)`` at ``times`` [s], linear, heading on the circle.

    ``groundtruth`` is ``(g, 4)`` rows ``(time, x, y, theta)`` with strictly increasing times; the
    heading is unwrapped, interpolated and wrapped to ``[-pi, pi)``. Raises ``ValueError`` for a
    time outside the ground-truth span (no extrapolation).
    """
    gt = np.asarray(groundtruth, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    if gt.ndim != 2 or gt.shape[1] != 4 or gt.shape[0] < 2:
        raise ValueError(f"groundtruth must be (g >= 2, 4), got shape {gt.shape}")
    if t.size and (t.min() < gt[0, 0] or t.max() > gt[-1, 0]):
        raise ValueError(
            f"times [{t.min()!r}, {t.max()!r}] outside the ground-truth span "
            f"[{gt[0, 0]!r}, {gt[-1, 0]!r}]"
        )
    out = np.empty((*t.shape, 3), dtype=np.float64)
    out[..., 0] = np.interp(t, gt[:, 0], gt[:, 1])
    out[..., 1] = np.interp(t, gt[:, 0], gt[:, 2])
    out[..., 2] = wrap_angle(np.interp(t, gt[:, 0], np.unwrap(gt[:, 3])))
    return out


def control_cov_for_step(dt: float) -> FloatArray:
    """Control covariance ``(2, 2)`` [(m/s)^2, (rad/s)^2] for a step of ``dt`` seconds.

    The white-noise equivalent of the measured odometry error: ``diag(V_PSD, OMEGA_PSD) / dt``,
    so the variance of the integrated distance and heading over a span does not depend on how it
    is cut into steps.
    """
    if not np.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    return np.diag([ODOMETRY_V_PSD, ODOMETRY_OMEGA_PSD]) / float(dt)


# --- the trace ------------------------------------------------------------------------------------


def _as_cov(value: Any, name: str) -> FloatArray:
    cov = np.asarray(value, dtype=np.float64)
    if cov.shape != (2, 2) or not np.isfinite(cov).all():
        raise ValueError(f"{name} must be a finite (2, 2) matrix, got shape {cov.shape}")
    if not np.allclose(cov, cov.T) or np.linalg.eigvalsh(cov).min() <= 0:
        raise ValueError(f"{name} must be symmetric positive definite, got {cov.tolist()}")
    return cov


def load_mrclam(
    dataset_dir: str | Path,
    robot: int = 1,
    t_start: float | None = None,
    t_end: float | None = None,
    downsample: int = 1,
    control_cov: FloatArray | None = None,
    obs_cov: FloatArray | None = None,
    assign: str = "interval",
) -> Trace:
    """Load one robot's run of an MRCLAM dataset as a unicycle :class:`Trace`.

    Args:
        dataset_dir: directory holding the ``.dat`` files (e.g. ``.../MRCLAM_Dataset7``).
        robot: robot number (1-5).
        t_start, t_end: time window [s] relative to the robot's first odometry sample; ``None``
            for the start / end of the log. Steps use the odometry samples inside the window and
            inside the ground-truth span.
        downsample: merge this many odometry intervals into one filter step (controls averaged
            over the merged time).
        control_cov: ``(2, 2)`` control covariance the filter should assume; default
            :func:`control_cov_for_step` at the median step length.
        obs_cov: ``(2, 2)`` ``[range m^2, bearing rad^2]``; default :data:`DEFAULT_OBS_COV`.
        assign: how sightings are attached to steps: ``"interval"`` (step ``i`` takes the
            sightings with ``t_i < s <= t_{i+1}``: causal, up to one step late) or ``"nearest"``
            (the step ending at the step time nearest to ``s``: up to half a step early or late).

    Returns:
        A trace with ``T`` steps (see the module docstring for the exact conventions); ``meta``
        records the dataset, robot, time origin ``start_time`` (Unix s of step 0), the subject of
        each landmark id and the sighting counts.
    """
    root = Path(dataset_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"no such dataset directory: {root}")
    robot = _check_robot(robot)
    if isinstance(downsample, bool) or not isinstance(downsample, int | np.integer):
        raise TypeError(f"downsample must be an int, got {type(downsample).__name__}")
    if downsample < 1:
        raise ValueError(f"downsample must be >= 1, got {downsample}")
    for name, value in (("t_start", t_start), ("t_end", t_end)):
        if value is not None and not np.isfinite(value):
            raise ValueError(f"{name} must be a finite number of seconds, got {value!r}")
    if assign not in OBS_ASSIGNMENTS:
        raise ValueError(f"assign must be one of {', '.join(OBS_ASSIGNMENTS)}, got {assign!r}")
    if t_start is not None and t_end is not None and t_end <= t_start:
        raise ValueError(f"t_end ({t_end}) must be greater than t_start ({t_start})")

    mmap = read_map(root)
    log = read_robot(root, robot)
    odo, gt = log.odometry, log.groundtruth

    origin = float(odo[0, 0])
    lo = max(origin + (t_start if t_start is not None else -np.inf), gt[0, 0])
    hi = min(origin + (t_end if t_end is not None else np.inf), gt[-1, 0])
    in_gt = (odo[:, 0] >= gt[0, 0]) & (odo[:, 0] <= gt[-1, 0])
    sel = in_gt & (odo[:, 0] >= lo) & (odo[:, 0] <= hi)
    used = odo[sel]
    if used.shape[0] < 2:
        raise ValueError(
            f"robot {robot}: fewer than 2 odometry samples in the window "
            f"[{t_start}, {t_end}] s inside the ground-truth span"
        )

    # Steps: odometry intervals, merged by `downsample`.
    t_odo = used[:, 0]
    dt_odo = np.diff(t_odo)
    u_odo = used[:-1, 1:3]
    n_int = dt_odo.shape[0]
    starts = np.arange(0, n_int, downsample)
    dt = np.add.reduceat(dt_odo, starts)
    controls = np.add.reduceat(u_odo * dt_odo[:, None], starts, axis=0) / dt[:, None]
    bounds = np.append(t_odo[starts], t_odo[-1])  # (T + 1,) absolute step times
    n_steps = dt.shape[0]

    # Sightings: barcode -> subject -> landmark id.
    meas = log.measurements
    barcodes = meas[:, 1].astype(np.int64)
    subject, known_mask = mmap.subjects(barcodes)
    is_robot = known_mask & (subject <= ROBOT_SUBJECTS[-1])
    is_landmark = known_mask & (subject >= LANDMARK_SUBJECTS[0])
    t_meas = meas[:, 0]
    if assign == "interval":  # bounds[i] < s <= bounds[i+1]
        in_window = (t_meas > bounds[0]) & (t_meas <= bounds[-1])
        step_all = np.searchsorted(bounds, t_meas, side="left") - 1
    else:  # nearest step end bounds[i+1], ties to the earlier one
        mids = 0.5 * (bounds[:-1] + bounds[1:])
        in_window = (t_meas > mids[0]) & (t_meas <= bounds[-1] + 0.5 * dt[-1])
        step_all = np.searchsorted(mids, t_meas, side="left") - 1
    keep = is_landmark & in_window
    kept = meas[keep]
    step_of = step_all[keep]
    obs = np.column_stack(
        [(subject[keep] - LANDMARK_SUBJECTS[0]).astype(np.float64), kept[:, 2], kept[:, 3]]
    )
    obs_offsets = np.searchsorted(step_of, np.arange(n_steps + 1), side="left").astype(np.intp)
    lag = bounds[step_of + 1] - kept[:, 0]

    true_poses = interpolate_poses(gt, bounds)
    if control_cov is None:
        ccov = control_cov_for_step(float(np.median(dt)))
        noise_source = "MRCLAM Dataset 7 robot 1 estimates (grr_env.mrclam constants)"
    else:
        ccov = _as_cov(control_cov, "control_cov")
        noise_source = "given"
    ocov = _as_cov(DEFAULT_OBS_COV if obs_cov is None else obs_cov, "obs_cov")

    model: dict[str, Any] = {
        "control_cov": ccov.tolist(),
        "obs_cov": ocov.tolist(),
        "control_psd": [ODOMETRY_V_PSD, ODOMETRY_OMEGA_PSD],
        "noise_source": noise_source,
    }
    barcode_of_subject = {s: b for b, s in mmap.barcode_to_subject.items()}
    meta: dict[str, Any] = {
        "source": "mrclam",
        "dataset": root.name,
        "dataset_dir": str(root.resolve()),
        "robot": robot,
        "start_time": float(bounds[0]),
        "end_time": float(bounds[-1]),
        "log_origin": origin,
        "t_start": t_start,
        "t_end": t_end,
        "downsample": int(downsample),
        "landmark_subjects": list(LANDMARK_SUBJECTS),
        "landmark_barcodes": [barcode_of_subject.get(s) for s in LANDMARK_SUBJECTS],
        "odometry_samples": int(odo.shape[0]),
        "odometry_samples_used": int(used.shape[0]),
        "odometry_outside_groundtruth": int(np.count_nonzero(~in_gt)),
        "odometry_repeated_times": log.odometry_repeated_times,
        "groundtruth_repeated_times": log.groundtruth_repeated_times,
        "sightings_total": int(meas.shape[0]),
        "sightings_kept": int(np.count_nonzero(keep)),
        "sightings_robot": int(np.count_nonzero(is_robot)),
        "sightings_unknown_barcode": int(np.count_nonzero(~known_mask)),
        "sightings_outside_window": int(np.count_nonzero(is_landmark & ~in_window)),
        "unknown_barcodes": sorted({int(b) for b in barcodes[~known_mask]}),
        "obs_assignment": assign,
        "obs_lag_mean": float(np.abs(lag).mean()) if lag.size else 0.0,
        "obs_lag_max": float(np.abs(lag).max()) if lag.size else 0.0,
    }
    return Trace(
        motion_model="unicycle",
        initial_pose=true_poses[0].copy(),
        controls=np.ascontiguousarray(controls),
        dt=dt,
        obs=obs,
        obs_offsets=obs_offsets,
        n_landmarks=N_LANDMARKS,
        true_poses=true_poses,
        landmarks=mmap.landmarks.copy(),
        model=model,
        meta=meta,
    )


# --- noise estimation -----------------------------------------------------------------------------


def _robust(residual: FloatArray) -> tuple[float, float, float]:
    """(median, 1.4826 * MAD, fraction beyond OUTLIER_SIGMAS robust sigmas)."""
    med = float(np.median(residual))
    sigma = float(_MAD_TO_SIGMA * np.median(np.abs(residual - med)))
    outliers = float(np.mean(np.abs(residual - med) > OUTLIER_SIGMAS * sigma)) if sigma > 0 else 0.0
    return med, sigma, outliers


def estimate_noise(
    dataset_dir: str | Path, robot: int = 1, window: float = NOISE_WINDOW_S
) -> dict[str, float]:
    """Estimate odometry and range/bearing noise of one robot against Vicon ground truth.

    Odometry: the log's overlap with ground truth is cut into consecutive windows of ``window``
    seconds; the commanded average ``(v, omega)`` over each window (the zero-order-hold integral of
    the commands) is compared with the velocities that explain the ground-truth motion under the
    filter's mid-point unicycle model (``v = (dx cos m + dy sin m) / window``, ``omega =
    dtheta / window``, ``m`` the mid heading). Sightings: each landmark sighting is compared with
    the range and bearing from the interpolated ground-truth pose at its time to the landmark's
    ground truth. All statistics are robust: bias = median residual (measured - truth),
    sigma = 1.4826 * MAD, outlier fraction = share beyond :data:`OUTLIER_SIGMAS` sigmas.

    Returns a dict with ``window``, ``n_windows``, ``v_bias``, ``v_sigma`` [m/s], ``omega_bias``,
    ``omega_sigma`` [rad/s], ``v_psd`` [(m/s)^2 s], ``omega_psd`` [(rad/s)^2 s] (``sigma^2 *
    window``), ``n_sightings``, ``range_bias``, ``range_sigma`` [m], ``bearing_bias``,
    ``bearing_sigma`` [rad] and the ``*_outliers`` fractions.
    """
    if not np.isfinite(window) or window <= 0:
        raise ValueError(f"window must be a positive number of seconds, got {window!r}")
    mmap = read_map(dataset_dir)
    log = read_robot(dataset_dir, robot)
    odo, gt = log.odometry, log.groundtruth

    lo = max(odo[0, 0], gt[0, 0])
    hi = min(odo[-1, 0], gt[-1, 0])
    n_windows = int(np.floor((hi - lo) / window))
    if n_windows < 2:
        raise ValueError(f"robot {robot}: fewer than 2 windows of {window} s with ground truth")
    edges = lo + window * np.arange(n_windows + 1)
    cum = np.zeros((odo.shape[0], 2))
    cum[1:] = np.cumsum(odo[:-1, 1:3] * np.diff(odo[:, 0])[:, None], axis=0)
    commanded = np.column_stack(
        [np.diff(np.interp(edges, odo[:, 0], cum[:, k])) / window for k in range(2)]
    )
    poses = interpolate_poses(gt, edges)
    dx = np.diff(poses[:, 0])
    dy = np.diff(poses[:, 1])
    dth = wrap_angle(np.diff(poses[:, 2]))
    mid = poses[:-1, 2] + 0.5 * dth
    v_true = (dx * np.cos(mid) + dy * np.sin(mid)) / window
    w_true = dth / window
    v_bias, v_sigma, v_out = _robust(commanded[:, 0] - v_true)
    w_bias, w_sigma, w_out = _robust(commanded[:, 1] - w_true)

    meas = log.measurements
    subject, _ = mmap.subjects(meas[:, 1].astype(np.int64))
    ids = subject - LANDMARK_SUBJECTS[0]
    ok = (subject >= LANDMARK_SUBJECTS[0]) & (meas[:, 0] >= gt[0, 0]) & (meas[:, 0] <= gt[-1, 0])
    ok[ok] &= np.isfinite(mmap.landmarks[ids[ok], 0])
    m = meas[ok]
    lm = mmap.landmarks[ids[ok]]
    p = interpolate_poses(gt, m[:, 0])
    rng = np.hypot(lm[:, 0] - p[:, 0], lm[:, 1] - p[:, 1])
    brg = wrap_angle(np.arctan2(lm[:, 1] - p[:, 1], lm[:, 0] - p[:, 0]) - p[:, 2])
    r_bias, r_sigma, r_out = _robust(m[:, 2] - rng)
    b_bias, b_sigma, b_out = _robust(wrap_angle(m[:, 3] - brg))
    return {
        "robot": float(robot),
        "window": float(window),
        "n_windows": float(n_windows),
        "v_bias": v_bias,
        "v_sigma": v_sigma,
        "v_outliers": v_out,
        "omega_bias": w_bias,
        "omega_sigma": w_sigma,
        "omega_outliers": w_out,
        "v_psd": v_sigma**2 * window,
        "omega_psd": w_sigma**2 * window,
        "n_sightings": float(m.shape[0]),
        "range_bias": r_bias,
        "range_sigma": r_sigma,
        "range_outliers": r_out,
        "bearing_bias": b_bias,
        "bearing_sigma": b_sigma,
        "bearing_outliers": b_out,
    }
