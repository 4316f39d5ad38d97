"""One cell of a grid of runs (`stabilize-sweep`) on a Dask worker: `stabilize ARGV --json`
run in the worker's process, by the command itself (stabilizer.app.stabilize_cli under
clikit.run: the same parsing, checks, experiment and JSON text as the console script), so a
cell's result is, by construction, what running the cell alone prints.
"""

from __future__ import annotations

import contextlib
import io
import json
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass

import clikit

_STDIO = threading.Lock()
"""The command writes to sys.stdout / sys.stderr, which are per process: one cell at a time
per worker process (run workers with one thread each: `dask worker --nthreads 1`)."""


class CellCrashed(RuntimeError):
    """`stabilize` stopped on an internal error (exit 1): raised so that Dask retries it."""


@dataclass(frozen=True)
class CellOutcome:
    """What one cell's `stabilize --json` gave: its exit code, its JSON object (exit 0), its
    one-line error (otherwise), and the wall time of the run on the worker (s)."""

    exit_code: int
    result: dict | None
    error: str
    wall_s: float
    worker: str = ""


def _worker_address() -> str:
    try:
        from distributed import get_worker
        return get_worker().address
    except (ImportError, ValueError):  # not on a Dask worker (a local call)
        return ""


def run_cell(argv: Sequence[str]) -> CellOutcome:
    """`stabilize ARGV --json` in this process: exit 0 gives the JSON object; 2 and 3 (bad
    input, failed checks: the same on every retry) their one-line message; any other exit (1,
    a bug or a lost resource) raises CellCrashed, for Dask's retries."""
    # a worker imports the command, and with its first run the experiment, once per process
    from stabilizer.app.stabilize_cli import main

    out, err = io.StringIO(), io.StringIO()
    start = time.perf_counter()
    with _STDIO, contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([*argv, "--json"])
    wall_s = time.perf_counter() - start
    message = " ".join(err.getvalue().strip().splitlines()[-1:])
    if code not in (clikit.EXIT_OK, clikit.EXIT_BAD_INPUT, clikit.EXIT_FAILED_CHECK):
        raise CellCrashed(f"exit {code}: {message}")
    result = json.loads(out.getvalue()) if code == clikit.EXIT_OK else None
    return CellOutcome(code, result, "" if result is not None else message, wall_s,
                       _worker_address())
