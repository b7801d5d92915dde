"""Reading named numeric columns from CSV files, with errors that name the file and column.

Layout: one header row of column names (units in the names, e.g. ``time_s``,
``q_fe_rad``, ``tau_tremor_fe_Nm``), then one row per sample, comma separated. The column
``time_s`` is required and must increase strictly.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

# what a column name looks like; anything else in a header is not echoed (the file may be
# something else entirely, and its contents are not ours to print)
_COLUMN_NAME = re.compile(r"[A-Za-z0-9_]{1,64}")


class TableFileError(ValueError):
    """A CSV file cannot be used; the message names the file and, where one is at fault,
    the column."""


def _describe_header(header: list[str]) -> str:
    names = [name for name in header if _COLUMN_NAME.fullmatch(name)]
    others = len(header) - len(names)
    found = f"columns found: {', '.join(names)}" if names else "no column names found in the first line"
    return found + (f"; {others} other field(s) not shown" if others and names else "")


def read_columns(path, required: tuple[str, ...], optional: tuple[str, ...] = (),
                 kind: str = "data") -> dict[str, np.ndarray]:
    """``{column: values}`` for ``time_s``, the ``required`` columns and those of
    ``optional`` present in the file (all or none of them). ``kind`` names the file's
    role in messages ("reference file", "tremor record")."""
    path = Path(path)
    where = f"{kind} {path}"
    if not path.is_file():
        raise TableFileError(f"{where}: no such file")
    with path.open() as handle:
        header = [name.strip() for name in handle.readline().split(",")]
    for column in ("time_s", *required):
        if column not in header:
            raise TableFileError(f"{where}: missing column {column!r} ({_describe_header(header)})")
    present = [c in header for c in optional]
    if any(present) and not all(present):
        missing = optional[present.index(False)]
        raise TableFileError(f"{where}: missing column {missing!r} (give all of {', '.join(optional)} or none)")
    wanted = ["time_s", *required, *(optional if all(present) and optional else ())]
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, usecols=[header.index(c) for c in wanted])
    except ValueError as exc:
        at = re.search(r"row (\d+), column (\d+)", str(exc))  # numpy: 0-based row, 1-based column
        place = f" of column {wanted[int(at.group(2)) - 1]!r} on line {int(at.group(1)) + 2}" if at else ""
        raise TableFileError(f"{where}: a value{place} is not a number") from None
    for i, column in enumerate(wanted):
        bad = np.flatnonzero(~np.isfinite(data[:, i]))
        if bad.size:
            raise TableFileError(f"{where}: column {column!r} has {bad.size} missing or non-finite "
                                 f"value(s) (NaN gaps), first at data row {bad[0] + 1}")
    if len(data) < 2:
        raise TableFileError(f"{where}: column 'time_s' needs at least 2 rows, got {len(data)}")
    steps = np.diff(data[:, 0])
    if np.any(steps <= 0):
        row = int(np.flatnonzero(steps <= 0)[0]) + 2
        raise TableFileError(f"{where}: column 'time_s' must increase, it does not at data row {row}")
    return {column: data[:, i] for i, column in enumerate(wanted)}


def check_sample_time(path, time: np.ndarray, sample_time: float, kind: str = "data") -> None:
    """Raise TableFileError unless ``time`` (s) is spaced by ``sample_time`` (s) to 1e-6
    relative (a rate mismatch is an error, not a silent resampling)."""
    steps = np.diff(time)
    off = np.flatnonzero(np.abs(steps - sample_time) > 1e-6 * sample_time)
    if off.size:
        raise TableFileError(f"{kind} {path}: column 'time_s' must be spaced by {sample_time:g} s "
                             f"({1 / sample_time:g} Hz), got {steps[off[0]]:.6g} s at data row "
                             f"{off[0] + 2} (rate mismatch)")
