"""Kinematic calibration from measured tool positions: rigid registration, identifiability by a
pivoted QR of the scaled Jacobian, Levenberg-Marquardt (seed 002 §4.2), covariance, outlier
rejection, optional ridge prior and gravity-deflection terms.

Scaling: 1 mrad counts as 1 mm (docs/reference.md §9), so the scaled Jacobian is in mm per
mm or mm per mrad and its condition number compares like with like.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import qr
from scipy.optimize import least_squares
from scipy.stats import chi2

from clikit import FailedCheck
from sysid.kincal.chain import Chain, RobotTable, build_chain, fk, gravity_torques, jacobians
from sysid.kincal.data import DataError, PoseSet

RANK_TOL = 1e-7
"""|R_kk| / |R_00| of the pivoted QR below which a parameter is unidentifiable (exact
redundancies such as d1 with the base z come out near 1e-13; genuine ones above 1e-4)."""

COND_LIMIT = 1000.0
"""Largest condition number of the scaled identifiable Jacobian accepted without a prior:
with 1 mm ~ 1 mrad, a larger one lets the unmodelled residual (tenths of mm) move parameter
combinations by millimetres."""

OUTLIER_FALSE_RATE = 0.01
"""Expected number of good poses rejected per data set under Gaussian residuals (the 3-D
threshold is the chi(3) quantile at 1 - rate / N: Bonferroni)."""

STRONG_CORRELATION = 0.95


class CalibrationFailed(FailedCheck):
    """A fit that failed its own checks (ill-conditioned, not converged): no model."""


@dataclass(frozen=True)
class FitOptions:
    """Model and fit options."""

    gravity: bool = False
    harmonics: int = 0
    """Orders of the sin/cos joint-angle harmonics on every revolute joint (0: none)."""
    prior_sigma: float | None = None
    """Ridge prior: parameter deviations ~ N(0, prior_sigma^2) in mm / mrad (None: no prior)."""
    reject_outliers: bool = True
    max_outlier_rounds: int = 3
    rank_tol: float = RANK_TOL
    cond_limit: float = COND_LIMIT
    fixed: tuple[str, ...] = ()
    """Parameters held at their nominal values whatever the data say."""


@dataclass(frozen=True)
class Calibration:
    """A calibrated chain: parameters, covariance, identifiability and the fit's report."""

    table: RobotTable
    chain: Chain
    params: np.ndarray
    cov: np.ndarray
    identifiable: tuple[str, ...]
    unidentifiable: tuple[str, ...]
    condition_number: float
    converged: bool
    residual_cov_mm2: np.ndarray
    """Covariance of the unmodelled residual per pose (3x3, mm^2, degrees-of-freedom corrected,
    rejected poses included)."""
    n_train: int
    outliers: tuple[int, ...] = ()
    """Rows of the training set rejected as outliers."""
    outlier_threshold_mm: float = float("inf")
    options: FitOptions = field(default_factory=FitOptions)

    @property
    def dof(self) -> int:
        """Residual degrees of freedom of the fit: 3 n_train minus the identified parameters."""
        return max(3 * self.n_train - len(self.identifiable), 1)

    @property
    def std(self) -> np.ndarray:
        """Standard deviation of every parameter (0 for the fixed ones)."""
        return np.sqrt(np.clip(np.diag(self.cov), 0.0, None))

    def predict(self, q: np.ndarray) -> np.ndarray:
        """Predicted tool positions (N,3) in the measurement frame."""
        return fk(self.chain, self.params, q)

    def correlations(self, threshold: float = STRONG_CORRELATION):
        """Pairs of identified parameters with |r| > threshold: (name_i, name_j, r)."""
        return strong_correlations(self.cov, self.chain.names, self.identifiable, threshold)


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


def kabsch(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Rigid transform (4x4) minimising |R src + t - dst|^2 (Kabsch, no scaling)."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    u, _, vt = np.linalg.svd((src - cs).T @ (dst - cd))
    s = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))])
    rot = vt.T @ s @ u.T
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = cd - rot @ cs
    return out


def registered_chain(table: RobotTable, poses: PoseSet, gravity: bool = False,
                     harmonics: int = 0) -> Chain:
    """The nominal chain with its base0 set to the rigid registration onto the measurements."""
    chain = build_chain(table, gravity=gravity, harmonics=harmonics)
    return chain.with_base0(kabsch(fk(chain, chain.nominal, poses.q), poses.xyz_mm))


def identifiability(js: np.ndarray, rank_tol: float = RANK_TOL):
    """Pivoted QR of the scaled Jacobian: (identifiable column indices in pivot order,
    unidentifiable indices, condition number of the identifiable columns)."""
    _, r, piv = qr(js, mode="economic", pivoting=True)
    diag = np.abs(np.diag(r))
    rank = int(np.sum(diag > rank_tol * diag[0]))
    keep = np.sort(piv[:rank])
    sv = np.linalg.svd(js[:, keep], compute_uv=False)
    return keep, np.sort(piv[rank:]), float(sv[0] / sv[-1])


def _solve(chain, q, meas, keep, scale, z0, prior_sigma, sigma_mm):
    """LM over the scaled deviations z of the kept parameters (prior rows when given)."""
    nominal = chain.nominal
    sigma_rows = np.broadcast_to(np.asarray(sigma_mm, float), meas.shape).reshape(-1, 1)
    tau = gravity_torques(chain, q)  # nominal geometry's moments: fixed during the fit

    def unpack(z):
        p = nominal.copy()
        p[keep] += z * scale[keep]
        return p

    def fun(z):
        r = (fk(chain, unpack(z), q, tau) - meas).ravel() / sigma_rows[:, 0]
        return r if prior_sigma is None else np.concatenate([r, z / prior_sigma])

    def jac(z):
        _, jp, _ = jacobians(chain, unpack(z), q, joints=False, tau=tau)
        j = jp.reshape(-1, len(nominal))[:, keep] * scale[keep] / sigma_rows
        return j if prior_sigma is None else np.vstack([j, np.eye(len(keep)) / prior_sigma])

    res = least_squares(fun, z0, jac=jac, method="lm", xtol=1e-12, ftol=1e-12, gtol=1e-12)
    return res, unpack(res.x)


def calibrate(table: RobotTable, poses: PoseSet, options: FitOptions = FitOptions(),
              base0: np.ndarray | None = None) -> Calibration:
    """Identify the chain's parameters from measured tool positions (mm); base0: the
    measurement frame's pre-transform (default: rigid registration of the nominal model).

    Raises CalibrationFailed when the identifiable Jacobian is ill-conditioned and no prior is
    given, or when LM does not converge; DataError when there are too few poses.
    """
    if base0 is None:
        chain = registered_chain(table, poses, options.gravity, options.harmonics)
    else:
        chain = build_chain(table, gravity=options.gravity,
                            harmonics=options.harmonics).with_base0(base0)
    n_par = len(chain.params)
    unknown = [n for n in options.fixed if n not in chain.names]
    if unknown:
        raise DataError(f"no parameter(s) {', '.join(unknown)} in this model")
    free = np.array([i for i, n in enumerate(chain.names) if n not in options.fixed])
    scale = chain.unit_scale()
    _, jp, _ = jacobians(chain, chain.nominal, poses.q, joints=False)
    js = jp.reshape(-1, n_par) * scale
    keep, drop, cond = identifiability(js[:, free], options.rank_tol)
    keep = free[keep]
    drop = np.sort(np.setdiff1d(np.arange(n_par), keep))
    if 3 * len(poses) < len(keep) + 3 or len(poses) < 3:
        raise DataError(f"{len(poses)} poses are too few for {len(keep)} identifiable "
                        f"parameters (need at least {int(np.ceil((len(keep) + 3) / 3))})")
    if options.prior_sigma is None and cond > options.cond_limit:
        raise CalibrationFailed(
            f"ill-conditioned: condition number {cond:.0f} of the scaled Jacobian exceeds "
            f"{options.cond_limit:.0f}; the poses do not excite the model (give --prior SIGMA)")
    q, meas = poses.q, poses.xyz_mm
    rows = np.arange(len(poses))
    z = np.zeros(len(keep))
    sigma = 1.0
    outliers: list[int] = []
    threshold = float("inf")
    rounds = options.max_outlier_rounds if options.reject_outliers else 0
    for _ in range(rounds + 1):
        passes = 2 if options.prior_sigma is not None else 1
        for _ in range(passes):
            res, params = _solve(chain, q[rows], meas[rows], keep, scale, z,
                                 options.prior_sigma, sigma)
            z = res.x
            resid = fk(chain, params, q[rows]) - meas[rows]
            sigma = float(np.sqrt(np.mean(resid ** 2)))
        if not options.reject_outliers:
            break
        robust = 1.4826 * float(np.median(np.abs(resid - np.median(resid, axis=0))))
        threshold = robust * float(np.sqrt(chi2.ppf(1.0 - OUTLIER_FALSE_RATE / len(rows), 3)))
        bad = np.linalg.norm(resid, axis=1) > threshold
        if not bad.any():
            break
        outliers.extend(int(i) for i in rows[bad])
        rows = rows[~bad]
    if not res.success:
        raise CalibrationFailed(f"Levenberg-Marquardt did not converge: {res.message}")
    dof = max(resid.size - len(keep), 1)
    s2 = float(np.sum(resid ** 2) / dof)
    _, jp, _ = jacobians(chain, params, q[rows], joints=False)
    j = jp.reshape(-1, n_par)[:, keep] * scale[keep]
    info = j.T @ j
    if options.prior_sigma is not None:
        info = info + np.eye(len(keep)) * s2 / options.prior_sigma ** 2
    cov_z = s2 * np.linalg.inv(info)
    cov = np.zeros((n_par, n_par))
    cov[np.ix_(keep, keep)] = cov_z * np.outer(scale[keep], scale[keep])
    n_rows = len(rows)
    # the unmodelled error's covariance counts the rejected poses too: they leave the parameter
    # estimate, not the error statistics a prediction of a new pose must carry
    resid_all = fk(chain, params, q) - meas
    resid_cov = resid_all.T @ resid_all / max(len(q) - len(keep) / 3.0, 1.0)
    names = chain.names
    return Calibration(table, chain, params, cov, tuple(names[i] for i in keep),
                       tuple(names[i] for i in drop), cond, bool(res.success), resid_cov,
                       n_rows, tuple(sorted(outliers)), threshold, options)


def errors_mm(predicted: np.ndarray, measured: np.ndarray) -> dict:
    """Position-error statistics (mm): mean, rms, max and 95th percentile of |error|."""
    e = np.linalg.norm(np.asarray(predicted) - np.asarray(measured), axis=1)
    return {"mean_mm": float(e.mean()), "rms_mm": float(np.sqrt(np.mean(e ** 2))),
            "max_mm": float(e.max()), "p95_mm": float(np.percentile(e, 95))}
