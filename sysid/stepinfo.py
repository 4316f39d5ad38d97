"""Step characteristics (paper Table 2) of the delay-free model, and the prediction horizon.

python-control's ``step_info`` is used on a fine simulation of the unit-DC-gain model,
minding its traps (docs/reference.md §5): it does not interpolate (so the time grid is
fine: 20 000 points over the settling horizon), does not subtract the initial value (the
response starts at 0), ignores ``final_output=0`` and measures settling against the final
value (we pass ``yfinal=1`` explicitly on the normalised response).  Its ``bandwidth``
misbehaves for a negative DC gain, so the -3 dB frequency is found here on |G(jw)/G(0)|.

python-control and scipy.optimize are imported where they are used: model files (which hold
a ``StepInfo``) and the horizon rule are read by commands that never simulate.

The paper's DoF-1 pan loop (MX-64, docs/reference.md §2), whose Table-2 row is rise 0.133 s,
settling 0.539 s, overshoot 10.79 %, peak 0.293 s, bandwidth 2.726 Hz:

>>> from sysid.paper import DOF1_DEN
>>> si = step_info([DOF1_DEN[-1]], DOF1_DEN)
>>> round(si.rise_time_s, 3), round(si.settling_time_s, 3), round(si.overshoot_pct, 1)
(0.133, 0.539, 10.8)
>>> round(si.peak_time_s, 3), round(si.bandwidth_hz, 2)
(0.293, 2.73)

and its camera-observed delay tau_d = 76.48 ms at the 26 Hz camera is k = 2 frames:

>>> from sysid.paper import TAU_D_S
>>> horizon_steps(TAU_D_S, 26.0)
2
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class StepInfo:
    """Table-2 rows: 10-90 % rise, 2 % settling, overshoot, peak time, -3 dB bandwidth.

    ``peak_time_s`` is None (JSON null) for a response that does not overshoot: a monotone
    response has no peak, and the time of its maximum is only where it stops creeping up.
    """

    rise_time_s: float
    settling_time_s: float
    overshoot_pct: float
    peak_time_s: float | None
    bandwidth_hz: float

    def to_dict(self) -> dict:
        """Plain dict with the docs/design.md key names."""
        return asdict(self)


def _normalised(num, den) -> control.TransferFunction:  # noqa: F821 (imported below)
    """num/den divided by its DC gain (which must be finite and non-zero)."""
    import control

    num = np.atleast_1d(np.asarray(num, float))
    den = np.atleast_1d(np.asarray(den, float))
    if den[-1] == 0 or num[-1] == 0:
        raise ValueError("step characteristics need a finite, non-zero DC gain")
    return control.tf(num * den[-1] / num[-1], den)


OVERSHOOT_MIN_PCT = 0.01
"""Overshoot (%) at or below which a response counts as monotone (no peak time).

Far below any overshoot a model can be said to have (paper Table 2's smallest is 0.487 %),
far above the simulation's numerical noise around the final value."""


def bandwidth_hz(num, den) -> float:
    """First frequency (Hz) where |G(jw)| falls to |G(0)|/sqrt(2), any sign of DC gain."""
    import scipy.optimize

    g = _normalised(num, den)
    b, a = np.asarray(g.num[0][0], float), np.asarray(g.den[0][0], float)
    radius = max(np.max(np.abs(np.roots(den))), 1e-6)

    # |G(jw)| - 1/sqrt(2) with G normalised to G(0) = 1, on w = 10^logw rad/s
    def db3(logw):
        s = 1j * 10.0**logw
        return np.abs(np.polyval(b, s) / np.polyval(a, s)) - 1.0 / math.sqrt(2.0)

    logw = np.linspace(math.log10(radius) - 4, math.log10(radius) + 4, 2001)
    vals = db3(logw)
    below = np.nonzero(vals < 0)[0]
    if below.size == 0:
        return float("inf")
    i = int(below[0])
    if i == 0:
        return float(10.0 ** logw[0] / (2 * math.pi))
    root = scipy.optimize.brentq(lambda v: float(db3(v)), logw[i - 1], logw[i], xtol=1e-14)
    return float(10.0**root / (2 * math.pi))


def step_info(num, den, n_points: int = 20_001) -> StepInfo:
    """Table-2 characteristics of the delay-free num/den from a fine simulation."""
    import control

    g = _normalised(num, den)
    slowest = float(np.min(np.abs(np.roots(den).real)))
    t_end = 12.0 / max(slowest, 1e-9)
    T = np.linspace(0.0, t_end, n_points)
    resp = control.step_response(g, T)
    info = control.step_info(np.asarray(resp.outputs).ravel(), T, yfinal=1.0)
    overshoot = float(info["Overshoot"])
    return StepInfo(
        rise_time_s=float(info["RiseTime"]),
        settling_time_s=float(info["SettlingTime"]),
        overshoot_pct=overshoot,
        peak_time_s=float(info["PeakTime"]) if overshoot > OVERSHOOT_MIN_PCT else None,
        bandwidth_hz=bandwidth_hz(num, den),
    )


def horizon_steps(delay_s: float, camera_rate_hz: float) -> int:
    """Prediction horizon k = ceil(tau_d / camera period) (docs/design.md), the one home of
    this rule. Floor 0: a delay-free model needs no prediction. The 1e-9 keeps an exact
    multiple (2 periods) from rounding up to 3."""
    return max(int(math.ceil(delay_s * camera_rate_hz - 1e-9)), 0)
