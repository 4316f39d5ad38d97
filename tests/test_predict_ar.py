"""AR estimation against statsmodels (oracle) and the paper's Table 3 roots."""

import numpy as np
import pytest
from statsmodels.regression.linear_model import burg as sm_burg
from statsmodels.regression.linear_model import yule_walker
from statsmodels.tsa.ar_model import AutoReg

from predict.ar import (
    autocovariance,
    bic,
    burg,
    diff_to_levels,
    fit_ar,
    kstep_weights,
    levinson_durbin,
    max_root_modulus,
    ols,
)
from predict.paper import TABLE3, simulate_table3


@pytest.fixture(scope="module")
def x():
    return simulate_table3(3604, 7)[:, 0]


def test_levinson_matches_statsmodels_yule_walker_all_orders(x):
    coefs, s2, _ = levinson_durbin(autocovariance(x, 15), 15)
    for p in (1, 5, 11, 15):
        rho, sigma = yule_walker(x, p, method="mle", demean=False, result_object=False)
        np.testing.assert_allclose(coefs[p - 1], rho, rtol=1e-9, atol=1e-12)
        # statsmodels returns sigma, a standard deviation: the variance is sigma**2
        assert s2[p] == pytest.approx(sigma**2, rel=1e-9)
        assert s2[p] != pytest.approx(sigma, rel=1e-3)


def test_burg_matches_statsmodels(x):
    coefs, _ = burg(x, 11)
    b, _ = sm_burg(x, 11, demean=False)
    np.testing.assert_allclose(coefs[10], b, atol=1e-10)


def test_ols_and_bic_match_autoreg(x):
    p = 11
    coefs, s2, n_eff = ols(x, p)
    res = AutoReg(x, p, trend="n").fit()
    np.testing.assert_allclose(coefs[p - 1], res.params, rtol=1e-8)
    # paper eq. 9 with the exact conditional Gaussian likelihood
    assert bic(s2, n_eff)[p - 1] == pytest.approx(-2 * res.llf + (p + 1) * np.log(n_eff),
                                                 rel=1e-9)


def test_table3_roots():
    assert max_root_modulus(TABLE3["x"]["coefs"]) == pytest.approx(0.9505, abs=1e-4)
    assert max_root_modulus(TABLE3["y"]["coefs"]) == pytest.approx(0.971, abs=1e-3)


def test_kstep_weights_equal_iterated_recursion():
    a = np.asarray(TABLE3["y"]["coefs"])
    rng = np.random.default_rng(0)
    h = list(rng.normal(size=11))  # newest first
    hist = list(h)
    for _ in range(3):
        hist.insert(0, float(np.dot(a, hist[:11])))
    assert np.dot(kstep_weights(a, 3), h) == pytest.approx(hist[0], rel=1e-12)


def test_diff_to_levels_is_the_integrated_model():
    a = np.array([0.5, -0.2, 0.1])
    c = diff_to_levels(a)
    x = np.random.default_rng(1).normal(size=10)  # x_t ... x_{t-9}, newest first
    d = x[:-1] - x[1:]  # differences, newest first
    assert np.dot(c, x[:4]) == pytest.approx(x[0] + np.dot(a, d[:3]), rel=1e-12)


def test_unstable_adjusted_yule_walker_falls_back_with_reason():
    # one smooth arm raise and return (like the Vicon recordings): the unbiased (N-k)
    # autocovariance is not positive definite; statsmodels' adjusted Yule-Walker returns an
    # unstable model and a negative variance (sigma = NaN)
    rng = np.random.default_rng(3)
    t = np.arange(200)
    x = 0.1 * (1 - np.cos(2 * np.pi * t / 200)) + rng.normal(0, 1e-4, 200)
    rho, sigma = yule_walker(x, 8, method="adjusted", demean=False, result_object=False)
    assert max_root_modulus(rho) > 1 and np.isnan(sigma)
    f = fit_ar(x, 8, "yw", adjusted=True, demean=False)
    assert f.method in ("burg", "ols")
    assert "yw" in f.fallback_reason and "unstable" in f.fallback_reason
    assert "variance" in f.fallback_reason
    assert f.stationary and f.sigma2 > 0
    # the default (biased) Yule-Walker is positive definite: stationary, no fallback
    g = fit_ar(x, 8, "yw", demean=False)
    assert g.method == "yw" and g.fallback_reason is None and g.stationary
