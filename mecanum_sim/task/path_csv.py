"""Reading a path CSV: a header naming ``t, x, y, phi`` once each, then rows of plain finite decimal numbers.

Every problem is a :class:`~mecanum_sim.errors.PathError` naming the file and
the row: a missing or repeated column, a cell that is not a plain decimal
number (no ``_`` separators, no ``inf`` / ``nan``), a value beyond
+-1e6, ``t`` not strictly increasing, fewer than 4 rows.
"""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path as FilePath

import numpy as np

from mecanum_sim.errors import PathError

__all__ = ["read_path_csv"]

#: Largest magnitude of any CSV value (t [s], x, y [m], phi [rad]): beyond it the spline overflows.
_MAX_CSV_VALUE = 1e6
_COLUMNS = ("t", "x", "y", "phi")
#: A plain decimal number: no ``_`` separators, no inf / nan, no hex.
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


def _csv_table(file: FilePath) -> tuple[list[str], list[list[str]]]:
    """The header and rows of a CSV file (UTF-8, a BOM allowed)."""
    if not file.is_file():
        raise PathError(f"path CSV file {str(file)!r} does not exist (expected a file with columns t, x, y, phi)")
    try:
        with file.open(newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            rows = list(reader)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise PathError(f"cannot read path CSV file {str(file)!r}: {exc}") from exc
    if header is None:
        raise PathError(f"path CSV file {str(file)!r} is empty; expected a header row with columns t, x, y, phi")
    return header, rows


def _column_indices(file: FilePath, header: list[str]) -> list[int]:
    """Where t, x, y, phi are in ``header``; a missing or repeated name is refused."""
    names = [h.strip().lower() for h in header]
    repeated = sorted({n for n in names if n and names.count(n) > 1})
    if repeated:
        raise PathError(
            f"path CSV file {str(file)!r} has column(s) {', '.join(repeated)} more than once in its header "
            f"{header}; each column name must appear once"
        )
    missing = [c for c in _COLUMNS if c not in names]
    if missing:
        raise PathError(
            f"path CSV file {str(file)!r} lacks column(s) {', '.join(missing)}; its header is {header} "
            "but t, x, y, phi are required"
        )
    return [names.index(c) for c in _COLUMNS]


def _row_values(file: FilePath, i: int, row: list[str], cols: list[int]) -> list[float]:
    """Row ``i``'s t, x, y, phi as numbers, parsed strictly and bounded."""
    try:
        cells = [row[c].strip() for c in cols]
    except IndexError:
        raise PathError(
            f"path CSV file {str(file)!r} row {i}: expected numbers in columns t, x, y, phi, got {row}"
        ) from None
    bad = [c for c in cells if not _NUMBER.fullmatch(c)]
    if bad:
        raise PathError(
            f"path CSV file {str(file)!r} row {i}: {bad[0]!r} is not a finite decimal number (e.g. 1000, -0.5, 2.5e-3; "
            "no '_', inf or nan) in columns t, x, y, phi"
        )
    values = [float(c) for c in cells]
    if not all(math.isfinite(v) for v in values):
        raise PathError(f"path CSV file {str(file)!r} row {i}: non-finite value in {values}")
    if max(abs(v) for v in values) > _MAX_CSV_VALUE:
        raise PathError(
            f"path CSV file {str(file)!r} row {i}: {values} has a value beyond +-{_MAX_CSV_VALUE:g} "
            "(t [s], x, y [m], phi [rad]); a chassis path lies well inside that"
        )
    return values


def read_path_csv(file: FilePath) -> np.ndarray:
    """The t, x, y, phi rows of a path CSV, shape (n, 4), t strictly increasing, n >= 4."""
    header, rows = _csv_table(file)
    cols = _column_indices(file, header)
    data: list[list[float]] = []
    for i, row in enumerate(rows, start=2):  # row 1 is the header
        if not row or all(not c.strip() for c in row):
            continue
        values = _row_values(file, i, row, cols)
        if data and values[0] <= data[-1][0]:
            raise PathError(
                f"path CSV file {str(file)!r} row {i}: t = {values[0]:g} is not greater than the previous "
                f"t = {data[-1][0]:g}; t must increase strictly"
            )
        data.append(values)
    if len(data) < 4:
        raise PathError(
            f"path CSV file {str(file)!r} has {len(data)} data row(s); at least 4 are needed for a smooth interpolation"
        )
    return np.array(data)
