"""Choosing the base predictor of the loop by name: the `predict` predictors, `none` (no
prediction: hold the last measurement), and `oracle` (the simulator's true future base).

Every fitted or file-loaded predictor runs inside the online skill gate by default
(predict.gate.GatedPredictor: per axis and horizon, a least-squares mix toward hold learnt
as frames arrive), so that --preview and --mpc, which read the gated trajectory, fall back
to hold's goals when prediction stops paying. `PredictionOptions.paper()` is the paper's
configuration: no gate, deviations from the first sample, no mean (docs/reference.md §3).

The oracle is not a bound on the loop's error: it is the same controller fed the true base
at the same horizons, i.e. what a perfect predictor gives *to that controller*. A causal
predictor can beat it where the controller's horizon or lag model is not optimal; it is
never gated."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from predict.base import LEARNED, PREDICTORS, make_predictor
from predict.gate import GatedPredictor
from predict.io import read_predictor
from sysid.model_file import same_rate

LOOP_PREDICTORS = ("none", "oracle", *(p for p in PREDICTORS + LEARNED if p != "hold"))


class PredictorChoiceError(ValueError):
    """An unknown predictor name, an unreadable predictor file, or oracle without a simulator."""


STABILIZE_DEMEAN = False
"""The loop's mean convention: the paper's (deviations from the first sample, constant 0),
chosen by measurement (benchmarks/stabilize_bench.py gate --demean: the real recordings, each
fitted on the other five): with the mean removed the gated AR keeps less of its reduction on
held-out arm raises and --preview does worse than none on shrugs. A raise leaves the rest
pose the run starts from and comes back to it, which the paper's convention reverts to; a
training mean is a level the wearer is not at.
`predict` removes the mean by default: its figures are open-loop k-step errors."""


@dataclass(frozen=True)
class PredictionOptions:
    """How the loop's predictor is fitted and run: the online skill gate (predict.gate) on
    or off, and the mean convention of the fit (demean False: the paper's)."""

    gate: bool = True
    demean: bool = STABILIZE_DEMEAN

    @classmethod
    def paper(cls) -> PredictionOptions:
        """The paper's configuration exactly: no gate, no mean removed (stabilize --paper)."""
        return cls(gate=False, demean=False)


class OraclePredictor:
    """The true base position k frames after the last update (simulator only; what a
    perfect predictor feeds the same controller, not a bound on the loop's error): the base
    as the camera shows it without noise (`sim.backend.SimBackend.base_tag_true_m`), the
    quantity the loop measures and its IK takes."""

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


def check_rate(rate_hz: float, frame_period_s: float, what: str) -> None:
    """A predictor runs on the camera's timebase only: PredictorChoiceError if rate_hz (its
    fit's) is not the camera's 1 / frame_period_s (within sysid.model_file.RATE_MATCH_REL).
    Refused rather than resampled: a fitted AR model's coefficients belong to its rate."""
    camera_hz = 1.0 / frame_period_s
    if not same_rate(float(rate_hz), camera_hz):
        raise PredictorChoiceError(f"{what} fitted at {rate_hz:g} Hz but the camera runs at "
                                   f"{camera_hz:g} Hz; fit it at the camera rate")


def gated(predictor, options: PredictionOptions, frame_period_s: float):
    """A fitted predictor inside the online skill gate at the camera rate (options.gate),
    or bare (a gated file's own gate is removed by --no-gate); hold is never gated."""
    inner = predictor.inner if isinstance(predictor, GatedPredictor) else predictor
    if not options.gate or getattr(inner, "name", None) == "hold":
        return inner
    if isinstance(predictor, GatedPredictor):  # a gated file: its gate, at the camera rate
        return GatedPredictor(inner, 1.0 / frame_period_s, predictor.tau_s, predictor.prior_s,
                              predictor.prior_gain)
    return GatedPredictor(inner, 1.0 / frame_period_s)


def build_predictor(name: str, horizons: tuple[int, ...], training_xy_m: np.ndarray | None,
                    rate_hz: float | None, frame_period_s: float,
                    base_true_m: Callable[[float], np.ndarray] | None = None,
                    predictor_file: Path | None = None,
                    options: PredictionOptions = PredictionOptions()):
    """The loop's predictor: `name` fitted on training_xy_m sampled at rate_hz (or read from
    predictor_file), refused unless fitted at the camera rate 1 / frame_period_s, inside the
    online skill gate unless options say otherwise (`none` and `oracle` never are)."""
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
        p = read_predictor(predictor_file)
        if getattr(p, "rate_hz", None) is not None:   # learned window models keep no rate
            check_rate(p.rate_hz, frame_period_s, f"{predictor_file}: predictor")
        return gated(p, options, frame_period_s)
    if training_xy_m is None or rate_hz is None:
        raise PredictorChoiceError(f"predictor {name!r} needs a training series or --predictor")
    check_rate(rate_hz, frame_period_s, f"predictor {name!r}: training data")
    try:
        if name == "direct":
            p = PerHorizon({h: make_predictor("direct", horizon=h, demean=options.demean)
                            .fit(training_xy_m, rate_hz)
                            for h in sorted(set(horizons)) if h > 0})
        else:
            p = make_predictor(name, demean=options.demean).fit(training_xy_m, rate_hz)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise PredictorChoiceError(f"cannot fit {name} on {len(training_xy_m)} training "
                                   f"samples: {exc}") from None
    return gated(p, options, frame_period_s)


def prediction_entry(predictor) -> dict | None:
    """The JSON `prediction` entry of a run: the gate (null when bare) and the fit's mean
    convention (demean; null where it does not apply); null for none and the oracle."""
    name = getattr(predictor, "name", None)
    if name in ("hold", "oracle"):
        return None
    inner = predictor.inner if isinstance(predictor, GatedPredictor) else predictor
    inner = next(iter(inner.by_horizon.values())) if isinstance(inner, PerHorizon) else inner
    gate = predictor.gate_config() if isinstance(predictor, GatedPredictor) else None
    return {"gate": gate, "demean": getattr(inner, "demean", None)}
