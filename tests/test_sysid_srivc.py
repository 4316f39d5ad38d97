"""SRIVC against independent truth: scipy simulations, the paper's Table 2, Rao–Garnier."""

import numpy as np
import pytest
import scipy.signal

from sysid import DelaySearch, identify
from sysid.filters import bank_foh, bank_zoh
from sysid.paper import DOF1_DEN, DOF3_DEN, STEP_INFO_FIELDS, TABLE2_STEPS, TAU_D_S
from sysid.srivc import StopRule, srivc, stabilise
from sysid.stepinfo import step_info
from sysid.synth import RAO_GARNIER_DEN, RAO_GARNIER_NUM, Sensor, prbs, step_record, zoh_response

TABLE2 = {  # paper Table 2: model, step, (rise, settling, overshoot, peak, bandwidth)
    dof: (den, TABLE2_STEPS[servo]["step_rad"],
          tuple(TABLE2_STEPS[servo][k] for k in STEP_INFO_FIELDS))
    for dof, den, servo in (("dof1", DOF1_DEN, "MX-64"), ("dof3", DOF3_DEN, "MX-28"))
}
RG_REF_STD_10DB = np.array([0.062, 1.21, 4.13, 9.45, 44.7, 76.2])


def _info_tuple(si):
    return np.array(
        [si.rise_time_s, si.settling_time_s, si.overshoot_pct, si.peak_time_s, si.bandwidth_hz]
    )


def test_zoh_bank_matches_scipy_lsim_with_fractional_delay():
    den = np.array([1.0, 2.0, 3.0, 1.5])
    h, tau = 0.1, 0.25  # 2.5 samples: the delayed switches fall mid-interval
    t = np.arange(0, 8, h)
    u = np.sign(np.sin(1.3 * t))
    u[:5] = 0
    fine = np.arange(0, t[-1] + 1e-9, h / 100)
    idx = np.searchsorted(t, fine - tau + 1e-12, side="right") - 1
    ud = np.where(idx >= 0, u[np.clip(idx, 0, None)], 0.0)
    _, ref, _ = scipy.signal.lsim(([1.0], den), ud, fine, interp=False)
    got = bank_zoh(den, t, u, tau)[0]
    assert np.max(np.abs(got - ref[::100])) < 1e-10


def test_foh_bank_matches_scipy_lsim_on_irregular_times():
    den = np.array([1.0, 2.0, 3.0, 1.5])
    rng = np.random.default_rng(0)
    t = np.sort(np.arange(0, 8, 0.1) + rng.uniform(-0.03, 0.03, 80))
    t[0] = 0.0
    y = np.sin(t)
    fine = np.linspace(0, t[-1], 80001)
    _, ref, _ = scipy.signal.lsim(([1.0, 0.0], den), np.interp(fine, t, y), fine)
    got = bank_foh(den, t, y)[1]
    assert np.max(np.abs(got - np.interp(t, fine, ref))) < 1e-7


def test_stabilise_reflects_right_half_plane_roots():
    den = np.real(np.poly([1.0, -2.0 + 3j, -2.0 - 3j]))
    np.testing.assert_allclose(np.sort_complex(np.roots(stabilise(den))),
                               np.sort_complex(np.array([-2 - 3j, -2 + 3j, -1.0])), atol=1e-9)


def test_noise_free_third_order_with_delay_recovered_to_1e6():
    t, u, y = step_record(DOF3_DEN, Sensor(rate_hz=200), duration_s=4.0,
                          steps=((0.5, 1.0), (2.0, -0.5), (3.0, 0.3)), delay_s=TAU_D_S)
    m = identify(t, u, y, delay=DelaySearch(max_delay_s=0.3))
    assert abs(m.delay_s - TAU_D_S) / TAU_D_S < 1e-6
    np.testing.assert_allclose(m.den, DOF3_DEN, rtol=1e-6)
    np.testing.assert_allclose(m.num, [DOF3_DEN[-1]], rtol=1e-6)
    assert m.converged and m.fit_nrmse > 0.999999


def test_noise_free_irregular_sampling_recovered_exactly():
    t, u, y = step_record(DOF3_DEN, Sensor(rate_hz=50, jitter_s=0.006), duration_s=4.0,
                          steps=((0.5, 1.0), (2.2, 0.2)), delay_s=TAU_D_S, seed=4)
    m = identify(t, u, y)
    assert abs(m.delay_s - TAU_D_S) / TAU_D_S < 1e-6
    np.testing.assert_allclose(m.den, DOF3_DEN, rtol=1e-6)
    res = srivc(t, u, y, 3, 0, delay=TAU_D_S)
    np.testing.assert_allclose(res.num, [DOF3_DEN[-1]], rtol=1e-6)


@pytest.mark.parametrize("name", ["dof1", "dof3"])
def test_step_info_oracle_reproduces_table2(name):
    den, _, table = TABLE2[name]
    np.testing.assert_allclose(_info_tuple(step_info([den[-1]], den)), table, rtol=0.01)


@pytest.mark.parametrize("name", ["dof1", "dof3"])
def test_paper_motor_models_identified_within_2pct_of_table2(name):
    den, step, table = TABLE2[name]
    t, u, y = step_record(den, Sensor(rate_hz=1000), duration_s=4.0,
                          steps=((0.5, step), (2.5, 0.0)), delay_s=0.0123)
    m = identify(t, u, y)
    got = _info_tuple(m.step_info)
    assert np.all(np.abs(got - table) <= 0.02 * np.abs(table)), (got, table)


@pytest.mark.parametrize("name", ["dof1", "dof3"])
def test_paper_motor_models_with_encoder_noise(name):
    """0.5 % noise at 200 Hz: time rows and bandwidth within 2 %, overshoot within 0.5 points."""
    den, step, table = TABLE2[name]
    t, u, y = step_record(den, Sensor(rate_hz=200, noise_std=0.005 * step), duration_s=4.0,
                          steps=((0.5, step), (2.5, 0.0)), seed=11)
    got = _info_tuple(identify(t, u, y, delay=None).step_info)
    rows = [0, 1, 3, 4]
    assert np.all(np.abs(got[rows] - np.take(table, rows)) <= 0.02 * np.take(table, rows))
    assert abs(got[2] - table[2]) < 0.5


def test_rao_garnier_noise_free_recovered():
    u = prbs(10, 7)
    t = np.arange(u.size) * 0.01
    x = zoh_response(RAO_GARNIER_NUM, RAO_GARNIER_DEN, u, 0.01)
    res = srivc(t, u, x, 4, 1)
    np.testing.assert_allclose(np.r_[res.den, res.num], np.r_[RAO_GARNIER_DEN, RAO_GARNIER_NUM],
                               rtol=1e-8)


@pytest.mark.slow
def test_rao_garnier_monte_carlo_10db():
    u = prbs(10, 7)
    t = np.arange(u.size) * 0.01
    x = zoh_response(RAO_GARNIER_NUM, RAO_GARNIER_DEN, u, 0.01)
    sigma = np.sqrt(x.var() / 10.0)
    truth = np.r_[RAO_GARNIER_DEN[1:], RAO_GARNIER_NUM]
    est, conv = [], []
    for seed in range(100):
        e = np.random.default_rng(seed).standard_normal(x.size) * sigma
        r = srivc(t, u, x + e, 4, 1, stop=StopRule(tol=1e-6))
        est.append(np.r_[r.den[1:], r.num])
        conv.append(r.converged)
    est = np.array(est)
    mean, std = est.mean(0), est.std(0, ddof=1)
    assert all(conv)
    assert np.all(np.abs(mean - truth) <= 0.4 * std), (mean, std)
    assert np.all(std <= 1.2 * RG_REF_STD_10DB), std
