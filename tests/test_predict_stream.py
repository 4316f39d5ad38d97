"""Streaming behaviour of every predictor: the interface, known-model arithmetic, Kalman
against statsmodels' filter, dropped frames (NaN / None / timestamp gaps), save/load."""

import json

import numpy as np
import pytest
from statsmodels.tsa.statespace.mlemodel import MLEModel

from predict import PREDICTORS, Predictor, StreamingPredictor, load_predictor, make_predictor
from predict.analysis import stream_predictions
from predict.kalman import kinematic_F
from predict.paper import PAPER_RATE_HZ, TABLE3, simulate_table3
from predict.predictors import LinearPredictor, anchored_deviations

RATE = PAPER_RATE_HZ


@pytest.fixture(scope="module")
def data():
    return simulate_table3(1600, 11)


@pytest.fixture(scope="module")
def fitted(data):
    return {n: make_predictor(n, horizon=2).fit(data[:1000], RATE) for n in PREDICTORS}


def test_every_name_builds_a_predictor(fitted):
    for name, p in fitted.items():
        assert isinstance(p, Predictor) and p.name == name


def test_known_ar_model_arithmetic():
    a = np.asarray(TABLE3["x"]["coefs"])
    p = LinearPredictor.from_coefs(a, a, RATE)
    xy = simulate_table3(300, 2) + np.array([0.3, -0.2])  # absolute plane position
    p.reset()
    for i in range(200):
        p.update(i / RATE, xy[i])
    d = xy[:200, 0][::-1] - xy[0, 0]  # deviations from the first sample, newest first
    one = a @ d[:11]
    two = a @ np.concatenate([[one], d[:10]])
    assert p.predict(2)[0] == pytest.approx(xy[0, 0] + two, rel=1e-12)
    assert p.predict(1)[0] == pytest.approx(xy[0, 0] + one, rel=1e-12)


def test_kalman_one_step_matches_statsmodels_filter(data, fitted):
    p = fitted["kalman-cv"]
    z = data[1000:, 0]
    dt = 1 / RATE
    mod = MLEModel(z, k_states=2)
    mod.initialize_known(np.array([z[0], 0.0]), p.P0["x"])
    mod["design"] = np.eye(1, 2)
    mod["transition"] = kinematic_F(2, dt)
    mod["selection"] = np.eye(2)
    mod["state_cov"] = p.kf.Q[:2, :2]
    mod["obs_cov"] = np.array([[p.r["x"]]])
    sm_pred = mod.ssm.filter().forecasts[0]  # prediction of z_t given z_0..z_{t-1}
    ours = stream_predictions(p, np.arange(len(z)) / RATE, data[1000:], 1)[:, 0]
    # the initialisations differ (statsmodels' P0 is a prior before z_0, ours a posterior
    # at z_0); the transient dies out and the filters then agree to rounding
    np.testing.assert_allclose(ours[100:-1], sm_pred[101:], rtol=0, atol=1e-9)


def test_reset_keeps_parameters(data, fitted):
    t = np.arange(300) / RATE
    for p in fitted.values():
        a = stream_predictions(p, t, data[1000:1300], 2)
        b = stream_predictions(p, t, data[1000:1300], 2)
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", PREDICTORS)
def test_save_load_round_trip(name, data, fitted):
    p = fitted[name]
    q = load_predictor(json.loads(json.dumps(p.to_dict())))
    t = np.arange(400) / RATE
    np.testing.assert_allclose(stream_predictions(q, t, data[1000:1400], 2),
                               stream_predictions(p, t, data[1000:1400], 2), rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", PREDICTORS)
def test_dropped_frames_coast_and_recover(name, data, fitted):
    p = fitted[name]
    xy = data[1000:1400].copy()
    t = np.arange(len(xy)) / RATE
    xy[100:103] = np.nan  # three dropped frames
    xy[200:260] = np.nan  # 2.3 s without the camera: longer than any model's memory
    xy[300, 1] = np.nan  # one coordinate missing = the frame is dropped
    pr = stream_predictions(p, t, xy, 2)
    assert np.isfinite(pr).all()
    # coasting predictions stay near the motion (its std is ~8 cm); after the long gap the
    # model re-anchors on the new measurement within the usual error
    err = np.abs(pr[:-2] - data[1002:1400])
    assert np.nanmax(err[100:103]) < 0.08
    assert np.max(err[262:270]) < 0.08


@pytest.mark.parametrize("name", PREDICTORS)
def test_none_nan_and_timestamp_gap_are_the_same_dropped_frame(name, data, fitted):
    p = fitted[name]
    xy = data[1000:1100]
    outs = []
    for mode in ("nan", "none", "skip"):
        p.reset()
        for i in range(100):
            if 50 <= i < 53:
                if mode == "nan":
                    p.update(i / RATE, np.array([np.nan, np.nan]))
                elif mode == "none":
                    p.update(i / RATE, None)
                continue
            p.update(i / RATE, xy[i])
        outs.append(p.predict(2))
    np.testing.assert_allclose(outs[0], outs[1], atol=1e-12)
    np.testing.assert_allclose(outs[0], outs[2], atol=1e-12)


def test_direct_refuses_another_horizon(data):
    p = make_predictor("direct", horizon=3).fit(data[:1000], RATE)
    p.update(0.0, data[0])
    p.predict(3)
    with pytest.raises(ValueError, match="horizon 3"):
        p.predict(2)


def test_predict_before_update_is_an_error(fitted):
    for p in fitted.values():
        p.reset()
        with pytest.raises(RuntimeError):
            p.predict(2)


def test_fit_accepts_missing_rows(data):
    xy = data[:1000].copy()
    xy[::37] = np.nan
    for name in PREDICTORS:
        p = make_predictor(name).fit(xy, RATE)
        d = p.describe()
        if d["stationary"]:
            assert all(d["stationary"].values())


def test_fit_prologue_anchor_and_missing_rows():
    xy = np.array([[np.nan, 1.0], [2.0, 3.0], [4.0, np.nan], [6.0, 7.0]])
    first, dev = anchored_deviations(xy, demean=False)
    assert first == (2.0, 3.0)
    np.testing.assert_array_equal(dev["x"], [np.nan, 0.0, np.nan, 4.0])
    np.testing.assert_array_equal(dev["y"], [np.nan, 0.0, np.nan, 4.0])
    mean, dev = anchored_deviations(xy, demean=True)
    assert mean == (4.0, 5.0)  # the mean of the complete rows only
    np.testing.assert_array_equal(dev["x"], [np.nan, -2.0, np.nan, 2.0])
    with pytest.raises(ValueError, match="no valid samples"):
        anchored_deviations(np.full((3, 2), np.nan), demean=False)


def test_streaming_part_is_the_loop_interface(fitted):
    assert all(isinstance(p, StreamingPredictor) for p in fitted.values())
