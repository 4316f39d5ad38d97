"""Table-4 metrics, confidence ellipses and the Fig. 16 plot."""

from __future__ import annotations

import numpy as np
import pytest

from predict.paper import PAPER_RATE_HZ
from stabilizer.app.plots import confidence_ellipse, plot_runs
from stabilizer.arm.kinematics import EXT_MOTOR_RANGE_RAD
from stabilizer.control.loop import LOG_COLUMNS
from stabilizer.control.metrics import (
    extension_saturated,
    gap_closed_pct,
    reach_floor,
    reduction_pct,
    table4,
)


def test_table4_by_hand_and_missing_samples_skipped():
    err = np.array([[0.01, -0.02], [-0.03, 0.04], [np.nan, 0.5]])
    m = table4(err)
    assert m["samples"] == 2
    assert m["mean_abs_dx_cm"] == pytest.approx(2.0)
    assert m["std_abs_dx_cm"] == pytest.approx(np.std([1.0, 3.0], ddof=1))
    assert m["mean_abs_dy_cm"] == pytest.approx(3.0)


def test_paper_table4_reductions():
    # Table 4: 5.921 -> 4.765 cm (x), 3.706 -> 2.959 cm (y); the paper rounds to 19.4 / 20.1 %
    assert reduction_pct(5.921, 4.765) == pytest.approx(19.52, abs=0.01)
    assert reduction_pct(3.706, 2.959) == pytest.approx(20.16, abs=0.01)
    assert gap_closed_pct(6.0, 4.0, 2.0) == pytest.approx(50.0)


def test_extension_saturation_count():
    lo, hi = EXT_MOTOR_RANGE_RAD
    assert extension_saturated(np.array([lo, hi, 0.5 * (lo + hi), np.nan])) == 2


def test_95_percent_ellipse_holds_95_percent_of_gaussian_samples():
    rng = np.random.default_rng(0)
    cov = np.array([[4.0, 1.5], [1.5, 1.0]])
    pts = rng.multivariate_normal([1.0, -2.0], cov, size=20000)
    centre, w, h, angle = confidence_ellipse(pts)
    a = np.radians(angle)
    rot = np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
    local = (pts - centre) @ rot.T
    inside = (local[:, 0] / (w / 2)) ** 2 + (local[:, 1] / (h / 2)) ** 2 <= 1
    assert inside.mean() == pytest.approx(0.95, abs=0.005)


def test_fig16_plot_is_written(tmp_path):
    rng = np.random.default_rng(1)
    runs = {}
    for name, s in (("none", 0.05), ("ar", 0.03)):
        log = np.zeros((400, len(LOG_COLUMNS)))
        log[:, LOG_COLUMNS.index("t")] = np.arange(400) / PAPER_RATE_HZ
        for c in ("err_dx", "err_dy", "base_x", "base_y", "pred_ext_x", "pred_ext_y"):
            log[:, LOG_COLUMNS.index(c)] = rng.normal(0, s, 400)
        runs[name] = log
    out = plot_runs(runs, tmp_path / "fig.png", title="test")
    assert out.stat().st_size > 20000


def test_reach_floor_is_the_overshoot_beyond_the_12_cm_travel():
    # reach 0.51..0.63 m from the base; targets 0.70 m ahead, 0.50 m diagonal, 0.57 m ahead
    base = np.array([[0.0, 0.0], [0.0, 0.0], [0.1, -0.2]])
    target = np.array([[0.0, 0.70], [0.3, 0.4], [0.1, 0.37]])
    got = np.array([reach_floor(b, t)[0] for b, t in zip(base, target, strict=True)])
    assert got == pytest.approx(np.array([[0.0, -0.07], [0.006, 0.008], [0.0, 0.0]]), abs=1e-12)
