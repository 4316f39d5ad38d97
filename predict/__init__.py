"""Prediction of the wearer's motion: AR(p) by Yule-Walker + BIC and stronger predictors.

    from predict import make_predictor, load_predictor, read_predictor, PREDICTORS

`Predictor` is the interface every method implements, `StreamingPredictor` the part of it
the closed loop uses. Names are imported from their modules on first use
(`clikit.lazy.lazy_exports`), so `import predict` loads none of the predictors.
"""

from clikit.lazy import lazy_exports

_HOMES = {
    "PREDICTORS": "predict.base",
    "LEARNED": "predict.base",
    "Predictor": "predict.base",
    "StreamingPredictor": "predict.base",
    "available_predictors": "predict.base",
    "load_predictor": "predict.base",
    "make_predictor": "predict.base",
    "GatedPredictor": "predict.gate",
    "ARFit": "predict.ar",
    "fit_ar": "predict.ar",
    "Motion": "predict.io",
    "read_motion": "predict.io",
    "read_predictor": "predict.io",
    "TABLE3": "predict.paper",
    "PAPER_RATE_HZ": "predict.paper",
    "simulate_table3": "predict.paper",
    "Trajectory": "predict.motion",
    "motion_from_spec": "predict.motion",
}
__all__ = sorted(_HOMES)
__getattr__, __dir__ = lazy_exports(__name__, _HOMES)
