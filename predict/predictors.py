"""Hold and the linear AR-family predictors (ar, ar-burg, ar-ols, ar-diff, direct).

Every AR-family model is, for each coordinate, a linear k-step rule on the last m positions
(deviations from an anchor): x_{t+k|t} = w_k . [x_t, ..., x_{t-m+1}]. The weights are computed
once per k (companion-matrix power), so a tick costs O(m): push into the history, one dot
product. A dropped frame is coasted on the 1-step rule; when measurements resume after a gap
longer than the model's memory the history is re-initialised at the new measurement.
"""

from __future__ import annotations

import numpy as np

from predict.ar import (
    ARFit,
    bic,
    diff_to_levels,
    fit_ar,
    kstep_weights,
    max_root_modulus,
    nested_lstsq,
)
from predict.stream import Coasting, dot, sample_xy

FORMAT = "predict/1"
AXES = ("x", "y")


def anchored_deviations(series_xy_m: np.ndarray, demean: bool
                        ) -> tuple[tuple[float, float], dict[str, np.ndarray]]:
    """The fit prologue shared by the AR-family predictors: the anchor (m; the mean of the
    complete rows, or the first complete row) and each axis's deviation from it, NaN on
    every row that misses a coordinate."""
    xy = np.asarray(series_xy_m, float)
    valid = ~np.isnan(xy).any(axis=1)
    if not valid.any():
        raise ValueError("no valid samples to fit")
    anchor = np.nanmean(xy[valid], axis=0) if demean else xy[valid][0]
    deviations = {}
    for i, ax in enumerate(AXES):
        dev = xy[:, i] - anchor[i]
        dev[~valid] = np.nan
        deviations[ax] = dev
    return (float(anchor[0]), float(anchor[1])), deviations


def arfit_to_dict(f: ARFit) -> dict:
    """An ARFit as JSON-serialisable values (the `fits` entries of a predictor file)."""
    return {
        "method": f.method, "order": f.order, "coefs": [float(a) for a in f.coefs],
        "sigma2": f.sigma2, "bic": [None if np.isnan(b) else float(b) for b in f.bic],
        "max_root": f.max_root, "n": f.n, "requested": f.requested,
        "fallback_reason": f.fallback_reason,
    }


def arfit_from_dict(d: dict) -> ARFit:
    """Inverse of arfit_to_dict."""
    return ARFit(
        method=d["method"], order=d["order"], coefs=np.asarray(d["coefs"], float),
        sigma2=d["sigma2"], bic=np.array([np.nan if b is None else b for b in d["bic"]]),
        max_root=d["max_root"], n=d["n"], requested=d["requested"],
        fallback_reason=d["fallback_reason"],
    )


class HoldPredictor:
    """No prediction: the last measured position, at every horizon (the baseline)."""

    name = "hold"

    def __init__(self) -> None:
        self.rate_hz = 0.0
        self.reset()

    def fit(self, series_xy_m: np.ndarray, rate_hz: float) -> HoldPredictor:
        self.rate_hz = float(rate_hz)
        return self

    def reset(self) -> None:
        self._last: tuple[float, float] | None = None

    def update(self, t_s: float, xy_m) -> None:
        s = sample_xy(xy_m)
        if s is not None:
            self._last = s

    def predict(self, k: int) -> np.ndarray:
        if self._last is None:
            raise RuntimeError("hold: predict() before any measurement")
        return np.array(self._last)

    def describe(self) -> dict:
        return {"order": {"x": 0, "y": 0}, "coefficients": {"x": [], "y": []},
                "sigma2": None, "bic": None, "stationary": None}

    def to_dict(self) -> dict:
        return {"format": FORMAT, "name": self.name, "rate_hz": self.rate_hz}

    @classmethod
    def from_dict(cls, d: dict) -> HoldPredictor:
        p = cls()
        p.rate_hz = d.get("rate_hz", 0.0)
        return p


class LinearPredictor(Coasting):
    """AR-family predictor over per-coordinate linear k-step rules on recent positions.

    kind: ar (Yule-Walker, the paper's), ar-burg, ar-ols, ar-diff (AR on first differences,
    Burg), direct (least-squares regression of x_{t+h} - x_t on past differences, for one
    fixed horizon h). demean: anchor the deviations at the training mean instead of at the
    first sample after reset (the paper: deviations from the initial position, no constant).
    """

    KINDS = {"ar": "yw", "ar-burg": "burg", "ar-ols": "ols", "ar-diff": "burg", "direct": None}

    def __init__(self, kind: str = "ar", max_order: int = 20, order: int | None = None,
                 demean: bool = False, horizon: int = 2, adjusted: bool = False) -> None:
        if kind not in self.KINDS:
            raise ValueError(f"unknown linear predictor {kind!r}")
        self.name = kind
        self.max_order = int(max_order)
        self.order = order
        self.demean = bool(demean)
        self.horizon = int(horizon)
        self.adjusted = bool(adjusted)
        self.rate_hz = 0.0
        self.fits: dict[str, ARFit] = {}
        self.levels: dict[str, np.ndarray] = {}  # 1-step levels coefficients per axis
        self.direct_w: dict[str, dict[int, np.ndarray]] = {}
        self.mean = (0.0, 0.0)
        self._w: dict[int, tuple[tuple[float, ...], tuple[float, ...]]] = {}
        self.reset()

    # --- fitting ---------------------------------------------------------------------------
    def fit(self, series_xy_m: np.ndarray, rate_hz: float) -> LinearPredictor:
        self.rate_hz = float(rate_hz)
        self.mean, deviations = anchored_deviations(series_xy_m, self.demean)
        for ax, dev in deviations.items():
            if self.name == "direct":
                w1, f1 = direct_fit(dev, 1, self.max_order, self.order)
                wh, f = direct_fit(dev, self.horizon, self.max_order, self.order)
                f.max_root = f1.max_root  # coasting recurses the 1-step rule
                self.direct_w[ax] = {1: w1, self.horizon: wh}
                self.fits[ax] = f
                self.levels[ax] = w1
            elif self.name == "ar-diff":
                f = fit_ar(np.diff(dev), self.max_order, "burg", self.order)
                self.fits[ax] = f
                self.levels[ax] = diff_to_levels(f.coefs)
            else:
                f = fit_ar(dev, self.max_order, self.KINDS[self.name], self.order, self.adjusted)
                self.fits[ax] = f
                self.levels[ax] = f.coefs.copy()
        self._w = {}
        self.reset()
        return self

    def weights(self, k: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """k-step weights per axis (cached)."""
        if k not in self._w:
            if not self.levels:
                raise RuntimeError(f"{self.name}: predict() before fit()")
            if self.name == "direct":
                if k not in self.direct_w["x"] or (k != self.horizon and k != 1):
                    raise ValueError(
                        f"direct predictor was fitted for horizon {self.horizon}, not {k}; "
                        f"refit with horizon={k}")
                ws = [self.direct_w[ax][k] for ax in AXES]
            else:
                ws = [kstep_weights(self.levels[ax], k) for ax in AXES]
            self._w[k] = (tuple(map(float, ws[0])), tuple(map(float, ws[1])))
        return self._w[k]

    @property
    def memory(self) -> int:
        return max(1, max(len(self.levels[ax]) for ax in AXES)) if self.levels else 1

    # --- streaming -------------------------------------------------------------------------
    def reset(self) -> None:
        self._hx: list[float] = []
        self._hy: list[float] = []
        self._anchor: tuple[float, float] | None = self.mean if self.demean else None
        self._t_last: float | None = None
        self._gap = 0

    def _push(self, dx: float, dy: float) -> None:
        hx, hy = self._hx, self._hy
        hx.insert(0, dx)
        hx.pop()
        hy.insert(0, dy)
        hy.pop()

    def _coast(self) -> None:
        if self._hx:
            wx, wy = self.weights(1)
            self._push(dot(wx, self._hx), dot(wy, self._hy))
            self._gap += 1

    def update(self, t_s: float, xy_m) -> None:
        s = self._measured(t_s, xy_m)
        if s is None:
            return
        dx, dy = s[0] - self._anchor[0], s[1] - self._anchor[1]
        if not self._hx or self._gap >= self.memory:
            m = self.memory
            self._hx = [dx] * m
            self._hy = [dy] * m
        else:
            self._push(dx, dy)
        self._gap = 0

    def predict(self, k: int) -> np.ndarray:
        wx, wy = self.weights(k)
        if not self._hx:
            raise RuntimeError(f"{self.name}: predict() before any measurement")
        ax, ay = self._anchor
        return np.array((ax + dot(wx, self._hx), ay + dot(wy, self._hy)))

    # --- reporting / persistence -----------------------------------------------------------
    def describe(self) -> dict:
        f = self.fits
        out = {
            "order": {ax: f[ax].order for ax in AXES},
            "coefficients": {ax: [float(a) for a in f[ax].coefs] for ax in AXES},
            "sigma2": {ax: f[ax].sigma2 for ax in AXES},
            "bic": {ax: [None if np.isnan(b) else float(b) for b in f[ax].bic] for ax in AXES},
            "stationary": {ax: f[ax].stationary for ax in AXES},
            "max_root": {ax: f[ax].max_root for ax in AXES},
            "estimator": {ax: f[ax].method for ax in AXES},
            "fallback": {ax: f[ax].fallback_reason for ax in AXES},
        }
        if self.name in ("ar-diff", "direct"):
            # differences are integrated: the levels model has a unit root by construction
            out["model_of"] = "first differences" if self.name == "ar-diff" else (
                f"x(t+{self.horizon}) - x(t) on past differences")
        return out

    def to_dict(self) -> dict:
        return {
            "format": FORMAT, "name": self.name, "rate_hz": self.rate_hz,
            "config": {"max_order": self.max_order, "order": self.order, "demean": self.demean,
                       "horizon": self.horizon, "adjusted": self.adjusted},
            "mean": list(self.mean),
            "fits": {ax: arfit_to_dict(self.fits[ax]) for ax in AXES},
            "levels": {ax: [float(a) for a in self.levels[ax]] for ax in AXES},
            "direct": {ax: {str(k): [float(a) for a in w] for k, w in self.direct_w[ax].items()}
                       for ax in self.direct_w},
        }

    @classmethod
    def from_coefs(cls, coefs_x, coefs_y, rate_hz: float, sigma2=(np.nan, np.nan)
                   ) -> LinearPredictor:
        """A fixed, known AR model (e.g. the paper's Table 3) as an `ar` predictor."""
        p = cls("ar", order=max(len(coefs_x), len(coefs_y)))
        p.rate_hz = float(rate_hz)
        for ax, a, s2 in zip(AXES, (coefs_x, coefs_y), sigma2, strict=True):
            a = np.asarray(a, float)
            p.levels[ax] = a
            p.fits[ax] = ARFit(method="given", order=len(a), coefs=a, sigma2=float(s2),
                               bic=np.full(len(a), np.nan), max_root=max_root_modulus(a), n=0,
                               requested="given")
        p.reset()
        return p

    @classmethod
    def from_dict(cls, d: dict) -> LinearPredictor:
        p = cls(d["name"], **d["config"])
        p.rate_hz = d["rate_hz"]
        p.mean = tuple(d["mean"])
        p.fits = {ax: arfit_from_dict(d["fits"][ax]) for ax in AXES}
        p.levels = {ax: np.asarray(d["levels"][ax], float) for ax in AXES}
        p.direct_w = {ax: {int(k): np.asarray(w, float) for k, w in v.items()}
                      for ax, v in d.get("direct", {}).items()}
        p.reset()
        return p


def direct_fit(dev: np.ndarray, h: int, p_max: int, order: int | None) -> tuple[np.ndarray, ARFit]:
    """Direct h-step least squares: x_{t+h} - x_t = sum_j b_j (x_{t-j+1} - x_{t-j}) + e.

    Order q by BIC over 1..p_max on a common sample; returns the levels weights on
    [x_t..x_{t-q}] and the fit record (coefs = b, sigma2 = residual variance of the h-step,
    max_root = stability of b read as an AR on differences, meaningful for h = 1).
    """
    d = np.diff(dev)  # d[t-1] = x_t - x_{t-1}
    n = len(d)
    # rows: t index into d (d[t] = x_{t+1} - x_t); target sum d[t+1 .. t+h]
    csum = np.concatenate([[0.0], np.cumsum(np.nan_to_num(d))])
    nan_c = np.concatenate([[0], np.cumsum(np.isnan(d))])
    start = p_max - 1
    ts = np.arange(start, n - h)
    target = csum[ts + h + 1] - csum[ts + 1]
    target[(nan_c[ts + h + 1] - nan_c[ts + 1]) > 0] = np.nan
    X = np.column_stack([d[ts - j] for j in range(p_max)])
    ok = ~np.isnan(target) & ~np.isnan(X).any(axis=1)
    y, X = target[ok], X[ok]
    n_eff = len(y)
    if n_eff <= p_max + 1:
        raise ValueError(f"too few samples for direct regression of order {p_max}")
    coefs, s2 = nested_lstsq(y, X)
    table = bic(s2, n_eff)
    q = order if order is not None else int(np.nanargmin(table)) + 1
    b = coefs[q - 1]
    w = np.zeros(q + 1)
    w[0] = 1.0
    w[:q] += b
    w[1:] -= b
    f = ARFit(method="ols", order=q, coefs=np.asarray(b, float), sigma2=float(s2[q]), bic=table,
              max_root=max_root_modulus(b), n=n_eff, requested="direct")
    return w, f

