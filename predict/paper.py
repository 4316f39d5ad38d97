"""Paper Table 3: AR(11) coefficients A1..A11 and innovation variance (m^2) of the base's x
and y motion, the sampling rate and data sizes it was fitted on, and a simulator of such
series (the benchmark's and tests' ground truth); docs/reference.md section 3.

Worked example: if the motion truly followed Table 3, the best 2-step prediction error has
variance sigma^2 (1 + A1^2) (the first two terms of the MA(infinity) form, psi_0 = 1,
psi_1 = A1), so no predictor can do better than an RMSE of 1.31 cm in x and 0.54 cm in y:

>>> import math
>>> for ax in ("x", "y"):
...     a1, s2 = TABLE3[ax]["coefs"][0], TABLE3[ax]["sigma2"]
...     print(ax, round(100 * math.sqrt(s2 * (1 + a1 ** 2)), 2), "cm")
x 1.31 cm
y 0.54 cm

Both models are stationary: the largest characteristic root moduli are 0.9505 and 0.971.

>>> from predict.ar import max_root_modulus
>>> [round(max_root_modulus(TABLE3[ax]["coefs"]), 4) for ax in ("x", "y")]
[0.9505, 0.9713]
"""

from __future__ import annotations

import numpy as np

TABLE3 = {
    "x": {"coefs": (1.2619, -0.0722, -0.0686, 0.0050, -0.0406, -0.2326, 0.2070, -0.0372,
                    -0.1961, 0.1999, -0.0510), "sigma2": 6.6439e-5},
    "y": {"coefs": (1.6304, -0.3713, -0.2085, -0.1065, 0.0342, -0.0755, 0.2587, -0.1537,
                    -0.1247, 0.0516, 0.0598), "sigma2": 8.0532e-6},
}
PAPER_RATE_HZ = 26.0  # camera frames per second of the recordings behind Table 3
N_TRAIN, N_VALIDATION = 3604, 1050  # samples the paper fitted on and validated on
TRAIN_FRACTION = round(N_TRAIN / (N_TRAIN + N_VALIDATION), 2)
"""The paper's chronological training share, 0.77 (`predict --split` by default)."""


def simulate_ar(coefs, sigma2: float, n: int, rng: np.random.Generator) -> np.ndarray:
    """n samples of x_t = sum A_i x_{t-i} + e_t, e ~ N(0, sigma2), starting at rest: the first
    sample is the initial position 0 (and so are the p before it), as in the paper."""
    a = np.asarray(coefs, float)
    p = len(a)
    e = rng.normal(0.0, np.sqrt(sigma2), n)
    x = np.zeros(n + p)
    ar = a[::-1]
    for t in range(n):
        x[t + p] = ar @ x[t: t + p] + e[t]
    return x[p - 1: p - 1 + n]


def simulate_table3(n: int, seed: int) -> np.ndarray:
    """(n, 2) series in metres from the Table 3 x and y models (independent), one seed."""
    rng = np.random.default_rng(seed)
    return np.column_stack([simulate_ar(TABLE3[ax]["coefs"], TABLE3[ax]["sigma2"], n, rng)
                            for ax in ("x", "y")])
