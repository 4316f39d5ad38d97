"""Choosing the base predictor of the loop by name: the `predict` predictors, `none` (no
prediction: hold the last measurement), and `oracle` (the simulator's true future base,
the bound no causal predictor can beat)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from predict.base import LEARNED, PREDICTORS, load_predictor, make_predictor

LOOP_PREDICTORS = ("none", "oracle", *(p for p in PREDICTORS + LEARNED if p != "hold"))


class PredictorChoiceError(ValueError):
    """An unknown predictor name, an unreadable predictor file, or oracle without a simulator."""


class OraclePredictor:
    """The true base position k frames after the last update (simulator only)."""

    name = "oracle"

    def __init__(self, base_true_m: Callable[[float], np.ndarray], frame_period_s: float):
        self.base_true_m, self.frame_period_s = base_true_m, frame_period_s
        self.reset()

    def reset(self) -> None:
        self.t_s = None

    def update(self, t_s: float, xy_m) -> None:
        self.t_s = t_s

    def predict(self, k: int) -> np.ndarray:
        """True base at t + k frame periods."""
        return np.asarray(self.base_true_m(self.t_s + k * self.frame_period_s), float)


class PerHorizon:
    """One fitted predictor per horizon, fed the same stream (for `direct`, which is fitted
    for a single horizon)."""

    def __init__(self, by_horizon: dict):
        self.by_horizon = by_horizon
        self.name = next(iter(by_horizon.values())).name

    def reset(self) -> None:
        for p in self.by_horizon.values():
            p.reset()

    def update(self, t_s: float, xy_m) -> None:
        for p in self.by_horizon.values():
            p.update(t_s, xy_m)

    def predict(self, k: int) -> np.ndarray:
        if k in self.by_horizon:
            return self.by_horizon[k].predict(k)
        return np.full(2, np.nan)


def read_predictor_file(path: Path):
    """A fitted predictor saved by `predict --save`."""
    try:
        return load_predictor(json.loads(Path(path).read_text()))
    except (OSError, json.JSONDecodeError, ValueError, KeyError, TypeError) as exc:
        raise PredictorChoiceError(f"{path}: not a usable predictor file ({exc})") from None


def build_predictor(name: str, horizons: tuple[int, ...], training_xy_m: np.ndarray | None,
                    rate_hz: float, frame_period_s: float,
                    base_true_m: Callable[[float], np.ndarray] | None = None,
                    predictor_file: Path | None = None):
    """The loop's predictor: `name` fitted on training_xy_m (or read from predictor_file)."""
    if name not in LOOP_PREDICTORS:
        raise PredictorChoiceError(
            f"unknown predictor {name!r}; choose from {', '.join(LOOP_PREDICTORS)}")
    if name == "oracle":
        if base_true_m is None:
            raise PredictorChoiceError("--predict oracle needs the simulator's true base motion")
        return OraclePredictor(base_true_m, frame_period_s)
    if name == "none":
        return make_predictor("hold")
    if predictor_file is not None:
        return read_predictor_file(predictor_file)
    if training_xy_m is None:
        raise PredictorChoiceError(f"predictor {name!r} needs a training series or --predictor")
    try:
        if name == "direct":
            return PerHorizon({h: make_predictor("direct", horizon=h).fit(training_xy_m, rate_hz)
                               for h in sorted(set(horizons)) if h > 0})
        return make_predictor(name).fit(training_xy_m, rate_hz)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise PredictorChoiceError(f"cannot fit {name} on {len(training_xy_m)} training "
                                   f"samples: {exc}") from None
