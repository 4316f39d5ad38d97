"""Analysis like the paper's: ADF, ACF/PACF with two-standard-error bounds, k-step streaming
validation (MAE and std per coordinate, beside last-value hold) and choosing a method by
validation error. Pure functions over arrays and Predictor objects; no I/O."""

from __future__ import annotations

import warnings

import numpy as np

from predict.base import Predictor, make_predictor
from predict.stream import pause_frames

CM = 100.0
SEPARATOR = 64  # NaN rows between concatenated recordings (longer than any lag or coast)
INNER_SPLIT = 0.7
"""Training fraction of choose_method's inner chronological split (one training recording)."""


def adf(x: np.ndarray) -> dict:
    """Augmented Dickey-Fuller test (constant, lags by AIC) on the non-missing samples."""
    from statsmodels.tsa.stattools import adfuller  # heavy: only when a report is made

    v = np.asarray(x, float)
    v = v[~np.isnan(v)]
    stat, pvalue, lags, nobs, crit, _ = adfuller(v, autolag="AIC")
    return {"statistic": float(stat), "pvalue": float(pvalue), "lags": int(lags),
            "nobs": int(nobs), "critical_5pct": float(crit["5%"]),
            "stationary_5pct": bool(pvalue < 0.05)}


def acf_pacf(x: np.ndarray, nlags: int) -> dict:
    """ACF (Bartlett 2-SE band) and PACF (+-2/sqrt(N)) of the deviations, lags 0..nlags."""
    from statsmodels.tsa.stattools import acf, pacf

    v = np.asarray(x, float)
    v = v[~np.isnan(v)]
    n = len(v)
    nlags = min(nlags, n // 2 - 1)
    r = acf(v, nlags=nlags, fft=True)
    # Bartlett: var(r_k) = (1 + 2 sum_{j<k} r_j^2) / N
    se = np.sqrt(np.concatenate([[0.0, 1.0 / n], (1 + 2 * np.cumsum(r[1:-1] ** 2)) / n]))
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


def validate_jobs(p: Predictor, jobs: list[tuple[np.ndarray, np.ndarray, int]], k: int
                  ) -> tuple[dict, list[tuple[np.ndarray, ...]]]:
    """Pooled k-step validation of a fitted predictor beside hold.

    jobs: (t, xy, start) per recording; each whole recording is streamed and only targets at
    index >= start are scored, so a chronological split sees the anchor and history it would
    have live. Returns (stats, per job (t, xy, predictions, hold predictions, start)).
    """
    e, eh, runs = [], [], []
    finite = True
    for t, xy, start in jobs:
        pr = stream_predictions(p, t, xy, k)
        ho = stream_predictions(make_predictor("hold"), t, xy, k)
        first = int(np.argmax(~np.isnan(xy).any(axis=1)))
        finite = finite and bool(np.isfinite(pr[first:]).all())
        e.append(kstep_errors(pr, xy, k, start))
        eh.append(kstep_errors(ho, xy, k, start))
        runs.append((t, xy, pr, ho, start))
    s = error_stats(np.vstack(e))
    h = error_stats(np.vstack(eh))
    s.update({"hold_mae_x_cm": h["mae_x_cm"], "hold_mae_y_cm": h["mae_y_cm"],
              "hold_std_x_cm": h["std_x_cm"], "hold_std_y_cm": h["std_y_cm"], "finite": finite})
    for ax in "xy":
        s[f"reduction_{ax}_pct"] = 100.0 * (1 - s[f"mae_{ax}_cm"] / h[f"mae_{ax}_cm"])
    return s, runs


def validate(p: Predictor, t_s: np.ndarray, xy_m: np.ndarray, k: int, start: int) -> dict:
    """k-step validation on samples >= start of one recording (see validate_jobs)."""
    return validate_jobs(p, [(t_s, xy_m, start)], k)[0]


def choose_method(xy_m: np.ndarray, rate_hz: float, k: int, candidates: list[str],
                  inner_split: float = INNER_SPLIT, recordings: list[np.ndarray] | None = None,
                  **kwargs) -> tuple[str, dict[str, float]]:
    """Pick the method with the lowest validation MAE (x + y, cm) on the training data alone.

    With several training recordings: leave one recording out (each fitted on the others and
    streamed whole, errors pooled over the folds), so every recording counts and no single
    slice decides. With one: fitted on its first inner_split and scored on the rest
    (chronological). hold is always a candidate, so a method that does not pay against hold
    is not chosen. kwargs go to make_predictor (e.g. gate=True scores the gated predictors).
    Returns (name, score by method).
    """
    names = list(dict.fromkeys(["hold", *candidates]))
    if recordings is not None and len(recordings) >= 2:
        folds = []
        for i, held in enumerate(recordings):
            train = concat_recordings([r for j, r in enumerate(recordings) if j != i], rate_hz)
            folds.append((train, [(np.arange(len(held)) / rate_hz, held, 0)]))
    else:
        n = len(xy_m)
        cut = int(round(inner_split * n))
        folds = [(xy_m[:cut], [(np.arange(n) / rate_hz, xy_m, cut)])]
    scores: dict[str, float] = {}
    for name in names:
        try:
            e = []
            for train, jobs in folds:
                p = make_predictor(name, horizon=k, **kwargs).fit(train, rate_hz)
                v, _ = validate_jobs(p, jobs, k)
                if not v["finite"]:
                    raise ValueError("non-finite prediction")
                e.append((v["mae_x_cm"] * v["n"], v["mae_y_cm"] * v["n"], v["n"]))
        except (ValueError, np.linalg.LinAlgError):
            continue
        e = np.asarray(e)
        scores[name] = float((e[:, 0].sum() + e[:, 1].sum()) / max(e[:, 2].sum(), 1))
    return min(scores, key=scores.get), scores


def concat_recordings(xys: list[np.ndarray], rate_hz: float | None = None) -> np.ndarray:
    """One training series from several recordings, each as deviations from its first sample,
    separated by NaN rows (missing frames) so no lag spans two recordings and each is a
    piece of its own (a separator is a pause, `stream.pause_frames`, at rate_hz)."""
    if len(xys) == 1:
        return xys[0]
    sep = max(SEPARATOR, pause_frames(rate_hz) + 1) if rate_hz else SEPARATOR
    parts = []
    for xy in xys:
        first = xy[int(np.argmax(~np.isnan(xy).any(axis=1)))]
        parts += [xy - first, np.full((sep, 2), np.nan)]
    return np.vstack(parts[:-1])


def leave_one_out(recs: dict[str, tuple[np.ndarray, np.ndarray]], rate_hz: float, k: int,
                  methods: list[str], **kwargs) -> dict:
    """Leave-one-recording-out k-step validation: fit on the other recordings, stream the
    held-out one whole. Also 'chosen': per fold the method choose_method picks on the
    training recordings only. Returns pooled stats per method and the choices per fold."""
    errors: dict[str, list[np.ndarray]] = {m: [] for m in ["hold", *methods, "chosen"]}
    chosen: dict[str, str] = {}
    finite = {m: True for m in errors}
    for test, (t, xy) in recs.items():
        others = [v[1] for n, v in recs.items() if n != test]
        train = concat_recordings(others, rate_hz)
        chosen[test], _ = choose_method(train, rate_hz, k, methods, recordings=others, **kwargs)
        fitted = {}
        for m in dict.fromkeys(["hold", *methods, chosen[test]]):
            fitted[m] = make_predictor(m, horizon=k, **kwargs).fit(train, rate_hz)
        fitted["chosen"] = fitted[chosen[test]]
        for m in errors:
            pr = stream_predictions(fitted[m], t, xy, k)
            finite[m] = finite[m] and bool(np.isfinite(pr[int(np.argmax(~np.isnan(xy).any(
                axis=1))):]).all())
            errors[m].append(kstep_errors(pr, xy, k))
    stats = {m: error_stats(np.vstack(e)) for m, e in errors.items()}
    for m, s in stats.items():
        s["finite"] = finite[m]
        for ax in "xy":
            s[f"ratio_{ax}"] = s[f"mae_{ax}_cm"] / stats["hold"][f"mae_{ax}_cm"]
    return {"stats": stats, "chosen": chosen}
