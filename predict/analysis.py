"""Analysis like the paper's: ADF, ACF/PACF with two-standard-error bounds, k-step streaming
validation (MAE and std per coordinate, beside last-value hold) and choosing a method by
validation error. Pure functions over arrays and Predictor objects; no I/O."""

from __future__ import annotations

import warnings

import numpy as np
from statsmodels.tsa.stattools import acf, adfuller, pacf

from predict.base import Predictor, make_predictor

CM = 100.0


def adf(x: np.ndarray) -> dict:
    """Augmented Dickey-Fuller test (constant, lags by AIC) on the non-missing samples."""
    v = np.asarray(x, float)
    v = v[~np.isnan(v)]
    stat, pvalue, lags, nobs, crit, _ = adfuller(v, autolag="AIC")
    return {"statistic": float(stat), "pvalue": float(pvalue), "lags": int(lags),
            "nobs": int(nobs), "critical_5pct": float(crit["5%"]),
            "stationary_5pct": bool(pvalue < 0.05)}


def acf_pacf(x: np.ndarray, nlags: int) -> dict:
    """ACF (Bartlett 2-SE band) and PACF (+-2/sqrt(N)) of the deviations, lags 0..nlags."""
    v = np.asarray(x, float)
    v = v[~np.isnan(v)]
    n = len(v)
    nlags = min(nlags, n // 2 - 1)
    r = acf(v, nlags=nlags, fft=True)
    se = np.sqrt(np.concatenate([[0.0], (1 + 2 * np.cumsum(r[1:-1] ** 2)) / n]))
    se[1] = np.sqrt(1.0 / n)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ph = pacf(v, nlags=nlags, method="ywm")
    return {"lags": list(range(nlags + 1)), "acf": r.tolist(), "acf_bound": (2 * se).tolist(),
            "pacf": ph.tolist(), "pacf_bound": 2.0 / np.sqrt(n)}


def stream_predictions(p: Predictor, t_s: np.ndarray, xy_m: np.ndarray, k: int) -> np.ndarray:
    """Stream the series through p (reset first); row i = prediction of sample i + k made at i."""
    p.reset()
    out = np.full((len(t_s), 2), np.nan)
    seen = False
    for i in range(len(t_s)):
        p.update(float(t_s[i]), xy_m[i])
        seen = seen or not np.isnan(xy_m[i]).any()
        if seen:
            out[i] = p.predict(k)
    return out


def kstep_errors(pred: np.ndarray, xy_m: np.ndarray, k: int, start: int = 0) -> np.ndarray:
    """Signed errors pred[i] - xy[i + k] for targets i + k >= start (NaN where truth missing)."""
    e = pred[:-k] - xy_m[k:]
    first = max(start - k, 0)
    return e[first:]


def error_stats(e: np.ndarray) -> dict:
    """MAE and std of the signed k-step error per coordinate, in cm (the paper's 1.53 / 0.73)."""
    ok = ~np.isnan(e).any(axis=1)
    e = e[ok] * CM
    return {"mae_x_cm": float(np.mean(np.abs(e[:, 0]))),
            "mae_y_cm": float(np.mean(np.abs(e[:, 1]))),
            "std_x_cm": float(np.std(e[:, 0])), "std_y_cm": float(np.std(e[:, 1])),
            "n": int(ok.sum())}


def validate(p: Predictor, t_s: np.ndarray, xy_m: np.ndarray, k: int, start: int) -> dict:
    """k-step validation of a fitted predictor on samples >= start of (t, xy), beside hold.

    The whole series is streamed (samples before `start` are warm-up, not scored), so a
    chronological split sees the same anchor and history it would have live.
    """
    pred = stream_predictions(p, t_s, xy_m, k)
    hold = stream_predictions(make_predictor("hold"), t_s, xy_m, k)
    e = kstep_errors(pred, xy_m, k, start)
    eh = kstep_errors(hold, xy_m, k, start)
    s = error_stats(e)
    h = error_stats(eh)
    first = int(np.argmax(~np.isnan(xy_m).any(axis=1)))
    s.update({"hold_mae_x_cm": h["mae_x_cm"], "hold_mae_y_cm": h["mae_y_cm"],
              "hold_std_x_cm": h["std_x_cm"], "hold_std_y_cm": h["std_y_cm"],
              "finite": bool(np.isfinite(pred[first:]).all())})
    for ax in "xy":
        s[f"reduction_{ax}_pct"] = 100.0 * (1 - s[f"mae_{ax}_cm"] / h[f"mae_{ax}_cm"])
    return s


def choose_method(xy_m: np.ndarray, rate_hz: float, k: int, candidates: list[str],
                  inner_split: float = 0.7, **kwargs) -> tuple[str, dict[str, float]]:
    """Pick the method with the lowest inner-validation MAE (x + y) on the training series.

    Each candidate is fitted on the first inner_split of the training data and scored on the
    rest (chronological); hold is always a candidate, so a method that does not pay against
    hold is not chosen. The test data take no part. Returns (name, score by method, cm).
    """
    n = len(xy_m)
    cut = int(round(inner_split * n))
    t = np.arange(n) / rate_hz
    names = list(dict.fromkeys(["hold", *candidates]))
    scores: dict[str, float] = {}
    for name in names:
        try:
            p = make_predictor(name, horizon=k, **kwargs).fit(xy_m[:cut], rate_hz)
            v = validate(p, t, xy_m, k, cut)
        except (ValueError, np.linalg.LinAlgError):
            continue
        if v["finite"]:
            scores[name] = v["mae_x_cm"] + v["mae_y_cm"]
    return min(scores, key=scores.get), scores
