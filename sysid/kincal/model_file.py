"""The calibration file (cal.json): the robot table, the calibrated parameters with their
covariance and identifiability, the fit's report and, for the hybrid, the residual model's
training set (the forest is rebuilt from it with its seed: scikit-learn forests are
deterministic for a given random_state, and a JSON file stays portable across versions; the
Gaussian process is re-solved from it with its stored kernels, no optimiser run)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from clikit import InputFileError
from sysid.kincal.chain_fit import Calibration, FitOptions
from sysid.kincal.dh import build_chain
from sysid.kincal.robots import RobotFileError, table_from_dict, table_to_dict
from sysid.kincal.smooth import SmoothField

FORMAT = "kincal-calibration/1"


@dataclass(frozen=True)
class ResidualData:
    """What rebuilds the residual forest: training joints, residuals (mm) and the seed."""

    q: np.ndarray
    residual_mm: np.ndarray
    seed: int
    smooth: object = None
    """A SmoothField backfitted with the geometry (the forest then models what it leaves), or
    None."""
    kind: str = "rf"
    max_features: float = 1.0
    """The residual model (residual_models.ForestSpec's fields: rf, et, gb or gp)."""
    revolute: tuple[bool, ...] | None = None
    kernels: tuple | None = None
    """The Gaussian process's fitted kernels (residual_models.GPKernel per axis), once known."""

    def spec(self):
        """The residual_models.ForestSpec of this residual model."""
        from sysid.kincal.residual_models import ForestSpec
        return ForestSpec(self.kind, self.max_features, self.revolute)


@dataclass
class CalFile:
    """A calibration with its optional residual model and report."""

    cal: Calibration
    residual: ResidualData | None = None
    report: dict = field(default_factory=dict)
    train_q: np.ndarray | None = None
    coverage_radius2: float | None = None
    """Squared radius of the 95 % prediction ellipsoid from the training poses' leave-one-out
    distances (propagate.conformal_radius2), or None (Gaussian radius)."""
    _flat: object = None
    _forest: object = None

    def forest(self):
        """The residual forest (rebuilt once), or None."""
        if self.residual is None:
            return None
        if self._forest is None:
            from sysid.kincal.residual_models import (  # scikit-learn
                GaussianProcessField,
                fit_forest,
            )
            r = self.residual
            if r.kind == "gp":
                self._forest = GaussianProcessField(r.seed, r.revolute, r.kernels).fit(
                    r.q, r.residual_mm)
            else:
                self._forest = fit_forest(r.q, r.residual_mm, r.seed, spec=r.spec())
        return self._forest

    def flat_forest(self):
        """The residual model in its fast single-target form (flat arrays for a forest, the
        Gaussian process as it is), or None."""
        if self._flat is None and self.forest() is not None:
            from sysid.kincal.residual_models import FlatForest, GaussianProcessField
            model = self.forest()
            self._flat = (model if isinstance(model, GaussianProcessField)
                          else FlatForest.from_sklearn(model))
        return self._flat

    def residual_function(self):
        """q -> learned residual (N,3) mm for the compensation (smooth field plus flat forest),
        or None."""
        flat = self.flat_forest()
        if flat is None:
            return None
        smooth = self.residual.smooth
        if smooth is None:
            return flat.predict
        return lambda q: smooth.predict(q) + flat.predict(q)

    def predict(self, q: np.ndarray) -> np.ndarray:
        """Calibrated position plus the learned residual where there is one (mm)."""
        p = self.cal.predict(q)
        if self.residual is None:
            return p
        q = np.atleast_2d(q)
        p = p + self.forest().predict(q)
        return p if self.residual.smooth is None else p + self.residual.smooth.predict(q)


def to_dict(f: CalFile) -> dict:
    """The JSON form of a calibration file."""
    c = f.cal
    out = {
        "format": FORMAT,
        "robot": table_to_dict(c.table),
        "model": "geometric+gravity" if c.options.gravity else "geometric",
        "harmonics": c.options.harmonics,
        "prior_sigma": c.options.prior_sigma,
        "harmonic_prior_sigma": c.options.harmonic_prior_sigma,
        "orientation_weight": c.options.orientation_weight,
        "tool_alignment": None if c.tool_alignment is None else c.tool_alignment.tolist(),
        "base0": c.chain.base0.tolist(),
        "names": c.chain.names,
        "units": [p.unit for p in c.chain.params],
        "groups": [p.group for p in c.chain.params],
        "nominal": c.chain.nominal.tolist(),
        "params": c.params.tolist(),
        "cov": c.cov.tolist(),
        "identifiable": list(c.identifiable),
        "unidentifiable": list(c.unidentifiable),
        "condition_number": c.condition_number,
        "converged": c.converged,
        "residual_cov_mm2": c.residual_cov_mm2.tolist(),
        "n_train": c.n_train,
        "outliers": list(c.outliers),
        "outlier_threshold_mm": c.outlier_threshold_mm if np.isfinite(c.outlier_threshold_mm)
        else None,
        "train_q": None if f.train_q is None else f.train_q.tolist(),
        "coverage_radius2": f.coverage_radius2,
        "report": f.report,
        "residual": None if f.residual is None else {
            "kind": "gp" if f.residual.kind == "gp" else "forest", "seed": f.residual.seed,
            "q": f.residual.q.tolist(),
            "forest": f.residual.kind, "max_features": f.residual.max_features,
            "revolute": None if f.residual.revolute is None else list(f.residual.revolute),
            "gp_kernels": _gp_kernels(f),
            "residual_mm": f.residual.residual_mm.tolist(),
            "smooth": None if f.residual.smooth is None else {
                "orders": f.residual.smooth.orders, "coef": f.residual.smooth.coef.tolist(),
                "intercept": f.residual.smooth.intercept.tolist()}},
    }
    return out


def _gp_kernels(f: CalFile) -> list | None:
    """The Gaussian process's kernels per axis (fitted now if not yet), or None."""
    if f.residual.kind != "gp":
        return None
    return [{"amplitude": k.amplitude, "length_scales": list(k.length_scales),
             "noise": k.noise} for k in f.forest().kernels]


def _kernels_from(items) -> tuple | None:
    from sysid.kincal.residual_models import GPKernel
    if items is None:
        return None
    return tuple(GPKernel(float(k["amplitude"]), tuple(float(v) for v in k["length_scales"]),
                          float(k["noise"])) for k in items)


def dumps(f: CalFile) -> str:
    """The JSON text of a calibration file (the caller writes it atomically)."""
    return json.dumps(to_dict(f), separators=(",", ":"))


def load(path: str | Path) -> CalFile:
    """Read a calibration file; a file that is not one is an input error (exit 2)."""
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputFileError(path, f"not a kincal calibration file ({exc})") from exc
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise InputFileError(path, f"not a kincal calibration file (format is not {FORMAT})")
    try:
        table = table_from_dict(d["robot"])
        options = FitOptions(gravity=d["model"] == "geometric+gravity",
                             harmonics=int(d.get("harmonics", 0)), prior_sigma=d["prior_sigma"],
                             harmonic_prior_sigma=d.get("harmonic_prior_sigma"),
                             orientation_weight=d.get("orientation_weight"))
        chain = build_chain(table, gravity=options.gravity, harmonics=options.harmonics,
                            tool_rotation=options.orientation_weight is not None
                            ).with_base0(np.array(d["base0"]))
        alignment = d.get("tool_alignment")
        if chain.names != d["names"]:
            raise InputFileError(path, "parameter names do not match the robot table")
        thr = d["outlier_threshold_mm"]
        cal = Calibration(
            names=tuple(chain.names), params=np.array(d["params"], float),
            cov=np.array(d["cov"], float), identifiable=tuple(d["identifiable"]),
            unidentifiable=tuple(d["unidentifiable"]),
            condition_number=float(d["condition_number"]), converged=bool(d["converged"]),
            table=table, chain=chain, residual_cov_mm2=np.array(d["residual_cov_mm2"], float),
            n_train=int(d["n_train"]), outliers=tuple(d["outliers"]),
            outlier_threshold_mm=float("inf") if thr is None else float(thr), options=options,
            tool_alignment=None if alignment is None else np.array(alignment, float))
        r = d.get("residual")
        sm = None if r is None else r.get("smooth")
        smooth = None if sm is None else SmoothField(np.array(sm["coef"], float),
                                                     np.array(sm["intercept"], float),
                                                     int(sm["orders"]))
        residual = None if r is None else ResidualData(np.array(r["q"], float),
                                                       np.array(r["residual_mm"], float),
                                                       int(r["seed"]), smooth,
                                                       str(r.get("forest", "rf")),
                                                       float(r.get("max_features", 1.0)),
                                                       None if r.get("revolute") is None else
                                                       tuple(bool(v) for v in r["revolute"]),
                                                       _kernels_from(r.get("gp_kernels")))
        train_q = None if d.get("train_q") is None else np.array(d["train_q"], float)
    except (KeyError, TypeError, ValueError, RobotFileError) as exc:
        if isinstance(exc, InputFileError):
            raise
        raise InputFileError(path, f"bad calibration file ({exc})") from exc
    r2 = d.get("coverage_radius2")
    return CalFile(cal, residual, d.get("report", {}), train_q,
                   None if r2 is None else float(r2))
