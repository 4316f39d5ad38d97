"""The identified model as a value, and its JSON form (the DESIGN.md model file).

Complex poles and zeros are stored as ``[re, im]`` pairs; polynomials in descending powers
of s; ``delay_ci_s`` is ``[low, high]`` or null when the delay was not estimated;
``delay_std_s`` its coloured-noise (sandwich) standard deviation; ``delay_identifiable`` is
false and ``delay_warning`` says why when the record cannot pin the delay down;
``decimation`` is the block length (samples) the fit ran on (1: every sample).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from sysid.stepinfo import StepInfo

FORMAT = "sysid-model/1"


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
    """(poles, zeros) of a model-file dict: the ``poles``/``zeros`` lists, else roots of den/num."""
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
