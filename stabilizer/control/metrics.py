"""Table-4 metrics of the paper: mean and std of |dx|, |dy| (cm) of the end-effector from its
start position, plus the comparisons the reports print (reduction, gap to the oracle).

Two ticks seen (the third lost its end-effector), errors in metres:

    >>> m = table4(np.array([[0.01, -0.02], [-0.03, 0.04], [np.nan, 0.0]]))
    >>> m["samples"], round(m["mean_abs_dx_cm"], 3), round(m["std_abs_dx_cm"], 3)
    (2, 2.0, 1.414)
    >>> round(m["mean_abs_dy_cm"], 3), round(m["std_abs_dy_cm"], 3)
    (3.0, 1.414)
"""

from __future__ import annotations

import numpy as np

from stabilizer.arm.kinematics import EE_OFFSET_M, EXT_MOTOR_RANGE_RAD, EXTENSION_RANGE_M

M_TO_CM = 100.0

PAPER_TABLE4 = {
    "none": {"mean_abs_dx_cm": 5.921, "std_abs_dx_cm": 3.732,
             "mean_abs_dy_cm": 3.706, "std_abs_dy_cm": 2.402},
    "ar": {"mean_abs_dx_cm": 4.765, "std_abs_dx_cm": 3.398,
           "mean_abs_dy_cm": 2.959, "std_abs_dy_cm": 2.768},
    "reduction_x_pct": 19.4, "reduction_y_pct": 20.1,
}
"""Paper Table 4 (docs/reference.md §4): the end-effector error without prediction and with the
AR predictor at k = 2, and the reductions of the mean |dx| / |dy| the paper quotes (%)."""


def table4(err_xy_m: np.ndarray) -> dict:
    """Paper Table 4 over the ticks where the end-effector was seen: mean/std |dx|, |dy| in cm
    (std with ddof=1, like the paper's sample standard deviation)."""
    err = np.asarray(err_xy_m, float).reshape(-1, 2)
    err = err[np.all(np.isfinite(err), axis=1)]
    if len(err) < 2:
        nan = float("nan")
        return {"samples": len(err), "mean_abs_dx_cm": nan, "std_abs_dx_cm": nan,
                "mean_abs_dy_cm": nan, "std_abs_dy_cm": nan}
    # mean |e| and sample std (ddof=1) per axis, cm
    a = np.abs(err) * M_TO_CM
    return {"samples": len(err),
            "mean_abs_dx_cm": float(a[:, 0].mean()), "std_abs_dx_cm": float(a[:, 0].std(ddof=1)),
            "mean_abs_dy_cm": float(a[:, 1].mean()), "std_abs_dy_cm": float(a[:, 1].std(ddof=1))}


def reduction_pct(baseline: float, value: float) -> float:
    """Relative reduction of a mean error against a baseline, in %.

    Table 4's mean |dx| without and with AR prediction (the paper quotes 19.4 %):

    >>> none, ar = PAPER_TABLE4["none"], PAPER_TABLE4["ar"]
    >>> round(reduction_pct(none["mean_abs_dx_cm"], ar["mean_abs_dx_cm"]), 1)
    19.5
    """
    # 100 (baseline - value) / baseline
    return float(100.0 * (baseline - value) / baseline)


def gap_closed_pct(none: float, value: float, oracle: float) -> float:
    """Share of the none-to-oracle improvement a configuration achieves, in %.

    >>> gap_closed_pct(none=6.0, value=4.5, oracle=3.0)
    50.0
    """
    # 100 (none - value) / (none - oracle)
    return float(100.0 * (none - value) / (none - oracle))


def extension_saturated(goal_ext_rad: np.ndarray, tol_rad: float = 1e-9) -> int:
    """Number of ticks whose extension goal sits on a limit of its travel (EXT_MOTOR_RANGE_RAD)."""
    g = np.asarray(goal_ext_rad, float)
    g = g[np.isfinite(g)]
    lo, hi = EXT_MOTOR_RANGE_RAD
    return int(np.sum((g <= lo + tol_rad) | (g >= hi - tol_rad)))


def reach_floor(base_xy_m: np.ndarray, target_xy_m) -> np.ndarray:
    """Per tick, the end-effector error (m, signed x and y) of the reachable point nearest the
    target: zero while |target - base| is within the reach range [d3_min, d3_max] + EE_OFFSET_M,
    else the overshoot along the arm. No controller can do better on that tick."""
    # v = target - base, r = |v|; the nearest reachable point is base + v clip(r, lo, hi) / r
    v = np.asarray(target_xy_m, float) - np.asarray(base_xy_m, float).reshape(-1, 2)
    r = np.hypot(v[:, 0], v[:, 1])
    lo, hi = (EXTENSION_RANGE_M[0] + EE_OFFSET_M, EXTENSION_RANGE_M[1] + EE_OFFSET_M)
    with np.errstate(invalid="ignore", divide="ignore"):
        # e = reachable - target = -v (r - clip(r, lo, hi)) / r
        return -v * ((r - np.clip(r, lo, hi)) / r)[:, None]
