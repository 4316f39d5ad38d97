"""Numeric CSV tables with a header row: written with a fixed float format (equal data gives
equal bytes), read back into named columns (`clikit.read_columns`) with one-line
`SessionError`s on bad input."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from clikit import InputFileError, read_columns
from stabilizer.session.meta import SessionError


def format_csv(columns: Iterable[str], rows: np.ndarray, fmt: str = "%.9g") -> str:
    """CSV text with a header row; fixed float format so equal data gives equal bytes."""
    columns = list(columns)
    rows = np.asarray(rows, dtype=float).reshape(-1, len(columns)) if len(rows) else \
        np.zeros((0, len(columns)))
    if rows.shape[1] != len(columns):
        raise ValueError(f"{len(columns)} columns but rows have {rows.shape[1]}")
    lines = [",".join(columns)]
    lines += [",".join(fmt % v for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def write_csv(path: Path, columns: Iterable[str], rows: np.ndarray, fmt: str = "%.9g") -> None:
    """Write a CSV with a header row (see format_csv)."""
    Path(path).write_text(format_csv(columns, rows, fmt))


def read_csv(path: Path, required: Iterable[str]) -> dict[str, np.ndarray]:
    """Every column of a numeric CSV with a header ('#' comment lines allowed), read by the
    shared column reader (`clikit.read_columns`); SessionError when the file, a required
    column or a number is missing or bad."""
    try:
        table = read_columns(path, tuple(required), all_columns=True, min_rows=0)
    except InputFileError as exc:
        raise SessionError(str(exc)) from None
    return dict(table.columns)
