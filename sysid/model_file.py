"""The identified model as a value, and its JSON form (the docs/design.md model file).

Complex poles and zeros are stored as ``[re, im]`` pairs; polynomials in descending powers
of s; ``delay_ci_s`` is ``[low, high]`` or null when the delay was not estimated;
``delay_std_s`` its coloured-noise (sandwich) standard deviation; ``delay_identifiable`` is
false and ``delay_warning`` says why when the record cannot pin the delay down;
``decimation`` is the block length (samples) the fit ran on (1: every sample).

``read_model_file`` is the one reader of model files for their consumers (the stabilizer's
lag-aware preview and MPC): it needs only ``num``, ``den`` and optionally ``delay_s``,
``camera_rate_hz`` and ``horizon_steps``, and gives one-line ``ModelFileError`` messages.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sysid.stepinfo import StepInfo, horizon_steps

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
    decimation: int = 1
    delay_std_s: float | None = None
    delay_warning: str | None = None

    @property
    def poles(self) -> np.ndarray:
        """Roots of den."""
        return np.roots(self.den)

    @property
    def zeros(self) -> np.ndarray:
        """Roots of num."""
        return np.roots(self.num) if np.size(self.num) > 1 else np.array([], dtype=complex)

    def to_dict(self) -> dict:
        """JSON-ready dict (docs/design.md model-file keys plus covariance and provenance)."""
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
            "decimation": int(self.decimation),
            "delay_std_s": None if self.delay_std_s is None else float(self.delay_std_s),
            "delay_identifiable": self.delay_warning is None,
            "delay_warning": self.delay_warning,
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
            step_info=StepInfo(**{k: None if si[k] is None else float(si[k])
                                  for k in StepInfo.__dataclass_fields__}),
            covariance=np.asarray(d.get("covariance", []), float),
            parameter_names=tuple(d.get("parameter_names", ())),
            n_samples=int(d.get("n_samples", 0)),
            decimation=int(d.get("decimation", 1)),
            delay_std_s=None if d.get("delay_std_s") is None else float(d["delay_std_s"]),
            delay_warning=d.get("delay_warning"),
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


class ModelFileError(ValueError):
    """A model file that is missing, not JSON, or not a lag model of order 1..3 without zeros."""


RATE_MATCH_REL = 0.005
"""Two camera rates within 0.5 % are the same timebase (a nominal 30 Hz and a measured 29.97)."""


def same_rate(a_hz: float, b_hz: float) -> bool:
    """True if two rates name the same camera timebase (RATE_MATCH_REL)."""
    return abs(a_hz - b_hz) <= RATE_MATCH_REL * max(abs(a_hz), abs(b_hz))


@dataclass(frozen=True)
class ModelFile:
    """A model file as its consumers see it: e^(-delay_s s) num(s)/den(s) (descending powers),
    and, when sysid wrote it, the camera rate its horizon_steps was computed for."""

    num: np.ndarray
    den: np.ndarray
    delay_s: float
    camera_rate_hz: float | None = None
    horizon_steps: int | None = None

    def all_pole(self) -> tuple[float, float, float, float]:
        """(B0, A0, A1, A2) of B0 / (s^3 + A2 s^2 + A1 s + A0) (paper Table 2's form); den of
        degree 1..3 (missing A's are 0), num a single gain; ModelFileError otherwise."""
        num = np.trim_zeros(self.num, "f")
        den = np.trim_zeros(self.den, "f")
        if not 2 <= den.size <= 4 or not np.all(np.isfinite(den)):
            raise ModelFileError(f"model den must be of degree 1..3, got {den.tolist()}")
        if num.size != 1 or not np.isfinite(num[0]):
            raise ModelFileError(f"model num must be a single gain B0 (no zeros), got "
                                 f"{num.tolist()}")
        asc = (den / den[0])[::-1]                 # c0, c1, ... with the leading c_n = 1
        a2 = asc[2] if asc.size > 2 else 0.0
        return float(num[0] / den[0]), float(asc[0]), float(asc[1]), float(a2)

    def horizon_at(self, camera_rate_hz: float) -> int:
        """k = ceil(tau_d / T) at this camera rate: the file's own horizon_steps when it was
        computed for the same rate, else recomputed from delay_s (horizon_steps)."""
        if self.horizon_steps is not None and self.camera_rate_hz is not None \
                and same_rate(self.camera_rate_hz, camera_rate_hz):
            return self.horizon_steps
        return horizon_steps(self.delay_s, camera_rate_hz)


def model_file_from_dict(d: dict) -> ModelFile:
    """ModelFile from a model-file dict (sysid --save, or a hand-written num/den/delay_s);
    ModelFileError naming the field when the model is unusable (`check_model_dict`)."""
    try:
        check_model_dict(d)
    except ValueError as exc:
        raise ModelFileError(str(exc)) from None
    try:
        num = np.atleast_1d(np.asarray(d["num"], float))
        den = np.atleast_1d(np.asarray(d["den"], float))
        delay = float(d.get("delay_s", 0.0) or 0.0)
        rate = d.get("camera_rate_hz")
        k = d.get("horizon_steps")
        rate = None if rate is None else float(rate)
        k = None if k is None else int(k)
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelFileError(f"model needs numeric num, den (and delay_s): {exc}") from None
    if not math.isfinite(delay) or delay < 0:
        raise ModelFileError(f"model delay_s must be finite and >= 0, got {delay}")
    return ModelFile(num, den, delay, rate, k)


def read_model_file(path: Path) -> ModelFile:
    """The model file at path; ModelFileError (one line naming the file) if it is unusable."""
    try:
        d = json.loads(Path(path).read_text())
    except OSError as exc:
        raise ModelFileError(f"{path}: cannot read model file ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise ModelFileError(f"{path}: invalid JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(d, dict):
        raise ModelFileError(f"{path}: model file must hold a JSON object")
    try:
        f = model_file_from_dict(d)
        f.all_pole()
    except ModelFileError as exc:
        raise ModelFileError(f"{path}: {exc}") from None
    return f
