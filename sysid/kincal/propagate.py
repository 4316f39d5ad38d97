"""Error propagation of a chain calibration, after "calibration error propagation in the
kinematic chain of a six-DOF robotic manipulator's end-effector pose" (the MDH calibration
study with an AT960 laser tracker, docs/reference.md §9, its §3.2 and §4.3): per-group
sensitivity ranking, the combined standard uncertainty u and the expanded U per axis by Monte
Carlo and by linearisation (J Sigma J^T, `sysid.kincal.uncertainty`), the study's Table-3
layout, and the coverage of held-out measured poses with the unmodelled residual variance
included."""

from __future__ import annotations

import numpy as np

import sysid.kincal.uncertainty as uncertainty
from sysid.kincal.chain import GROUPS, base_frame, fk, gravity_torques, jacobians
from sysid.kincal.chain_fit import Calibration
from sysid.kincal.uncertainty import LEVEL, MC_DRAWS

AXES = ("x", "y", "z")


def robot_frame(cal: Calibration) -> np.ndarray:
    """The calibrated robot base frame in the measurement frame (4x4): the MDH study reports the
    end-effector position in the robot base frame (the table's reference frame: its nominal
    turn about the first axis, e.g. a UR's ROS base_link, undone)."""
    c, s = np.cos(cal.table.base_rz_rad), np.sin(cal.table.base_rz_rad)
    undo = np.eye(4)
    undo[:2, :2] = [[c, s], [-s, c]]
    return base_frame(cal.chain, cal.params) @ undo


def to_frame(frame: np.ndarray, x_mm: np.ndarray) -> np.ndarray:
    """Points (..., 3) of the measurement frame expressed in frame."""
    return (np.asarray(x_mm) - frame[:3, 3]) @ frame[:3, :3]


def linearised_cov(cal: Calibration, q: np.ndarray, frame: np.ndarray | None = None
                   ) -> np.ndarray:
    """Per-pose position covariance (N,3,3) mm^2 from the parameter covariance: J Sigma J^T
    (in frame's axes when given)."""
    _, jp, _ = jacobians(cal.chain, cal.params, q, joints=False)
    if frame is not None:
        # J' = R^T J: the Jacobian in the frame's axes
        jp = np.einsum("ji,njp->nip", frame[:3, :3], jp)
    return uncertainty.linearised(jp, cal.cov)


def monte_carlo(cal: Calibration, q: np.ndarray, draws: int = MC_DRAWS, seed: int = 0,
                frame: np.ndarray | None = None):
    """Monte Carlo over the parameter covariance: per-pose mean (N,3), covariance (N,3,3) and
    the central LEVEL interval (N,3,2) of the tool position, by nonlinear forward kinematics
    (in frame's coordinates when given, else the measurement frame's)."""
    q = np.atleast_2d(q)
    tau_all = gravity_torques(cal.chain, q)

    def forward(samples, points):
        # x_dn = fk(p_d, q_n) for every draw d and pose n of the batch
        qs = q[points]
        m, n_draws = len(qs), len(samples)
        tau = None if tau_all is None else np.tile(tau_all[points], (n_draws, 1))
        x = fk(cal.chain, np.repeat(samples, m, axis=0), np.tile(qs, (n_draws, 1)), tau)
        x = x.reshape(n_draws, m, 3)
        return x if frame is None else to_frame(frame, x)

    return uncertainty.monte_carlo(forward, cal.params, cal.cov, len(q), draws, seed, LEVEL)


def table3(mean_mm: np.ndarray, u_mm: np.ndarray, interval_mm: np.ndarray) -> list[dict]:
    """The MDH study's Table 3 for one pose: mean, interval, u, U = k u, relative U / |mean|
    (%), with k the half-width of the Monte Carlo interval over u."""
    rows = []
    for i, axis in enumerate(AXES):
        # k = (x_hi - x_lo) / (2 u),  U = k u
        k = float((interval_mm[i, 1] - interval_mm[i, 0]) / (2 * u_mm[i])) if u_mm[i] > 0 else 0.0
        big_u = k * float(u_mm[i])
        rel = 100 * big_u / abs(mean_mm[i]) if mean_mm[i] != 0 else float("nan")
        rows.append({"axis": axis, "mean_mm": float(mean_mm[i]),
                     "interval_mm": [float(interval_mm[i, 0]), float(interval_mm[i, 1])],
                     "u_mm": float(u_mm[i]), "U_mm": big_u, "k": k, "relative_pct": rel})
    return rows


def format_table3(rows: list[dict]) -> str:
    """The MDH study's Table 3 as text."""
    out = ["Axis | Mean Position (mm) | Uncertainty Interval (mm) | Standard Uncertainty (mm) | "
           "Expanded Uncertainty (mm) | Relative Uncertainty (%)"]
    for r in rows:
        lo, hi = r["interval_mm"]
        out.append(f"{r['axis']}    | {r['mean_mm']:18.3f} | ({lo:.3f}, {hi:.3f}) | "
                   f"{r['u_mm']:25.4f} | {r['U_mm']:25.4f} | {r['relative_pct']:.4f}")
    return "\n".join(out)


def coverage(cov_param: np.ndarray, residual_cov: np.ndarray, predicted: np.ndarray,
             measured: np.ndarray, level: float = LEVEL, dof: int | None = None,
             radius2: float | None = None) -> dict:
    """Share of held-out poses inside the LEVEL region: 3-D ellipsoid and per axis, with the
    parameter covariance alone and with the unmodelled residual covariance added. With dof
    (the fit's residual degrees of freedom, the variance being estimated) the regions are
    those of Student's t: 3 F(3, dof) for the ellipsoid, t(dof) per axis; else chi2 and
    normal. With radius2 (conformal_radius2 of the training poses) the ellipsoid with the
    residual has that squared Mahalanobis radius instead ('ellipsoid_gaussian' keeps the
    Gaussian one)."""
    from scipy.stats import chi2, norm
    from scipy.stats import f as f_dist
    from scipy.stats import t as t_dist

    e = np.asarray(measured) - np.asarray(predicted)
    # Gaussian: d^2 <= chi2_3(level), |z| <= Phi^-1((1 + level) / 2); variance estimated with
    # dof degrees of freedom: d^2 <= 3 F_{3,dof}(level), |z| <= t_dof((1 + level) / 2)
    if dof is None:
        r2, half = chi2.ppf(level, 3), norm.ppf(0.5 + level / 2)
    else:
        r2, half = 3 * f_dist.ppf(level, 3, dof), t_dist.ppf(0.5 + level / 2, dof)
    out = {}
    for label, extra in (("parameters", 0.0), ("with_residual", residual_cov)):
        total = cov_param + extra
        # d^2 = e^T C^-1 e,  z_i = |e_i| / sqrt(C_ii)
        d2 = np.einsum("ni,nij,nj->n", e, np.linalg.pinv(total), e)
        z = np.abs(e) / np.sqrt(np.clip(np.diagonal(total, axis1=1, axis2=2), 1e-300, None))
        out[label] = {"ellipsoid": float(np.mean(d2 <= r2)),
                      "per_axis": [float(np.mean(z[:, i] <= half)) for i in range(3)]}
        if label == "with_residual" and radius2 is not None:
            out[label]["ellipsoid_gaussian"] = out[label]["ellipsoid"]
            out[label]["ellipsoid"] = float(np.mean(d2 <= radius2))
            out[label]["radius2"] = float(radius2)
    return out


def loo_mahalanobis2(cal: Calibration, q: np.ndarray, measured_mm: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis distance of every training pose's leave-one-out residual under the
    predictive covariance J Sigma J^T + residual covariance (N,): the linearised jackknife,
    e_(i) = (I - H_ii)^-1 e_i with H_ii the pose's 3x3 block of the (ridge) hat matrix; the
    rejected outliers did not take part in the fit, so theirs is their plain residual."""
    keep = [cal.chain.names.index(n) for n in cal.identifiable]
    _, jp, _ = jacobians(cal.chain, cal.params, q, joints=False)
    j = jp[:, :, keep]
    sub = cal.cov[np.ix_(keep, keep)]
    e = np.asarray(measured_mm) - cal.predict(q)
    rows = np.setdiff1d(np.arange(len(q)), cal.outliers)
    # s^2 = |e|^2 / (3 N - K) over the fitted poses
    s2 = float(np.sum(e[rows] ** 2) / max(e[rows].size - len(keep), 1))
    jsj = np.einsum("nip,pq,njq->nij", j, sub, j)
    hat = jsj / s2  # cov = s2 (J^T J + prior)^-1, so J cov J^T / s2 is the hat block
    hat[list(cal.outliers)] = 0.0
    # e_(i) = (I - H_ii)^-1 e_i;  d_i^2 = e_(i)^T (J_i Sigma J_i^T + C_res)^-1 e_(i)
    e_loo = np.linalg.solve(np.eye(3) - hat, e[..., None])[..., 0]
    return np.einsum("ni,nij,nj->n", e_loo, np.linalg.inv(jsj + cal.residual_cov_mm2), e_loo)


def conformal_radius2(cal: Calibration, q: np.ndarray, measured_mm: np.ndarray,
                      level: float = LEVEL) -> float:
    """Squared radius of the LEVEL prediction ellipsoid from the training poses' own
    leave-one-out distances (jackknife conformal prediction, Barber, Candes, Ramdas and
    Tibshirani 2021, Annals of Statistics 49(1): the ceil((n+1) level)-th smallest of n):
    free of the Gaussian assumption the tracker residuals (heavy-tailed, systematic) break."""
    d2 = np.sort(loo_mahalanobis2(cal, q, measured_mm))
    # r^2 = d^2_(k), k = ceil((n + 1) level)
    k = int(np.ceil((len(d2) + 1) * level))
    return float(d2[min(k, len(d2)) - 1])


def sensitivity(cal: Calibration, q: np.ndarray) -> list[dict]:
    """Per parameter group and axis over the poses (RMS): the impact of the identified error
    (J_g dp_g, mm), the uncertainty it contributes (sqrt of J_g Sigma_gg J_g^T, mm) and the
    raw sensitivity (mm per mm or per mrad); ranked by the impact's norm."""
    _, jp, _ = jacobians(cal.chain, cal.params, q, joints=False)
    dp = cal.params - cal.chain.nominal
    scale = cal.chain.unit_scale()
    groups = np.array([p.group for p in cal.chain.params])
    rows = []
    for g in GROUPS:
        idx = np.flatnonzero(groups == g)
        if not len(idx):
            continue
        j = jp[:, :, idx]
        # impact = rms_n(J_g dp_g);  u_g^2 = mean_n diag(J_g Sigma_gg J_g^T);  raw = rms(J_g S_g)
        impact = np.sqrt(np.mean((j @ dp[idx]) ** 2, axis=0))
        var = np.einsum("nip,pq,niq->ni", j, cal.cov[np.ix_(idx, idx)], j)
        raw = np.sqrt(np.mean((j * scale[idx]) ** 2, axis=(0, 2)))
        rows.append({"group": g, "n": int(len(idx)), "impact_mm": impact.tolist(),
                     "u_mm": np.sqrt(np.mean(var, axis=0)).tolist(),
                     "sensitivity": raw.tolist()})
    rows.sort(key=lambda r: -float(np.linalg.norm(r["impact_mm"])))
    return rows


def ranking_per_axis(rows: list[dict], key: str = "impact_mm") -> dict:
    """Group names ranked per axis by one column of the sensitivity rows."""
    return {axis: [r["group"] for r in sorted(rows, key=lambda r: -r[key][i])]
            for i, axis in enumerate(AXES)}


def format_sensitivity(rows: list[dict]) -> str:
    """The sensitivity table as text, ranked, with each axis' ranking below."""
    out = ["group     n  impact x/y/z (mm)        u x/y/z (mm)             dp/dparam x/y/z"]
    for r in rows:
        out.append(f"{r['group']:<8} {r['n']:2d}  " + " ".join(f"{v:7.4f}" for v in r["impact_mm"])
                   + "  " + " ".join(f"{v:7.4f}" for v in r["u_mm"])
                   + "  " + " ".join(f"{v:7.3f}" for v in r["sensitivity"]))
    for axis, names in ranking_per_axis(rows).items():
        out.append(f"rank {axis}: " + " > ".join(names))
    return "\n".join(out)
