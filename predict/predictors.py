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
    PER_ORDER,
    ARFit,
    TooLittleData,
    bic,
    diff_to_levels,
    fit_ar,
    kstep_weights,
    max_root_modulus,
    nested_lstsq,
    pieces,
)
from predict.stream import Coasting, Level, dot, pause_frames, sample_xy

FORMAT = "predict/1"
AXES = ("x", "y")


def anchored_deviations(series_xy_m: np.ndarray, demean: bool, rate_hz: float | None = None
                        ) -> tuple[tuple[float, float], dict[str, np.ndarray]]:
    """The fit prologue shared by the AR-family predictors: the anchor (m; the mean of the
    complete rows, or the first complete row) and each axis's deviation, NaN on every row
    that misses a coordinate. demean with rate_hz: each piece between pauses
    (`stream.pause_frames`; recordings are concatenated with longer separators) is taken
    from its own mean, as the streaming `Level` restarts after a pause."""
    xy = np.asarray(series_xy_m, float)
    valid = ~np.isnan(xy).any(axis=1)
    if not valid.any():
        raise ValueError("no valid samples to fit")
    anchor = np.nanmean(xy[valid], axis=0) if demean else xy[valid][0]
    deviations = {}
    for i, ax in enumerate(AXES):
        dev = xy[:, i] - anchor[i]
        dev[~valid] = np.nan
        if demean and rate_hz:
            for sl in pieces(valid, pause_frames(rate_hz)):
                dev[sl] -= np.nanmean(dev[sl])
        deviations[ax] = dev
    return (float(anchor[0]), float(anchor[1])), deviations


def level_window(series_xy_m: np.ndarray, rate_hz: float) -> int:
    """Samples in the longest piece between pauses: how many the training means averaged."""
    valid = ~np.isnan(np.asarray(series_xy_m, float)).any(axis=1)
    return max((int(valid[sl].sum()) for sl in pieces(valid, pause_frames(rate_hz))),
               default=1)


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
    fixed horizon h). demean (default): the model is of deviations from the mean, estimated
    per piece in training and streamed as a running mean (`stream.Level`); False: the paper's
    literal convention, deviations from the first sample after reset, constant 0.
    The history holds absolute positions: x_{t+k|t} = L + w_k . (h - L) with L the level.
    """

    KINDS = {"ar": "yw", "ar-burg": "burg", "ar-ols": "ols", "ar-diff": "burg", "direct": None}

    def __init__(self, kind: str = "ar", max_order: int = 20, order: int | None = None,
                 demean: bool = True, horizon: int = 2, adjusted: bool = False,
                 level_window: int = 1000) -> None:
        if kind not in self.KINDS:
            raise ValueError(f"unknown linear predictor {kind!r}")
        self.name = kind
        self.max_order = int(max_order)
        self.order = order
        self.demean = bool(demean)
        self.horizon = int(horizon)
        self.adjusted = bool(adjusted)
        self.level_window = int(level_window)
        self.rate_hz = 0.0
        self.fits: dict[str, ARFit] = {}
        self.levels: dict[str, np.ndarray] = {}  # 1-step levels coefficients per axis
        self.direct_w: dict[str, dict[int, np.ndarray]] = {}
        self.mean = (0.0, 0.0)
        self._w: dict[int, tuple[tuple[float, ...], tuple[float, ...], float, float]] = {}
        self.reset()

    # --- fitting ---------------------------------------------------------------------------
    def fit(self, series_xy_m: np.ndarray, rate_hz: float) -> LinearPredictor:
        self.rate_hz = float(rate_hz)
        self.mean, deviations = anchored_deviations(series_xy_m, self.demean, self.rate_hz)
        self.level_window = level_window(series_xy_m, self.rate_hz)
        for ax, dev in deviations.items():
            if self.name == "direct":
                # differences remove the level: a mean would be a drift term, kept at 0
                w1, f1 = direct_fit(dev, 1, self.max_order, self.order)
                wh, f = direct_fit(dev, self.horizon, self.max_order, self.order)
                f.max_root = f1.max_root  # coasting recurses the 1-step rule
                self.direct_w[ax] = {1: w1, self.horizon: wh}
                self.fits[ax] = f
                self.levels[ax] = w1
            elif self.name == "ar-diff":
                f = fit_ar(np.diff(dev), self.max_order, "burg", self.order, demean=False,
                           ls_select=self.demean)
                self.fits[ax] = f
                self.levels[ax] = diff_to_levels(f.coefs)
            else:
                # deviations are already demeaned per piece (or paper: from the first sample)
                f = fit_ar(dev, self.max_order, self.KINDS[self.name], self.order, self.adjusted,
                           demean=False, ls_select=self.demean)
                self.fits[ax] = f
                self.levels[ax] = f.coefs.copy()
        self._w = {}
        self.reset()
        return self

    def weights(self, k: int) -> tuple[tuple[float, ...], tuple[float, ...], float, float]:
        """k-step weights per axis and 1 - their sums (the level's share), cached."""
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
            self._w[k] = (tuple(map(float, ws[0])), tuple(map(float, ws[1])),
                          1.0 - float(np.sum(ws[0])), 1.0 - float(np.sum(ws[1])))
        return self._w[k]

    @property
    def memory(self) -> int:
        return max(1, max(len(self.levels[ax]) for ax in AXES)) if self.levels else 1

    # --- streaming -------------------------------------------------------------------------
    def reset(self) -> None:
        self._hx: list[float] = []
        self._hy: list[float] = []
        self._level = Level(self.demean, self.level_window)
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
            wx, wy, cx, cy = self.weights(1)
            lx, ly = self._level.value
            self._push(cx * lx + dot(wx, self._hx), cy * ly + dot(wy, self._hy))
            self._gap += 1

    def update(self, t_s: float, xy_m) -> None:
        s = self._measured(t_s, xy_m)
        if s is None:
            return
        if not self._hx or self._gap >= self.memory:
            m = self.memory
            self._hx = [s[0]] * m
            self._hy = [s[1]] * m
        else:
            self._push(s[0], s[1])
        self._gap = 0

    def predict(self, k: int) -> np.ndarray:
        wx, wy, cx, cy = self.weights(k)
        if not self._hx:
            raise RuntimeError(f"{self.name}: predict() before any measurement")
        lx, ly = self._level.value
        return np.array((cx * lx + dot(wx, self._hx), cy * ly + dot(wy, self._hy)))

    # --- reporting / persistence -----------------------------------------------------------
    def describe(self) -> dict:
        f = self.fits
        out = {
            "order": {ax: f[ax].order for ax in AXES},
            "coefficients": {ax: [float(a) for a in f[ax].coefs] for ax in AXES},
            "sigma2": {ax: f[ax].sigma2 for ax in AXES},
            "bic": {ax: [None if np.isnan(b) else float(b) for b in f[ax].bic] for ax in AXES},
            "stationary": {ax: f[ax].stationary for ax in AXES},
            "estimator": {ax: f[ax].method for ax in AXES},
            "fallback": {ax: f[ax].fallback_reason for ax in AXES},
            "mean": "estimated (running mean)" if self.demean else "paper (first sample, 0)",
        }
        if self.name != "direct":  # direct regresses h-step increments: it has no AR roots
            out["max_root"] = {ax: f[ax].max_root for ax in AXES}
        if self.name in ("ar-diff", "direct"):
            # differences are integrated: the levels model has a unit root by construction
            out["model_of"] = "first differences" if self.name == "ar-diff" else (
                f"x(t+{self.horizon}) - x(t) on past differences")
        return out

    def to_dict(self) -> dict:
        return {
            "format": FORMAT, "name": self.name, "rate_hz": self.rate_hz,
            "config": {"max_order": self.max_order, "order": self.order, "demean": self.demean,
                       "horizon": self.horizon, "adjusted": self.adjusted,
                       "level_window": self.level_window},
            "mean": list(self.mean),
            "fits": {ax: arfit_to_dict(self.fits[ax]) for ax in AXES},
            "levels": {ax: [float(a) for a in self.levels[ax]] for ax in AXES},
            "direct": {ax: {str(k): [float(a) for a in w] for k, w in self.direct_w[ax].items()}
                       for ax in self.direct_w},
        }

    @classmethod
    def from_coefs(cls, coefs_x, coefs_y, rate_hz: float, sigma2=(np.nan, np.nan)
                   ) -> LinearPredictor:
        """A fixed, known AR model (e.g. the paper's Table 3) as an `ar` predictor in the
        paper's convention (deviations from the first sample)."""
        p = cls("ar", order=max(len(coefs_x), len(coefs_y)), demean=False)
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
    # rows: t index into d (d[t] = x_{t+1} - x_t); target sum d[t+1 .. t+h]
    csum = np.concatenate([[0.0], np.cumsum(np.nan_to_num(d))])
    nan_c = np.concatenate([[0], np.cumsum(np.isnan(d))])
    for q_max in range(p_max if order is None else order, 0, -1):
        # the largest order the data support (PER_ORDER rows per coefficient; short segments)
        y, X = _direct_rows(d, csum, nan_c, h, q_max)
        if len(y) >= PER_ORDER * q_max:
            break
        if order is not None:
            raise TooLittleData(f"direct regression of order {order} needs "
                                f"{PER_ORDER * order} rows; the data have {len(y)}")
    else:
        raise TooLittleData(f"too little contiguous data for a direct {h}-step regression "
                            f"({len(y)} rows)")
    n_eff = len(y)
    coefs, s2 = nested_lstsq(y, X)
    table = bic(s2, n_eff)
    table = np.concatenate([table, np.full(max(0, p_max - len(table)), np.nan)])
    q = order if order is not None else int(np.nanargmin(table)) + 1
    b = coefs[q - 1]
    w = np.zeros(q + 1)
    w[0] = 1.0
    w[:q] += b
    w[1:] -= b
    f = ARFit(method="ols", order=q, coefs=np.asarray(b, float), sigma2=float(s2[q]), bic=table,
              max_root=max_root_modulus(b), n=n_eff, requested="direct")
    return w, f


def _direct_rows(d: np.ndarray, csum: np.ndarray, nan_c: np.ndarray, h: int, q: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(targets sum d[t+1..t+h], regressors d[t..t-q+1]) on rows with nothing missing."""
    ts = np.arange(q - 1, len(d) - h)
    if len(ts) == 0:
        return np.zeros(0), np.zeros((0, q))
    target = csum[ts + h + 1] - csum[ts + 1]
    target[(nan_c[ts + h + 1] - nan_c[ts + 1]) > 0] = np.nan
    X = np.column_stack([d[ts - j] for j in range(q)])
    ok = ~np.isnan(target) & ~np.isnan(X).any(axis=1)
    return target[ok], X[ok]
