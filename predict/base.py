"""The one predictor interface every method implements, and the registry that builds them by
name or from a saved file (`predict --save`). The closed loop (`stabilizer`) uses only its
streaming part (`StreamingPredictor`).

The registry imports a predictor's module only when that predictor is built or loaded: the
Kalman predictors need statsmodels, filterpy and scipy, the learned ones torch, and a
command's `--help` or a closed loop with an AR model should not wait for them.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from predict.ar import max_root_modulus
from predict.predictors import HoldPredictor, LinearPredictor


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


LINEAR = tuple(LinearPredictor.KINDS)
"""The AR-family predictors (predict.predictors.LinearPredictor; KINDS gives each estimator)."""
KALMAN = ("kalman-cv", "kalman-ca")
"""Kinematic Kalman predictors (predict.kalman)."""
PREDICTORS = ("hold", *LINEAR, *KALMAN, "ar-rls")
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


def make_predictor(name: str, gate: bool = False, **kwargs) -> Predictor:
    """Build an unfitted predictor by name, wrapped in the online skill gate if gate (hold is
    never gated: it is what the gate falls back to). kwargs (only those that apply are used):
    max_order, order, demean, horizon, adjusted (AR family); horizon (direct, ar-rls)."""
    p = _make(name, **kwargs)
    if not gate or name == "hold":
        return p
    from predict.gate import GatedPredictor

    return GatedPredictor(p)


def _make(name: str, **kwargs) -> Predictor:
    if name == "hold":
        return HoldPredictor()
    if name in LINEAR:
        keys = ("max_order", "order", "demean", "horizon", "adjusted")
        return LinearPredictor(name, **{k: v for k, v in kwargs.items() if k in keys})
    if name in KALMAN:
        from predict.kalman import KalmanPredictor

        return KalmanPredictor(name.split("-")[1])
    if name == "ar-rls":
        from predict.rls import RLSPredictor

        keys = ("max_order", "order", "horizon", "demean")
        return RLSPredictor(**{k: v for k, v in kwargs.items() if k in keys})
    if name in LEARNED:
        from predict.learned.window_data import require_torch
        from predict.learned_predictor import LearnedPredictor

        require_torch()
        keys = ("horizon", "seed")
        return LearnedPredictor(name, **{k: v for k, v in kwargs.items() if k in keys})
    raise ValueError(f"unknown predictor {name!r}; choose from "
                     f"{', '.join(PREDICTORS + LEARNED)}")


MAX_RATE_HZ = 10_000.0
"""Largest sample rate a predictor file may claim (a camera or a mocap system, not a typo)."""


def _non_finite(value, where: str = "") -> str | None:
    """The path of the first non-finite or non-numeric-where-numeric value, or None."""
    if isinstance(value, dict):
        for k, v in value.items():
            bad = _non_finite(v, f"{where}.{k}" if where else str(k))
            if bad:
                return bad
    elif isinstance(value, list):
        for i, v in enumerate(value):
            bad = _non_finite(v, f"{where}[{i}]")
            if bad:
                return bad
    elif isinstance(value, float) and not np.isfinite(value):
        return where
    return None


def check_predictor_dict(d: dict) -> None:
    """ValueError naming the field unless a saved predictor is usable: finite numbers, a
    positive rate and stationary AR fits (an unstable model would drive the arm away; the
    `direct` predictor's AR fits only seed its order, its regression weights predict)."""
    bad = _non_finite(d)
    if bad:
        raise ValueError(f"field {bad} is not a finite number")
    rate = d.get("rate_hz")
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) \
            or not 0 < rate <= MAX_RATE_HZ:
        raise ValueError(f"field rate_hz must be a number in (0, {MAX_RATE_HZ:g}] Hz, "
                         f"got {rate!r}")
    fits = d.get("fits")
    if isinstance(fits, dict) and d.get("name") != "direct":  # direct predicts by regression
        for ax, fit in fits.items():
            coefs = fit.get("coefs") if isinstance(fit, dict) else None
            if not isinstance(coefs, list) or not all(
                    isinstance(a, (int, float)) and not isinstance(a, bool) for a in coefs):
                raise ValueError(f"field fits.{ax}.coefs must be a list of numbers")
            root = max_root_modulus(np.asarray(coefs, float)) if coefs else 0.0
            if root >= 1.0:
                raise ValueError(f"field fits.{ax}.coefs: unstable AR model (largest root "
                                 f"modulus {root:.3f} >= 1)")


def load_predictor(d: dict) -> Predictor:
    """Rebuild a fitted predictor from its to_dict() (e.g. a `predict --save` file); ValueError
    naming the field when the file is not a usable predictor (`check_predictor_dict`); a file
    with a "gate" entry comes back wrapped in its online skill gate (`predict.gate`)."""
    from predict.predictors import FORMAT

    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise ValueError(f"not a predictor file (expected format {FORMAT!r})")
    if isinstance(d.get("gate"), dict):
        from predict.gate import GatedPredictor

        inner = load_predictor({k: v for k, v in d.items() if k != "gate"})
        return GatedPredictor(inner, **d["gate"])
    check_predictor_dict(d)
    name = d.get("name")
    if name == "hold":
        return HoldPredictor.from_dict(d)
    if name in LINEAR:
        return LinearPredictor.from_dict(d)
    if name in KALMAN:
        from predict.kalman import KalmanPredictor

        return KalmanPredictor.from_dict(d)
    if name == "ar-rls":
        from predict.rls import RLSPredictor

        return RLSPredictor.from_dict(d)
    if name in LEARNED:
        from predict.learned.window_data import require_torch
        from predict.learned_predictor import LearnedPredictor

        require_torch()
        return LearnedPredictor.from_dict(d)
    raise ValueError(f"unknown predictor {name!r} in file")
