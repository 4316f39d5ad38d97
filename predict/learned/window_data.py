"""Window data without torch: windows over a feature history, the chronological split,
feature scaling, the scores of a fit, and a synthetic problem with a known answer.

Windowed Transformer error compensation (docs/reference.md §9) regresses a target on the
last `width` time steps of many features; every window model (`predict.learned.model_file`)
is fitted on these windows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ("linear", "mlp", "transformer")
LEARNED_KINDS = ("mlp", "transformer")
SPLIT = (0.70, 0.15, 0.15)
"""Chronological train / validation / test fractions of windowed Transformer error
compensation (no shuffling across them)."""
MIN_STD = 1e-12


class FeatureMismatch(ValueError):
    """The features (names, order or window) offered to a model are not those it was fitted on."""


class LearnedUnavailable(ValueError):
    """A learned model was asked for but torch (the `learned` extra) is not installed."""


EXTRA_HINT = ("torch is not installed; install the 'learned' extra: "
              "pip install -e '.[learned]' (CPU build torch==2.13.0)")


def windows(features: np.ndarray, targets: np.ndarray, width: int, horizon: int
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, width, F) windows ending at row i and the (M, D) targets at row i + horizon, for
    every i whose window and target are all finite; also the end rows i."""
    f = np.asarray(features, float)
    y = np.asarray(targets, float)
    if f.ndim != 2 or y.ndim != 2 or len(f) != len(y):
        raise ValueError("features and targets must be (N, F) and (N, D) with the same N")
    if width < 1 or horizon < 0:
        raise ValueError(f"width must be >= 1 and horizon >= 0 (got {width}, {horizon})")
    n = len(f)
    ends = np.arange(width - 1, n - horizon)
    if len(ends) == 0:
        return np.empty((0, width, f.shape[1])), np.empty((0, y.shape[1])), ends
    bad = ~np.isfinite(f).all(axis=1)
    # a window is usable when none of its rows is bad: running count of bad rows
    cbad = np.concatenate([[0], np.cumsum(bad)])
    ok = (cbad[ends + 1] - cbad[ends + 1 - width] == 0) & np.isfinite(y[ends + horizon]).all(1)
    ends = ends[ok]
    idx = ends[:, None] + np.arange(-width + 1, 1)[None, :]
    return f[idx], y[ends + horizon], ends


def chrono_split(n: int, fractions: tuple[float, float, float] = SPLIT
                 ) -> tuple[slice, slice, slice]:
    """Chronological train / validation / test slices of n samples (SPLIT by default)."""
    a = int(round(fractions[0] * n))
    b = int(round((fractions[0] + fractions[1]) * n))
    return slice(0, a), slice(a, b), slice(b, n)


@dataclass(frozen=True)
class Scaling:
    """Per-feature and per-target z-scoring fitted on the training windows."""

    x_mean: np.ndarray
    x_std: np.ndarray
    y_mean: np.ndarray
    y_std: np.ndarray

    @classmethod
    def fit(cls, X: np.ndarray, Y: np.ndarray) -> Scaling:
        f = X.reshape(-1, X.shape[-1])
        return cls(f.mean(0), np.maximum(f.std(0), MIN_STD), Y.mean(0),
                   np.maximum(Y.std(0), MIN_STD))

    def x(self, X: np.ndarray) -> np.ndarray:
        return (X - self.x_mean) / self.x_std

    def y_inverse(self, Z: np.ndarray) -> np.ndarray:
        return Z * self.y_std + self.y_mean

    def to_dict(self) -> dict:
        return {k: [float(v) for v in getattr(self, k)]
                for k in ("x_mean", "x_std", "y_mean", "y_std")}

    @classmethod
    def from_dict(cls, d: dict) -> Scaling:
        return cls(*(np.asarray(d[k], float) for k in ("x_mean", "x_std", "y_mean", "y_std")))


def explained_variance(y: np.ndarray, pred: np.ndarray) -> float:
    """1 - var(residual) / var(y), pooled over target columns (each column's own variance)."""
    y, pred = np.asarray(y, float), np.asarray(pred, float)
    return float(1.0 - np.sum(np.var(y - pred, axis=0)) / np.sum(np.var(y, axis=0)))


def mae_table(y: np.ndarray, pred: np.ndarray, names) -> dict:
    """The error-compensation tables' layout (docs/reference.md §9, Tables 1-2) per target:
    MAE before (the error's own MAE, i.e. no compensation), after (MAE of error -
    prediction) and the % improvement; plus the mean."""
    y, pred = np.asarray(y, float), np.asarray(pred, float)
    before = np.mean(np.abs(y), axis=0)
    after = np.mean(np.abs(y - pred), axis=0)
    rows = {n: {"before": float(b), "after": float(a), "improvement_pct": float(100 * (1 - a / b))}
            for n, b, a in zip(names, before, after)}
    mb, ma = float(before.mean()), float(after.mean())
    rows["mean"] = {"before": mb, "after": ma, "improvement_pct": 100 * (1 - ma / mb)}
    return rows


def require_torch() -> None:
    """Raise LearnedUnavailable (one line naming the extra) when torch cannot be imported."""
    try:
        import torch  # noqa: F401
    except ImportError:
        raise LearnedUnavailable(EXTRA_HINT) from None


def backlash_lag_problem(n: int, seed: int, joints: int = 2, backlash: float = 0.3,
                         tau_steps: float = 2.0, noise: float = 0.1
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A synthetic window problem with a known nonlinear answer: random joint motion q
    (integrated AR(1) velocity), its output through a backlash (play +-backlash) and a
    first-order lag of tau_steps; the error = output - q plus white noise of `noise` times
    its std. Returns features (n, 2 * joints) = [q, dq/step], noisy and noise-free errors."""
    rng = np.random.default_rng(seed)
    v = np.zeros((n, joints))
    for i in range(1, n):
        v[i] = 0.9 * v[i - 1] + 0.03 * rng.standard_normal(joints)
    q = np.cumsum(v, axis=0)
    q -= q.mean(axis=0)
    out = np.empty_like(q)
    play, y = q[0].copy(), q[0].copy()
    for i in range(n):
        play = np.clip(play, q[i] - backlash, q[i] + backlash)
        y = y + (play - y) / tau_steps
        out[i] = y
    clean = out - q
    noisy = clean + noise * clean.std(axis=0) * rng.standard_normal(clean.shape)
    return np.hstack([q, np.gradient(q, axis=0)]), noisy, clean
