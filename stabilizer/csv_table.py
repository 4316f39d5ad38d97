"""Numeric CSV tables with a header row: written with a fixed float format (equal data gives
equal bytes), read back into named columns with one-line `SessionError`s on bad input."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from stabilizer.session_meta import SessionError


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
    """Read a numeric CSV with a header ('#' comment lines allowed) into column arrays;
    SessionError when the file, a required column or a number is missing or bad."""
    path = Path(path)
    if not path.is_file():
        raise SessionError(f"{path}: file not found")
    lines = [ln.strip() for ln in path.read_text().splitlines()]
    lines = [ln for ln in lines if ln and not ln.startswith("#")]
    if not lines:
        raise SessionError(f"{path}: empty (no header row)")
    header = [h.strip() for h in lines[0].split(",")]
    missing = [c for c in required if c not in header]
    if missing:
        raise SessionError(f"{path}: missing column(s) {', '.join(missing)} "
                           f"(header is {','.join(header)})")
    data = np.zeros((len(lines) - 1, len(header)))
    for i, ln in enumerate(lines[1:]):
        cells = ln.split(",")
        if len(cells) != len(header):
            raise SessionError(f"{path}: line {i + 2} has {len(cells)} fields, "
                               f"expected {len(header)}")
        try:
            data[i] = [float(c) for c in cells]
        except ValueError:
            raise SessionError(f"{path}: line {i + 2} is not numeric: {ln[:60]!r}") from None
    if not np.all(np.isfinite(data)):
        raise SessionError(f"{path}: contains NaN or infinite values")
    return {name: data[:, j] for j, name in enumerate(header)}
