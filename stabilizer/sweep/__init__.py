"""Grids of `stabilize` runs on Dask (`stabilize-sweep`): the grid's axes expanded into cells
(each one `stabilize` argument list), a cell run on a worker by the command itself, and the
resumable results table with its summary. (The arm's pose sweep is `stabilize --arm-sweep`,
stabilizer.arm.)

    from stabilizer.sweep import Axes, expand, sweep_results
"""

from clikit.lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "stabilizer.sweep.grid": ("Axes", "Cell", "expand"),
    "stabilizer.sweep.cell": ("CellOutcome", "run_cell"),
    "stabilizer.sweep.table": ("ResultsTable", "summarise"),
    "stabilizer.sweep.cli": ("dask_client", "run_cells", "sweep_results"),
})
