"""The one predictor interface every method implements, and the registry that builds them by
name or from a saved file (`predict --save`). The closed loop (`stabilizer`) uses only its
streaming part (`StreamingPredictor`)."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from predict.kalman import KalmanPredictor
from predict.predictors import FORMAT, HoldPredictor, LinearPredictor
from predict.rls import RLSPredictor


@runtime_checkable
class StreamingPredictor(Protocol):
    """Streams absolute plane positions (m) and predicts k camera frames ahead: the part of
    `Predictor` the closed loop uses (the simulator's oracle has only this part)."""

    def reset(self) -> None:
        """Forget streaming state, keep fitted parameters."""
        ...

    def update(self, t_s: float, xy_m) -> None:
        """One camera frame; xy None or NaN = dropped frame (coast on the model)."""
        ...

    def predict(self, k: int) -> np.ndarray:
        """(2,) absolute plane position k frames ahead of the last update."""
        ...


@runtime_checkable
class Predictor(StreamingPredictor, Protocol):
    """A streaming predictor fitted on a series and saved as a file (`predict --save`)."""

    name: str

    def fit(self, series_xy_m: np.ndarray, rate_hz: float) -> Predictor:
        """Fit on an (N, 2) series in plane metres at rate_hz; NaN rows = missing frames."""
        ...

    def to_dict(self) -> dict:
        """JSON-serialisable parameters; load_predictor() rebuilds the predictor."""
        ...


PREDICTORS = ("hold", "ar", "ar-burg", "ar-ols", "ar-diff", "direct",
              "kalman-cv", "kalman-ca", "ar-rls")
LEARNED = ("transformer", "mlp")
"""Learned predictors (predict.learned_predictor; need torch, the `learned` extra)."""


def learned_available() -> bool:
    """Whether torch can be imported (checked without importing it)."""
    import importlib.util
    import sys

    if "torch" in sys.modules:  # imported already, or blocked (None)
        return sys.modules["torch"] is not None
    try:
        return importlib.util.find_spec("torch") is not None
    except (ImportError, ValueError):
        return False


def available_predictors() -> tuple[str, ...]:
    """PREDICTORS plus the learned ones when torch is installed (`--method all` / `best`)."""
    return PREDICTORS + (LEARNED if learned_available() else ())


def make_predictor(name: str, **kwargs) -> Predictor:
    """Build an unfitted predictor by name. kwargs (only those that apply are used):
    max_order, order, demean, horizon, adjusted (AR family); horizon (direct, ar-rls)."""
    if name == "hold":
        return HoldPredictor()
    if name in LinearPredictor.KINDS:
        keys = ("max_order", "order", "demean", "horizon", "adjusted")
        return LinearPredictor(name, **{k: v for k, v in kwargs.items() if k in keys})
    if name in ("kalman-cv", "kalman-ca"):
        return KalmanPredictor(name.split("-")[1])
    if name == "ar-rls":
        keys = ("max_order", "order", "horizon", "demean")
        return RLSPredictor(**{k: v for k, v in kwargs.items() if k in keys})
    if name in LEARNED:
        from predict.learned_predictor import LearnedPredictor
        from predict.window import require_torch

        require_torch()
        keys = ("horizon", "seed")
        return LearnedPredictor(name, **{k: v for k, v in kwargs.items() if k in keys})
    raise ValueError(f"unknown predictor {name!r}; choose from "
                     f"{', '.join(PREDICTORS + LEARNED)}")


def load_predictor(d: dict) -> Predictor:
    """Rebuild a fitted predictor from its to_dict() (e.g. a `predict --save` file)."""
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise ValueError(f"not a predictor file (expected format {FORMAT!r})")
    name = d.get("name")
    if name == "hold":
        return HoldPredictor.from_dict(d)
    if name in LinearPredictor.KINDS:
        return LinearPredictor.from_dict(d)
    if name in ("kalman-cv", "kalman-ca"):
        return KalmanPredictor.from_dict(d)
    if name == "ar-rls":
        return RLSPredictor.from_dict(d)
    if name in LEARNED:
        from predict.learned_predictor import LearnedPredictor
        from predict.window import require_torch

        require_torch()
        return LearnedPredictor.from_dict(d)
    raise ValueError(f"unknown predictor {name!r} in file")
