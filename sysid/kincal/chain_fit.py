"""Kinematic calibration from measured tool positions (and, where measured, orientations): rigid
registration, identifiability by a pivoted QR of the scaled Jacobian, Levenberg-Marquardt (seed
002 §4.2), covariance, outlier rejection, optional ridge priors (on every parameter, or on the
joint-angle harmonics alone) and gravity-deflection terms.

Scaling: 1 mrad counts as 1 mm (docs/reference.md §9), so the scaled Jacobian is in mm per
mm or mm per mrad and its condition number compares like with like.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import qr
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from clikit import FailedCheck
from sysid.kincal.chain import (
    Chain,
    RobotTable,
    build_chain,
    fk,
    fk_frames,
    gravity_torques,
    jacobians,
    rotation_jacobian,
)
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
    harmonic_prior_sigma: float | None = None
    """Ridge prior on the joint-angle harmonics only (mrad; None: prior_sigma's, if any): high
    orders fitted on some grid points must not swing on the others."""
    reject_outliers: bool = True
    max_outlier_rounds: int = 3
    rank_tol: float = RANK_TOL
    cond_limit: float = COND_LIMIT
    fixed: tuple[str, ...] = ()
    """Parameters held at their nominal values whatever the data say."""
    orientation_weight: float | None = None
    """Fit the measured tool orientation too (with a tool rotation in the chain): its rows
    weigh this multiple of their maximum-likelihood weight (position and orientation rows each
    divided by their own residual RMS, re-estimated between passes); None: positions only."""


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
    tool_alignment: np.ndarray | None = None
    """With orientation rows: the probe's mounting rotation M (measured frame = tool frame M)."""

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
                     harmonics: int = 0, tool_rotation: bool = False) -> Chain:
    """The nominal chain with its base0 set to the rigid registration onto the measurements."""
    chain = build_chain(table, gravity=gravity, harmonics=harmonics, tool_rotation=tool_rotation)
    return chain.with_base0(kabsch(fk(chain, chain.nominal, poses.q), poses.xyz_mm))


def tool_alignment(chain: Chain, params: np.ndarray, q: np.ndarray, rot: np.ndarray
                   ) -> np.ndarray:
    """The constant rotation M (3x3) that best maps the chain's tool frames onto the measured
    ones, rot ~ R_tool M (the probe's mounting, least squares in the chordal metric)."""
    r_tool = fk_frames(chain, params, q)[:, :3, :3]
    u, _, vt = np.linalg.svd(np.einsum("nji,njk->ik", r_tool, rot))
    return u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt


def identifiability(js: np.ndarray, rank_tol: float = RANK_TOL):
    """Pivoted QR of the scaled Jacobian: (identifiable column indices in pivot order,
    unidentifiable indices, condition number of the identifiable columns)."""
    _, r, piv = qr(js, mode="economic", pivoting=True)
    diag = np.abs(np.diag(r))
    rank = int(np.sum(diag > rank_tol * diag[0]))
    keep = np.sort(piv[:rank])
    sv = np.linalg.svd(js[:, keep], compute_uv=False)
    return keep, np.sort(piv[rank:]), float(sv[0] / sv[-1])


def rotation_residual_rad(r_pred: np.ndarray, r_meas: np.ndarray) -> np.ndarray:
    """World-frame rotation vector (N,3) rad taking the measured frames to the predicted ones."""
    return Rotation.from_matrix(np.einsum("nij,nkj->nik", r_pred, r_meas)).as_rotvec()


@dataclass(frozen=True)
class _Rows:
    """What the LM fits: joints, measured points and, for orientation rows, the measured tool
    rotations already turned by the probe alignment (R_meas M^T) and their weight multiplier."""

    q: np.ndarray
    xyz_mm: np.ndarray
    rot: np.ndarray | None = None
    weight: float = 1.0

    def take(self, idx) -> _Rows:
        """The subset of rows idx."""
        return _Rows(self.q[idx], self.xyz_mm[idx], None if self.rot is None else self.rot[idx],
                     self.weight)


def _residuals(chain, params, rows: _Rows, tau=None):
    """Position residuals (N,3) mm and orientation residuals (N,3) mrad (or None)."""
    if rows.rot is None:
        return fk(chain, params, rows.q, tau) - rows.xyz_mm, None
    frames = fk_frames(chain, params, rows.q, tau)
    return (frames[:, :3, 3] - rows.xyz_mm,
            1e3 * rotation_residual_rad(frames[:, :3, :3], rows.rot))


def _scaled_jacobian(chain, params, rows: _Rows, keep, scale, tau=None):
    """Scaled Jacobians of the kept parameters: position rows (3N,K) mm per mm / mrad and
    orientation rows (3N,K) mrad per mm / mrad (or None): 1 mm ~ 1 mrad (docs/reference.md §9)."""
    n_par = len(chain.params)
    _, jp, _ = jacobians(chain, params, rows.q, joints=False, tau=tau)
    jp = jp.reshape(-1, n_par)[:, keep] * scale[keep]
    if rows.rot is None:
        return jp, None
    _, jw = rotation_jacobian(chain, params, rows.q, tau)
    return jp, 1e3 * jw.reshape(-1, n_par)[:, keep] * scale[keep]


def prior_sigmas(chain: Chain, keep: np.ndarray, options: FitOptions) -> np.ndarray | None:
    """Prior standard deviation (mm / mrad) of each kept parameter, inf where it has none;
    None when no parameter has a prior."""
    sigma = np.full(len(keep), np.inf if options.prior_sigma is None else options.prior_sigma,
                    dtype=float)
    if options.harmonic_prior_sigma is not None:
        harmonic = np.isin(keep, chain.harmonic_params)
        sigma[harmonic] = options.harmonic_prior_sigma
    return None if np.all(np.isinf(sigma)) else sigma


def _solve(chain, rows: _Rows, keep, scale, z0, prior, sigma_mm, sigma_mrad):
    """LM over the scaled deviations z of the kept parameters: position rows divided by
    sigma_mm, orientation rows by sigma_mrad / weight, prior rows (prior_sigmas) when given."""
    nominal = chain.nominal
    with_prior = None if prior is None else np.flatnonzero(np.isfinite(prior))
    tau = gravity_torques(chain, rows.q)  # nominal geometry's moments: fixed during the fit
    w_rot = rows.weight / sigma_mrad

    def unpack(z):
        p = nominal.copy()
        p[keep] += z * scale[keep]
        return p

    def fun(z):
        rp, rw = _residuals(chain, unpack(z), rows, tau)
        parts = [rp.ravel() / sigma_mm]
        if rw is not None:
            parts.append(rw.ravel() * w_rot)
        if prior is not None:
            parts.append(z[with_prior] / prior[with_prior])
        return np.concatenate(parts)

    def jac(z):
        jp, jw = _scaled_jacobian(chain, unpack(z), rows, keep, scale, tau)
        parts = [jp / sigma_mm]
        if jw is not None:
            parts.append(jw * w_rot)  # d rotvec ~ d omega for the small residuals here
        if prior is not None:
            parts.append(np.eye(len(keep))[with_prior] / prior[with_prior, None])
        return np.vstack(parts)

    res = least_squares(fun, z0, jac=jac, method="lm", xtol=1e-12, ftol=1e-12, gtol=1e-12)
    return res, unpack(res.x)


def _rms(r: np.ndarray) -> float:
    """Root mean square of every component."""
    return float(np.sqrt(np.mean(r ** 2)))


def calibrate(table: RobotTable, poses: PoseSet, options: FitOptions = FitOptions(),
              base0: np.ndarray | None = None) -> Calibration:
    """Identify the chain's parameters from measured tool positions (mm) and, with
    options.orientation_weight, orientations; base0: the measurement frame's pre-transform
    (default: rigid registration of the nominal model).

    Raises CalibrationFailed when the identifiable Jacobian is ill-conditioned and no prior is
    given, or when LM does not converge; DataError when there are too few poses.
    """
    oriented = options.orientation_weight is not None
    if oriented and poses.rot is None:
        raise DataError(f"{poses.source}: no measured orientations for the orientation rows")
    if base0 is None:
        chain = registered_chain(table, poses, options.gravity, options.harmonics, oriented)
    else:
        chain = build_chain(table, gravity=options.gravity, harmonics=options.harmonics,
                            tool_rotation=oriented).with_base0(base0)
    n_par = len(chain.params)
    unknown = [n for n in options.fixed if n not in chain.names]
    if unknown:
        raise DataError(f"no parameter(s) {', '.join(unknown)} in this model")
    alignment = None
    data = _Rows(poses.q, poses.xyz_mm)
    if oriented:
        alignment = tool_alignment(chain, chain.nominal, poses.q, poses.rot)
        data = _Rows(poses.q, poses.xyz_mm, poses.rot @ alignment.T, options.orientation_weight)
    free = np.array([i for i, n in enumerate(chain.names) if n not in options.fixed])
    scale = chain.unit_scale()
    jp, jw = _scaled_jacobian(chain, chain.nominal, data, np.arange(n_par), scale)
    js = jp if jw is None else np.vstack([jp, jw])
    keep, drop, cond = identifiability(js[:, free], options.rank_tol)
    keep = free[keep]
    drop = np.sort(np.setdiff1d(np.arange(n_par), keep))
    rows_per_pose = 3 if jw is None else 6
    if rows_per_pose * len(poses) < len(keep) + 3 or len(poses) < 3:
        raise DataError(f"{len(poses)} poses are too few for {len(keep)} identifiable "
                        f"parameters (need at least "
                        f"{max(3, int(np.ceil((len(keep) + 3) / rows_per_pose)))})")
    unregularised = cond
    if options.prior_sigma is None and options.harmonic_prior_sigma is not None:
        # the harmonics' prior regularises their directions: the rest must be well posed alone
        rest = keep[~np.isin(keep, chain.harmonic_params)]
        sv = np.linalg.svd(js[:, rest], compute_uv=False)
        unregularised = float(sv[0] / sv[-1])
    if options.prior_sigma is None and unregularised > options.cond_limit:
        cond = unregularised
        raise CalibrationFailed(
            f"ill-conditioned: condition number {cond:.0f} of the scaled Jacobian exceeds "
            f"{options.cond_limit:.0f}; the poses do not excite the model (give --prior SIGMA)")
    rows = np.arange(len(poses))
    z = np.zeros(len(keep))
    sigma, sigma_rot = 1.0, 1.0
    outliers: list[int] = []
    threshold = float("inf")
    rounds = options.max_outlier_rounds if options.reject_outliers else 0
    # the prior and the orientation rows' weight are relative to the residual RMS: a second
    # pass refits with the RMS of the first
    prior = prior_sigmas(chain, keep, options)
    passes = 2 if prior is not None or oriented else 1
    for _ in range(rounds + 1):
        for _ in range(passes):
            res, params = _solve(chain, data.take(rows), keep, scale, z, prior,
                                 sigma, sigma_rot)
            z = res.x
            resid, resid_rot = _residuals(chain, params, data.take(rows))
            sigma = _rms(resid)
            if resid_rot is not None:
                sigma_rot = _rms(resid_rot)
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
    jp, jw = _scaled_jacobian(chain, params, data.take(rows), keep, scale)
    n_res = resid.size + (0 if resid_rot is None else resid_rot.size)
    # each kind of row carries its share of the fitted parameters' degrees of freedom
    s2 = float(np.sum(resid ** 2) / max(resid.size * (1 - len(keep) / n_res), 1))
    info = jp.T @ jp / s2
    if jw is not None:
        s2_rot = float(np.sum(resid_rot ** 2) / max(resid_rot.size * (1 - len(keep) / n_res), 1))
        info = info + jw.T @ jw * data.weight ** 2 / s2_rot
    if prior is not None:
        info = info + np.diag(1.0 / prior ** 2)
    cov_z = np.linalg.inv(info)
    cov = np.zeros((n_par, n_par))
    cov[np.ix_(keep, keep)] = cov_z * np.outer(scale[keep], scale[keep])
    n_rows = len(rows)
    # the unmodelled error's covariance counts the rejected poses too: they leave the parameter
    # estimate, not the error statistics a prediction of a new pose must carry
    resid_all = fk(chain, params, poses.q) - poses.xyz_mm
    resid_cov = resid_all.T @ resid_all / max(len(poses) - len(keep) / 3.0, 1.0)
    names = chain.names
    return Calibration(table, chain, params, cov, tuple(names[i] for i in keep),
                       tuple(names[i] for i in drop), cond, bool(res.success), resid_cov,
                       n_rows, tuple(sorted(outliers)), threshold, options, alignment)


def errors_mm(predicted: np.ndarray, measured: np.ndarray) -> dict:
    """Position-error statistics (mm): mean, rms, max and 95th percentile of |error|."""
    e = np.linalg.norm(np.asarray(predicted) - np.asarray(measured), axis=1)
    return {"mean_mm": float(e.mean()), "rms_mm": float(np.sqrt(np.mean(e ** 2))),
            "max_mm": float(e.max()), "p95_mm": float(np.percentile(e, 95))}
