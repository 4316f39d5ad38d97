"""Independent truth for tests and benchmarks: exact responses of known systems.

Nothing here uses the SRIVC filter bank: step-type records are superpositions of the
analytic step response (partial fractions from ``scipy.signal.residue``) evaluated at
arbitrary (jittered) times and fractional delays; PRBS records with whole-sample delays use
``scipy.signal.cont2discrete`` (exact ZOH).  Every random thing takes a seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.signal

from sysid.paper import DOF3_DEN


@dataclass(frozen=True)
class Sensor:
    """How a record is stamped and measured.

    Stamps k / ``rate_hz`` + uniform(-``jitter_s``, +``jitter_s``), sorted, the first at 0;
    the exact response plus noise of std ``noise_std`` (white, or AR(1) with coefficient
    ``ar_rho`` and the same marginal std), rounded to multiples of ``quantum`` when it is
    > 0.  ``noise_std`` and ``quantum`` are in the output's unit.
    """

    rate_hz: float
    jitter_s: float = 0.0
    noise_std: float = 0.0
    quantum: float = 0.0
    ar_rho: float = 0.0


def _measure(x: np.ndarray, sensor: Sensor, rng: np.random.Generator) -> np.ndarray:
    """y = x + noise, quantised: the sensor's reading of the exact response x."""
    w = rng.standard_normal(x.size)
    if sensor.ar_rho:
        # w_k = rho w_{k-1} + sqrt(1 - rho^2) e_k: unit marginal variance
        w = scipy.signal.lfilter([np.sqrt(1 - sensor.ar_rho**2)], [1.0, -sensor.ar_rho], w)
    y = x + sensor.noise_std * w
    if sensor.quantum > 0:
        return np.round(y / sensor.quantum) * sensor.quantum
    return y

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
    sensor: Sensor = Sensor(rate_hz=200.0),
    num=None,
    duration_s: float = 4.0,
    steps=((0.5, 1.0), (2.5, 0.0)),
    delay_s: float = 0.0,
    seed: int = 0,
):
    """(t, u, y): command steps applied at sample times, exact delayed response as ``sensor``
    reads it; ``num`` None is the unit-DC-gain numerator [den[-1]].

    ``steps`` are (nominal time s, level) pairs; each command step starts at the first
    timestamp at or after its nominal time, so u is exactly ZOH.  Jitter is drawn only when
    ``sensor.jitter_s`` > 0.
    """
    rng = np.random.default_rng(seed)
    num = np.array([den[-1]]) if num is None else np.asarray(num, float)
    k = np.arange(int(round(duration_s * sensor.rate_hz)) + 1)
    t = k / sensor.rate_hz
    if sensor.jitter_s > 0:
        t = t + rng.uniform(-sensor.jitter_s, sensor.jitter_s, t.size)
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
    return t, u, _measure(x, sensor, rng)


def ramp_response_at(num, den, t: np.ndarray) -> np.ndarray:
    """Analytic response of num/den to the unit ramp max(t, 0) at times t (s), distinct poles."""
    r, p, k = scipy.signal.residue(num, np.polymul(den, [1.0, 0.0, 0.0]))
    t = np.asarray(t, float)
    tt = np.maximum(t, 0.0)
    # residue returns the repeated pole at 0 as (1/s, 1/s^2) terms: t^(j) / j! factors
    out = np.zeros(t.size, complex)
    seen: dict[complex, int] = {}
    for ri, pi in zip(r, p, strict=True):
        key = complex(np.round(pi, 12))
        j = seen.get(key, 0)
        seen[key] = j + 1
        out += ri * tt**j / np.prod(np.arange(1, j + 1)) * np.exp(pi * tt)
    return np.where(t >= 0, np.real(out), 0.0)


def slewed_response(num, den, t, t_switch, levels, slew_per_s: float,
                    delay_s: float = 0.0) -> np.ndarray:
    """Exact x(t) when the commanded levels reach the plant through a rate limiter.

    Each command jump d at t_j becomes a ramp of slope sign(d) * slew lasting |d| / slew (the
    ramps must not overlap, which ``servo_record``'s hold times guarantee); the rate limit
    models a servo's profile velocity.  A ramp is the difference of two unit ramps.
    """
    levels = np.asarray(levels, float)
    jumps = np.diff(np.concatenate([[0.0], levels]))
    t = np.asarray(t, float)
    x = np.zeros(t.size)
    for tj, dj in zip(t_switch, jumps, strict=True):
        if dj == 0.0:
            continue
        if not np.isfinite(slew_per_s):
            x += dj * step_response_at(num, den, t - tj - delay_s)
            continue
        rate = np.sign(dj) * slew_per_s
        dur = abs(dj) / slew_per_s
        x += rate * (ramp_response_at(num, den, t - tj - delay_s)
                     - ramp_response_at(num, den, t - tj - delay_s - dur))
    return x


SERVO_DEN = np.array(DOF3_DEN)
SERVO_NUM = SERVO_DEN[-1:].copy()
"""Generating model of ``servo_record``: paper Table 2's MX-28 loop (unit DC gain)."""


@dataclass(frozen=True)
class ServoPlant:
    """The servo under test: e^(-delay_s s) num/den (descending powers of s) driven through a
    rate limiter of ``slew_deg_per_s`` (its maximum speed; ``inf`` for none).

    The MX-28 loop's peak unit-step rate is 3.50 /s, so with the defaults a 20 degree step
    needs 70 degrees/s (the limit is not active) and a 60 degree step 210 degrees/s (active).
    """

    num: tuple[float, ...] = tuple(SERVO_NUM)
    den: tuple[float, ...] = tuple(SERVO_DEN)
    delay_s: float = 0.010
    slew_deg_per_s: float = 120.0


SERVO_SENSOR = Sensor(rate_hz=1000.0, jitter_s=0.3e-3, noise_std=0.1, quantum=360.0 / 1024)
"""A logging PC stamping serial reads at ~1 kHz, irregularly, and a 1024-tick-per-turn
hobby-servo potentiometer ADC (degrees; coarser than the simulator's 4096-tick encoder)."""


def servo_record(
    seed: int = 0,
    servo: ServoPlant = ServoPlant(),
    sensor: Sensor = SERVO_SENSOR,
    duration_s: float = 20.0,
    sizes_deg=(20.0, 60.0),
    n_steps: int = 5,
):
    """(t, u, y) like a real hobby-servo step test: the generator of the sysid acceptance records.

    - stamps and measurement: ``sensor`` (jitter drawn always, unlike ``step_record``);
    - command u (degrees): ``n_steps`` up/down pulses over ``duration_s``, alternating the two
      ``sizes_deg`` (small, large, small, ...), each up for half its slot and back to 0 for
      the rest, switches at sample stamps (u is exactly zero-order hold);
    - plant: ``servo``, the command through its rate limiter.

    Everything is exact (analytic step/ramp responses, no filter bank) and seeded.
    """
    rng = np.random.default_rng(seed)
    k = np.arange(int(round(duration_s * sensor.rate_hz)) + 1)
    t = k / sensor.rate_hz + rng.uniform(-sensor.jitter_s, sensor.jitter_s, k.size)
    t[0] = 0.0
    t = np.sort(t)
    slot = duration_s / (n_steps + 0.5)
    switches, levels = [], []
    u = np.zeros(t.size)
    for i in range(n_steps):
        size = sizes_deg[i % len(sizes_deg)]
        for t_nom, level in ((0.5 * slot + i * slot, size), (slot + i * slot, 0.0)):
            j = int(np.searchsorted(t, t_nom))
            u[j:] = level
            switches.append(t[j])
            levels.append(level)
    x = slewed_response(np.asarray(servo.num, float), np.asarray(servo.den, float), t, switches,
                        levels, servo.slew_deg_per_s, servo.delay_s)
    return t, u, _measure(x, sensor, rng)
