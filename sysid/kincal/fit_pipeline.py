"""The `kincal fit` pipeline: the model choice (--model auto by cross-validation inside the
training set), the calibration, the residual model on its inliers, the predictions of the
scored poses and the fit's report."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from sysid.kincal import model_file
from sysid.kincal.chain import fk
from sysid.kincal.chain_fit import FitOptions, calibrate, errors_mm, registered_chain
from sysid.kincal.data import PoseSet
from sysid.kincal.select import cv_folds, select_options
from sysid.kincal.smooth import backfit

MODELS = {"geometric": FitOptions(), "geometric+gravity": FitOptions(gravity=True),
          "geometric+harmonics": FitOptions(harmonics=2),
          "geometric+gravity+harmonics": FitOptions(gravity=True, harmonics=2)}
"""--model choices: the error-model terms on top of the geometry."""
TRAIN_Q_KEPT = 50
"""Training joint vectors kept in cal.json for the default Monte Carlo and the report's
sensitivity (the MDH calibration study calibrates and propagates over 50 poses)."""


@dataclass(frozen=True)
class FitRequest:
    """The fit command's model choices."""

    model: str
    residual: str
    prior_sigma: float | None
    """Ridge prior on every parameter, mm / mrad (None: none)."""
    harmonics: int | None
    harmonic_prior_mrad: float | None
    orientation_weight: float | None
    seed: int
    fold_kind: str
    """How the cross-validation folds inside the training set are drawn (the split's kind)."""

    def options(self, base: FitOptions) -> FitOptions:
        """A --model's FitOptions with the command's prior, harmonics and orientation rows."""
        extra = {} if self.harmonics is None else {"harmonics": self.harmonics}
        return replace(base, prior_sigma=self.prior_sigma,
                       harmonic_prior_sigma=self.harmonic_prior_mrad,
                       orientation_weight=self.orientation_weight, **extra)


def calibrated(table, train_set: PoseSet, request: FitRequest):
    """(the calibration file, the request with the model chosen, the cross-validation scores
    of the choices made): --model auto's selection, the fit and the residual model."""
    chosen = {}
    if request.model == "auto":
        candidates = [request.options(o) for o in MODELS.values()]
        best, scored = select_options(table, train_set, candidates, request.fold_kind,
                                      seed=request.seed)
        model = next(name for name, o in MODELS.items() if request.options(o) == best)
        chosen["model_cv_mm"] = {name: s for name, (_, s) in zip(MODELS, scored)}
        request = replace(request, model=model)
    options = request.options(MODELS[request.model])
    smooth = None
    if request.residual == "smooth+forest":
        cal, smooth = backfit(table, train_set, options)
    else:
        cal = calibrate(table, train_set, options)
    residual = residual_data(table, train_set, cal, smooth, request, chosen)
    return model_file.CalFile(cal, residual), request, chosen


def residual_data(table, train_set: PoseSet, cal, smooth, request: FitRequest, chosen: dict
                   ) -> model_file.ResidualData | None:
    """The residual model's training set (the calibration's inliers), its kind chosen by
    --residual (forest-cv: by cross-validation, its scores into chosen)."""
    if request.residual == "none":
        return None
    from sysid.kincal import residual_models as fm  # scikit-learn when needed

    keep = np.setdiff1d(np.arange(len(train_set)), cal.outliers)
    res = train_set.xyz_mm[keep] - cal.predict(train_set.q[keep])
    if smooth is not None:
        res = res - smooth.predict(train_set.q[keep])
    revolute = tuple(bool(lk.joint == "R") for lk in table.links if lk.joint in "RP")
    spec = fm.FOREST_SPEC
    if request.residual == "gp":
        spec = fm.ForestSpec("gp", revolute=revolute)
    if request.residual == "forest-cv":
        kept = train_set.take(keep)
        folds = cv_folds(kept, request.fold_kind, seed=request.seed)
        spec, scores = fm.cv_forest(kept.q, res, folds, request.seed,
                                    candidates=fm.residual_candidates(len(keep), revolute))
        chosen["forest_cv_mm"] = {f"{s.kind}:{s.max_features:g}": v for s, v in scores.items()}
    return model_file.ResidualData(train_set.q[keep], res, request.seed, smooth, spec.kind,
                                   spec.max_features, spec.revolute)


def predictions(table, train_set: PoseSet, scored: PoseSet, out: model_file.CalFile) -> dict:
    """Tool points (mm) of the scored poses: the registered nominal model, the calibrated one
    and, with a residual model, the compensated (hybrid) one."""
    nominal_chain = registered_chain(table, train_set)
    preds = {"nominal": fk(nominal_chain, nominal_chain.nominal, scored.q),
             "calibrated": out.cal.predict(scored.q)}
    if out.residual is not None:
        preds["compensated"] = out.predict(scored.q)
    return preds


def fit_report(cal, request: FitRequest, chosen: dict, test_set: PoseSet | None,
                scored: PoseSet, preds: dict, elapsed_s: float) -> dict:
    """The fit's report (the --json object and cal.json's "report")."""
    per_pose = {k: np.linalg.norm(p - scored.xyz_mm, axis=1).tolist() for k, p in preds.items()}
    report = {
        "robot": cal.table.name, "model": request.model, "residual": request.residual,
        "n_train": cal.n_train, "n_test": 0 if test_set is None else len(test_set),
        "scored_on": "train" if test_set is None else "test",
        "nominal": errors_mm(preds["nominal"], scored.xyz_mm),
        "calibrated": errors_mm(preds["calibrated"], scored.xyz_mm),
        **cal.summary(cal.chain.nominal, [p.unit for p in cal.chain.params]),
        "outliers": {"count": len(cal.outliers), "rows": list(cal.outliers),
                     "threshold_mm": cal.outlier_threshold_mm
                     if math.isfinite(cal.outlier_threshold_mm) else None},
        "prior_sigma": request.prior_sigma, "harmonics": cal.options.harmonics,
        "harmonic_prior_sigma": request.harmonic_prior_mrad,
        "orientation_weight": request.orientation_weight,
        "seconds": elapsed_s, **chosen,
        "per_pose_mm": {k: per_pose[k] for k in ("nominal", "calibrated")},
    }
    if "compensated" in preds:
        report["compensated"] = errors_mm(preds["compensated"], scored.xyz_mm)
        report["per_pose_mm"]["compensated"] = per_pose["compensated"]
    return report


def kept_train_q(q: np.ndarray, seed: int) -> np.ndarray:
    """At most TRAIN_Q_KEPT training joint vectors (a seeded choice, in their order)."""
    rng = np.random.default_rng(seed)
    return q if len(q) <= TRAIN_Q_KEPT else q[
        np.sort(rng.choice(len(q), TRAIN_Q_KEPT, replace=False))]
