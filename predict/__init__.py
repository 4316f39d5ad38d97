"""Prediction of the wearer's motion: AR(p) by Yule-Walker + BIC and stronger predictors.

    from predict import make_predictor, load_predictor, read_predictor, PREDICTORS

`Predictor` is the interface every method implements, `StreamingPredictor` the part of it
the closed loop uses. Names are imported from their modules on first use
(`clikit.lazy.lazy_exports`), so `import predict` loads none of the predictors.
"""

from clikit.lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "predict.base": ("available_predictors", "LEARNED", "load_predictor", "make_predictor",
                     "Predictor", "PREDICTORS", "StreamingPredictor"),
    "predict.gate": ("GatedPredictor",),
    "predict.ar": ("ARFit", "fit_ar"),
    "predict.io": ("Motion", "read_motion", "read_predictor"),
    "predict.paper": ("PAPER_RATE_HZ", "simulate_table3", "TABLE3"),
    "predict.motion": ("motion_from_spec", "Trajectory"),
})
