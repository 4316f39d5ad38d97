"""The application, the composition root: every `stabilize*` and `errmodel` command, the
experiment (runs, comparisons), the backends (simulator, replay, hardware), the report and
the plots. The only part of `stabilizer` that imports `sim`."""
