"""Prediction of the wearer's motion: AR(p) by Yule-Walker + BIC and stronger predictors.

    from predict import make_predictor, load_predictor, PREDICTORS, Predictor

(`StreamingPredictor`: the part of `Predictor` the closed loop uses.)
"""

from predict.base import PREDICTORS, Predictor, StreamingPredictor, load_predictor, make_predictor

__all__ = ["PREDICTORS", "Predictor", "StreamingPredictor", "load_predictor", "make_predictor"]
