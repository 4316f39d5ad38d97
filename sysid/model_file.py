"""The identified model as a value, and its JSON form (the DESIGN.md model file).

Complex poles and zeros are stored as ``[re, im]`` pairs; polynomials in descending powers
of s; ``delay_ci_s`` is ``[low, high]`` or null when the delay was not estimated.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from sysid.stepinfo import StepInfo

FORMAT = "sysid-model/1"
MAX_DELAY_S = 5.0
"""Longest dead time a model file may hold: the servos' is ~0.1 s (docs/reference.md); seconds
of delay mean a unit mistake, and the prediction horizon would be absurd."""
MAX_HORIZON_STEPS = 1000


def _numbers(d: dict, key: str, required: bool = True) -> np.ndarray | None:
    """Field ``key`` as a finite float vector, or ValueError naming it."""
    if key not in d:
        if required:
            raise ValueError(f"field {key} is missing")
        return None
    v = d[key]
    items = v if isinstance(v, list) else [v]
    flat = [x for item in items for x in (item if isinstance(item, list) else [item])]
    if not flat or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in flat):
        if key == "zeros" and not flat:
            return np.zeros(0)
        raise ValueError(f"field {key} must be a non-empty list of numbers, got {v!r}")
    arr = np.asarray(flat, float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"field {key} holds a non-finite number ({v!r})")
    return arr


def check_model_dict(d) -> None:
    """ValueError naming the field unless ``d`` is a model the code can use: finite num/den,
    fewer zeros than poles, A0 != 0, every pole in the left half plane, 0 <= delay_s <=
    MAX_DELAY_S, positive rates and a sane horizon."""
    if not isinstance(d, dict):
        raise ValueError("a model file must hold a JSON object")
    num = np.trim_zeros(_numbers(d, "num"), "f")
    den = np.trim_zeros(_numbers(d, "den"), "f")
    if den.size < 2:
        raise ValueError(f"field den must be a polynomial of degree >= 1, got {d['den']!r}")
    if num.size == 0:
        raise ValueError("field num is all zeros (no gain)")
    if num.size >= den.size:
        raise ValueError(f"fields num/den: {num.size - 1} zeros but {den.size - 1} poles "
                         "(need fewer zeros than poles)")
    if den[-1] == 0:
        raise ValueError("field den: A0 (the constant term) is 0, a pole at s = 0")
    poles = np.roots(den)
    if np.any(poles.real >= 0):
        raise ValueError(f"field den: unstable (pole {poles[np.argmax(poles.real)]:.4g} not in "
                         "the left half plane)")
    if "poles" in d:
        _numbers(d, "poles")
        p = _complex(d["poles"])
        z = _complex(d.get("zeros") or [])
        if np.any(p.real >= 0):
            raise ValueError("field poles: a pole is not in the left half plane")
        if z.size >= p.size:
            raise ValueError(f"fields poles/zeros: {z.size} zeros but {p.size} poles")
    delay = d.get("delay_s", 0.0)
    if delay is not None:
        if isinstance(delay, bool) or not isinstance(delay, (int, float)) \
                or not np.isfinite(delay) or not 0 <= delay <= MAX_DELAY_S:
            raise ValueError(f"field delay_s must be seconds in [0, {MAX_DELAY_S:g}], "
                             f"got {delay!r}")
    for key in ("sample_rate_hz", "camera_rate_hz"):
        r = d.get(key)
        if r is not None and (isinstance(r, bool) or not isinstance(r, (int, float))
                              or not np.isfinite(r) or r <= 0):
            raise ValueError(f"field {key} must be a positive number of Hz, got {r!r}")
    k = d.get("horizon_steps")
    if k is not None and (isinstance(k, bool) or not isinstance(k, int)
                          or not 0 <= k <= MAX_HORIZON_STEPS):
        raise ValueError(f"field horizon_steps must be an integer in [0, {MAX_HORIZON_STEPS}], "
                         f"got {k!r}")


def _pairs(z) -> list[list[float]]:
    return [[float(np.real(v)), float(np.imag(v))] for v in np.asarray(z, complex)]


def _complex(items) -> np.ndarray:
    out = []
    for v in items:
        if isinstance(v, (list, tuple)) and len(v) == 2:
            out.append(complex(float(v[0]), float(v[1])))
        else:
            out.append(complex(float(v)))
    return np.array(out, dtype=complex)


@dataclass(frozen=True)
class Model:
    """Continuous-time model e^(-delay_s s) num(s)/den(s) with its fit and Table-2 rows."""

    num: np.ndarray
    den: np.ndarray
    delay_s: float
    delay_ci_s: tuple[float, float] | None
    fit_nrmse: float
    sample_rate_hz: float
    camera_rate_hz: float
    horizon_steps: int
    iterations: int
    converged: bool
    step_info: StepInfo
    covariance: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    parameter_names: tuple[str, ...] = ()
    n_samples: int = 0

    @property
    def poles(self) -> np.ndarray:
        """Roots of den."""
        return np.roots(self.den)

    @property
    def zeros(self) -> np.ndarray:
        """Roots of num."""
        return np.roots(self.num) if np.size(self.num) > 1 else np.array([], dtype=complex)

    def to_dict(self) -> dict:
        """JSON-ready dict (DESIGN.md model-file keys plus covariance and provenance)."""
        return {
            "format": FORMAT,
            "num": [float(v) for v in self.num],
            "den": [float(v) for v in self.den],
            "poles": _pairs(self.poles),
            "zeros": _pairs(self.zeros),
            "delay_s": float(self.delay_s),
            "delay_ci_s": None if self.delay_ci_s is None else [float(v) for v in self.delay_ci_s],
            "fit_nrmse": float(self.fit_nrmse),
            "sample_rate_hz": float(self.sample_rate_hz),
            "camera_rate_hz": float(self.camera_rate_hz),
            "horizon_steps": int(self.horizon_steps),
            "iterations": int(self.iterations),
            "converged": bool(self.converged),
            "step_info": self.step_info.to_dict(),
            "parameter_names": list(self.parameter_names),
            "covariance": np.asarray(self.covariance, float).tolist(),
            "n_samples": int(self.n_samples),
        }

    def to_json(self) -> str:
        """The model file text."""
        return json.dumps(self.to_dict(), indent=2)

    @classmethod
    def from_dict(cls, d: dict) -> Model:
        """Inverse of to_dict; raises KeyError/ValueError/TypeError on a malformed dict."""
        check_model_dict(d)
        si = d["step_info"]
        ci = d.get("delay_ci_s")
        return cls(
            num=np.asarray(d["num"], float),
            den=np.asarray(d["den"], float),
            delay_s=float(d["delay_s"]),
            delay_ci_s=None if ci is None else (float(ci[0]), float(ci[1])),
            fit_nrmse=float(d["fit_nrmse"]),
            sample_rate_hz=float(d["sample_rate_hz"]),
            camera_rate_hz=float(d.get("camera_rate_hz", d["sample_rate_hz"])),
            horizon_steps=int(d["horizon_steps"]),
            iterations=int(d.get("iterations", 0)),
            converged=bool(d.get("converged", True)),
            step_info=StepInfo(**{k: float(si[k]) for k in StepInfo.__dataclass_fields__}),
            covariance=np.asarray(d.get("covariance", []), float),
            parameter_names=tuple(d.get("parameter_names", ())),
            n_samples=int(d.get("n_samples", 0)),
        )

    @classmethod
    def from_json(cls, text: str) -> Model:
        """Parse a model file's text."""
        return cls.from_dict(json.loads(text))


def dynamics_from_dict(d: dict) -> tuple[np.ndarray, np.ndarray]:
    """(poles, zeros) of a model-file dict: the ``poles``/``zeros`` lists, else roots of den/num
    (ValueError naming the field when the model is unusable, `check_model_dict`)."""
    check_model_dict(d)
    if "poles" in d:
        poles = _complex(d["poles"])
        zeros = _complex(d.get("zeros", []))
    else:
        poles = np.roots(np.asarray(d["den"], float))
        num = np.asarray(d["num"], float)
        zeros = np.roots(num) if num.size > 1 else np.array([], dtype=complex)
    if poles.size == 0:
        raise ValueError("model has no poles")
    return poles, zeros
