"""Choices made by cross-validation inside a training set only (never on the test poses): the
folds follow the split's kind so that they do not leak either (grouped by commanded point,
or forward-chained in time for a chronological split), and the error model (gravity,
harmonics, prior) is the candidate with the least mean validation error."""

from __future__ import annotations

import numpy as np

from sysid.kincal.chain_fit import FitOptions, calibrate
from sysid.kincal.data import DataError, PoseSet
from sysid.kincal.dh import RobotTable
from sysid.kincal.lm_fit import CalibrationFailed

N_FOLDS = 3


def cv_folds(poses: PoseSet, kind: str, n_folds: int = N_FOLDS, seed: int = 0
             ) -> list[tuple[np.ndarray, np.ndarray]]:
    """(fit rows, validation rows) inside poses: 'random' K-fold, 'grouped' K-fold over pose
    groups, 'chrono' forward chaining (fit on the first k blocks, validate on block k+1: the
    later poses are extrapolated as the chronological test is)."""
    n = len(poses)
    rng = np.random.default_rng(seed)
    if kind == "chrono":
        blocks = np.array_split(np.arange(n), n_folds + 1)
        return [(np.concatenate(blocks[:k + 1]), blocks[k + 1]) for k in range(n_folds)]
    if kind == "grouped":
        ids = rng.permutation(np.unique(poses.groups))
        parts = np.array_split(ids, n_folds)
        inside = [np.isin(poses.groups, p) for p in parts]
        return [(np.flatnonzero(~m), np.flatnonzero(m)) for m in inside]
    if kind == "random":
        parts = np.array_split(rng.permutation(n), n_folds)
        return [(np.sort(np.concatenate(parts[:k] + parts[k + 1:])), np.sort(parts[k]))
                for k in range(n_folds)]
    raise DataError(f"unknown fold kind {kind!r} (random, grouped or chrono)")


def cv_error_mm(table: RobotTable, poses: PoseSet, options: FitOptions, folds) -> float:
    """Mean validation |error| (mm) of a calibration over folds; inf when a fold's fit fails
    its checks (that model is not an option for these poses)."""
    errs = []
    for fit_rows, val_rows in folds:
        try:
            cal = calibrate(table, poses.take(fit_rows), options)
        except (CalibrationFailed, DataError):
            return float("inf")
        errs.append(np.linalg.norm(cal.predict(poses.q[val_rows]) - poses.xyz_mm[val_rows],
                                   axis=1))
    return float(np.mean(np.concatenate(errs)))


def select_options(table: RobotTable, poses: PoseSet, candidates, kind: str,
                   n_folds: int = N_FOLDS, seed: int = 0) -> tuple[FitOptions, list[tuple]]:
    """The candidate FitOptions with the least cross-validated error on poses (the training
    set): (best, [(options, mean error mm)]); DataError when every candidate fails."""
    folds = cv_folds(poses, kind, n_folds, seed)
    scored = [(o, cv_error_mm(table, poses, o, folds)) for o in candidates]
    best = min(scored, key=lambda t: t[1])
    if not np.isfinite(best[1]):
        # every candidate fails on its folds: the simplest one's failure on all the poses is
        # the message (or, if it fits there, that no model survives the folds)
        calibrate(table, poses, candidates[0])
        raise CalibrationFailed("no candidate model survives the cross-validation folds")
    return best[0], scored
