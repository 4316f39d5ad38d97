"""The application, the composition root: every `stabilize*` and `errmodel` command, one run
of the loop and its comparison against none and the oracle, the training data and the
recorded sessions of an experiment, the backends (simulator, replay, hardware) and their
options, the report and the plots. The only part of `stabilizer` that imports `sim`.

    from stabilizer.app import BackendOptions, RunSpec, Setup, run_spec

The commands are console scripts (pyproject.toml); their modules are `*_cli.py` here.
"""

from clikit.lazy import lazy_exports

_HOMES = {
    "BackendOptions": "stabilizer.app.backend_options",
    "make_backend": "stabilizer.app.backends",
    "training_series": "stabilizer.app.backends",
    "NONE_SPEC": "stabilizer.app.runs",
    "RunSpec": "stabilizer.app.runs",
    "ServoModels": "stabilizer.app.runs",
    "Setup": "stabilizer.app.runs",
    "load_models": "stabilizer.app.runs",
    "run_spec": "stabilizer.app.runs",
    "comparison": "stabilizer.app.compare",
    "run_all": "stabilizer.app.compare",
    "run_label": "stabilizer.app.compare",
    "run_specs": "stabilizer.app.compare",
    "Replay": "stabilizer.app.recorded",
    "evaluate_session": "stabilizer.app.recorded",
    "track": "stabilizer.app.recorded",
    "prepare": "stabilizer.app.training",
    "plot_runs": "stabilizer.app.plots",
}
__all__ = sorted(_HOMES)
__getattr__, __dir__ = lazy_exports(__name__, _HOMES)
