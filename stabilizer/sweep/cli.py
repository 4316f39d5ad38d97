"""`stabilize-sweep`: a grid of `stabilize` runs as independent tasks on Dask distributed (a
LocalCluster of --workers processes, or the cluster of --scheduler ADDRESS), the results a
tidy CSV table appended as cells finish (--resume continues an interrupted grid), the
summary (best configuration per source, spread over seeds) and a plot.

A cell is a `stabilize` argument list, and a worker runs it through the `stabilize` command
itself (stabilizer.sweep.cell): its row holds exactly what `stabilize ARGV --json` prints.
Dask retries a cell that crashed (--retries) and re-runs the cells of a lost worker.

Exit codes (clikit): 0 ok, 2 bad grid or options (one line on stderr) or cells that
`stabilize` refused, 3 cells that failed their checks or were lost past the retries (the
others are in the table; --resume runs those again), 130 interrupted (the finished cells
stay in the table).
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import click

import clikit
import stabilizer.sweep.grid as grid
from clikit import BadInput, FailedCheck
from stabilizer.sweep.cell import CellOutcome, run_cell
from stabilizer.sweep.table import (
    ResultsTable,
    plot_summary,
    rows_of,
    summarise,
    summary_json,
    summary_text,
)

CONNECT_TIMEOUT_S = 30.0
"""How long --scheduler waits to connect and for a first worker to join."""


@contextlib.contextmanager
def dask_client(workers: int | None, scheduler: str | None) -> Iterator:
    """A Dask client: of the cluster at `scheduler`, or of a LocalCluster of `workers`
    processes with one thread each (a cell holds the GIL; run_cell runs one at a time per
    process)."""
    from distributed import Client, LocalCluster

    if scheduler is None:
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
                Client(cluster) as client:
            yield client
        return
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise BadInput(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    with client:
        try:
            client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
        except TimeoutError:
            raise BadInput(f"--scheduler {scheduler}: no worker joined in "
                           f"{CONNECT_TIMEOUT_S:g} s") from None
        yield client


@dataclass
class SweepRun:
    """What one pass over the grid did: the finished outcomes by cell key (this pass's), the
    failed cells with their one-line reasons and exit codes, and its wall time (s)."""

    outcomes: dict[str, CellOutcome] = field(default_factory=dict)
    failed: list[tuple[grid.Cell, str, int]] = field(default_factory=list)
    wall_s: float = 0.0


def run_cells(cells: Sequence[grid.Cell], client, retries: int = 2,
              table: ResultsTable | None = None,
              on_finished: Callable[[grid.Cell, CellOutcome], None] | None = None) -> SweepRun:
    """Run every cell not yet in `table` as one Dask task each; each finished cell is
    appended to the table (when given) as soon as it arrives, so an interruption loses none."""
    from distributed import as_completed

    todo = [c for c in cells if table is None or not table.done(c)]
    run = SweepRun()
    start = time.perf_counter()
    futures = {client.submit(run_cell, c.argv, key=f"stabilize-{c.key}", retries=retries,
                             pure=False): c for c in todo}
    bar = clikit.progress_bar(len(todo), "cells", "cell")
    try:
        for future in as_completed(futures):
            cell = futures[future]
            try:
                outcome = future.result()
            except Exception as exc:  # noqa: BLE001 - a crash past the retries, a lost worker
                run.failed.append((cell, f"{exc.__class__.__name__}: {exc}",
                                   clikit.EXIT_FAILED_CHECK))
            else:
                if outcome.exit_code == clikit.EXIT_OK:
                    if table is not None:
                        table.append(cell, outcome)
                    run.outcomes[cell.key] = outcome
                else:
                    run.failed.append((cell, outcome.error, outcome.exit_code))
                if on_finished is not None:
                    on_finished(cell, outcome)
            future.release()
            bar.update()
    finally:
        bar.close()
        client.cancel(list(futures))
    run.wall_s = time.perf_counter() - start
    return run


def sweep_results(cells: Sequence[grid.Cell], workers: int | None = None,
                  scheduler: str | None = None, retries: int = 2) -> dict[str, dict]:
    """The `stabilize --json` object of every cell by cell key (no table): the benchmarks'
    grids. Any failed cell raises FailedCheck."""
    with dask_client(workers, scheduler) as client:
        run = run_cells(cells, client, retries)
    if run.failed:
        cell, message, _ = run.failed[0]
        raise FailedCheck(f"{len(run.failed)} cell(s) failed; first `{cell.command}`: {message}")
    return {k: o.result for k, o in run.outcomes.items()}


def read_axes(grid_path: Path | None, flags: dict, extra: Sequence[str]) -> grid.Axes:
    """The axes of the TOML file (if any), each replaced by its flags when given."""
    axes = grid.read_toml(grid_path) if grid_path is not None else grid.Axes()
    for axis in grid.AXES:
        if flags[axis]:
            axes.values[axis] = grid.axis_values(axis, flags[axis])
    axes.extra = [*axes.extra, *extra]
    return axes


def _where(client, scheduler: str | None) -> str:
    n = len(client.scheduler_info().get("workers", {}))
    return (f"cluster {scheduler}, {n} workers" if scheduler is not None
            else f"local cluster, {n} worker processes")


def _finish(cells, table: ResultsTable, run: SweepRun, done_before: int, header: str,
            plot_path: Path | None, as_json: bool) -> int:
    rows = rows_of(table, cells)
    summary = summarise(rows)
    if plot_path is not None and rows:
        plot_summary(summary, plot_path, header)
    if as_json:
        import json
        click.echo(json.dumps({"cells": len(cells), "ran": len(run.outcomes),
                               "already_done": done_before,
                               "failed": len(run.failed), "wall_s": run.wall_s,
                               "table": str(table.path), "summary": summary_json(summary)}))
    else:
        click.echo(header + ("\n" + summary_text(summary) if rows else ""))
    if run.failed:
        cell, message, code = run.failed[0]
        text = (f"{len(run.failed)} of {len(cells)} cells failed (not in the table; --resume "
                f"runs them again); first `{cell.command}`: {message}")
        if any(c == clikit.EXIT_BAD_INPUT for _, _, c in run.failed):
            raise BadInput(text)
        raise FailedCheck(text)
    return 0


def run(o: dict) -> int:
    """The command's body over its options."""
    if o["resume"] and o["force"]:
        raise BadInput("--resume continues the table, --force replaces it: choose one")
    if o["scheduler"] is not None and o["workers"] is not None:
        raise BadInput("--workers sizes the local cluster; with --scheduler the cluster's "
                       "workers run the cells")
    clikit.check_output(o["out"], o["force"] or o["resume"], "--out")
    # the plot is drawn from the table: resuming the table redraws it
    clikit.check_output(o["plot_path"], o["force"] or o["resume"], "--plot")
    cells = grid.expand(read_axes(o["grid_path"], o, o["stabilize_args"]))
    table = ResultsTable(o["out"], resume=o["resume"]) if not o["dry_run"] else None
    if o["dry_run"]:
        done = ResultsTable(o["out"], resume=True) if o["out"].exists() else None
        for c in cells:
            mark = "done" if done is not None and done.done(c) else "todo"
            click.echo(f"{mark} stabilize {c.command}")
        return 0
    workers = o["workers"] or (None if o["scheduler"] else os.cpu_count() or 1)
    done_before = sum(table.done(c) for c in cells)
    if done_before == len(cells):  # nothing to run: no cluster to start
        where, result = "nothing to run", SweepRun()
    else:
        with dask_client(workers, o["scheduler"]) as client:
            where = _where(client, o["scheduler"])
            result = run_cells(cells, client, o["retries"], table)
    header = (f"stabilize-sweep: {len(cells)} cells ({len(result.outcomes)} run, {done_before} "
              f"already in {o['out']}), {where}, {result.wall_s:.1f} s")
    return _finish(cells, table, result, done_before, header, o["plot_path"], o["as_json"])


def _axis(name: str, help_text: str, metavar: str):
    return click.option(f"--{name}", name, multiple=True, metavar=metavar, help=help_text)


@click.command(context_settings=clikit.CONTEXT_SETTINGS, epilog=clikit.epilog("stabilize-sweep"))
@click.option("--grid", "grid_path", type=click.Path(dir_okay=False, path_type=Path),
              help="TOML file of the axes (keys: " + ", ".join(grid.AXES) + ", and args: the "
                   "fixed stabilize arguments); a flag given replaces its axis")
@_axis("predictors", "predictors (repeat or comma-separate; stabilize --predict)", "P[,P..]")
@_axis("horizons", "horizons: K, K_PAN,K_EXT or auto (repeat or space-separate)", "H")
@_axis("controllers", "controllers: ik (plain goals), preview, mpc (repeat or comma-separate)",
       "C[,C..]")
@_axis("cameras", "cameras: render, ideal (repeat or comma-separate)", "CAM[,CAM..]")
@_axis("seeds", "seeds: integers or ranges A-B (repeat or comma-separate)", "S[,A-B..]")
@_axis("motions", "disturbances: ar11 or motion files (repeat or comma-separate)", "M[,M..]")
@_axis("replays", "recorded sessions to replay (repeat or comma-separate); with --motions, "
       "the source axis holds both", "SESSION")
@_axis("durations", "run lengths in seconds (repeat or comma-separate)", "SECONDS")
@click.option("-o", "--out", type=click.Path(path_type=Path), required=True,
              help="results table (CSV), one row per finished cell, appended as they finish")
@click.option("--workers", type=clikit.POSITIVE_INT, default=None,
              help="local cluster: worker processes, one thread each  [default: the cores]")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="run on the Dask cluster of this scheduler (tcp://HOST:PORT; started with "
                   "`dask scheduler`, workers with `dask worker ADDRESS --nthreads 1`)")
@click.option("--retries", type=clikit.NON_NEGATIVE_INT, default=2, show_default=True,
              help="Dask retries of a cell that crashed")
@click.option("--resume", is_flag=True,
              help="continue the table: run only the cells it does not hold")
@click.option("--plot", "plot_path", type=click.Path(path_type=Path),
              help="PNG: per source, the best configurations with the spread over seeds "
                   "(redrawn by --resume)")
@click.option("--dry-run", is_flag=True, help="list the cells (todo/done) and run none")
@clikit.force_option
@clikit.json_option
@click.argument("stabilize_args", nargs=-1, type=click.UNPROCESSED, metavar="[-- ARGS]")
def command(**o):
    """Run a grid of `stabilize` configurations on Dask; ARGS after `--` go to every cell."""
    return run(o)


def main(argv=None) -> int:
    """Console entry point under the CLI contract (clikit.run)."""
    return clikit.run(command, argv, "stabilize-sweep")


if __name__ == "__main__":
    sys.exit(main())
