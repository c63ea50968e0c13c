"""Strict numeric text tables: every bad row is an error naming ``file:line``.

The fast path of both log formats (:mod:`grr_env.replay.mrclam`: whitespace-separated;
:mod:`grr_env.replay.csv`: comma-separated), through :mod:`grr_env.replay.log`. ``#`` starts a
comment (whole line or trailing), blank lines are skipped. Files are parsed with
:func:`numpy.loadtxt` (vectorised); lines are only scanned one by one to locate an error. The
strict line-by-line reader that returns every row's line number (for logs whose rows are
re-ordered) is :func:`grr_env.replay.log.read_rows`.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


def split_fields(text: str, delimiter: str | None) -> list[str]:
    """The fields of one line: ``#`` comments removed, split on ``delimiter`` (``None``: any
    whitespace; a trailing delimiter is ignored), each stripped."""
    body = text.split("#", 1)[0]
    if delimiter is None:
        return body.split()
    if not body.strip():
        return []
    return [p.strip() for p in body.strip().rstrip(delimiter).split(delimiter)]


def data_lines(path: Path, delimiter: str | None = None) -> tuple[list[int], list[list[str]]]:
    """Line numbers (1-based) and fields of the data lines (not blank, ``#`` comments removed)."""
    numbers: list[int] = []
    fields: list[list[str]] = []
    with open(path, "rb") as fh:
        for lineno, raw in enumerate(fh, start=1):
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError as exc:
                raise ValueError(f"{path}:{lineno}: not UTF-8 text ({exc})") from None
            parts = split_fields(text, delimiter)
            if parts:
                numbers.append(lineno)
                fields.append(parts)
    return numbers, fields


def _check_fields(
    path: Path, lineno: int, parts: list[str], n_columns: int, nan_ok: tuple[int, ...] = ()
) -> list[float]:
    if len(parts) != n_columns:
        raise ValueError(
            f"{path}:{lineno}: expected {n_columns} columns, found {len(parts)}: "
            f"{' '.join(parts)!r}"
        )
    out = []
    for col, token in enumerate(parts, start=1):
        try:
            value = float(token)
        except ValueError:
            raise ValueError(f"{path}:{lineno}: column {col} is not a number: {token!r}") from None
        if not np.isfinite(value) and not (col - 1 in nan_ok and np.isnan(value)):
            raise ValueError(f"{path}:{lineno}: column {col} is not finite: {token!r}")
        out.append(value)
    return out


def _locate_bad_row(path: Path, n_columns: int, delimiter: str | None) -> None:
    """Raise ``ValueError`` at the first data line that is not ``n_columns`` finite numbers."""
    numbers, fields = data_lines(path, delimiter)
    for lineno, parts in zip(numbers, fields, strict=True):
        _check_fields(path, lineno, parts, n_columns)


def data_line_number(path: str | Path, row: int, delimiter: str | None = None) -> int:
    """The 1-based line number in ``path`` of data row ``row`` (0-based, comments skipped)."""
    numbers, _ = data_lines(Path(path), delimiter)
    return numbers[row]


def read_table(path: str | Path, n_columns: int, delimiter: str | None = None) -> FloatArray:
    """Read a numeric table with ``#`` comments, strictly.

    Args:
        path: the file.
        n_columns: columns every data row must have.
        delimiter: ``None`` for whitespace, else the separator (``","``).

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
            data = np.loadtxt(p, comments="#", ndmin=2, dtype=np.float64, delimiter=delimiter)
    except ValueError:
        _locate_bad_row(p, n_columns, delimiter)
        raise  # pragma: no cover - loadtxt failed on something the scan accepts
    if data.shape[0] == 0:
        raise ValueError(f"{p}: no data rows")
    if data.shape[1] != n_columns or not np.isfinite(data).all():
        _locate_bad_row(p, n_columns, delimiter)
    return data


def integer_column(
    path: Path, column: FloatArray, name: str, lines: IntArray | None = None
) -> NDArray[np.int64]:
    """``column`` as int64; ``ValueError`` at the first non-integer value (``path:line``)."""
    bad = np.flatnonzero(column != np.round(column))
    if bad.size:
        row = int(bad[0])
        line = int(lines[row]) if lines is not None else data_line_number(path, row)
        raise ValueError(f"{path}:{line}: {name} must be an integer, got {column[row]!r}")
    return column.astype(np.int64)
