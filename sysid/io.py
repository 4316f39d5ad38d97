"""Reading and validating step-response CSV files (``t,u,y``; ``#`` comments allowed).

The file is read by the shared column reader (`clikit.read_columns`); every problem raises
`clikit.BadInput` with one line a user can act on, which the CLI turns into exit code 2.
``to_rest`` shifts a record that does not start at rest.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from clikit import InputFileError, check_magnitude, check_seconds, read_columns

MIN_SAMPLES = 20
MAX_ROWS = 1_000_000
"""Default row limit (`--max-rows`): a million rows identify in about 0.5 GB and 6 s; ten
million would need ~11 GB."""
MAX_ABS_VALUE = 1e6
"""Largest |u| or |y| accepted: joint angles in rad (even raw encoder ticks stay below)."""


@dataclass(frozen=True)
class StepRecord:
    """Time (s), commanded reference u and measured output y, as read from the file."""

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray


def read_step_csv(path, t_col: str = "t", u_col: str = "u", y_col: str = "y",
                  max_rows: int = MAX_ROWS) -> StepRecord:
    """Read and validate a step-response CSV; raises BadInput with a one-line reason."""
    table = read_columns(Path(path), (t_col, u_col, y_col), min_rows=MIN_SAMPLES,
                         max_rows=max_rows)
    t, u, y = table[t_col], table[u_col], table[y_col]
    check_seconds(table.path, t, t_col)
    for col, v in ((u_col, u), (y_col, y)):
        check_magnitude(table.path, v, col, MAX_ABS_VALUE, "rad")
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.nonzero(dt <= 0)[0][0])
        raise InputFileError(table.path, f"time not strictly increasing (t={t[k + 1]:g} after "
                                         f"{t[k]:g})", int(table.lines[k + 1]))
    if np.all(u == u[0]):
        raise InputFileError(table.path, f"input column {u_col} never changes: nothing to "
                                         "identify")
    return StepRecord(t=t, u=u, y=y)


def to_rest(rec: StepRecord) -> tuple[StepRecord, str | None]:
    """Subtract the initial command and rest output; a warning text when they were not zero."""
    from sysid.identification import rest_offsets  # the rest rule's home (loads SRIVC)

    u0, y0 = rest_offsets(rec.u, rec.y)
    span = float(np.max(np.abs(rec.y - y0))) or 1.0
    warning = None
    if u0 != 0.0 or abs(y0) > 0.01 * span:
        warning = (
            f"data not at rest at the start: subtracted initial command {u0:g} "
            f"and position {y0:g}"
        )
    return StepRecord(t=rec.t, u=rec.u - u0, y=rec.y - y0), warning
