"""One robot's log in the form every format loads into, and the one path from a log to a Trace.

A format reader (:mod:`grr_env.replay.mrclam`, :mod:`grr_env.replay.csv`) produces a
:class:`Log`: odometry ``(t, v, omega)``, landmark sightings ``(t, landmark id, range,
bearing)``, optional ground truth ``(t, x, y, theta)`` and landmark positions, each row
traceable to its ``file:line`` (:func:`read_rows`, :func:`read_table_rows`: the strict text
parsing both formats and the TUM reader share). Then, the same for every format:

1. :func:`clean_log` — **times**: a time going backwards is an error (``file:line``); of rows
   with a repeated time the last is kept (a zero-length interval) and the dropped rows counted.
   **Physical limits** (:class:`Limits`, configurable): odometry rows with ``|v|`` above
   ``max_speed`` or ``|omega|`` above ``max_turn_rate``, sightings with a range ``<= 0`` or above
   ``max_range`` or a bearing beyond ``±2 pi`` (others are wrapped to ``[-pi, pi)``),
   ground-truth rows with ``|x|`` or ``|y|`` above :data:`filters.validation.MAX_COORDINATE`,
   ``|theta|`` above :data:`MAX_HEADING` or farther than
   ``arena_margin`` outside the landmarks' bounding box are *rejected* — dropped, counted per
   kind and listed with ``file:line`` (``meta["rejected"]``, ``meta["rejected_rows"]``); with
   ``Limits(strict=True)`` the first one is a ``ValueError`` instead. An odometry row rejected
   means the command before it is held over the longer interval.
2. :func:`log_to_trace` — **steps**: one filter step per odometry interval; with odometry times
   ``t_0 < t_1 < ...``, step ``i`` applies the command logged at ``t_i`` (zero-order hold) over
   ``dt_i = t_{i+1} - t_i``; ``downsample=k`` merges ``k`` consecutive intervals into one step
   whose control is the time average of the merged commands (``sum(u dt) / sum(dt)``: distance and
   turn preserved); a shorter final group is kept. **Timing gaps**: a step longer than
   ``gap_factor`` times the median step (a pause of the odometry stream) is cut into
   ``ceil(dt / median)`` equal sub-steps holding the same command, so the white-noise control
   covariance (fixed per step) stays right over the gap; counted in ``meta["timing_gaps"]``
   (``meta["gap_substeps"]`` added steps, ``meta["longest_gap"]`` [s]); a cut giving more than
   :data:`MAX_STEPS` steps (a time typo) is a ``ValueError`` naming the odometry row. With
   ground truth only odometry inside its time span is used, so every step time has ground truth.
   **Sightings** are fused at their own time (``assign="exact"``, the default): a step with
   sightings inside it is cut at each sighting time (within :data:`EXACT_TOLERANCE`), each piece
   with the time average of the logged commands over it, so a sighting is fused at the pose of
   its timestamp and the step count grows by about the number of distinct sighting times
   (``meta["sighting_cuts"]``). Or, on the steps as they are, a sighting attaches to the step
   whose interval contains it (``"interval"``, ``t_i < s <= t_{i+1}``: up to one step late) or
   to the step ending nearest to it (``"nearest"``); the lag is reported
   (``meta["obs_lag_mean"]``, ``meta["obs_lag_max"]`` [s]). A lag is a bearing error of
   ``omega * lag`` on a turning robot: on MRCLAM Dataset 7 with ``downsample=10`` (steps of
   ~0.12 s) an RMS of 0.014-0.020 rad, as large as the cameras' own bearing noise
   (``docs/results/mrclam.md``). Steps then differ in length; a replay gives each step the
   control covariance ``diag(psd) / dt`` (:class:`grr_env.replay.robust.RobustFilter`).
   Sightings outside the steps are dropped and counted. **Ground truth** is interpolated
   linearly at the step times, the heading on the circle.
"""

from __future__ import annotations

import codecs
import functools
import re
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from filters.motion import wrap_angle
from filters.validation import MAX_COORDINATE
from grr_env.replay.tables import data_lines, read_table, split_fields
from grr_env.trace import Trace

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

#: Ways of attaching a sighting to a step.
OBS_ASSIGNMENTS: tuple[str, ...] = ("exact", "interval", "nearest")
#: The default of every loader and of ``grr-slam replay`` (module docstring).
DEFAULT_ASSIGNMENT: str = "exact"
#: With ``assign="exact"``, a sighting this close [s] to a step boundary is fused at that boundary
#: instead of cutting a step this short.
EXACT_TOLERANCE: float = 1e-6
#: Rejected rows listed (with ``file:line``) in ``meta["rejected_rows"]``; all are counted.
MAX_LISTED: int = 20
#: Most filter steps a trace may have after cutting timing gaps (a time typo such as one row at
#: ``1e9`` s in a log from 0 would otherwise ask for billions of sub-steps).
MAX_STEPS: int = 10_000_000
#: Largest ground-truth heading magnitude [rad] accepted (headings may be unwrapped, so the
#: bound is not 2 pi; beyond 1e6 rad the heading cannot be wrapped to better than ~1e-10 rad).
MAX_HEADING: float = 1e6
#: Characters of an offending line or value quoted in an error message.
MAX_SHOWN: int = 60

# --------------------------------------------------------------------------- strict text rows

#: A number as the formats write it: ASCII decimal, optional exponent, or inf / nan (no ``_``
#: digit separators, hex or non-ASCII digits, which Python's ``float`` would accept).
_NUMBER = re.compile(
    r"[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|inf(?:inity)?|nan)", re.IGNORECASE | re.ASCII
)
_LONE_CR = re.compile(rb"\r(?!\n)")


def shown(text: str) -> str:
    """``repr(text)``, cut to :data:`MAX_SHOWN` characters (for error messages)."""
    if len(text) <= MAX_SHOWN:
        return repr(text)
    return f"{text[:MAX_SHOWN]!r}... ({len(text)} characters)"


def check_file(path: Path) -> None:
    """``FileNotFoundError`` unless ``path`` is an existing regular file (says what it is)."""
    if path.is_file():
        return
    if path.is_dir():
        raise FileNotFoundError(f"{path}: is a directory, not a file")
    if path.is_symlink():
        raise FileNotFoundError(f"{path}: broken symbolic link")
    if path.exists():
        raise FileNotFoundError(f"{path}: not a regular file")
    raise FileNotFoundError(f"no such file: {path}")


def check_encoding(path: Path, raw: bytes) -> bytes:
    """``raw`` without a leading UTF-8 byte-order mark; ``ValueError`` (``file:line``) for UTF-16
    text, a NUL byte (a binary file) or a carriage return that does not end a line (old Mac line
    endings: the readers' line numbers would not match)."""
    if raw.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        raise ValueError(f"{path}:1: UTF-16 text (byte-order mark); save the file as UTF-8")
    if raw.startswith(codecs.BOM_UTF8):
        raw = raw[len(codecs.BOM_UTF8) :]
    nul = raw.find(b"\0")
    if nul >= 0:
        line = raw.count(b"\n", 0, nul) + 1
        raise ValueError(f"{path}:{line}: a NUL byte: a binary file, not text")
    cr = _LONE_CR.search(raw)
    if cr is not None:
        line = raw.count(b"\n", 0, cr.start()) + 1
        raise ValueError(
            f"{path}:{line}: carriage return (\\r) not followed by a line feed; lines must end "
            "with \\n or \\r\\n"
        )
    return raw


def read_rows(
    path: str | Path,
    n_columns: int,
    delimiter: str | None = None,
    header: tuple[str, ...] = (),
    nan_ok: tuple[int, ...] = (),
) -> tuple[FloatArray, IntArray]:
    """A numeric text table, strictly, with the line number of every row.

    ``#`` starts a comment, blank lines are skipped, fields are split at ``delimiter`` (``None``:
    any whitespace) and stripped; a leading UTF-8 byte-order mark is ignored. ``header``: column
    names; a first data line equal to them (case-insensitive) is skipped. ``nan_ok``: 0-based
    columns where ``nan`` is allowed. Returns ``(rows (n, n_columns), 1-based line numbers
    (n,))``. ``FileNotFoundError`` if ``path`` is not a file; ``ValueError`` naming
    ``file:line`` for text that is not UTF-8, a stray carriage return, a row with the wrong
    number of fields, a value that is not a plain decimal number or not finite, and
    ``file: ... no data rows`` for a file without data rows.
    """
    p = Path(path)
    check_file(p)
    raw = check_encoding(p, p.read_bytes())
    numbers: list[int] = []
    rows: list[list[float]] = []
    header_seen = False
    names = [h.lower() for h in header]
    for lineno, line in enumerate(raw.split(b"\n"), start=1):
        try:
            text = line.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ValueError(f"{p}:{lineno}: not UTF-8 text ({exc})") from None
        parts = split_fields(text, delimiter)
        if not parts:
            continue
        if names and not numbers and not header_seen and [f.lower() for f in parts] == names:
            header_seen = True
            continue
        if len(parts) != n_columns:
            shown_line = shown((delimiter or " ").join(parts))
            raise ValueError(
                f"{p}:{lineno}: expected {n_columns} columns, found {len(parts)}: {shown_line}"
            )
        values = []
        for col, token in enumerate(parts, start=1):
            if not _NUMBER.fullmatch(token):
                raise ValueError(f"{p}:{lineno}: column {col} is not a number: {shown(token)}")
            value = float(token)
            if not np.isfinite(value) and not (col - 1 in nan_ok and np.isnan(value)):
                raise ValueError(f"{p}:{lineno}: column {col} is not finite: {shown(token)}")
            values.append(value)
        numbers.append(lineno)
        rows.append(values)
    if not rows:
        if header_seen:
            what = "only a header line"
        else:
            what = "empty file" if not raw.strip() else "only comments and blank lines"
        raise ValueError(f"{p}: {what}, no data rows")
    return np.asarray(rows, dtype=np.float64), np.asarray(numbers, dtype=np.intp)


@dataclass(frozen=True)
class Table:
    """Rows of one file, each traceable to its line.

    Attributes:
        path: the file the rows come from.
        rows: ``(n, k)`` values.
        index: ``(n,)`` data-row index in the file of each row (after re-ordering/dropping).
        lines: ``(rows in file,)`` 1-based line number of each data row, or ``None`` (then found
            by scanning the file when first needed).
        delimiter: the file's separator (``None``: whitespace), for that scan.
    """

    path: Path
    rows: FloatArray
    index: IntArray
    lines: IntArray | None = None
    delimiter: str | None = None

    @classmethod
    def of(
        cls, path: Path, rows: FloatArray, lines: IntArray | None = None,
        delimiter: str | None = None,
    ) -> Table:  # fmt: skip
        """A table of the file's rows in file order."""
        return cls(path, rows, np.arange(rows.shape[0], dtype=np.intp), lines, delimiter)

    @functools.cached_property
    def _numbers(self) -> IntArray:
        if self.lines is not None:
            return self.lines
        return np.asarray(data_lines(self.path, self.delimiter)[0], dtype=np.intp)

    def line(self, i: int) -> int:
        """1-based line number of row ``i``."""
        return int(self._numbers[int(self.index[i])])

    def row_lines(self) -> IntArray:
        """``(n,)`` 1-based line numbers of the rows, in the table's order."""
        return self._numbers[self.index]

    def where(self, i: int) -> str:
        """``"file:line"`` of row ``i``."""
        return f"{self.path}:{self.line(i)}"

    def take(self, keep: BoolArray | IntArray) -> Table:
        """The rows selected by a mask or index array (line numbers follow)."""
        return replace(self, rows=self.rows[keep], index=self.index[keep])

    def __len__(self) -> int:
        return int(self.rows.shape[0])


def read_table_rows(path: str | Path, n_columns: int) -> Table:
    """A whitespace-separated numeric file as a :class:`Table`, strictly (every error
    ``file:line``; see :func:`read_rows` for the rules).

    The fast path is :func:`~grr_env.replay.tables.read_table` (``numpy.loadtxt``); a file it
    rejects is scanned line by line (:func:`read_rows`) for the culprit. A
    file with a UTF-8 byte-order mark is read by the scan; a carriage return that does not end a
    line is an error (``loadtxt`` would count lines differently from the ``file:line`` scan).
    """
    path = Path(path)
    check_file(path)
    raw = path.read_bytes()
    if check_encoding(path, raw) is not raw:  # a byte-order mark: loadtxt would choke on it
        rows, lines = read_rows(path, n_columns)
        return Table.of(path, rows, lines)
    try:
        return Table.of(path, read_table(path, n_columns))
    except ValueError as exc:
        read_rows(path, n_columns)  # raises naming file:line
        if str(path) in str(exc):  # pragma: no cover - the scan found what loadtxt did
            raise
        raise ValueError(f"{path}: {exc}") from None  # pragma: no cover - defensive


@dataclass(frozen=True)
class Log:
    """One robot's log, format-independent.

    Attributes:
        odometry: ``(n, 3)`` rows ``t [s], v [m/s], omega [rad/s]``.
        sightings: ``(m, 4)`` rows ``t [s], landmark id (0 .. F-1), range [m], bearing [rad]``
            (landmark sightings only; the reader dropped and counted anything else).
        groundtruth: ``(g, 4)`` rows ``t [s], x [m], y [m], theta [rad]``, or ``None``.
        landmarks: ``(F, 2)`` landmark positions [m] by id (NaN rows: unknown), or ``None``.
        n_landmarks: ``F``.
        meta: provenance and the reader's counts (JSON-serialisable).
    """

    odometry: Table
    sightings: Table
    groundtruth: Table | None
    landmarks: FloatArray | None
    n_landmarks: int
    meta: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Limits:
    """Physically possible values; rows outside are rejected (:func:`clean_log`).

    Generic bounds for ground robots, not fitted to any data set.

    Attributes:
        max_speed: largest ``|v|`` [m/s] an odometry row may report.
        max_turn_rate: largest ``|omega|`` [rad/s].
        max_range: largest sighting range [m] (ranges must also be > 0).
        arena_margin: ground truth may lie at most this far [m] outside the bounding box of the
            known landmarks (no check without landmark positions).
        strict: raise ``ValueError`` at the first impossible row instead of rejecting it.
    """

    max_speed: float = 10.0
    max_turn_rate: float = 20.0
    max_range: float = 100.0
    arena_margin: float = 50.0
    strict: bool = False

    def __post_init__(self) -> None:
        for name in ("max_speed", "max_turn_rate", "max_range", "arena_margin"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not v > 0:
                raise ValueError(f"{name} must be a positive number, got {v!r}")
            if not np.isfinite(v):
                raise ValueError(f"{name} must be finite, got {v!r}")


class _Rejections:
    def __init__(self, strict: bool) -> None:
        self.strict = strict
        self.counts: dict[str, int] = {}
        self.listed: list[str] = []

    def reject(self, table: Table, bad: BoolArray, kind: str, describe: str) -> Table:
        rows = np.flatnonzero(bad)
        self.counts[kind] = self.counts.get(kind, 0) + int(rows.size)
        if not rows.size:
            return table
        for i in rows[: max(0, MAX_LISTED - len(self.listed))]:
            values = " ".join(f"{v:.6g}" for v in table.rows[i])
            msg = f"{table.where(int(i))}: {describe} ({values})"
            if self.strict:
                raise ValueError(msg)
            self.listed.append(msg)
        if self.strict:  # pragma: no cover - the loop raised
            raise ValueError(kind)
        return table.take(~bad)


def check_times(table: Table) -> None:
    """``ValueError`` at the first row whose time is earlier than the row before."""
    t = table.rows[:, 0]
    with np.errstate(over="ignore", invalid="ignore"):  # +-1e308 rows: the step check names them
        back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        row = int(back[0]) + 1
        raise ValueError(
            f"{table.where(row)}: time {t[row]!r} is earlier than the previous row's "
            f"{t[row - 1]!r} (times must not decrease)"
        )


def _keep_last_of_repeated_times(table: Table) -> tuple[Table, int]:
    keep = np.ones(len(table), dtype=bool)
    with np.errstate(over="ignore", invalid="ignore"):  # +-1e308 rows: the step check names them
        keep[:-1] = np.diff(table.rows[:, 0]) > 0
    return table.take(keep), int(len(table) - np.count_nonzero(keep))


def clean_log(log: Log, limits: Limits | None = None) -> Log:
    """Check times and physical limits (module docstring, step 1); returns the cleaned log."""
    lim = limits or Limits()
    rej = _Rejections(lim.strict)
    odo, sig, gt = log.odometry, log.sightings, log.groundtruth
    for table in (odo, sig) + ((gt,) if gt is not None else ()):
        check_times(table)
    odo, odo_rep = _keep_last_of_repeated_times(odo)
    odo = rej.reject(odo, np.abs(odo.rows[:, 1]) > lim.max_speed, "odometry_speed",
                     f"|v| above the limit max_speed = {lim.max_speed:g} m/s")  # fmt: skip
    odo = rej.reject(odo, np.abs(odo.rows[:, 2]) > lim.max_turn_rate, "odometry_turn_rate",
                     f"|omega| above the limit max_turn_rate = {lim.max_turn_rate:g} rad/s",
                     )  # fmt: skip
    sig = rej.reject(sig, sig.rows[:, 2] <= 0, "sighting_range_not_positive",
                     "range <= 0 m")  # fmt: skip
    sig = rej.reject(sig, sig.rows[:, 2] > lim.max_range, "sighting_range_too_far",
                     f"range above the limit max_range = {lim.max_range:g} m")  # fmt: skip
    sig = rej.reject(sig, np.abs(sig.rows[:, 3]) > 2 * np.pi, "sighting_bearing",
                     "|bearing| above 2 pi rad")  # fmt: skip
    if len(sig):
        wrapped = sig.rows.copy()
        wrapped[:, 3] = wrap_angle(wrapped[:, 3])
        sig = replace(sig, rows=wrapped)
    gt_rep = 0
    if gt is not None:
        gt, gt_rep = _keep_last_of_repeated_times(gt)
        huge: BoolArray = np.asarray((np.abs(gt.rows[:, 1:3]) > MAX_COORDINATE).any(axis=1))
        gt = rej.reject(gt, huge, "groundtruth_coordinate",
                        f"|x| or |y| above {MAX_COORDINATE:g} m")  # fmt: skip
        gt = rej.reject(gt, np.abs(gt.rows[:, 3]) > MAX_HEADING, "groundtruth_heading",
                        f"|theta| above {MAX_HEADING:g} rad")  # fmt: skip
        if log.landmarks is not None and np.isfinite(log.landmarks).any():
            ok = np.isfinite(log.landmarks[:, 0])
            lo = log.landmarks[ok].min(axis=0) - lim.arena_margin
            hi = log.landmarks[ok].max(axis=0) + lim.arena_margin
            xy = gt.rows[:, 1:3]
            far = ((xy < lo) | (xy > hi)).any(axis=1)
            gt = rej.reject(gt, far, "groundtruth_outside_arena",
                            f"more than arena_margin = {lim.arena_margin:g} m outside the "
                            "landmarks' bounding box")  # fmt: skip
        if len(gt) < 2:
            raise ValueError(f"{log.groundtruth.path if log.groundtruth else ''}: fewer than 2 "
                             "usable ground-truth rows")  # fmt: skip
    if len(odo) < 2:
        raise ValueError(f"{log.odometry.path}: fewer than 2 usable odometry rows")
    meta = {
        **log.meta,
        "odometry_repeated_times": odo_rep,
        "groundtruth_repeated_times": gt_rep,
        "rejected": dict(rej.counts),
        "rejected_total": int(sum(rej.counts.values())),
        "rejected_rows": list(rej.listed),
        "limits": {
            "max_speed": lim.max_speed,
            "max_turn_rate": lim.max_turn_rate,
            "max_range": lim.max_range,
            "arena_margin": lim.arena_margin,
        },
    }
    return replace(log, odometry=odo, sightings=sig, groundtruth=gt, meta=meta)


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


def as_cov(value: Any, name: str) -> FloatArray:
    """A finite symmetric positive-definite ``(2, 2)`` matrix, or ``ValueError``."""
    cov = np.asarray(value, dtype=np.float64)
    if cov.shape != (2, 2) or not np.isfinite(cov).all():
        raise ValueError(f"{name} must be a finite (2, 2) matrix, got shape {cov.shape}")
    if not np.allclose(cov, cov.T) or np.linalg.eigvalsh(cov).min() <= 0:
        raise ValueError(f"{name} must be symmetric positive definite, got {cov.tolist()}")
    return cov


def _split_gaps(
    dt: FloatArray,
    controls: FloatArray,
    bounds: FloatArray,
    gap_factor: float | None,
    where: Callable[[int], str] | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, int, int, float]:
    """Cut steps longer than ``gap_factor * median`` into equal sub-steps (module docstring).

    ``where(i)``: ``"file:line"`` of the odometry row starting step ``i`` (for the error when the
    cut would give more than :data:`MAX_STEPS` steps).
    """
    med = float(np.median(dt))
    longest = float(dt.max()) if dt.size else 0.0
    if gap_factor is None or med <= 0:
        return dt, controls, bounds, 0, 0, longest
    split = np.where(dt > gap_factor * med, np.ceil(dt / med), 1.0)
    total = float(split.sum())
    if not total <= MAX_STEPS:
        i = int(np.argmax(dt))
        at = f"{where(i)}: " if where is not None else ""
        raise ValueError(
            f"{at}a timing gap of {dt[i]:.6g} s after the odometry row at {float(bounds[i])!r} s "
            f"would be cut into {split[i]:.6g} steps of the median {med:.6g} s ({total:.6g} "
            f"steps in all, more than MAX_STEPS = {MAX_STEPS}); check the times, or pass "
            "gap_factor=None"
        )
    pieces = split.astype(np.intp)
    n_gaps = int(np.count_nonzero(pieces > 1))
    if not n_gaps:
        return dt, controls, bounds, 0, 0, longest
    rep = np.repeat(np.arange(dt.shape[0]), pieces)
    first = np.repeat(np.cumsum(pieces) - pieces, pieces)
    k = np.arange(rep.shape[0]) - first  # sub-step within its step
    sub_dt = dt[rep] / pieces[rep]
    new_bounds = np.append(bounds[:-1][rep] + k * sub_dt, bounds[-1])
    return sub_dt, controls[rep], new_bounds, n_gaps, int(pieces.sum() - dt.shape[0]), longest


def _cut_at(
    bounds: FloatArray, times: FloatArray, t_odo: FloatArray, u_odo: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, int]:
    """Cut the steps between ``bounds`` at the sighting ``times`` (module docstring).

    Cut points closer than :data:`EXACT_TOLERANCE` to a bound or to each other are merged. Every
    step then gets the time average of the zero-order-hold commands ``u_odo`` (the odometry rows
    at ``t_odo``; the last row's command is never applied) over itself: the integral of the
    commands is piecewise linear in time, so this is exact for any piece, and the distance and
    turn of every merged step are kept. (A step without a cut gets its merged average again, up
    to rounding; a timing gap's sub-steps, which :func:`_split_gaps` gave the merged step's
    average, get the motion where it was logged.) Returns ``(dt, controls, bounds, cut points)``.
    """
    inside = times[(times > bounds[0] + EXACT_TOLERANCE) & (times < bounds[-1] - EXACT_TOLERANCE)]
    cand = np.unique(inside)
    if cand.size:
        j = np.searchsorted(bounds, cand)  # bounds[j-1] < c <= bounds[j]
        near = np.minimum(cand - bounds[j - 1], bounds[j] - cand) <= EXACT_TOLERANCE
        cand = cand[~near]  # first: a sighting near a bound is fused there
        keep = np.ones(cand.size, dtype=bool)
        last = -np.inf
        for k, c in enumerate(cand):  # then a cut within the tolerance of the one before merges
            if c - last <= EXACT_TOLERANCE:
                keep[k] = False
            else:
                last = c
        cand = cand[keep]
    new_bounds = np.union1d(bounds, cand)
    new_dt = np.diff(new_bounds)
    t0 = float(t_odo[0])  # relative times: a log's epoch times would cost digits in the pieces
    rel = t_odo - t0
    cum = np.zeros((t_odo.shape[0], 2))
    cum[1:] = np.cumsum(u_odo[:-1] * np.diff(rel)[:, None], axis=0)
    new_controls = np.empty((new_dt.shape[0], 2))
    for k in range(2):
        c = np.interp(new_bounds - t0, rel, cum[:, k])
        new_controls[:, k] = np.diff(c) / new_dt
    return new_dt, new_controls, new_bounds, int(cand.size)


def log_to_trace(
    log: Log,
    *,
    t_start: float | None = None,
    t_end: float | None = None,
    downsample: int = 1,
    assign: str = DEFAULT_ASSIGNMENT,
    control_cov: FloatArray | None = None,
    obs_cov: FloatArray | None = None,
    gap_factor: float | None = 3.0,
    noise_source: str = "",
) -> Trace:
    """A cleaned :class:`Log` as a unicycle :class:`Trace` (module docstring, step 2).

    Args:
        log: from a format reader, through :func:`clean_log`.
        t_start, t_end: time window [s] relative to the first odometry row (``None``: all).
        downsample: odometry intervals merged into one filter step.
        assign: ``"exact"``, ``"interval"`` or ``"nearest"`` (module docstring).
        control_cov: ``(2, 2)`` control covariance of a step of the median length (before any
            cut at the sighting times); default :func:`grr_env.replay.noise.default_model`'s.
            Its diagonal times that length is ``model["control_psd"]``, the white-noise
            densities from which a replay gives each step of an ``"exact"`` trace
            ``diag(psd) / dt`` (off-diagonal terms are not carried over).
        obs_cov: ``(2, 2)`` ``[range m^2, bearing rad^2]``; default the default model's.
        gap_factor: steps longer than this many median steps are cut (``None``: never).
        noise_source: text for ``model["noise_source"]`` (default: the default model's).
    """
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
    if gap_factor is not None and not gap_factor >= 1.0:
        raise ValueError(f"gap_factor must be None or >= 1, got {gap_factor!r}")

    odo = log.odometry.rows
    gt = log.groundtruth.rows if log.groundtruth is not None else None
    origin = float(odo[0, 0])
    gt_lo = gt[0, 0] if gt is not None else -np.inf
    gt_hi = gt[-1, 0] if gt is not None else np.inf
    lo = max(origin + (t_start if t_start is not None else -np.inf), gt_lo)
    hi = min(origin + (t_end if t_end is not None else np.inf), gt_hi)
    in_gt = (odo[:, 0] >= gt_lo) & (odo[:, 0] <= gt_hi)
    sel = in_gt & (odo[:, 0] >= lo) & (odo[:, 0] <= hi)
    used = odo[sel]
    if used.shape[0] < 2:
        span = " inside the ground-truth span" if gt is not None else ""
        raise ValueError(
            f"{log.meta.get('name', 'log')}: fewer than 2 odometry samples in the window "
            f"[{t_start}, {t_end}] s{span}"
        )

    t_odo = used[:, 0]
    used_rows = np.flatnonzero(sel)
    with np.errstate(over="ignore"):
        dt_odo = np.diff(t_odo)
    if not np.isfinite(dt_odo).all():
        i = int(np.flatnonzero(~np.isfinite(dt_odo))[0])
        raise ValueError(
            f"{log.odometry.where(int(used_rows[i + 1]))}: the time step from "
            f"{float(t_odo[i])!r} s to {float(t_odo[i + 1])!r} s is not a finite number of seconds"
        )
    u_odo = used[:-1, 1:3]
    starts = np.arange(0, dt_odo.shape[0], downsample)
    dt = np.add.reduceat(dt_odo, starts)
    controls = np.add.reduceat(u_odo * dt_odo[:, None], starts, axis=0) / dt[:, None]
    bounds = np.append(t_odo[starts], t_odo[-1])

    def step_row(i: int) -> str:
        return log.odometry.where(int(used_rows[starts[i]]))

    dt, controls, bounds, n_gaps, n_sub, longest = _split_gaps(
        dt, controls, bounds, gap_factor, step_row
    )
    sig = log.sightings.rows
    t_meas = sig[:, 0]
    n_cuts = 0
    step_median = float(np.median(dt))  # the steps' own length, before any cut
    if assign == "exact":
        dt, controls, bounds, n_cuts = _cut_at(bounds, t_meas, t_odo, used[:, 1:3])
    n_steps = dt.shape[0]
    if assign == "exact":  # every sighting is at a step end, or within the tolerance of one
        in_window = (t_meas > bounds[0] + EXACT_TOLERANCE) & (
            t_meas <= bounds[-1] + EXACT_TOLERANCE
        )
        j = np.clip(np.searchsorted(bounds, t_meas), 1, bounds.shape[0] - 1)
        earlier = np.abs(t_meas - bounds[j - 1]) < np.abs(bounds[j] - t_meas)
        step_all = j - 1 - earlier.astype(np.intp)
    elif assign == "interval":  # bounds[i] < s <= bounds[i+1]
        in_window = (t_meas > bounds[0]) & (t_meas <= bounds[-1])
        step_all = np.searchsorted(bounds, t_meas, side="left") - 1
    else:  # nearest step end bounds[i+1], ties to the earlier one
        mids = 0.5 * (bounds[:-1] + bounds[1:])
        in_window = (t_meas > mids[0]) & (t_meas <= bounds[-1] + 0.5 * dt[-1])
        step_all = np.searchsorted(mids, t_meas, side="left") - 1
    kept = sig[in_window]
    step_of = step_all[in_window]
    obs = np.ascontiguousarray(kept[:, 1:4])
    obs_offsets = np.searchsorted(step_of, np.arange(n_steps + 1), side="left").astype(np.intp)
    lag = bounds[step_of + 1] - kept[:, 0]

    true_poses = interpolate_poses(gt, bounds) if gt is not None else None
    from grr_env.replay.noise import default_model

    dflt = default_model()
    ccov = (
        dflt.control_cov(step_median)
        if control_cov is None
        else as_cov(control_cov, "control_cov")
    )
    ocov = dflt.obs_cov() if obs_cov is None else as_cov(obs_cov, "obs_cov")
    model: dict[str, Any] = {
        "control_cov": ccov.tolist(),
        "obs_cov": ocov.tolist(),
        "control_psd": (np.diag(ccov) * step_median).tolist(),
        "noise_source": noise_source or (dflt.source if control_cov is None else "given"),
    }
    meta: dict[str, Any] = {
        **log.meta,
        "start_time": float(bounds[0]),
        "end_time": float(bounds[-1]),
        "log_origin": origin,
        "t_start": t_start,
        "t_end": t_end,
        "downsample": int(downsample),
        "odometry_samples": int(log.meta.get("odometry_samples") or odo.shape[0]),
        "odometry_samples_used": int(used.shape[0]),
        "odometry_outside_groundtruth": int(np.count_nonzero(~in_gt)),
        "timing_gaps": n_gaps,
        "gap_substeps": n_sub,
        "longest_gap": longest,
        "gap_factor": gap_factor,
        "sightings_kept": int(np.count_nonzero(in_window)),
        "sightings_outside_window": int(np.count_nonzero(~in_window)),
        "obs_assignment": assign,
        "sighting_cuts": n_cuts,
        "obs_lag_mean": float(np.abs(lag).mean()) if lag.size else 0.0,
        "obs_lag_max": float(np.abs(lag).max()) if lag.size else 0.0,
    }
    start = true_poses[0].copy() if true_poses is not None else np.zeros(3)
    return Trace(
        motion_model="unicycle",
        initial_pose=start,
        controls=np.ascontiguousarray(controls),
        dt=dt,
        obs=obs,
        obs_offsets=obs_offsets,
        n_landmarks=int(log.n_landmarks),
        true_poses=true_poses,
        landmarks=None if log.landmarks is None else log.landmarks.copy(),
        model=model,
        meta=meta,
    )
