"""Windowed multi-feature regression without torch: windows over a feature history, the
chronological split, feature scaling, the linear window regression (the floor the learned
models must beat) and the one-file model format shared by all window models.

Seed 000 (docs/reference.md §9) regresses a target on the last `width` time steps of many
features. A model file is one JSON object: kind, configuration, feature and target names,
scaling, and the weights as base64 little-endian float32 (byte-identical for the same
seed); loading it with other features is refused (FeatureMismatch).
"""

from __future__ import annotations

import base64
import json
from dataclasses import dataclass

import numpy as np

from clikit.output import json_ready

MODEL_FORMAT = "window-model/1"
KINDS = ("linear", "mlp", "transformer")
LEARNED_KINDS = ("mlp", "transformer")
SPLIT = (0.70, 0.15, 0.15)
"""Seed 000's chronological train / validation / test fractions (no shuffling across them)."""
LINEAR_RCOND = 1e-8
"""Least squares cut-off (relative singular value): exactly collinear features (goal,
present and their difference) get the minimum-norm weights, which survive float32 storage."""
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
    """Chronological train / validation / test slices of n samples (seed 000: 70/15/15)."""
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


def encode_array(a: np.ndarray) -> dict:
    """An array as {shape, base64 of little-endian float32} (exact and compact in JSON)."""
    a = np.ascontiguousarray(a, dtype="<f4")
    return {"shape": list(a.shape), "f32": base64.b64encode(a.tobytes()).decode("ascii")}


def decode_array(d: dict) -> np.ndarray:
    """Inverse of encode_array."""
    raw = base64.b64decode(d["f32"])
    return np.frombuffer(raw, dtype="<f4").reshape(d["shape"]).astype(np.float32)


@dataclass
class WindowModel:
    """A fitted window regressor: (M, width, F) feature windows -> (M, D) targets.

    kind: linear | mlp | transformer; weights: name -> float32 array (for torch kinds, the
    module's state_dict); config: architecture and training hyper-parameters; training: the
    record of the fit (epochs, best epoch, losses) - no wall times, so files are reproducible.
    """

    kind: str
    features: tuple[str, ...]
    targets: tuple[str, ...]
    width: int
    horizon: int
    scaling: Scaling
    weights: dict[str, np.ndarray]
    config: dict
    training: dict
    meta: dict

    def check_features(self, features, width: int | None = None) -> None:
        """Raise FeatureMismatch unless the names (in order) and the window width match."""
        got = tuple(features)
        if got != self.features:
            missing = [f for f in self.features if f not in got]
            extra = [f for f in got if f not in self.features]
            what = (f"missing {missing}" if missing else "") + \
                   (f" unexpected {extra}" if extra else "") or "a different order"
            raise FeatureMismatch(f"model was fitted on features {list(self.features)}; "
                                  f"offered {list(got)} ({what.strip()})")
        if width is not None and width != self.width:
            raise FeatureMismatch(f"model window is {self.width} steps; offered {width}")

    def predict(self, X: np.ndarray) -> np.ndarray:
        """(M, width, F) raw windows -> (M, D) predictions in target units."""
        X = np.asarray(X, float)
        if X.ndim != 3 or X.shape[1:] != (self.width, len(self.features)):
            raise FeatureMismatch(f"windows must be (M, {self.width}, {len(self.features)}); "
                                  f"got {X.shape}")
        Z = self.scaling.x(X)
        if self.kind == "linear":
            flat = Z.reshape(len(Z), -1)
            out = flat @ self.weights["w"].astype(float) + self.weights["b"].astype(float)
        else:
            require_torch()
            from predict.learned import forward  # torch only for the learned kinds

            out = forward(self, Z)
        return self.scaling.y_inverse(out)

    def predict_one(self, window: np.ndarray) -> np.ndarray:
        """One (width, F) window -> (D,) prediction (the per-tick call)."""
        return self.predict(np.asarray(window, float)[None])[0]

    def to_dict(self) -> dict:
        return {"format": MODEL_FORMAT, "kind": self.kind, "features": list(self.features),
                "targets": list(self.targets), "width": self.width, "horizon": self.horizon,
                "scaling": self.scaling.to_dict(), "config": self.config,
                "training": self.training, "meta": self.meta,
                "weights": {k: encode_array(v) for k, v in sorted(self.weights.items())}}

    def dumps(self) -> str:
        """The model file's text (sorted keys: the same model gives the same bytes)."""
        return json.dumps(json_ready(self.to_dict()), sort_keys=True, indent=1) + "\n"

    @classmethod
    def from_dict(cls, d: dict) -> WindowModel:
        if not isinstance(d, dict) or d.get("format") != MODEL_FORMAT:
            raise ValueError(f"not a window model file (expected format {MODEL_FORMAT!r})")
        if d.get("kind") not in KINDS:
            raise ValueError(f"unknown window model kind {d.get('kind')!r}")
        try:
            return cls(kind=d["kind"], features=tuple(d["features"]),
                       targets=tuple(d["targets"]), width=int(d["width"]),
                       horizon=int(d["horizon"]), scaling=Scaling.from_dict(d["scaling"]),
                       weights={k: decode_array(v) for k, v in d["weights"].items()},
                       config=dict(d["config"]), training=dict(d["training"]),
                       meta=dict(d.get("meta", {})))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"malformed window model file ({exc})") from None

    @classmethod
    def loads(cls, text: str) -> WindowModel:
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"not a window model file (invalid JSON at line {exc.lineno})"
                             ) from None
        return cls.from_dict(d)


def fit_linear(X: np.ndarray, Y: np.ndarray, features, targets, horizon: int,
               fractions: tuple[float, float, float] = SPLIT, meta: dict | None = None
               ) -> WindowModel:
    """Linear window regression (the floor): minimum-norm least squares of the standardised
    targets on the whole standardised, flattened window, fitted on the chronological
    training part (validation and test parts are scored for the record)."""
    tr, va, te = chrono_split(len(X), fractions)
    if tr.stop - tr.start < 2:
        raise ValueError(f"{len(X)} windows: too few to fit")
    sc = Scaling.fit(X[tr], Y[tr])
    Z = sc.x(X).reshape(len(X), -1)
    T = (Y - sc.y_mean) / sc.y_std
    w = np.linalg.lstsq(Z[tr], T[tr], rcond=LINEAR_RCOND)[0]
    b = np.zeros(Y.shape[1])
    model = WindowModel("linear", tuple(features), tuple(targets), X.shape[1], horizon, sc,
                        {"w": w.astype(np.float32), "b": b.astype(np.float32)},
                        {"rcond": LINEAR_RCOND, "split": list(fractions)}, {}, meta or {})
    mse = {}
    for name, s in (("train", tr), ("validation", va), ("test", te)):
        if s.stop > s.start:
            mse[name] = float(np.mean((model.predict(X[s]) - Y[s]) ** 2 / sc.y_std ** 2))
    model.training = {"n_windows": len(X), "scaled_mse": mse}
    return model


def explained_variance(y: np.ndarray, pred: np.ndarray) -> float:
    """1 - var(residual) / var(y), pooled over target columns (each column's own variance)."""
    y, pred = np.asarray(y, float), np.asarray(pred, float)
    return float(1.0 - np.sum(np.var(y - pred, axis=0)) / np.sum(np.var(y, axis=0)))


def mae_table(y: np.ndarray, pred: np.ndarray, names) -> dict:
    """Seed 000 Tables 1-2 layout per target: MAE before (the error's own MAE, i.e. no
    compensation), after (MAE of error - prediction) and the % improvement; plus the mean."""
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


def fit_window_model(kind: str, X: np.ndarray, Y: np.ndarray, features, targets, horizon: int,
                     seed: int = 0, config: dict | None = None, progress=None,
                     meta: dict | None = None) -> WindowModel:
    """Fit a window model of any kind; torch is imported only for the learned kinds.
    config: TrainConfig fields (predict.learned) for mlp / transformer; split for all."""
    config = dict(config or {})
    split = tuple(config.get("split", SPLIT))
    if kind == "linear":
        return fit_linear(X, Y, features, targets, horizon, split, meta)
    if kind not in LEARNED_KINDS:
        raise ValueError(f"unknown window model {kind!r}; choose from {', '.join(KINDS)}")
    require_torch()
    from predict.learned import TrainConfig, train

    return train(kind, X, Y, features, targets, horizon, TrainConfig.from_dict(config), seed,
                 progress, meta)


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
