"""Prediction of the wearer's motion: AR(p) by Yule-Walker + BIC and stronger predictors."""
