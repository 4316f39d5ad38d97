"""Motion sources: AR(11) of Table 3 against statsmodels, recorded files, sines, splines."""

import numpy as np
import pytest
from statsmodels.regression.linear_model import yule_walker
from statsmodels.tsa.arima_process import ArmaProcess

from predict.motion import (
    MotionError,
    ar_motion,
    motion_from_spec,
    series_motion,
    sines_motion,
)
from predict.paper import TABLE3, simulate_ar


@pytest.mark.parametrize("axis, std_m", [("x", 0.084), ("y", 0.066)])
def test_ar_series_has_table3_statistics(axis, std_m):
    coefs, var = TABLE3[axis]["coefs"], TABLE3[axis]["sigma2"]
    x = simulate_ar(coefs, var, 60000, np.random.default_rng(0))[2000:]
    theory = ArmaProcess(np.r_[1, -np.asarray(coefs)], [1]).acovf(1)[0] * var
    assert np.sqrt(theory) == pytest.approx(std_m, rel=0.03)      # docs/reference.md §3
    assert np.var(x) == pytest.approx(theory, rel=0.15)
    rho, sigma = yule_walker(x, order=11, method="mle", result_object=False)
    np.testing.assert_allclose(rho, coefs, atol=0.03)
    assert sigma ** 2 == pytest.approx(var, rel=0.03)


def test_ar_motion_seeded_starts_at_rest():
    a, b, c = ar_motion(10.0, 1), ar_motion(10.0, 1), ar_motion(10.0, 2)
    assert np.array_equal(a.xy_m, b.xy_m) and not np.allclose(a.xy_m, c.xy_m)
    np.testing.assert_allclose(a.position(0.0), [0, 0], atol=1e-12)
    assert a.position(np.linspace(0, 10, 50)).shape == (50, 2)


def test_spline_velocity_and_acceleration_consistent():
    m = sines_motion(5.0, amplitudes_m=((0.05, 0.02),), freqs_hz=(0.5,),
                     phases_rad=((0.0, 0.0),))
    t = np.linspace(1, 4, 301)
    w = 2 * np.pi * 0.5
    np.testing.assert_allclose(m.position(t)[:, 0], 0.05 * np.sin(w * t), atol=1e-6)
    np.testing.assert_allclose(m.acceleration(t)[:, 0], -0.05 * w ** 2 * np.sin(w * t),
                               atol=2e-3)


def test_recorded_csv_via_predict_io(tmp_path):
    t = np.arange(100) / 26.0
    xy = np.column_stack([0.3 + 0.05 * np.sin(t), 0.1 * np.cos(t)])
    f = tmp_path / "m.csv"
    f.write_text("t,x,y\n" + "".join(f"{a},{b},{c}\n" for a, b, c in zip(t, *xy.T,
                                                                         strict=True)))
    m = motion_from_spec(str(f), 3.0, 0)
    np.testing.assert_allclose(m.position(t), xy - xy[0], atol=1e-12)


def test_series_bridges_gaps_and_rejects_garbage():
    t = np.arange(10.0)
    xy = np.column_stack([t, -t])
    xy[4] = np.nan
    m = series_motion(t, xy)
    np.testing.assert_allclose(m.position(4.0), [4.0, -4.0], atol=1e-9)
    with pytest.raises(MotionError, match="increase"):
        series_motion(t[::-1], xy)
    with pytest.raises(MotionError):
        motion_from_spec(str(t), 1.0, 0)


def test_real_trc_marker_drives_the_base(shared_data):
    """A real Vicon .trc marker (read by predict.io) as the wearer's motion."""
    f = shared_data / "motion" / "vicon_arm" / "ABD02.trc"
    m = motion_from_spec(f"{f}:centelbow", 2.0, 0)
    assert m.end_s > 2.0
    np.testing.assert_allclose(m.position(0.0), [0, 0], atol=1e-12)
    assert 0.01 < np.ptp(m.position(np.linspace(0, m.end_s, 500)), axis=0).max() < 1.0
    with pytest.raises(MotionError, match="nosuch"):
        motion_from_spec(f"{f}:nosuch", 2.0, 0)
