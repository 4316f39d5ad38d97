"""The application, the composition root: every `stabilize*` and `errmodel` command, one run
of the loop and its comparison against none and the oracle, the training data and the
recorded sessions of an experiment, the backends (simulator, replay, hardware) and their
options, the report and the plots. The only part of `stabilizer` that imports `sim`.

    from stabilizer.app import BackendOptions, RunSpec, Setup, run_spec

The commands are console scripts (pyproject.toml); their modules are `*_cli.py` here.
"""

from clikit.lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "stabilizer.app.backend_options": ("BackendOptions",),
    "stabilizer.app.backends": ("make_backend", "training_series"),
    "stabilizer.app.runs": ("load_models", "NONE_SPEC", "run_spec", "RunSpec", "ServoModels",
                            "Setup"),
    "stabilizer.app.compare": ("comparison", "run_all", "run_label", "run_specs"),
    "stabilizer.app.recorded": ("evaluate_session", "Replay", "track"),
    "stabilizer.app.training": ("prepare",),
    "stabilizer.app.plots": ("plot_runs",),
})
