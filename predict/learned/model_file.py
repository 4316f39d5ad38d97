"""The one-file model format shared by every window model, the linear window regression (the
floor the learned models must beat) and the fit of any kind (torch only for the learned ones).

A model file is one JSON object: kind, configuration, feature and target names, scaling,
and the weights as base64 little-endian float32 (byte-identical for the same seed); loading
it with other features is refused (FeatureMismatch).
"""

from __future__ import annotations

import base64
import json
from dataclasses import dataclass

import numpy as np

from clikit.output import json_ready
from predict.learned.window_data import (
    KINDS,
    LEARNED_KINDS,
    SPLIT,
    FeatureMismatch,
    Scaling,
    chrono_split,
    require_torch,
)

MODEL_FORMAT = "window-model/1"
LINEAR_RCOND = 1e-8
"""Least squares cut-off (relative singular value): exactly collinear features (goal,
present and their difference) get the minimum-norm weights, which survive float32 storage."""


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
            from predict.learned.torch_models import forward  # torch only for the learned kinds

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


@dataclass(frozen=True)
class WindowData:
    """A window regression problem: feature windows X (M, width, F) and targets Y (M, D) in
    their own units (`predict.learned.window_data.windows`), the names of the F features and D
    targets, and how many steps the targets lie ahead of a window's last row."""

    X: np.ndarray
    Y: np.ndarray
    features: tuple[str, ...]
    targets: tuple[str, ...]
    horizon_steps: int


def fit_window_model(kind: str, data: WindowData, seed: int = 0, config: dict | None = None,
                     progress=None, meta: dict | None = None) -> WindowModel:
    """Fit a window model of any kind; torch is imported only for the learned kinds.
    config: TrainConfig fields (predict.learned.torch_models) for mlp / transformer; split for
    all. progress(epoch, max_epochs, validation_mse) after every epoch of a learned kind."""
    config = dict(config or {})
    split = tuple(config.get("split", SPLIT))
    X, Y = data.X, data.Y
    if kind == "linear":
        return fit_linear(X, Y, data.features, data.targets, data.horizon_steps, split, meta)
    if kind not in LEARNED_KINDS:
        raise ValueError(f"unknown window model {kind!r}; choose from {', '.join(KINDS)}")
    require_torch()
    from predict.learned.torch_models import TrainConfig, train

    fit = train(kind, X, Y, TrainConfig.from_dict(config), seed, progress)
    model = WindowModel(kind, tuple(data.features), tuple(data.targets), X.shape[1],
                        data.horizon_steps, fit.scaling, fit.weights, fit.config, fit.training,
                        meta or {})
    model._module = fit.module
    return model
