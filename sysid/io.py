"""Reading and validating step-response CSV files (``t,u,y``; ``#`` comments allowed).

Every problem with the file raises ``InputError`` with one line a user can act on; the CLI
turns it into exit code 2.  ``to_rest`` shifts a record that does not start at rest.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sysid.identify import rest_offsets

MIN_SAMPLES = 20


class InputError(ValueError):
    """Unusable input file or arguments (one-line message)."""


@dataclass(frozen=True)
class StepRecord:
    """Time (s), commanded reference u and measured output y, as read from the file."""

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray


def _rows(path: Path):
    """(line number, fields) of the non-comment, non-blank lines."""
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            lines = fh.readlines()
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, not a CSV file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read ({exc.__class__.__name__}: {exc})") from None
    numbered = [
        (i + 1, ln) for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")
    ]
    for (lineno, _), fields in zip(
        numbered, csv.reader(ln for _, ln in numbered), strict=True
    ):
        yield lineno, [f.strip() for f in fields]


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_step_csv(path, t_col: str = "t", u_col: str = "u", y_col: str = "y") -> StepRecord:
    """Read and validate a step-response CSV; raises InputError with a one-line reason."""
    path = Path(path)
    rows = _rows(path)
    try:
        header_line, header = next(rows)
    except StopIteration:
        raise InputError(
            f"{path}: empty file (expected a header row {t_col},{u_col},{y_col})"
        ) from None
    if all(_is_number(h) for h in header):
        raise InputError(
            f"{path}: no header row (line {header_line} holds numbers; "
            f"expected {t_col},{u_col},{y_col})"
        )
    missing = [c for c in (t_col, u_col, y_col) if c not in header]
    if missing:
        raise InputError(
            f"{path}: missing column(s) {', '.join(missing)} (header has: {', '.join(header)})"
        )
    idx = [header.index(c) for c in (t_col, u_col, y_col)]
    data = []
    for lineno, fields in rows:
        if len(fields) != len(header):
            raise InputError(
                f"{path}: line {lineno}: {len(fields)} fields, header has {len(header)}"
            )
        vals = []
        for col, i in zip((t_col, u_col, y_col), idx, strict=True):
            try:
                v = float(fields[i])
            except ValueError:
                raise InputError(
                    f"{path}: line {lineno}: column {col}: not a number: {fields[i]!r}"
                ) from None
            if not math.isfinite(v):
                raise InputError(f"{path}: line {lineno}: column {col} is {fields[i]} (not finite)")
            vals.append(v)
        data.append(vals)
    if len(data) < MIN_SAMPLES:
        raise InputError(f"{path}: {len(data)} samples; need at least {MIN_SAMPLES}")
    arr = np.array(data)
    t, u, y = arr[:, 0], arr[:, 1], arr[:, 2]
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.nonzero(dt <= 0)[0][0])
        raise InputError(
            f"{path}: time not strictly increasing at sample {k + 2} "
            f"(t={t[k + 1]:g} after {t[k]:g})"
        )
    if np.all(u == u[0]):
        raise InputError(f"{path}: input column {u_col} never changes: nothing to identify")
    return StepRecord(t=t, u=u, y=y)


def to_rest(rec: StepRecord) -> tuple[StepRecord, str | None]:
    """Subtract the initial command and rest output; a warning text when they were not zero."""
    u0, y0 = rest_offsets(rec.u, rec.y)
    span = float(np.max(np.abs(rec.y - y0))) or 1.0
    warning = None
    if u0 != 0.0 or abs(y0) > 0.01 * span:
        warning = (
            f"data not at rest at the start: subtracted initial command {u0:g} "
            f"and position {y0:g}"
        )
    return StepRecord(t=rec.t, u=rec.u - u0, y=rec.y - y0), warning
