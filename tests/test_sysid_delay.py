"""Time-delay SRIVC against independent truth (analytic step responses, exact ZOH)."""

import numpy as np
import pytest

from predict.paper import PAPER_RATE_HZ
from sysid import DelaySearch, IdentificationFailed, IdentifyOptions, ModelStructure, identify
from sysid.paper import DOF1_DEN, DOF3_DEN, TAU_D_S
from sysid.stepinfo import horizon_steps
from sysid.synth import Sensor, prbs, step_record, zoh_response

CAMERA_HZ = PAPER_RATE_HZ


def _camera_record(seed):
    """26 Hz camera record, +/-4 ms timestamp jitter, 2 % noise, one 1 rad step."""
    return step_record(DOF3_DEN, Sensor(rate_hz=CAMERA_HZ, jitter_s=0.004, noise_std=0.02),
                       duration_s=3.0, steps=((0.5, 1.0),), delay_s=TAU_D_S, seed=seed)


@pytest.fixture(scope="module")
def encoder_model():
    """DoF-3 dynamics from a 200 Hz encoder record (0.5 % noise, no delay)."""
    t, u, y = step_record(DOF3_DEN, Sensor(rate_hz=200, noise_std=0.005), duration_s=4.0, seed=100)
    return identify(t, u, y, delay=None)


def test_horizon_of_the_paper_delay():
    assert horizon_steps(TAU_D_S, CAMERA_HZ) == 2
    assert horizon_steps(0.0, CAMERA_HZ) == 0
    assert horizon_steps(2 / CAMERA_HZ, CAMERA_HZ) == 2


@pytest.mark.slow
@pytest.mark.parametrize("den,step,tau", [(DOF1_DEN, 0.2, 0.0213), (DOF3_DEN, 1.0, TAU_D_S)])
def test_encoder_noise_delay_within_2ms(den, step, tau):
    hits = 0
    for seed in range(50):
        t, u, y = step_record(den, Sensor(rate_hz=200, noise_std=0.005 * step), duration_s=4.0,
                              steps=((0.5, step), (2.5, 0.0)), delay_s=tau, seed=seed)
        m = identify(t, u, y, delay=DelaySearch(max_delay_s=0.3))
        hits += abs(m.delay_s - tau) < 0.002
    assert hits >= 48, hits  # >= 95 % of 50


@pytest.mark.slow
def test_camera_rate_with_encoder_dynamics(encoder_model):
    errors, horizons = [], []
    for seed in range(50):
        t, u, y = _camera_record(seed)
        m = identify(t, u, y, dynamics=encoder_model, camera_rate_hz=CAMERA_HZ)
        errors.append(m.delay_s - TAU_D_S)
        horizons.append(m.horizon_steps)
        assert m.horizon_steps == (2 if m.delay_s <= 2 / CAMERA_HZ else 3)
    errors = np.array(errors)
    assert np.mean(np.abs(errors) < 0.006) >= 0.90, np.sort(errors)
    assert abs(errors.mean()) < 0.001  # no bias beyond 1 ms over 50 runs
    # tau_d = 76.48 ms is 0.44 ms below the 2-frame boundary 76.92 ms while one 26 Hz step
    # gives a ~2.7 ms standard deviation, so k = ceil(tau_hat * 26) is 2 or 3 (about half
    # each); at the truth it is 2.
    assert set(horizons) <= {2, 3}
    assert horizons.count(2) >= 15


@pytest.mark.slow
def test_camera_rate_free_dynamics_interval_coverage():
    covered, failures, n = 0, 0, 50
    for seed in range(n):
        t, u, y = _camera_record(seed)
        try:
            m = identify(t, u, y, camera_rate_hz=CAMERA_HZ)
        except IdentificationFailed:
            failures += 1
            continue
        assert np.all(m.poles.real < 0)  # nothing unstable is ever returned as a model
        lo, hi = m.delay_ci_s
        covered += lo <= TAU_D_S <= hi
    # failures count as misses: the interval must cover in >= 90 % of all runs
    assert covered >= 0.9 * n, (covered, failures)


def test_unstable_record_is_a_failure_not_a_model():
    t = np.arange(0, 3, 0.01)
    u = (t >= 0.5).astype(float)
    y = np.where(t >= 0.5, np.exp(1.5 * (t - 0.5)) - 1.0, 0.0)  # runaway: pole at +1.5
    with pytest.raises(IdentificationFailed):
        identify(t, u, y, ModelStructure(n_poles=1))


def test_delay_on_the_search_bound_is_a_failure():
    t, u, y = step_record(DOF3_DEN, Sensor(rate_hz=200), duration_s=4.0, delay_s=0.25)
    with pytest.raises(IdentificationFailed, match="max-delay"):
        identify(t, u, y, delay=DelaySearch(max_delay_s=0.1))


@pytest.mark.slow
@pytest.mark.parametrize(
    "num,den,hold",
    [([12.0], [1.0, 4.0, 4.0], 20), ([-4.0, 0.5], [1.0, 1.0, 4.0], 5)],
    ids=["12/(s2+4s+4)", "(-4s+0.5)/(s2+s+4)"],
)
def test_contsid_delay_demos(num, den, hold):
    u = prbs(8, hold)
    ts = 0.1
    t = np.arange(u.size) * ts
    x = zoh_response(num, den, u, ts, delay_samples=80)
    rng = np.random.default_rng(7)
    y = x + rng.standard_normal(x.size) * np.sqrt(x.var() / 10**1.5)  # SNR 15 dB
    m = identify(t, u, y, ModelStructure(n_poles=2, n_zeros=len(num) - 1),
                 delay=DelaySearch(max_delay_s=20.0), options=IdentifyOptions(subtract_rest=False))
    assert abs(m.delay_s - 8.0) < 0.05
    lo, hi = m.delay_ci_s
    assert lo <= 8.0 <= hi
