"""Independent truth for tests and benchmarks: exact responses of known systems.

Nothing here uses the SRIVC filter bank: step-type records are superpositions of the
analytic step response (partial fractions from ``scipy.signal.residue``) evaluated at
arbitrary (jittered) times and fractional delays; PRBS records with whole-sample delays use
``scipy.signal.cont2discrete`` (exact ZOH).  Every random thing takes a seed.
"""

from __future__ import annotations

import numpy as np
import scipy.signal

RAO_GARNIER_NUM = np.array([-6400.0, 1600.0])
RAO_GARNIER_DEN = np.array([1.0, 5.0, 408.0, 416.0, 1600.0])

_LFSR_TAPS = {8: (8, 6, 5, 4), 10: (10, 7)}


def prbs(stages: int, hold: int) -> np.ndarray:
    """Maximal-length PRBS (+/-1) of 2^stages - 1 bits, each held ``hold`` samples."""
    taps = _LFSR_TAPS[stages]
    reg = np.ones(stages, dtype=int)
    bits = np.empty(2**stages - 1, dtype=int)
    for k in range(bits.size):
        bits[k] = reg[-1]
        fb = 0
        for tp in taps:
            fb ^= reg[tp - 1]
        reg = np.roll(reg, 1)
        reg[0] = fb
    return np.repeat(2.0 * bits - 1.0, hold)


def step_response_at(num, den, t: np.ndarray) -> np.ndarray:
    """Analytic unit-step response of num/den at times t (s; 0 for t < 0), distinct poles."""
    r, p, k = scipy.signal.residue(num, np.polymul(den, [1.0, 0.0]))
    t = np.asarray(t, float)
    tt = np.maximum(t, 0.0)
    out = np.real(np.exp(np.multiply.outer(tt, p)) @ r)
    return np.where(t >= 0, out, 0.0)


def piecewise_response(num, den, t, t_switch, levels, delay_s: float = 0.0) -> np.ndarray:
    """Exact x(t) for an input that jumps to ``levels[j]`` at ``t_switch[j]`` (0 before; s)."""
    levels = np.asarray(levels, float)
    jumps = np.diff(np.concatenate([[0.0], levels]))
    x = np.zeros(np.size(t))
    for tj, dj in zip(t_switch, jumps, strict=True):
        if dj != 0.0:
            x += dj * step_response_at(num, den, np.asarray(t) - tj - delay_s)
    return x


def zoh_response(num, den, u: np.ndarray, ts: float, delay_samples: int = 0) -> np.ndarray:
    """Exact ZOH response at the samples (period ts in s), input delayed by whole samples."""
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete(scipy.signal.tf2ss(num, den), ts, "zoh")
    ud = np.concatenate([np.zeros(delay_samples), u[: u.size - delay_samples]])
    _, x, _ = scipy.signal.dlsim((Ad, Bd, Cd, Dd, ts), ud)
    return x[:, 0]


def step_record(
    den,
    num=None,
    rate_hz: float = 200.0,
    duration_s: float = 4.0,
    steps=((0.5, 1.0), (2.5, 0.0)),
    delay_s: float = 0.0,
    noise_std: float = 0.0,
    jitter_s: float = 0.0,
    seed: int = 0,
):
    """(t, u, y): command steps applied at sample times, exact delayed response plus noise.

    Timestamps are k / rate + uniform(-jitter, jitter) (first kept at 0); each command step
    starts at the first timestamp at or after its nominal time, so u is exactly ZOH.
    """
    rng = np.random.default_rng(seed)
    num = np.array([den[-1]]) if num is None else np.asarray(num, float)
    k = np.arange(int(round(duration_s * rate_hz)) + 1)
    t = k / rate_hz
    if jitter_s > 0:
        t = t + rng.uniform(-jitter_s, jitter_s, t.size)
        t[0] = 0.0
        t = np.sort(t)
    u = np.zeros(t.size)
    switches, levels = [], []
    for ts_nom, level in steps:
        i = int(np.searchsorted(t, ts_nom))
        u[i:] = level
        switches.append(t[i])
        levels.append(level)
    x = piecewise_response(num, den, t, switches, levels, delay_s)
    y = x + noise_std * rng.standard_normal(t.size)
    return t, u, y
