"""Propagation of a parameter covariance to any forward model: Monte Carlo (parameter draws
through the nonlinear model, the spread of the outputs and their central interval) beside the
linearisation J Sigma J^T, and the per-axis summary both calibrations report (standard
uncertainty u, expanded U = k u, the residual's share and the total). The chains
(`sysid.kincal.propagate`, mm) and the wearable arm (`stabilizer.arm.calibration`, m) use it.

    >>> import numpy as np
    >>> cov = np.diag([1e-6, 4e-6])                  # a 2-parameter model y = p0 + p1 x
    >>> x = np.array([0.0, 1.0])
    >>> forward = lambda s, rows: (s[:, :1] + s[:, 1:] * x[rows])[:, :, None]
    >>> mean, cov_mc, interval = monte_carlo(forward, np.zeros(2), cov, 2, 20_000, seed=1)
    >>> jac = np.stack([np.ones(2), x], 1)[:, None, :]          # (N, 1, P)
    >>> s = summarise(cov_mc, interval, linearised(jac, cov), np.zeros((1, 1)))
    >>> [round(float(v), 4) for v in (s.u[0], s.u_linearised[0])]    # RMS of 1 and sqrt(5) mm
    [0.0017, 0.0017]
    >>> round(float(s.k[0]), 2)                                        # Gaussian: 1.96
    1.96
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

MC_DRAWS = 10_000
"""10,000 Monte Carlo parameter sets (the MDH calibration study's §4.2)."""
LEVEL = 0.95
CHUNK_ROWS = 100_000
"""Points x draws evaluated per batch (bounds the memory of the Monte Carlo)."""


def factor(cov: np.ndarray) -> np.ndarray:
    """A matrix L with L L^T = cov for a positive semi-definite covariance (zero rows kept)."""
    # Sigma = V W V^T  ->  L = V W^1/2 (the fixed parameters' zero eigenvalues stay zero)
    w, v = np.linalg.eigh(cov)
    return v * np.sqrt(np.clip(w, 0.0, None))


def parameter_draws(params: np.ndarray, cov: np.ndarray, draws: int, seed: int) -> np.ndarray:
    """draws parameter vectors (D,P) from N(params, cov), seeded."""
    rng = np.random.default_rng(seed)
    # p_d = p + L xi_d,  xi_d ~ N(0, I)
    return params + rng.standard_normal((draws, len(params))) @ factor(cov).T


def spread(x: np.ndarray, level: float = LEVEL):
    """Of outputs x (D draws, N points, k axes): the mean (N,k), the covariance (N,k,k) and the
    central level interval (N,k,2) over the draws."""
    # mu = mean_d x_d,  C = sum_d (x_d - mu)(x_d - mu)^T / (D - 1)
    mean = x.mean(axis=0)
    d = x - x.mean(axis=0)
    cov = np.einsum("dni,dnj->nij", d, d) / (len(x) - 1)
    lo, hi = 50 * (1 - level), 50 * (1 + level)
    return mean, cov, np.moveaxis(np.percentile(x, [lo, hi], axis=0), 0, -1)


def monte_carlo(forward: Callable[[np.ndarray, slice], np.ndarray], params: np.ndarray,
                cov: np.ndarray, n_points: int, draws: int = MC_DRAWS, seed: int = 0,
                level: float = LEVEL, chunk_rows: int = CHUNK_ROWS):
    """Monte Carlo over the parameter covariance: forward(samples (D,P), points slice) gives
    the model's outputs (D, m, k) at those points; returns spread's mean (N,k), covariance
    (N,k,k) and level interval (N,k,2), evaluated over the points in batches."""
    samples = parameter_draws(params, cov, draws, seed)
    per = max(1, chunk_rows // max(draws, 1))
    parts = [spread(forward(samples, slice(start, start + per)), level)
             for start in range(0, n_points, per)]
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(3))


def linearised(jac: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Per-point output covariance (N,k,k) of the Jacobians (N,k,P): J Sigma J^T."""
    # C_n = J_n Sigma J_n^T
    return np.einsum("nip,pq,njq->nij", jac, cov, jac)


@dataclass(frozen=True)
class Summary:
    """Per axis, RMS over the points: the Monte Carlo and linearised standard uncertainties,
    the coverage factor k of the Monte Carlo interval, U = k u, the unmodelled residual's u
    and the total (what a new point carries)."""

    u: np.ndarray
    U: np.ndarray
    k: np.ndarray
    u_linearised: np.ndarray
    u_residual: np.ndarray
    u_total: np.ndarray
    u_per_point: np.ndarray
    """The Monte Carlo u of every point (N,k)."""

    def as_dict(self, unit: str) -> dict:
        """The summary's JSON fields, their names suffixed with the unit ('mm', 'm')."""
        return {f"u_{unit}": self.u.tolist(), f"U_{unit}": self.U.tolist(),
                "k": self.k.tolist(), f"u_linearised_{unit}": self.u_linearised.tolist(),
                f"u_residual_{unit}": self.u_residual.tolist(),
                f"u_total_{unit}": self.u_total.tolist()}


def summarise(cov_mc: np.ndarray, interval: np.ndarray, cov_lin: np.ndarray,
              residual_cov: np.ndarray) -> Summary:
    """The Summary of a Monte Carlo (covariance, interval), its linearisation and the
    residual covariance (k,k) of the fit."""
    u_mc = np.sqrt(np.diagonal(cov_mc, axis1=1, axis2=2))
    u_lin = np.sqrt(np.diagonal(cov_lin, axis1=1, axis2=2))
    # k = (x_hi - x_lo) / (2 u): the interval's half-width in standard uncertainties
    k = (interval[:, :, 1] - interval[:, :, 0]) / (2 * np.where(u_mc > 0, u_mc, np.inf))
    u_res = np.sqrt(np.diag(residual_cov))
    rms = lambda a: np.sqrt(np.mean(a ** 2, axis=0))  # noqa: E731
    # U = k u;  u_total = sqrt(u^2 + u_residual^2)
    return Summary(rms(u_mc), k.mean(axis=0) * rms(u_mc), k.mean(axis=0), rms(u_lin), u_res,
                   np.sqrt(rms(u_mc) ** 2 + u_res ** 2), u_mc)
