"""One reader for numeric CSV files with a header row: ``#`` comment lines and blank lines
skipped, a UTF-8 byte-order mark accepted, named columns, every value finite (or, where the
caller allows, an empty/``nan`` cell as missing). Every problem is one `InputFileError`
``FILE:LINE: reason``."""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from clikit.errors import InputFileError

MISSING_CELLS = frozenset({"", "nan", "na", "null"})
"""Cells read as a missing value (NaN) when the caller allows missing values."""

MAX_ABS_TIME_S = 1e10
"""Largest time stamp accepted as seconds: Unix seconds (1.7e9) pass, milliseconds or
nanoseconds since an epoch (1.7e12, 1.7e18) are unit mistakes."""

ROWS_OPTION = "--max-rows"
"""The option every command that reads a large CSV offers to raise its row limit."""


@dataclass(frozen=True)
class Table:
    """Named float columns of a CSV file and the file line of each row (for messages)."""

    path: Path
    header: tuple[str, ...]
    columns: dict[str, np.ndarray]
    lines: np.ndarray

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __len__(self) -> int:
        return len(self.lines)


def _lines(path: Path) -> Iterator[tuple[int, str]]:
    """(line number, text) of the non-comment, non-blank lines."""
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            for lineno, line in enumerate(fh, 1):
                stripped = line.strip()
                if stripped and not stripped.startswith("#"):
                    yield lineno, line
    except FileNotFoundError:
        raise InputFileError(path, "no such file") from None
    except IsADirectoryError:
        raise InputFileError(path, "is a directory, not a CSV file") from None
    except UnicodeDecodeError as exc:
        raise InputFileError(path, f"not a UTF-8 text file (byte {exc.start})") from None
    except OSError as exc:
        raise InputFileError(path, f"cannot read ({exc.strerror or exc})") from None


def _quick_data_lines(path: Path) -> int:
    """Number of lines that are neither blank nor ``#`` comments, counted on raw bytes (a
    10-million-row file in well under a second, without parsing it)."""
    n = 0
    last = b"\n"
    try:
        with path.open("rb") as fh:
            while chunk := fh.read(1 << 22):
                text = last + chunk
                n += chunk.count(b"\n") - text.count(b"\n#") - text.count(b"\n\n") \
                    - text.count(b"\n\r\n")
                last = chunk[-1:]
    except OSError:
        return 0  # the reader proper reports it
    return n + (last != b"\n")


def _rows(path: Path) -> Iterator[tuple[int, list[str]]]:
    numbered = _lines(path)
    current = [0]

    def texts():
        for lineno, text in numbered:
            current[0] = lineno
            yield text

    try:
        for fields in csv.reader(texts()):
            yield current[0], [f.strip() for f in fields]
    except csv.Error as exc:
        raise InputFileError(path, f"not CSV ({exc})", current[0]) from None


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _value(path: Path, lineno: int, column: str, text: str, allow_missing: bool) -> float:
    if allow_missing and text.lower() in MISSING_CELLS:
        return math.nan
    try:
        v = float(text)
    except ValueError:
        what = "empty" if text == "" else f"not a number: {text!r}"
        raise InputFileError(path, f"column {column}: {what}", lineno) from None
    if not math.isfinite(v):
        raise InputFileError(path, f"column {column} is {text} (not finite)", lineno)
    return v


def read_columns(path: str | Path, columns: Sequence[str], *, all_columns: bool = False,
                 allow_missing: bool = False, min_rows: int = 1,
                 max_rows: int | None = None) -> Table:
    """Read ``columns`` (all of the header's with ``all_columns``) of a CSV file as floats.

    allow_missing: empty, ``nan``, ``na`` and ``null`` cells, and cells past the end of a
    short row, are NaN (infinities are still refused); otherwise every value must be finite
    and every row as long as the header. Fewer than min_rows or more than max_rows data rows
    are refused.
    """
    path = Path(path)
    if max_rows is not None and path.is_file():
        n = _quick_data_lines(path) - 1  # the header
        if n > max_rows:
            raise InputFileError(path, f"{n} data rows, more than the limit of {max_rows}; "
                                       f"raise it with {ROWS_OPTION} N or decimate the file")
    rows = _rows(path)
    expected = ",".join(columns)
    first = next(rows, None)
    if first is None:
        raise InputFileError(path, f"empty file (expected a header row {expected})")
    header_line, header = first
    if all(_is_number(h) for h in header):
        raise InputFileError(path, f"no header row (this line holds numbers; expected "
                                   f"{expected})", header_line)
    missing = [c for c in columns if c not in header]
    if missing:
        raise InputFileError(path, f"missing column(s) {', '.join(missing)} "
                                   f"(header has: {', '.join(header)})")
    names = list(header) if all_columns else list(dict.fromkeys(columns))
    index = [header.index(c) for c in names]
    data: list[list[float]] = []
    lines: list[int] = []
    for lineno, fields in rows:
        if len(fields) != len(header) and not (allow_missing and len(fields) < len(header)):
            raise InputFileError(path, f"{len(fields)} fields, header has {len(header)}",
                                 lineno)
        if max_rows is not None and len(data) >= max_rows:
            raise InputFileError(path, f"more than {max_rows} data rows, the limit; raise it "
                                       f"with {ROWS_OPTION} N or decimate the file")
        data.append([_value(path, lineno, c, fields[i] if i < len(fields) else "",
                            allow_missing) for c, i in zip(names, index, strict=True)])
        lines.append(lineno)
    if len(data) < min_rows:
        raise InputFileError(path, f"{len(data)} data rows; need at least {min_rows}")
    arr = np.array(data, dtype=float).reshape(len(data), len(names))
    return Table(path, tuple(header), {c: arr[:, j] for j, c in enumerate(names)},
                 np.array(lines, dtype=int))


def check_seconds(path: str | Path, t_s: np.ndarray, column: str = "t",
                  max_step_s: float = 1.0) -> None:
    """InputFileError unless the time column looks like seconds: no |t| beyond MAX_ABS_TIME_S
    (epoch milliseconds), a median step of at most max_step_s (a record in milliseconds
    would otherwise be resampled to millions of samples)."""
    t = np.asarray(t_s, float)
    finite = np.abs(t[np.isfinite(t)])
    if finite.size and finite.max() > MAX_ABS_TIME_S:
        raise InputFileError(path, f"column {column}: time {finite.max():.4g} is not "
                                   f"seconds (more than {MAX_ABS_TIME_S:g} s; milliseconds or "
                                   "nanoseconds since an epoch?)")
    steps = np.diff(t)
    steps = steps[np.isfinite(steps)]
    if steps.size:
        step = float(np.median(steps))
        if step > max_step_s:
            raise InputFileError(path, f"column {column}: median time step {step:g} s is longer "
                                       f"than {max_step_s:g} s; times must be seconds "
                                       "(milliseconds?)")


def check_magnitude(path: str | Path, values: np.ndarray, column: str, limit: float,
                    unit: str) -> None:
    """InputFileError when a column holds a value beyond +-limit (a unit mistake or garbage
    that would only overflow the numerics)."""
    v = np.abs(np.asarray(values, float))
    v = v[np.isfinite(v)]
    if v.size and v.max() > limit:
        raise InputFileError(path, f"column {column}: value {v.max():.4g} beyond "
                                   f"+-{limit:g} {unit} (wrong unit?)")
