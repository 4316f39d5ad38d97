"""sysid on servo-like records: decimation, held commands, coloured-noise interval, peak time."""

import json
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from click.testing import CliRunner

from sysid import IdentifyOptions, ModelStructure, identify
from sysid.cli import command
from sysid.delay import coloured_covariance, residual_ar
from sysid.filters import SCAN_BLOCK, Held, bank_zoh, expm_batch, linear_scan
from sysid.identification import (
    DECIMATE_ABOVE,
    MAX_POLE_STEP,
    _resamplable,
    block_average,
    pilot_factor,
    resample_regular,
    rest_offsets,
    rest_until,
)
from sysid.paper import DOF1_DEN, DOF3_DEN
from sysid.stepinfo import step_info
from sysid.synth import (
    SERVO_DEN,
    SERVO_NUM,
    SERVO_SENSOR,
    Sensor,
    ServoPlant,
    ramp_response_at,
    servo_record,
    step_record,
    step_response_at,
)


def test_held_command_bank_matches_a_fine_sampled_command():
    den = np.array(DOF3_DEN)
    t = np.arange(0, 3, 0.01)
    ts, lv = np.array([0.0, 0.503, 1.2571, 2.0]), np.array([0.0, 1.0, -0.5, 2.0])
    fine = np.arange(0, 3, 1e-4)
    uf = np.zeros(fine.size)
    for x, level in zip(ts, lv, strict=True):
        uf[fine >= x - 1e-12] = level
    want = bank_zoh(den, fine, uf, 0.0133)[:, ::100]
    got = bank_zoh(den, t, Held(ts, lv), 0.0133)
    # the fine reference itself is only ~1e-7 accurate (lfilter poles within 1e-3 of 1)
    assert np.max(np.abs(got - want)) < 1e-6 * np.max(np.abs(want))


def test_block_average_is_exact_for_a_cubic_and_keeps_switch_times():
    rng = np.random.default_rng(0)
    t = np.sort(np.arange(4001) * 1e-3 + rng.uniform(-3e-4, 3e-4, 4001))
    t[0] = 0.0
    u = np.where(t >= t[1234], 2.0, 0.0)
    y = 1.0 + 2.0 * t - 3.0 * t**2 + 0.5 * t**3
    tc, held, yc = block_average(t, u, y, 10)
    assert np.allclose(np.diff(tc), np.diff(tc)[0])
    cubic = 1.0 + 2.0 * tc - 3.0 * tc**2 + 0.5 * tc**3
    assert np.max(np.abs(yc - cubic)) < 1e-7  # the bin mean would be off by ~h^2 x''/24 = 5e-5
    assert list(held.t_s) == [t[0], t[1234]] and list(held.levels) == [0.0, 2.0]


def test_ramp_response_is_the_integral_of_the_step_response():
    t = np.linspace(-0.1, 2.0, 20001)
    step = step_response_at(SERVO_NUM, SERVO_DEN, t)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (step[1:] + step[:-1]) * np.diff(t))])
    assert np.max(np.abs(ramp_response_at(SERVO_NUM, SERVO_DEN, t) - integral)) < 1e-6


def test_servo_record_has_the_real_record_rough_edges():
    t, u, y = servo_record(3)
    h = np.diff(t)
    assert 990 < 1 / np.median(h) < 1010 and np.std(h) > 1e-4  # ~1 kHz, irregular
    assert 19.9 < t[-1] <= 20.01
    jumps = np.diff(u)[np.diff(u) != 0]
    assert jumps.size == 10 and set(np.abs(jumps)) == {20.0, 60.0}
    q = 360.0 / 1024
    assert np.allclose(y / q, np.round(y / q))  # quantised
    _, _, x = servo_record(3, sensor=replace(SERVO_SENSOR, noise_std=0.0, quantum=0.0))
    rate = np.diff(x) / h
    assert rate.max() < 120.0 * 1.0001  # the unit-gain loop never outruns its slew-limited input
    _, _, x_free = servo_record(3, servo=ServoPlant(slew_deg_per_s=np.inf),
                                sensor=replace(SERVO_SENSOR, noise_std=0.0, quantum=0.0))
    assert (np.diff(x_free) / h).max() == pytest.approx(60 * 3.499, rel=0.01)  # 60 deg step


def test_peak_time_only_where_the_model_overshoots():
    assert step_info([1.0], [1.0, 3.0, 2.0]).peak_time_s is None  # poles -1, -2: monotone
    si = step_info([DOF1_DEN[-1]], DOF1_DEN)
    assert si.overshoot_pct > 10 and si.peak_time_s == pytest.approx(0.293, abs=1e-3)


def test_coloured_covariance_of_a_mean_under_ar1_noise():
    rho, N = 0.9, 200_000
    e = scipy.signal.lfilter([1.0], [1.0, -rho], np.random.default_rng(1).standard_normal(N))
    var = coloured_covariance(np.ones((N, 1)), e)[0, 0]
    truth = 1.0 / (1 - rho) ** 2 / N  # long-run variance of AR(1) with unit innovations
    assert var == pytest.approx(truth, rel=0.05)
    a, s2 = residual_ar(np.random.default_rng(2).standard_normal(5000))
    assert a.size == 1 and s2 == pytest.approx(1.0, rel=0.05)  # white: order 0


@pytest.mark.parametrize("scale", [1e-3, 1.0, 30.0])
def test_expm_batch_matches_scipy_expm(scale):
    M = scale * np.random.default_rng(4).standard_normal((20, 5, 5))
    want = np.array([scipy.linalg.expm(m) for m in M])
    got = expm_batch(M)
    assert np.max(np.abs(got - want) / np.abs(want).max(axis=(1, 2), keepdims=True)) < 1e-11


@pytest.mark.parametrize("N", [1, SCAN_BLOCK - 1, SCAN_BLOCK, 3 * SCAN_BLOCK + 5])
def test_blocked_linear_scan_matches_the_sequential_recursion(N):
    rng = np.random.default_rng(N)
    Phi = 0.5 * rng.standard_normal((N, 3, 3))
    d = rng.standard_normal((N, 3, 2))
    x = np.zeros((3, 2))
    want = [x]
    for k in range(N):
        x = Phi[k] @ x + d[k]
        want.append(x)
    np.testing.assert_allclose(linear_scan(Phi, d), np.array(want), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("rho", [0.0, 0.9])
def test_rest_offset_noise_enters_the_coloured_covariance(rho):
    # y = beta * step + e, fitted after subtracting the mean of the n0 rest samples: the
    # estimate is mean(e_after) - mean(e_rest), variance s_lr^2 (1/n1 + 1/n0) for long runs
    n0, n1 = 20_000, 60_000
    J = np.concatenate([np.zeros(n0), np.ones(n1)])[:, None]
    e = scipy.signal.lfilter([1.0], [1.0, -rho], np.random.default_rng(3).standard_normal(n0 + n1))
    rest = np.arange(n0 + n1) < n0
    long_run = 1.0 / (1 - rho) ** 2
    got = coloured_covariance(J, e, rest)[0, 0]
    assert got == pytest.approx(long_run * (1 / n1 + 1 / n0), rel=0.05)
    assert coloured_covariance(J, e)[0, 0] == pytest.approx(long_run / n1, rel=0.05)


def test_rest_window_is_the_samples_rest_offsets_averages():
    t = np.array([0.0, 0.1, 0.25, 0.4, 0.5])
    u = np.array([2.0, 2.0, 2.0, 3.0, 2.0])
    y = np.array([1.0, 2.0, 3.0, 9.0, 9.0])
    assert rest_offsets(u, y) == (2.0, 2.0) and rest_until(t, u) == 0.4
    assert rest_until(t, np.full(5, 1.0)) == np.inf


def test_servo_record_without_slew_recovers_the_model_fast():
    t, u, y = servo_record(7, servo=ServoPlant(slew_deg_per_s=np.inf))
    m = identify(t, u, y, ModelStructure(n_poles=3))
    truth = step_info(SERVO_NUM, SERVO_DEN)
    for k in ("rise_time_s", "settling_time_s", "peak_time_s", "bandwidth_hz"):
        assert getattr(m.step_info, k) == pytest.approx(getattr(truth, k), rel=0.05)
    assert m.delay_ci_s[0] <= 0.010 <= m.delay_ci_s[1]
    assert m.decimation > 1 and m.n_samples == t.size and m.delay_warning is None
    assert np.all(m.poles.real < 0) and m.fit_nrmse > 0.99


def test_unidentifiable_delay_is_warned_on_stderr_and_in_json(tmp_path):
    t, u, y = step_record(DOF3_DEN, Sensor(rate_hz=26.0, noise_std=0.25), duration_s=3.0,
                          steps=((0.5, 1.0),), delay_s=0.05, seed=2)
    path = tmp_path / "noisy.csv"
    np.savetxt(path, np.c_[t, u, y], delimiter=",", header="t,u,y", comments="")
    res = CliRunner().invoke(command, [str(path), "--json", "--min-fit", "0"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert d["delay_identifiable"] is False and "not identifiable" in d["delay_warning"]
    assert "warning: delay not identifiable" in res.stderr


def test_resample_regular_interpolates_only_the_output():
    rng = np.random.default_rng(3)
    t = np.sort(np.arange(3001) * 1e-3 + rng.uniform(-3e-4, 3e-4, 3001))
    t[0] = 0.0
    u = np.where(t >= t[777], 1.5, 0.0)
    grid, held, yl = resample_regular(t, u, 2.0 - 4.0 * t)
    h = float(np.median(np.diff(t)))
    assert np.allclose(np.diff(grid), h, rtol=1e-12, atol=0) and grid[-1] <= t[-1]
    assert grid[-1] > t[-1] - h
    assert np.max(np.abs(yl - (2.0 - 4.0 * grid))) < 1e-12  # a line is interpolated exactly
    assert list(held.t_s) == [t[0], t[777]] and list(held.levels) == [0.0, 1.5]
    _, _, ys = resample_regular(t, u, np.sin(3.0 * t))
    # linear interpolation error <= gap^2 max|y''| / 8, gaps <= h + 0.6 ms
    assert np.max(np.abs(ys - np.sin(3.0 * grid))) <= (h + 6e-4) ** 2 * 9.0 / 8


def test_short_irregular_record_is_fitted_on_the_grid_to_the_truth():
    t, u, y = servo_record(5, servo=ServoPlant(slew_deg_per_s=np.inf),
                           sensor=replace(SERVO_SENSOR, quantum=0.0), duration_s=2.0, n_steps=1)
    assert t.size > DECIMATE_ABOVE  # too short to decimate: the resampled full-rate path
    m = identify(t, u, y, ModelStructure(n_poles=3))
    assert m.decimation == 1 and m.n_samples == t.size
    assert m.delay_ci_s[0] <= 0.010 <= m.delay_ci_s[1]
    want = np.sort_complex(np.roots(SERVO_DEN))
    assert np.max(np.abs(np.sort_complex(m.poles) - want) / np.abs(want)) < 0.05
    assert m.fit_nrmse > 0.98  # reported on the measured samples, not on the grid


def test_pilot_picks_a_bin_that_resolves_the_true_fastest_pole():
    t, u, y = servo_record(2, servo=ServoPlant(slew_deg_per_s=np.inf),
                           sensor=replace(SERVO_SENSOR, quantum=0.0), duration_s=40.0, n_steps=10)
    u0, y0 = rest_offsets(u, y)
    first = t.size // DECIMATE_ABOVE
    h = float(np.median(np.diff(t)))
    fastest = float(np.max(np.abs(np.roots(SERVO_DEN))))
    assert fastest * first * h > MAX_POLE_STEP  # the length-only rule is too coarse here
    f = pilot_factor(t, u - u0, y - y0, ModelStructure(3, 0), first)
    assert MAX_POLE_STEP / 4 <= fastest * f * h <= MAX_POLE_STEP
    m = identify(t, u, y, ModelStructure(n_poles=3))
    assert m.decimation == f  # right first time: the fitted poles accept the pilot's bins
    assert m.delay_ci_s[0] <= 0.010 <= m.delay_ci_s[1]


def test_coarse_irregular_record_keeps_the_exact_samples():
    # 26 Hz camera stamps: |p| h ~ 0.4, too coarse to interpolate the output linearly
    t, u, y = step_record(DOF3_DEN, Sensor(rate_hz=26.0, jitter_s=0.004, noise_std=0.02),
                          duration_s=3.0, steps=((0.5, 1.0),), delay_s=0.0765, seed=4)
    a, b = identify(t, u, y), identify(t, u, y, options=IdentifyOptions(resample=False))
    assert a.delay_s == b.delay_s and np.array_equal(a.den, b.den)
    # a dropout is not jitter: no grid point may sit far from a measured sample
    t2, u2, y2 = servo_record(1, servo=ServoPlant(slew_deg_per_s=np.inf), duration_s=2.0, n_steps=1)
    keep = (t2 < 0.3) | (t2 > 0.31)
    assert not _resamplable(t2[keep]) and _resamplable(t2)
