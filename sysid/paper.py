"""Paper Table 2: the closed-loop servo models and the camera delay tau_d (docs/reference.md §2).

The closed loop of each joint under P-only position control is
B0 / (s^3 + A2 s^2 + A1 s + A0), third order, no zeros, unit DC gain (B0 = A0). The
coefficients are the fits that reproduce every row of Table 2; `TAU_D_S` is the delay the
camera-observed DoF-3 step adds. Everything that needs these numbers imports them from here.
"""

from __future__ import annotations

TABLE2 = {"MX-64": (31.9163, 513.2657, 4407.3459), "MX-28": (27.1120, 296.6156, 1273.4729)}
"""(A2, A1, A0) per servo: the DoF-1 pan on an MX-64, the DoF-3 extension on an MX-28."""

DOF1_DEN = (1.0, *TABLE2["MX-64"])
DOF3_DEN = (1.0, *TABLE2["MX-28"])
"""Denominators [1, A2, A1, A0] in descending powers of s; the numerator is [A0]."""

TABLE2_STEPS = {
    "MX-64": {"step_rad": 0.2, "rise_time_s": 0.133, "settling_time_s": 0.539,
              "overshoot_pct": 10.79, "peak_time_s": 0.293, "bandwidth_hz": 2.726},
    "MX-28": {"step_rad": 1.0, "rise_time_s": 0.294, "settling_time_s": 0.489,
              "overshoot_pct": 0.487, "peak_time_s": 0.650, "bandwidth_hz": 1.174},
}
"""Table 2's measured step responses per servo: the step's size (motor rad) and its 10-90 %
rise, 2 % settling, overshoot, peak time and -3 dB bandwidth (the `StepInfo` fields)."""
STEP_INFO_FIELDS = ("rise_time_s", "settling_time_s", "overshoot_pct", "peak_time_s",
                    "bandwidth_hz")

TAU_D_S = 0.07648
"""Camera-observed DoF-3 step: delay of e^(-tau_d s) in front of the model (s)."""
