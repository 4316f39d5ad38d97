"""Grids of `stabilize` runs on Dask (`stabilize-sweep`): the grid's axes expanded into cells
(each one `stabilize` argument list), a cell run on a worker by the command itself, and the
resumable results table with its summary. (The arm's pose sweep is `stabilize --arm-sweep`,
stabilizer.arm.)

    from stabilizer.sweep import Axes, expand, sweep_results
"""

from clikit.lazy import lazy_exports

_HOMES = {
    "Axes": "stabilizer.sweep.grid",
    "Cell": "stabilizer.sweep.grid",
    "expand": "stabilizer.sweep.grid",
    "CellOutcome": "stabilizer.sweep.cell",
    "run_cell": "stabilizer.sweep.cell",
    "ResultsTable": "stabilizer.sweep.table",
    "summarise": "stabilizer.sweep.table",
    "dask_client": "stabilizer.sweep.cli",
    "run_cells": "stabilizer.sweep.cli",
    "sweep_results": "stabilizer.sweep.cli",
}
__all__ = sorted(_HOMES)
__getattr__, __dir__ = lazy_exports(__name__, _HOMES)
