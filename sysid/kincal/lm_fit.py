"""The calibration fit of any robot model: a least-squares problem (weighted residual rows of
the parameters and their Jacobian), the free parameters and an optional ridge prior; the
identifiable parameters by a pivoted QR of the scaled Jacobian, a condition limit,
Levenberg-Marquardt and the parameter covariance. The chains of `sysid.kincal.chain_fit`
(mm, rad) and the wearable arm's planar build (`stabilizer.arm.calibration`, SI) are two
problems of this one fit.

Units: every parameter has a scale (its natural unit per fit unit), so the fit works in scaled
deviations z = (p - p0) / scale where 1 mm counts as 1 mrad (docs/reference.md §9): the scaled
Jacobian is in row units per mm or per mrad, and its condition number compares like with like
whatever units the model keeps (kincal's mm and rad: scale 1 and 1e-3; the arm's m and rad:
1e-3 for both).

    >>> import numpy as np
    >>> p0 = np.array([0.0, 1.0])                     # a line y = p[0] + p[1] x, in m
    >>> x = np.array([0.0, 1.0, 2.0, 3.0])
    >>> y = np.array([0.01, 1.02, 2.01, 3.02])
    >>> problem = Problem(
    ...     residual=lambda p: (p[0] + p[1] * x - y) / 1e-3,           # rows in mm
    ...     jacobian=lambda p, cols: np.c_[np.ones(4), x][:, cols],    # mm per mm
    ...     nominal=p0, scale=np.array([1e-3, 1e-3]), names=("offset_m", "slope"))
    >>> free = np.arange(2)
    >>> found = identifiable_parameters(problem.jacobian(p0, free), free, 2)
    >>> report = fit(problem, found)
    >>> [round(float(v), 4) for v in report.params]       # ordinary least squares' line
    [0.012, 1.002]
    >>> [round(float(v), 5) for v in report.std]          # s sqrt(1/N + xbar^2/Sxx), s/sqrt(Sxx)
    [0.00529, 0.00283]
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from clikit import FailedCheck

RANK_TOL = 1e-7
"""|R_kk| / |R_00| of the pivoted QR below which a parameter is unidentifiable (exact
redundancies such as d1 with the base z come out near 1e-13; genuine ones above 1e-4)."""

COND_LIMIT = 1000.0
"""Largest condition number of the scaled identifiable Jacobian accepted without a prior:
with 1 mm ~ 1 mrad, a larger one lets the unmodelled residual (tenths of mm) move parameter
combinations by millimetres."""

STRONG_CORRELATION = 0.95


class CalibrationFailed(FailedCheck):
    """A fit that failed its own checks (ill-conditioned, not converged): no model."""


@dataclass(frozen=True)
class Problem:
    """What the fit needs of a robot's model: its weighted residual rows and their Jacobian
    with respect to the scaled deviations, the nominal parameters, their scale and names."""

    residual: Callable[[np.ndarray], np.ndarray]
    """params (P,) -> weighted residual rows r(p) (R,): model minus measurement over its
    standard deviation (or any fixed row weighting)."""
    jacobian: Callable[[np.ndarray, np.ndarray], np.ndarray]
    """(params, columns) -> d r / d z of those columns (R, len(columns)), z the scaled
    deviation (p - nominal) / scale."""
    nominal: np.ndarray
    scale: np.ndarray
    """Natural unit per fit unit of every parameter (1 mm ~ 1 mrad)."""
    names: tuple[str, ...]

    def params(self, keep: np.ndarray, z: np.ndarray) -> np.ndarray:
        """The full parameter vector of the scaled deviations z of the columns keep."""
        # p = p0 + S z (the fixed and unidentifiable parameters stay at p0)
        p = self.nominal.copy()
        p[keep] += z * self.scale[keep]
        return p


@dataclass(frozen=True)
class Identified:
    """The identifiable columns of a problem (pivot order sorted), the rest (fixed or
    unidentifiable), and the condition number of the identifiable scaled Jacobian."""

    keep: np.ndarray
    drop: np.ndarray
    condition_number: float

    def check_conditioning(self, limit: float, hint: str) -> None:
        """CalibrationFailed when the condition number exceeds limit; hint says what to do."""
        if self.condition_number > limit:
            raise CalibrationFailed(
                f"ill-conditioned: condition number {self.condition_number:.0f} of the scaled "
                f"Jacobian exceeds {limit:.0f}; {hint}")


def identifiable_parameters(js: np.ndarray, free: np.ndarray, n_params: int,
                            rank_tol: float = RANK_TOL) -> Identified:
    """The identifiable parameters among the free ones (indices into the parameter vector of
    n_params) by a pivoted QR of js, the scaled Jacobian's free columns at the nominal
    parameters, and the condition number of the identifiable columns."""
    from scipy.linalg import qr

    # J_s P = Q R; column k of the pivot order is identifiable while |R_kk| > tol |R_00|
    _, r, piv = qr(js, mode="economic", pivoting=True)
    diag = np.abs(np.diag(r))
    rank = int(np.sum(diag > rank_tol * diag[0]))
    cols = np.sort(piv[:rank])
    # cond(J_s) = sigma_max / sigma_min of the identifiable columns
    sv = np.linalg.svd(js[:, cols], compute_uv=False)
    keep = free[cols]
    return Identified(keep, np.sort(np.setdiff1d(np.arange(n_params), keep)),
                      float(sv[0] / sv[-1]))


@dataclass(frozen=True)
class Solution:
    """Levenberg-Marquardt's result: scaled deviations, parameters, convergence."""

    z: np.ndarray
    params: np.ndarray
    converged: bool
    message: str

    def require_converged(self) -> None:
        """CalibrationFailed when Levenberg-Marquardt did not converge."""
        if not self.converged:
            raise CalibrationFailed(f"Levenberg-Marquardt did not converge: {self.message}")


def solve(problem: Problem, keep: np.ndarray, z0: np.ndarray | None = None,
          prior: np.ndarray | None = None) -> Solution:
    """Levenberg-Marquardt over the scaled deviations z of the columns keep, from z0 (default
    0: the nominal model); prior: per kept column the ridge prior's standard deviation in fit
    units (inf: none), or None."""
    from scipy.optimize import least_squares

    with_prior = None if prior is None else np.flatnonzero(np.isfinite(prior))

    def fun(z):
        # min_z |r(p0 + S z)|^2 + sum_k (z_k / sigma_k)^2   (ridge rows for the prior)
        r = problem.residual(problem.params(keep, z))
        if prior is None:
            return r
        return np.concatenate([r, z[with_prior] / prior[with_prior]])

    def jac(z):
        j = problem.jacobian(problem.params(keep, z), keep)
        if prior is None:
            return j
        return np.vstack([j, np.eye(len(keep))[with_prior] / prior[with_prior, None]])

    # each step solves (J^T J + lambda D^T D) dz = -J^T r, lambda adapted by the trust region
    # (MINPACK's lmder)
    z0 = np.zeros(len(keep)) if z0 is None else z0
    res = least_squares(fun, z0, jac=jac, method="lm", xtol=1e-12, ftol=1e-12, gtol=1e-12)
    return Solution(res.x, problem.params(keep, res.x), bool(res.success), str(res.message))


def covariance(blocks: Sequence[tuple[np.ndarray, np.ndarray, float]], keep: np.ndarray,
               scale: np.ndarray, prior: np.ndarray | None = None) -> np.ndarray:
    """Parameter covariance (P,P) in natural units, zero for the columns not kept, from the
    row blocks (scaled Jacobian (R_g, K), residual (R_g rows, any shape), weight w_g) of one
    or more kinds of rows, each with its own residual variance, and the prior (fit units)."""
    n_fit = len(keep)
    n_rows = sum(r.size for _, r, _ in blocks)
    info = None
    for j, r, w in blocks:
        # s_g^2 = |r_g|^2 / (R_g (1 - K / R)): each kind of row carries its share of the
        # K fitted parameters' degrees of freedom
        s2 = float(np.sum(r ** 2) / max(r.size * (1 - n_fit / n_rows), 1))
        # I = sum_g w_g^2 J_g^T J_g / s_g^2
        term = j.T @ j * w ** 2 / s2
        info = term if info is None else info + term
    if prior is not None:
        # + diag(1 / sigma_prior^2)
        info = info + np.diag(1.0 / prior ** 2)
    # Sigma_z = I^-1, Sigma_p = S Sigma_z S
    cov_z = np.linalg.inv(info)
    cov = np.zeros((len(scale), len(scale)))
    cov[np.ix_(keep, keep)] = cov_z * np.outer(scale[keep], scale[keep])
    return cov


def strong_correlations(cov: np.ndarray, names, identified, threshold: float = STRONG_CORRELATION
                        ) -> list[tuple[str, str, float]]:
    """Pairs of identified parameters whose correlation r = C_ij / sqrt(C_ii C_jj) has
    |r| > threshold: (name_i, name_j, r)."""
    names = list(names)
    idx = [names.index(n) for n in identified]
    sub = cov[np.ix_(idx, idx)]
    d = np.sqrt(np.diag(sub))
    r = sub / np.outer(d, d)
    return [(names[idx[i]], names[idx[j]], float(r[i, j]))
            for i in range(len(idx)) for j in range(i + 1, len(idx))
            if abs(r[i, j]) > threshold]


@dataclass(frozen=True)
class FitReport:
    """A fitted parameter vector with its covariance, identifiability and convergence: what
    every calibration reports (kincal's chains and the arm's build extend it)."""

    names: tuple[str, ...]
    params: np.ndarray
    cov: np.ndarray
    identifiable: tuple[str, ...]
    unidentifiable: tuple[str, ...]
    condition_number: float
    converged: bool

    @property
    def std(self) -> np.ndarray:
        """Standard deviation of every parameter (0 for the fixed ones)."""
        return np.sqrt(np.clip(np.diag(self.cov), 0.0, None))

    def correlations(self, threshold: float = STRONG_CORRELATION
                     ) -> list[tuple[str, str, float]]:
        """Pairs of identified parameters with |r| > threshold: (name_i, name_j, r)."""
        return strong_correlations(self.cov, self.names, self.identifiable, threshold)

    def summary(self, nominal, units) -> dict:
        """The report's fields for a JSON report: every parameter with its value, nominal value,
        std and unit, the identifiable and unidentifiable names, the condition number, the
        convergence and the strong correlations."""
        return {
            "parameters": [{"name": n, "value": float(v), "nominal": float(v0), "std": float(s),
                            "unit": u}
                           for n, v, v0, s, u in zip(self.names, self.params, nominal, self.std,
                                                     units)],
            "identifiable": list(self.identifiable), "unidentifiable": list(self.unidentifiable),
            "condition_number": self.condition_number, "converged": self.converged,
            "correlations": [{"a": a, "b": b, "r": r} for a, b, r in self.correlations()]}


def report_fields(names, found: Identified, params: np.ndarray, cov: np.ndarray,
                  converged: bool) -> dict:
    """The FitReport fields by name (for FitReport or a calibration type that extends it)."""
    names = tuple(names)
    return {"names": names, "params": params, "cov": cov,
            "identifiable": tuple(names[i] for i in found.keep),
            "unidentifiable": tuple(names[i] for i in found.drop),
            "condition_number": found.condition_number, "converged": converged}


def fit(problem: Problem, found: Identified, prior: np.ndarray | None = None) -> FitReport:
    """Levenberg-Marquardt over the identified parameters from the nominal ones and the
    covariance of one kind of row (their weighted residuals' own variance); CalibrationFailed
    when it does not converge."""
    sol = solve(problem, found.keep, prior=prior)
    sol.require_converged()
    j = problem.jacobian(sol.params, found.keep)
    cov = covariance([(j, problem.residual(sol.params), 1.0)], found.keep, problem.scale, prior)
    return FitReport(**report_fields(problem.names, found, sol.params, cov, sol.converged))
