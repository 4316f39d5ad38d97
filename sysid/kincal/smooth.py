"""A smooth residual field jointly identified with the geometry: an additive Fourier series in
the joint angles (per axis, per joint, orders 1..H; a gear's or a bearing's once- and
twice-per-revolution error seen in Cartesian space) fitted by ridge regression, alternated
with the calibration (backfitting, Hastie and Tibshirani 1990, Generalized Additive Models
§4.3: Gauss-Seidel on the joint least-squares problem), so the geometry no longer absorbs
part of the field and the field no longer fights the geometry."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from sysid.kincal.chain_fit import Calibration, FitOptions, calibrate
from sysid.kincal.data import PoseSet
from sysid.kincal.dh import RobotTable

ORDERS = 2
ROUNDS = 4
"""Backfitting passes: the field's change is below the tracker noise after three or four."""
ALPHAS = np.logspace(-3, 3, 13)
"""Ridge penalties tried by generalised cross-validation on the training residuals."""


def fourier_features(q: np.ndarray, orders: int = ORDERS) -> np.ndarray:
    """[sin(h q_j), cos(h q_j)] for h = 1..orders and every joint j: (N, 2 orders n)."""
    q = np.atleast_2d(q)
    return np.hstack([f(h * q) for h in range(1, orders + 1) for f in (np.sin, np.cos)])


@dataclass(frozen=True)
class SmoothField:
    """The fitted field: coefficients (F,3) mm, intercept (3,) mm and the orders."""

    coef: np.ndarray
    intercept: np.ndarray
    orders: int = ORDERS

    def predict(self, q: np.ndarray) -> np.ndarray:
        """Field value (N,3) mm at joint vectors q."""
        return fourier_features(q, self.orders) @ self.coef + self.intercept


def fit_field(q: np.ndarray, residual_mm: np.ndarray, orders: int = ORDERS) -> SmoothField:
    """Ridge regression of the residuals on the Fourier features, the penalty chosen by
    generalised (leave-one-out) cross-validation on these rows only."""
    from sklearn.linear_model import RidgeCV
    model = RidgeCV(alphas=ALPHAS).fit(fourier_features(q, orders), residual_mm)
    return SmoothField(np.asarray(model.coef_).T.copy(), np.asarray(model.intercept_), orders)


def backfit(table: RobotTable, poses: PoseSet, options: FitOptions = FitOptions(),
            orders: int = ORDERS, rounds: int = ROUNDS) -> tuple[Calibration, SmoothField]:
    """Calibration and smooth field fitted alternately on poses (the training set): each
    calibration sees the measurements minus the current field, each field the residual of the
    current calibration (outliers of the calibration left out). The measurement frame's
    registration is that of the first pass, kept fixed."""
    field = np.zeros_like(poses.xyz_mm)
    cal = None
    for _ in range(rounds):
        cal = calibrate(table, replace(poses, xyz_mm=poses.xyz_mm - field), options,
                        None if cal is None else cal.chain.base0)
        keep = np.setdiff1d(np.arange(len(poses)), cal.outliers)
        smooth = fit_field(poses.q[keep], poses.xyz_mm[keep] - cal.predict(poses.q[keep]),
                           orders)
        field = smooth.predict(poses.q)
    return cal, smooth
