"""Simulated Table-3 AR(11) data (3604 train / 1050 validation): BIC order, 2-step MAE
against the true model, coefficient recovery, all in the paper's convention (demean=False:
constant 0, deviations from the first sample), which reproduces Table 3."""

import numpy as np
import pytest

from predict.analysis import validate
from predict.ar import fit_ar
from predict.paper import N_TRAIN, N_VALIDATION, PAPER_RATE_HZ, TABLE3, simulate_table3
from predict.predictors import LinearPredictor

N = N_TRAIN + N_VALIDATION


def test_bic_selects_order_9_to_13_in_90pct_of_seeds():
    hits = {"x": 0, "y": 0}
    seeds = 100
    for seed in range(seeds):
        train = simulate_table3(N_TRAIN, seed)
        for i, ax in enumerate("xy"):
            p = fit_ar(train[:, i], 20, "yw", demean=False).order
            hits[ax] += 9 <= p <= 13
    assert hits["x"] >= 0.9 * seeds and hits["y"] >= 0.9 * seeds, hits


@pytest.mark.slow
def test_ar_two_step_mae_within_2pct_of_true_model():
    true = LinearPredictor.from_coefs(TABLE3["x"]["coefs"], TABLE3["y"]["coefs"], PAPER_RATE_HZ)
    t = np.arange(N) / PAPER_RATE_HZ
    ratios = []
    for seed in range(30):
        xy = simulate_table3(N, 1000 + seed)
        p = LinearPredictor("ar", demean=False).fit(xy[:N_TRAIN], PAPER_RATE_HZ)
        v, vt = validate(p, t, xy, 2, N_TRAIN), validate(true, t, xy, 2, N_TRAIN)
        assert v["finite"]
        ratios.append((v["mae_x_cm"] / vt["mae_x_cm"], v["mae_y_cm"] / vt["mae_y_cm"]))
        # the true model beats hold by the theory's margin (1.05 vs 1.55 / 0.43 vs 0.90 cm)
        assert vt["mae_x_cm"] < 0.8 * vt["hold_mae_x_cm"]
        assert vt["mae_y_cm"] < 0.6 * vt["hold_mae_y_cm"]
    r = np.asarray(ratios)
    assert r.mean(axis=0).max() <= 1.02, r.mean(axis=0)
    assert np.median(r, axis=0).max() <= 1.02


def test_true_model_mae_matches_theory():
    """sigma^2 (1 + A1^2) is the 2-step error variance: MAE = sqrt(2/pi) RMSE (1.05 / 0.43)."""
    true = LinearPredictor.from_coefs(TABLE3["x"]["coefs"], TABLE3["y"]["coefs"], PAPER_RATE_HZ)
    xy = simulate_table3(20000, 5)
    v = validate(true, np.arange(20000) / PAPER_RATE_HZ, xy, 2, 2000)
    for ax in "xy":
        a1, s2 = TABLE3[ax]["coefs"][0], TABLE3[ax]["sigma2"]
        mae = 100 * np.sqrt(s2 * (1 + a1**2)) * np.sqrt(2 / np.pi)
        assert v[f"mae_{ax}_cm"] == pytest.approx(mae, rel=0.03)


def test_yule_walker_recovers_table3_coefficients():
    """Per fit of 3604 samples the asymptotic SE of A2..A10 is 0.026, so 'all 11 within
    0.05' holds in only ~60 % of single fits; we assert what the estimator guarantees:
    bias under 0.015 and >= 90 % of the coefficient errors within 0.05."""
    a = np.asarray(TABLE3["x"]["coefs"])
    errs = np.array([fit_ar(simulate_table3(N_TRAIN, s)[:, 0], 11, "yw", order=11,
                           demean=False).coefs - a
                     for s in range(100)])
    assert np.abs(errs.mean(axis=0)).max() < 0.015  # bias (Monte Carlo SE of mean 0.003)
    assert np.mean(np.abs(errs) < 0.05) >= 0.9
    assert np.abs(errs).max() < 0.15  # ~5.5 SE
