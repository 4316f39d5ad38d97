"""The generic fit and propagation (sysid.kincal.lm_fit, sysid.kincal.uncertainty) against closed
forms: a linear model's least squares and ridge solutions and their covariances, the
identifiability of a duplicated column, the per-kind residual variance, and the Monte Carlo of
a linear model against J Sigma J^T."""

import numpy as np
import pytest

from sysid.kincal import uncertainty
from sysid.kincal.lm_fit import (
    CalibrationFailed,
    Problem,
    covariance,
    fit,
    identifiable_parameters,
    solve,
)


def _linear(a: np.ndarray, y: np.ndarray, sigma: float, scale: np.ndarray) -> Problem:
    """y ~ A p in natural units; rows divided by sigma; the fit in z = p / scale."""
    return Problem(residual=lambda p: (a @ p - y) / sigma,
                   jacobian=lambda p, cols: a[:, cols] * scale[cols] / sigma,
                   nominal=np.zeros(a.shape[1]), scale=scale,
                   names=tuple(f"p{i}" for i in range(a.shape[1])))


def _data(seed: int = 0, n: int = 60):
    rng = np.random.default_rng(seed)
    a = np.c_[np.ones(n), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n) ** 2]
    truth = np.array([0.002, -0.001, 0.0005])
    return a, truth, a @ truth + rng.normal(0, 1e-4, n)


def test_fit_is_ordinary_least_squares_in_any_scale():
    a, _, y = _data()
    p_ols = np.linalg.lstsq(a, y, rcond=None)[0]
    e = y - a @ p_ols
    s2 = e @ e / (len(y) - 3)
    cov_ols = s2 * np.linalg.inv(a.T @ a)
    for scale, sigma in ((np.full(3, 1e-3), 1e-3), (np.array([1.0, 1e-3, 10.0]), 1.0)):
        problem = _linear(a, y, sigma, scale)
        free = np.arange(3)
        found = identifiable_parameters(problem.jacobian(problem.nominal, free), free, 3)
        report = fit(problem, found)
        np.testing.assert_allclose(report.params, p_ols, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(report.cov, cov_ols, rtol=1e-8)
        assert report.identifiable == ("p0", "p1", "p2") and report.converged


def test_ridge_prior_is_the_closed_form_ridge():
    a, _, y = _data(1, 12)
    scale, sigma, prior_mm = np.full(3, 1e-3), 1e-3, 0.5
    problem = _linear(a, y, sigma, scale)
    keep = np.arange(3)
    sol = solve(problem, keep, prior=np.full(3, prior_mm))
    # min |(A S z - y) / sigma|^2 + |z / prior|^2  ->  (B^T B + I / prior^2) z = B^T y / sigma
    b = a * scale / sigma
    z = np.linalg.solve(b.T @ b + np.eye(3) / prior_mm ** 2, b.T @ (y / sigma))
    np.testing.assert_allclose(sol.z, z, rtol=1e-9)
    np.testing.assert_allclose(sol.params, z * scale, rtol=1e-9)


def test_a_duplicated_column_is_unidentifiable_and_a_narrow_one_ill_conditioned():
    a, _, y = _data(2)
    dup = np.c_[a, 2.0 * a[:, 1]]
    problem = _linear(dup, y, 1e-3, np.full(4, 1e-3))
    free = np.arange(4)
    found = identifiable_parameters(problem.jacobian(problem.nominal, free), free, 4)
    assert len(found.keep) == 3 and len(found.drop) == 1
    assert found.drop[0] in (1, 3)
    narrow = np.c_[a[:, :2], a[:, 1] + 1e-6 * a[:, 2]]
    problem = _linear(narrow, y, 1e-3, np.full(3, 1e-3))
    found = identifiable_parameters(problem.jacobian(problem.nominal, np.arange(3)),
                                    np.arange(3), 3)
    assert found.condition_number > 1e5
    with pytest.raises(CalibrationFailed, match="ill-conditioned: condition number .* exceeds "
                                                "1000; widen the poses"):
        found.check_conditioning(1000.0, "widen the poses")


def test_covariance_weighs_each_kind_of_row_by_its_own_variance():
    rng = np.random.default_rng(3)
    j1, j2 = rng.normal(size=(40, 2)), rng.normal(size=(30, 2))
    r1, r2 = rng.normal(0, 0.1, 40), rng.normal(0, 2.0, 30)
    cov = covariance([(j1, r1, 1.0), (j2, r2, 0.5)], np.arange(2), np.array([1.0, 1e-3]))
    k, n = 2, 70
    s1 = r1 @ r1 / (40 * (1 - k / n))
    s2 = r2 @ r2 / (30 * (1 - k / n))
    info = j1.T @ j1 / s1 + 0.25 * j2.T @ j2 / s2
    expect = np.linalg.inv(info) * np.outer([1.0, 1e-3], [1.0, 1e-3])
    np.testing.assert_allclose(cov, expect, rtol=1e-12)


def test_monte_carlo_of_a_linear_model_is_its_linearisation():
    rng = np.random.default_rng(4)
    q = rng.normal(size=(5, 3))
    cov = np.diag([1e-6, 4e-6, 0.0])                   # the third parameter fixed
    jac = np.stack([q, 2 * q], axis=1)                 # (N, 2 axes, 3 parameters)

    def forward(samples, points):
        return np.einsum("nkp,dp->dnk", jac[points], samples)

    mean, cov_mc, interval = uncertainty.monte_carlo(forward, np.zeros(3), cov, 5, 40_000,
                                                     seed=2, chunk_rows=80_000)
    lin = uncertainty.linearised(jac, cov)
    np.testing.assert_allclose(cov_mc, lin, rtol=0.03, atol=1e-9)
    s = uncertainty.summarise(cov_mc, interval, lin, np.diag([9e-6, 16e-6]))
    np.testing.assert_allclose(s.k, 1.96, atol=0.03)
    np.testing.assert_allclose(s.u_residual, [3e-3, 4e-3])
    np.testing.assert_allclose(s.u_total, np.hypot(s.u, s.u_residual))
    d = s.as_dict("mm")
    assert list(d) == ["u_mm", "U_mm", "k", "u_linearised_mm", "u_residual_mm", "u_total_mm"]
