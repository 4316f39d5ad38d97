"""Learned predictors of the wearer's motion (`transformer`, `mlp`) behind the Predictor
interface: the window models of windowed Transformer error compensation (predict.learned)
over the recent plane positions.

Input window: the last WIDTH frames, each as (x - x_now, y - y_now, dx, dy) in metres
(positions relative to the newest frame, and frame-to-frame steps), so the model is
translation invariant like the AR family. Output: the displacements x_{t+h} - x_t,
y_{t+h} - y_t for h = 1..max_horizon (one fit serves every horizon up to it; beyond it
predict() returns NaN, as stabilizer.control.predictor_choice.PerHorizon does). Training uses
the learned models' recipe with a chronological train / validation split and no test part
(FIT_SPLIT): the caller scores on held-out data itself. Dropped frames are coasted on the
model's own 1-step prediction. torch is imported only when a model is fitted or run.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from predict.learned.model_file import WindowData, WindowModel, fit_window_model
from predict.learned.window_data import LEARNED_KINDS, windows
from predict.predictors import FORMAT
from predict.stream import Coasting, Level

WIDTH = 16
"""Frames of history (0.6 s at the paper's 26 Hz: longer than the AR orders BIC picks)."""
MAX_HORIZON = 5
MIN_WINDOWS = 20  # complete training windows at least (fewer cannot fill a validation part)
FIT_SPLIT = (0.85, 0.15, 0.0)
FEATURES = ("dx_rel_m", "dy_rel_m", "step_x_m", "step_y_m")
MOTION_CONFIG = {"d_model": 64, "heads": 4, "layers": 2, "ff": 128, "dropout": 0.1,
                 "mlp_hidden": (128, 64), "epochs": 100, "split": FIT_SPLIT}
"""Smaller than the error-compensation encoder (TrainConfig): a few thousand frames of a 2-D
signal, not long logs of many joints."""


def motion_features(xy_m: np.ndarray) -> np.ndarray:
    """(N, 2) positions -> (N, 4) rows [x, y, step x, step y] (step NaN at row 0 and gaps)."""
    xy = np.asarray(xy_m, float)
    step = np.vstack([np.full((1, 2), np.nan), np.diff(xy, axis=0)])
    return np.hstack([xy, step])


def motion_windows(xy_m: np.ndarray, width: int, max_horizon: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Training windows (M, width, 4) and displacement targets (M, 2 * max_horizon)."""
    f = motion_features(xy_m)
    n = len(f)
    tgt = np.full((n, 2 * max_horizon), np.nan)
    for h in range(1, max_horizon + 1):
        tgt[: n - h, 2 * (h - 1): 2 * h] = f[h:, :2] - f[: n - h, :2]
    X, Y, _ = windows(f, tgt, width, 0)
    X = X.copy()
    X[:, :, :2] -= X[:, -1:, :2]
    return X, Y


class LearnedPredictor(Coasting):
    """A window model (transformer or mlp) predicting displacements up to max_horizon."""

    def __init__(self, kind: str = "transformer", horizon: int = 2, seed: int = 0,
                 width: int = WIDTH, config: dict | None = None) -> None:
        if kind not in LEARNED_KINDS:
            raise ValueError(f"unknown learned predictor {kind!r}")
        self.name = kind
        self.max_horizon = max(int(horizon), MAX_HORIZON)
        self.seed = int(seed)
        self.width = int(width)
        self.config = {**MOTION_CONFIG, **(config or {})}
        self.rate_hz = 0.0
        self.model: WindowModel | None = None
        self.reset()

    def fit(self, series_xy_m: np.ndarray, rate_hz: float) -> LearnedPredictor:
        X, Y = motion_windows(series_xy_m, self.width, self.max_horizon)
        if len(X) < MIN_WINDOWS:
            raise ValueError(f"{len(X)} complete windows of {self.width} frames; "
                             f"need {MIN_WINDOWS}")
        targets = [f"d{ax}_h{h}_m" for h in range(1, self.max_horizon + 1) for ax in "xy"]
        self.model = fit_window_model(self.name, WindowData(X, Y, FEATURES, tuple(targets), 0),
                                      self.seed, self.config, meta={"purpose": "motion"})
        self.rate_hz = float(rate_hz)
        return self

    def reset(self) -> None:
        self._hist: deque[tuple[float, float]] = deque(maxlen=self.width + 1)
        self._t_last: float | None = None
        self._gap = 0  # the Coasting prologue's pause counter (windows are of differences:
        self._level = Level(False, 1)  # no level is used)
        self._cache: np.ndarray | None = None

    def _window(self) -> np.ndarray:
        h = np.asarray(self._hist, float)
        return np.hstack([h[1:] - h[-1], np.diff(h, axis=0)])

    def _displacements(self) -> np.ndarray | None:
        if len(self._hist) <= self.width:
            return None
        if self._cache is None:
            self._cache = self.model.predict_one(self._window())
        return self._cache

    def _coast(self) -> None:
        if not self._hist:
            return
        d = self._displacements()
        last = self._hist[-1]
        nxt = last if d is None else (last[0] + float(d[0]), last[1] + float(d[1]))
        self._hist.append(nxt)
        self._cache = None

    def update(self, t_s: float, xy_m) -> None:
        if self.model is None:
            raise RuntimeError(f"{self.name}: update() before fit()")
        s = self._measured(t_s, xy_m)
        if s is not None:
            self._hist.append(s)
            self._cache = None

    def predict(self, k: int) -> np.ndarray:
        if not self._hist:
            raise RuntimeError(f"{self.name}: predict() before any measurement")
        last = np.asarray(self._hist[-1])
        if k <= 0:
            return last
        if k > self.max_horizon:
            return np.full(2, np.nan)
        d = self._displacements()
        if d is None:  # not yet a full window: hold
            return last
        return last + d[2 * (k - 1): 2 * k]

    def describe(self) -> dict:
        t = self.model.training if self.model else {}
        return {"order": {"x": self.width, "y": self.width}, "coefficients": None,
                "sigma2": None, "bic": None,
                "stationary": None, "window_frames": self.width,
                "max_horizon": self.max_horizon, "epochs_run": t.get("epochs_run"),
                "best_epoch": t.get("best_epoch")}

    def to_dict(self) -> dict:
        return {"format": FORMAT, "name": self.name, "rate_hz": self.rate_hz,
                "seed": self.seed, "width": self.width, "max_horizon": self.max_horizon,
                "model": self.model.to_dict() if self.model else None}

    @classmethod
    def from_dict(cls, d: dict) -> LearnedPredictor:
        p = cls(d["name"], int(d["max_horizon"]), int(d.get("seed", 0)), int(d["width"]))
        if d.get("model") is None:
            raise ValueError(f"{d['name']}: predictor file holds no fitted model")
        p.model = WindowModel.from_dict(d["model"])
        p.model.check_features(FEATURES, p.width)
        p.rate_hz = float(d.get("rate_hz", 0.0))
        return p
