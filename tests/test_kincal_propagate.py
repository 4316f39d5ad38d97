"""kincal error propagation (the MDH calibration study's): Monte Carlo vs linearisation,
Table-3 layout, coverage on held-out synthetic poses, sensitivity ranking."""

import numpy as np
from scipy.stats import chi2

from sysid.kincal import propagate, robots
from sysid.kincal.chain_fit import calibrate
from sysid.kincal.synth import as_built, measure, random_joints


def _cal(seed=0, n=60, noise=0.05):
    robot = as_built(robots.UR10, seed)
    return robot, calibrate(robots.UR10, measure(robot, random_joints(n, 6, seed + 1), noise, 2))


def test_monte_carlo_std_matches_linearisation_within_5_percent():
    _, cal = _cal()
    q = random_joints(20, 6, 3)
    _, cov, interval = propagate.monte_carlo(cal, q, draws=10_000, seed=4)
    u_mc = np.sqrt(np.diagonal(cov, axis1=1, axis2=2))
    u_lin = np.sqrt(np.diagonal(propagate.linearised_cov(cal, q), axis1=1, axis2=2))
    assert np.all(np.abs(u_mc / u_lin - 1) < 0.05)
    rows = propagate.table3(q[0] * 0 + 500.0, u_mc[0], interval[0])
    assert [r["axis"] for r in rows] == ["x", "y", "z"]
    for r in rows:  # Gaussian draws: the central 95 % half-width is 1.96 u
        assert abs(r["k"] - 1.96) < 0.06
        assert np.isclose(r["relative_pct"], 100 * r["U_mm"] / 500.0)
    text = propagate.format_table3(rows)
    assert "Expanded Uncertainty (mm)" in text and "Relative Uncertainty (%)" in text


def test_monte_carlo_is_seeded():
    _, cal = _cal()
    q = random_joints(3, 6, 5)
    a = propagate.monte_carlo(cal, q, 500, seed=1)[1]
    b = propagate.monte_carlo(cal, q, 500, seed=1)[1]
    c = propagate.monte_carlo(cal, q, 500, seed=2)[1]
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_coverage_of_held_out_poses_with_residual_variance():
    # noise is the only unmodelled error: parameter + residual covariance should cover ~95 %
    robot, cal = _cal(seed=1, n=50, noise=0.05)
    q = random_joints(1000, 6, 7)
    measured = robot.position(q) + np.random.default_rng(8).normal(0, 0.05, (1000, 3))
    cov = propagate.linearised_cov(cal, q)
    c = propagate.coverage(cov, cal.residual_cov_mm2, cal.predict(q), measured)
    assert 0.92 <= c["with_residual"]["ellipsoid"] <= 0.98
    assert c["parameters"]["ellipsoid"] < c["with_residual"]["ellipsoid"]
    assert chi2.ppf(0.95, 3) > 7.8  # the 3-D region is the chi2(3) ellipsoid


def test_sensitivity_ranks_the_group_that_carries_the_error():
    robot = as_built(robots.UR10, 2, length_mm=0.0, angle_rad=0.0)
    params = robot.params.copy()
    names = robot.chain.names
    params[names.index("a2")] += 2.0
    params[names.index("a3")] -= 1.5
    robot = type(robot)(robot.chain, params)
    cal = calibrate(robots.UR10, measure(robot, random_joints(100, 6, 3), 0.01, 4))
    rows = propagate.sensitivity(cal, random_joints(50, 6, 5))
    assert rows[0]["group"] == "length"
    ranking = propagate.ranking_per_axis(rows)
    assert all(order[0] == "length" for order in ranking.values())


def test_linearised_jackknife_residual_equals_the_refit_one():
    # the leave-one-out distance of a pose: refit without it (independent truth) vs the hat
    from sysid.kincal.chain_fit import FitOptions
    robot = as_built(robots.UR10, 4)
    poses = measure(robot, random_joints(60, 6, 5), 0.05, 6)
    opts = FitOptions(reject_outliers=False)
    cal = calibrate(robots.UR10, poses, opts)
    d2 = propagate.loo_mahalanobis2(cal, poses.q, poses.xyz_mm)
    total = propagate.linearised_cov(cal, poses.q) + cal.residual_cov_mm2
    for i in (0, 17, 42):
        rest = np.delete(np.arange(60), i)
        refit = calibrate(robots.UR10, poses.take(rest), opts, cal.chain.base0)
        e = poses.xyz_mm[i] - refit.predict(poses.q[i:i + 1])[0]
        assert np.isclose(d2[i], e @ np.linalg.inv(total[i]) @ e, rtol=0.05)


def test_conformal_radius_covers_heavy_tailed_held_out_errors():
    # Student-t (3 dof) tracker errors: the jackknife radius still covers ~95 %
    robot = as_built(robots.UR10, 5)
    rng = np.random.default_rng(9)
    q_train, q_test = random_joints(80, 6, 10), random_joints(3000, 6, 11)
    m_train = robot.position(q_train) + 0.03 * rng.standard_t(3, (80, 3))
    m_test = robot.position(q_test) + 0.03 * rng.standard_t(3, (3000, 3))
    from sysid.kincal.data import PoseSet, grid_groups
    cal = calibrate(robots.UR10, PoseSet(q_train, m_train, grid_groups(q_train * 1e3)))
    r2 = propagate.conformal_radius2(cal, q_train, m_train)
    c = propagate.coverage(propagate.linearised_cov(cal, q_test), cal.residual_cov_mm2,
                           cal.predict(q_test), m_test, dof=cal.dof, radius2=r2)
    assert 0.92 <= c["with_residual"]["ellipsoid"] <= 0.98
    assert c["with_residual"]["radius2"] == r2
    assert "ellipsoid_gaussian" in c["with_residual"]
