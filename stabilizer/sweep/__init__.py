"""Grids of `stabilize` runs on Dask (`stabilize-sweep`): the grid of cells, a cell run on a
worker, and the resumable results table with its summary."""
