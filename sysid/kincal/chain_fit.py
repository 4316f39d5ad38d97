"""Kinematic calibration of a chain from measured tool positions (and, where measured,
orientations): rigid registration, the chain's residual rows for the generic fit
(`sysid.kincal.lm_fit`: identifiability by a pivoted QR of the scaled Jacobian, Levenberg-Marquardt,
covariance), outlier rejection, optional ridge priors (on every parameter, or on the
joint-angle harmonics alone) and gravity-deflection terms.

Scaling: 1 mrad counts as 1 mm (docs/reference.md §9), so the scaled Jacobian is in mm per
mm or mm per mrad and its condition number compares like with like.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from sysid.kincal.chain import (
    Chain,
    fk,
    fk_frames,
    gravity_torques,
    jacobians,
    rotation_jacobian,
)
from sysid.kincal.data import DataError, PoseSet
from sysid.kincal.dh import RobotTable, build_chain
from sysid.kincal.lm_fit import (
    COND_LIMIT,
    RANK_TOL,
    FitReport,
    Identified,
    Problem,
    Solution,
    covariance,
    identifiable_parameters,
    report_fields,
    solve,
)

OUTLIER_FALSE_RATE = 0.01
"""Expected number of good poses rejected per data set under Gaussian residuals (the 3-D
threshold is the chi(3) quantile at 1 - rate / N: Bonferroni)."""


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
class Calibration(FitReport):
    """A calibrated chain: the fit's report (parameters, covariance, identifiability) with the
    robot, the chain and the residual statistics."""

    table: RobotTable
    chain: Chain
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

    def predict(self, q: np.ndarray) -> np.ndarray:
        """Predicted tool positions (N,3) in the measurement frame."""
        return fk(self.chain, self.params, q)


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


def rotation_residual_rad(r_pred: np.ndarray, r_meas: np.ndarray) -> np.ndarray:
    """World-frame rotation vector (N,3) rad taking the measured frames to the predicted ones."""
    from scipy.spatial.transform import Rotation

    # omega = log(R_pred R_meas^T)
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


def chain_problem(chain: Chain, rows: _Rows, sigma_mm: float = 1.0, sigma_mrad: float = 1.0
                  ) -> Problem:
    """The generic fit's problem of a chain and its rows: position rows divided by sigma_mm,
    orientation rows by sigma_mrad / weight, the parameters scaled 1 mm ~ 1 mrad."""
    tau = gravity_torques(chain, rows.q)  # nominal geometry's moments: fixed during the fit
    scale = chain.unit_scale()
    w_rot = rows.weight / sigma_mrad

    def residual(p):
        # r = [(x(p) - x_meas) / sigma_mm ; w log(R(p) R_meas^T) / sigma_mrad]
        rp, rw = _residuals(chain, p, rows, tau)
        parts = [rp.ravel() / sigma_mm]
        if rw is not None:
            parts.append(rw.ravel() * w_rot)
        return np.concatenate(parts)

    def jacobian(p, cols):
        # d r / d z = [J_x S / sigma_mm ; w J_omega S / sigma_mrad]
        jp, jw = _scaled_jacobian(chain, p, rows, cols, scale, tau)
        parts = [jp / sigma_mm]
        if jw is not None:
            parts.append(jw * w_rot)  # d rotvec ~ d omega for the small residuals here
        return np.vstack(parts)

    return Problem(residual, jacobian, chain.nominal, scale, tuple(chain.names))


def _rms(r: np.ndarray) -> float:
    """Root mean square of every component."""
    return float(np.sqrt(np.mean(r ** 2)))


def _prepared(table: RobotTable, poses: PoseSet, options: FitOptions,
              base0: np.ndarray | None) -> tuple[Chain, _Rows, np.ndarray | None]:
    """The registered chain, its rows (orientations turned by the probe alignment) and that
    alignment; DataError for missing orientations or unknown fixed parameters."""
    oriented = options.orientation_weight is not None
    if oriented and poses.rot is None:
        raise DataError(f"{poses.source}: no measured orientations for the orientation rows")
    if base0 is None:
        chain = registered_chain(table, poses, options.gravity, options.harmonics, oriented)
    else:
        chain = build_chain(table, gravity=options.gravity, harmonics=options.harmonics,
                            tool_rotation=oriented).with_base0(base0)
    unknown = [n for n in options.fixed if n not in chain.names]
    if unknown:
        raise DataError(f"no parameter(s) {', '.join(unknown)} in this model")
    if not oriented:
        return chain, _Rows(poses.q, poses.xyz_mm), None
    alignment = tool_alignment(chain, chain.nominal, poses.q, poses.rot)
    return chain, _Rows(poses.q, poses.xyz_mm, poses.rot @ alignment.T,
                        options.orientation_weight), alignment


def _identified(chain: Chain, data: _Rows, options: FitOptions) -> Identified:
    """The identifiable free parameters (the unweighted rows' scaled Jacobian at the nominal
    chain); DataError for too few poses, CalibrationFailed for an ill-conditioned problem
    without a prior (with a harmonics-only prior: the rest must be well posed alone)."""
    n_par = len(chain.params)
    free = np.array([i for i, n in enumerate(chain.names) if n not in options.fixed])
    jp, jw = _scaled_jacobian(chain, chain.nominal, data, np.arange(n_par), chain.unit_scale())
    js = jp if jw is None else np.vstack([jp, jw])
    found = identifiable_parameters(js[:, free], free, n_par, options.rank_tol)
    keep = found.keep
    rows_per_pose = 3 if jw is None else 6
    n = len(data.q)
    if rows_per_pose * n < len(keep) + 3 or n < 3:
        raise DataError(f"{n} poses are too few for {len(keep)} identifiable "
                        f"parameters (need at least "
                        f"{max(3, int(np.ceil((len(keep) + 3) / rows_per_pose)))})")
    if options.prior_sigma is not None:
        return found
    unregularised = found
    if options.harmonic_prior_sigma is not None:
        rest = keep[~np.isin(keep, chain.harmonic_params)]
        sv = np.linalg.svd(js[:, rest], compute_uv=False)
        unregularised = replace(found, condition_number=float(sv[0] / sv[-1]))
    unregularised.check_conditioning(
        options.cond_limit, "the poses do not excite the model (give --prior SIGMA)")
    return found


@dataclass
class _Rounds:
    """The state of the outlier rounds: rows in the fit, rejected rows, the last solution and
    its residuals, the residual RMS of each kind of row."""

    rows: np.ndarray
    z: np.ndarray
    outliers: list[int] = field(default_factory=list)
    threshold: float = float("inf")
    sigma: float = 1.0
    sigma_rot: float = 1.0
    solution: Solution | None = None
    resid: np.ndarray | None = None
    resid_rot: np.ndarray | None = None


def _fit_rounds(chain: Chain, data: _Rows, keep: np.ndarray, prior: np.ndarray | None,
                options: FitOptions) -> _Rounds:
    """LM on the rows, refitted without the outliers until none is left (at most
    max_outlier_rounds); the prior and the orientation rows' weight are relative to the
    residual RMS: a second pass refits with the RMS of the first."""
    state = _Rounds(np.arange(len(data.q)), np.zeros(len(keep)))
    rounds = options.max_outlier_rounds if options.reject_outliers else 0
    passes = 2 if prior is not None or data.rot is not None else 1
    for _ in range(rounds + 1):
        for _ in range(passes):
            rows = data.take(state.rows)
            state.solution = solve(chain_problem(chain, rows, state.sigma, state.sigma_rot),
                                   keep, state.z, prior)
            state.z = state.solution.z
            state.resid, state.resid_rot = _residuals(chain, state.solution.params, rows)
            state.sigma = _rms(state.resid)
            if state.resid_rot is not None:
                state.sigma_rot = _rms(state.resid_rot)
        if not options.reject_outliers or not _reject(state):
            break
    return state


def _reject(state: _Rounds) -> bool:
    """Drop the rows whose residual exceeds the robust chi(3) threshold; whether any was."""
    from scipy.stats import chi2

    # sigma_robust = 1.4826 MAD;  threshold = sigma_robust sqrt(chi2_3^-1(1 - rate / N))
    resid = state.resid
    robust = 1.4826 * float(np.median(np.abs(resid - np.median(resid, axis=0))))
    state.threshold = robust * float(np.sqrt(chi2.ppf(1.0 - OUTLIER_FALSE_RATE
                                                      / len(state.rows), 3)))
    bad = np.linalg.norm(resid, axis=1) > state.threshold
    if not bad.any():
        return False
    state.outliers.extend(int(i) for i in state.rows[bad])
    state.rows = state.rows[~bad]
    return True


def calibrate(table: RobotTable, poses: PoseSet, options: FitOptions = FitOptions(),
              base0: np.ndarray | None = None) -> Calibration:
    """Identify the chain's parameters from measured tool positions (mm) and, with
    options.orientation_weight, orientations; base0: the measurement frame's pre-transform
    (default: rigid registration of the nominal model).

    Raises CalibrationFailed when the identifiable Jacobian is ill-conditioned and no prior is
    given, or when LM does not converge; DataError when there are too few poses.
    """
    chain, data, alignment = _prepared(table, poses, options, base0)
    found = _identified(chain, data, options)
    keep = found.keep
    prior = prior_sigmas(chain, keep, options)
    state = _fit_rounds(chain, data, keep, prior, options)
    state.solution.require_converged()
    params = state.solution.params
    jp, jw = _scaled_jacobian(chain, params, data.take(state.rows), keep, chain.unit_scale())
    blocks = [(jp, state.resid, 1.0)]
    if jw is not None:
        blocks.append((jw, state.resid_rot, data.weight))
    cov = covariance(blocks, keep, chain.unit_scale(), prior)
    # the unmodelled error's covariance counts the rejected poses too: they leave the parameter
    # estimate, not the error statistics a prediction of a new pose must carry
    # C_res = E^T E / (N - K / 3)
    resid_all = fk(chain, params, poses.q) - poses.xyz_mm
    resid_cov = resid_all.T @ resid_all / max(len(poses) - len(keep) / 3.0, 1.0)
    return Calibration(**report_fields(chain.names, found, params, cov,
                                       state.solution.converged),
                       table=table, chain=chain, residual_cov_mm2=resid_cov,
                       n_train=len(state.rows), outliers=tuple(sorted(state.outliers)),
                       outlier_threshold_mm=state.threshold, options=options,
                       tool_alignment=alignment)


def errors_mm(predicted: np.ndarray, measured: np.ndarray) -> dict:
    """Position-error statistics (mm): mean, rms, max and 95th percentile of |error|."""
    e = np.linalg.norm(np.asarray(predicted) - np.asarray(measured), axis=1)
    return {"mean_mm": float(e.mean()), "rms_mm": float(np.sqrt(np.mean(e ** 2))),
            "max_mm": float(e.max()), "p95_mm": float(np.percentile(e, 95))}
