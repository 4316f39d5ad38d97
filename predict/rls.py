"""Online adaptive AR(p): recursive least squares with exponential forgetting, per coordinate.

Starts from the offline least-squares AR fit (order by BIC) with the matching covariance;
the forgetting factor lambda is chosen on the training series by replaying it and keeping
the lambda with the smallest k-step MAE. Cost per tick O(p^2) (the p x p covariance
update). Dropped frames are coasted on the offline model; k-step predictions use the
adapted coefficients.
"""

from __future__ import annotations

import numpy as np

from predict.ar import ARFit, fit_ar, lag_matrix
from predict.predictors import (
    AXES,
    FORMAT,
    anchored_deviations,
    arfit_from_dict,
    arfit_to_dict,
    level_window,
)
from predict.stream import Coasting, Level, dot

LAMBDAS = (0.95, 0.98, 0.99, 0.995, 0.999, 1.0)
P_TRACE_MAX = 1e12  # bound covariance wind-up when the signal stops exciting the model


class RLSPredictor(Coasting):
    """AR(p) on deviations from the level (`stream.Level`: the running mean, or the paper's
    first sample) with coefficients adapted online by RLS. The history holds absolute
    positions; deviations are taken from the current level when used."""

    name = "ar-rls"

    def __init__(self, max_order: int = 20, order: int | None = None, horizon: int = 2,
                 demean: bool = True, lam: float | None = None,
                 level_window: int = 1000) -> None:
        self.max_order = int(max_order)
        self.order = order
        self.horizon = int(horizon)
        self.demean = bool(demean)
        self.lam = lam
        self.level_window = int(level_window)
        self.rate_hz = 0.0
        self.mean = (0.0, 0.0)
        self.fits: dict[str, ARFit] = {}
        self.theta0: dict[str, np.ndarray] = {}
        self.R: dict[str, np.ndarray] = {}  # information matrix X'X / N of the training fit
        self.train_mae: dict[str, float] = {}

    def fit(self, series_xy_m: np.ndarray, rate_hz: float) -> RLSPredictor:
        xy = np.asarray(series_xy_m, float)
        self.rate_hz = float(rate_hz)
        self.mean, deviations = anchored_deviations(xy, self.demean, self.rate_hz)
        self.level_window = level_window(xy, self.rate_hz)
        for ax, dev in deviations.items():
            f = fit_ar(dev, self.max_order, "ols", self.order, demean=False,
                       ls_select=self.demean)
            self.fits[ax] = f
            self.theta0[ax] = f.coefs.copy()
            _, X = lag_matrix(dev, f.order, f.order)
            self.R[ax] = X.T @ X / max(len(X), 1)
        lams = (self.lam,) if self.lam is not None else LAMBDAS
        scores = []
        for lam in lams:
            self.lam = lam
            scores.append(self._replay_mae(xy))
        best = int(np.argmin([s[0] + s[1] for s in scores]))
        self.lam = lams[best]
        self.train_mae = {"x": scores[best][0], "y": scores[best][1]}
        self.reset()
        return self

    def _replay_mae(self, xy: np.ndarray) -> tuple[float, float]:
        k = self.horizon
        self.reset()
        preds = np.full_like(xy, np.nan)
        for t in range(len(xy)):
            self.update(t / self.rate_hz, xy[t])
            if self._h["x"]:
                preds[t] = self.predict(k)
        err = np.abs(preds[:-k] - xy[k:])
        burn = min(len(err) // 4, 2 * max(len(self.theta0[ax]) for ax in AXES))
        e = err[burn:]
        return float(np.nanmean(e[:, 0])), float(np.nanmean(e[:, 1]))

    def _P0(self, ax: str) -> np.ndarray:
        # P_0 = (X'X / N)^-1 / N_eff, N_eff = 1 / (1 - lambda) samples in the forgetting window
        n_eff = 1.0 / (1.0 - self.lam) if self.lam < 1 else max(self.fits[ax].n, 1)
        return np.linalg.pinv(self.R[ax]) / n_eff

    def reset(self) -> None:
        self._theta = {ax: self.theta0[ax].copy() for ax in self.theta0}
        self._theta0t = {ax: tuple(map(float, self.theta0[ax])) for ax in self.theta0}
        self._P = {ax: self._P0(ax) for ax in self.theta0} if self.lam is not None else {}
        self._h: dict[str, list[float]] = {ax: [] for ax in AXES}
        self._level = Level(self.demean, self.level_window)
        self._t_last: float | None = None
        self._gap = 0

    def _coast(self) -> None:
        # coast on the offline (stationary-checked) model: adapted coefficients are not
        # root-checked per tick, and a long recursion must not run on an unchecked model
        for i, ax in enumerate(AXES):
            h = self._h[ax]
            if h:
                lv = self._level.value[i]
                th = self._theta0t[ax]
                h.insert(0, lv + dot(th, h) - lv * sum(th))
                h.pop()
        self._gap += 1

    def update(self, t_s: float, xy_m) -> None:
        s = self._measured(t_s, xy_m)
        if s is None:
            return
        for i, ax in enumerate(AXES):
            lv = self._level.value[i]
            d = s[i] - lv
            h = self._h[ax]
            p = len(self._theta[ax])
            if not h or self._gap >= p:
                self._h[ax] = [s[i]] * p
                continue
            if self._gap == 0:  # adapt only on a regressor made of real measurements
                phi = np.asarray(h) - lv  # regressor: the last p deviations
                P, th = self._P[ax], self._theta[ax]
                Pphi = P @ phi
                # g = P phi / (lambda + phi' P phi)
                g = Pphi / (self.lam + phi @ Pphi)
                # theta <- theta + g (d - theta' phi)
                th += g * (d - th @ phi)
                # P <- (P - g phi' P) / lambda
                P -= np.outer(g, Pphi)
                P /= self.lam
                if np.trace(P) > P_TRACE_MAX:
                    self._P[ax] = self._P0(ax)
            h.insert(0, s[i])
            h.pop()
        self._gap = 0

    def predict(self, k: int) -> np.ndarray:
        if not self._h["x"]:
            raise RuntimeError("ar-rls: predict() before any measurement")
        out = []
        for i, ax in enumerate(AXES):
            th = self._theta[ax].tolist()
            lv = self._level.value[i]
            h = [v - lv for v in self._h[ax]]
            for _ in range(k):
                h.insert(0, dot(th, h))
                h.pop()
            out.append(lv + h[0])
        return np.array(out)

    def describe(self) -> dict:
        f = self.fits
        return {
            "order": {ax: f[ax].order for ax in AXES},
            "coefficients": {ax: [float(a) for a in self.theta0[ax]] for ax in AXES},
            "sigma2": {ax: f[ax].sigma2 for ax in AXES},
            "bic": {ax: [None if np.isnan(b) else float(b) for b in f[ax].bic] for ax in AXES},
            "stationary": {ax: f[ax].stationary for ax in AXES},
            "estimator": {ax: f"{f[ax].method} start, RLS" for ax in AXES},
            "max_root": {ax: f[ax].max_root for ax in AXES},
            "forgetting": self.lam,
            "mean": "estimated (running mean)" if self.demean else "paper (first sample, 0)",
        }

    def to_dict(self) -> dict:
        return {
            "format": FORMAT, "name": self.name, "rate_hz": self.rate_hz,
            "config": {"max_order": self.max_order, "order": self.order,
                       "horizon": self.horizon, "demean": self.demean, "lam": self.lam,
                       "level_window": self.level_window},
            "mean": list(self.mean),
            "fits": {ax: arfit_to_dict(self.fits[ax]) for ax in AXES},
            "R": {ax: self.R[ax].tolist() for ax in AXES},
        }

    @classmethod
    def from_dict(cls, d: dict) -> RLSPredictor:
        p = cls(**d["config"])
        p.rate_hz = d["rate_hz"]
        p.mean = tuple(d["mean"])
        p.fits = {ax: arfit_from_dict(d["fits"][ax]) for ax in AXES}
        p.theta0 = {ax: p.fits[ax].coefs.copy() for ax in AXES}
        p.R = {ax: np.asarray(d["R"][ax], float) for ax in AXES}
        p.reset()
        return p
