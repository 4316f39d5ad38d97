"""Real-data rough edges of `predict`: short segments for every estimator, dropouts vs jitter
vs pauses, the mean (against statsmodels and the AR(1) conditional mean), the online skill
gate, leave-one-recording-out selection, --save on all data, clean reports."""

import json

import numpy as np
import pytest
from statsmodels.tsa.ar_model import ar_select_order

from predict import PREDICTORS, StreamingPredictor, load_predictor, make_predictor
from predict.analysis import choose_method, validate
from predict.ar import TooLittleData, fit_ar, nested_lstsq
from predict.cli import main
from predict.gate import GatedPredictor
from predict.io import Motion, gap_report, resample, write_motion_csv
from predict.paper import PAPER_RATE_HZ, TABLE3, simulate_ar, simulate_table3
from predict.predictors import LinearPredictor
from predict.synth import kinect_like

RATE = PAPER_RATE_HZ


def run(args, capsys):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_short_segments_cap_the_order_for_every_estimator():
    xy = simulate_table3(1200, 2)
    xy[np.arange(len(xy)) % 9 == 8] = np.nan  # runs of 8 samples: AR(20) has no lag rows
    t = np.arange(len(xy)) / RATE
    for name in PREDICTORS:
        p = make_predictor(name).fit(xy[:900], RATE)
        v = validate(p, t, xy, 2, 900)
        assert v["finite"], name
        if hasattr(p, "fits"):
            assert all(p.fits[ax].order < 8 for ax in "xy"), name
    with pytest.raises(TooLittleData):
        nested_lstsq(np.zeros(0), np.zeros((0, 3)))
    pairs = np.full(300, np.nan)
    pairs[::3] = 1.0
    pairs[1::3] = 2.0  # runs of 2: 1 lag row each, 100 rows >= 5 for AR(1)
    assert fit_ar(pairs, 20).order == 1
    single = np.full(300, np.nan)
    single[::2] = np.arange(150.0)  # no two consecutive samples
    with pytest.raises(TooLittleData, match="too little contiguous data"):
        fit_ar(single, 20)


def test_jitter_is_resampled_dropouts_are_gaps_pauses_split():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.015, 0.040, 2000))
    xy = np.column_stack([np.sin(t), np.cos(t)])
    r = resample(Motion(t, xy, "jitter"), RATE)
    assert not np.isnan(r.xy_m).any()  # 15-40 ms steps are jitter at 26 Hz (38.5 ms frames)
    cut = (t > 10.0) & (t < 10.2)  # a 0.2 s dropout: > 2 frame periods
    t2 = np.concatenate([t[t <= 10.0], t[t >= 10.2], t[-1] + 30 + t[:200]])  # + a 30 s pause
    xy2 = np.column_stack([np.sin(t2), np.cos(t2)])
    r2 = resample(Motion(t2, xy2, "gaps"), RATE)
    g = gap_report(r2)
    assert g["pauses"] == 1 and g["segments"] == 2 and g["gaps"] == 2
    assert g["longest_s"] == pytest.approx(30, abs=0.1)
    assert 4 <= g["missing"] - g["longest_frames"] <= 7  # the dropout: 0.2 s at 26 Hz
    assert cut.any()
    # a looser --max-gap interpolates over the dropout
    assert gap_report(resample(Motion(t2, xy2, "gaps"), RATE, max_gap=10))["gaps"] == 1


def test_kinect_like_track_every_method_exits_0(tmp_path, capsys):
    paths = []
    for seed in (1, 2):
        t, xy = kinect_like(seed, active_s=45.0)
        steps = np.diff(t)
        assert steps.min() >= 0.015 and (steps > 20).sum() == 2  # two pauses of 20-40 s
        assert 0.85 < len(t) / (45.0 / 0.0275) < 0.95  # 10 % of the frames dropped
        paths.append(tmp_path / f"k{seed}.csv")
        write_motion_csv(paths[-1], t, xy)
    code, out, err = run([paths[0], "--validate", paths[1], "--method", "all", "--json"], capsys)
    assert code == 0, err
    assert "Traceback" not in err and "pause(s) split the data" in err
    assert all(line.startswith("predict: warning: ") for line in err.strip().splitlines())
    d = json.loads(out)
    for name, e in d["methods"].items():
        v = e["validation"]
        assert all(v[k] is not None and np.isfinite(v[k]) for k in ("mae_x_cm", "mae_y_cm")), name


def test_no_usable_data_is_a_clear_exit_2(tmp_path, capsys):
    path = tmp_path / "sparse.csv"
    t = np.arange(200) * 1.0  # 1 s apart: at 26 Hz every sample is alone between gaps
    write_motion_csv(path, t, np.column_stack([np.sin(t), np.cos(t)]))
    for m in ("ar", "direct", "ar-rls"):
        code, out, err = run([path, "--method", m], capsys)
        assert code == 2 and out == "" and "Traceback" not in err, (m, err)
        errors = [ln for ln in err.strip().splitlines() if ln.startswith("predict: error: ")]
        assert len(errors) == 1 and "no usable training data" in errors[0]
        assert err.strip().splitlines()[-1] == errors[0]


def test_default_order_matches_statsmodels_with_trend_c_under_an_offset():
    a = TABLE3["x"]["coefs"]
    agree = 0
    for seed in range(10):
        x = simulate_ar(a, TABLE3["x"]["sigma2"], 3604, np.random.default_rng(seed)) + 0.7
        sm = max(ar_select_order(x, 20, ic="bic", trend="c").ar_lags)
        agree += LinearPredictor("ar").fit(np.column_stack([x, x]), RATE).fits["x"].order == sm
    assert agree >= 9, agree


def test_demeaned_prediction_is_the_conditional_mean():
    """AR(1) with mean 0.7: E[x_{t+k} | x_t] = mu + phi^k (x_t - mu); the paper's convention
    (constant 0 about a first sample off the mean) biases phi toward 1 and misses it."""
    phi, mu = 0.6, 0.7
    rng = np.random.default_rng(4)
    x = mu + simulate_ar([phi], 1e-4, 6000, rng)
    x[0] += 0.05  # the first sample, the paper's anchor, is 5 cm off the mean
    xy = np.column_stack([x, x])
    truth = mu + phi**3 * (x[-1] - mu)
    miss = {}
    for demean in (True, False):
        p = LinearPredictor("ar", order=1, demean=demean).fit(xy, RATE)
        for i in range(len(x)):
            p.update(i / RATE, xy[i])
        miss[demean] = abs(p.predict(3)[0] - truth)
    assert miss[True] < 0.001 and miss[False] > 0.005, miss


class NoisyIncrement:
    """A useless 'predictor': hold plus an increment independent of the motion."""

    name = "noisy"
    rate_hz = RATE

    def __init__(self, scale_m):
        self.scale_m = scale_m
        self.rng = np.random.default_rng(0)
        self.last = None

    def reset(self):
        self.last = None

    def update(self, t_s, xy_m):
        if xy_m is not None and not np.isnan(xy_m).any():
            self.last = np.asarray(xy_m, float)

    def predict(self, k):
        return self.last + self.rng.normal(0, self.scale_m, 2)


def test_gate_shrinks_a_useless_prediction_to_hold():
    xy = simulate_table3(3000, 8)
    t = np.arange(3000) / RATE
    g = GatedPredictor(NoisyIncrement(0.02), RATE)
    assert isinstance(g, StreamingPredictor)
    raw = validate(NoisyIncrement(0.02), t, xy, 2, 500)
    v = validate(g, t, xy, 2, 500)
    assert raw["mae_x_cm"] > 1.3 * raw["hold_mae_x_cm"]  # the raw increments hurt
    for ax in "xy":
        assert v[f"mae_{ax}_cm"] <= 1.05 * v[f"hold_mae_{ax}_cm"]
    assert max(g.gains(2)) < 0.2  # the prior has faded: no floor


def test_gate_keeps_a_good_model_and_round_trips():
    true = LinearPredictor.from_coefs(TABLE3["x"]["coefs"], TABLE3["y"]["coefs"], RATE)
    xy = simulate_table3(4000, 9)
    t = np.arange(4000) / RATE
    g = GatedPredictor(true, RATE)
    v, vt = validate(g, t, xy, 2, 1000), validate(true, t, xy, 2, 1000)
    for ax in "xy":
        assert v[f"mae_{ax}_cm"] <= 1.02 * vt[f"mae_{ax}_cm"]
    assert min(g.gains(2)) > 0.8
    p = make_predictor("ar", gate=True).fit(xy[:2000], RATE)
    q = load_predictor(json.loads(json.dumps(p.to_dict())))
    assert isinstance(q, GatedPredictor) and q.name == "ar" and q.tau_s == p.tau_s
    for i in range(2000, 2100):
        p.update(t[i], xy[i])
        q.update(t[i], xy[i])
    np.testing.assert_allclose(p.predict(2), q.predict(2), rtol=1e-12)
    assert make_predictor("hold", gate=True).name == "hold"


def test_best_is_chosen_leave_one_recording_out_not_on_the_tail():
    rng = np.random.default_rng(5)
    smooth = [np.cumsum(np.cumsum(rng.normal(0, 1e-4, (400, 2)), axis=0), axis=0)
              for _ in range(2)]  # integrated random walks: prediction pays a lot
    noise = 0.3 + rng.normal(0, 5e-4, (400, 2))  # white noise: hold-like at best
    recs = [*smooth, noise]
    from predict.analysis import concat_recordings

    train = concat_recordings(recs, RATE)
    tail, _ = choose_method(train, RATE, 2, ["ar-burg"])
    lofo, scores = choose_method(train, RATE, 2, ["ar-burg"], recordings=recs)
    assert tail == "hold"  # the inner split scores only the last recording's tail
    assert lofo == "ar-burg" and scores["ar-burg"] < scores["hold"]


def test_save_fits_on_all_data_and_says_so(tmp_path, capsys):
    path = tmp_path / "m.csv"
    n = 800
    write_motion_csv(path, np.arange(n) / RATE, simulate_table3(n, 3))
    save = tmp_path / "p.json"
    code, out, err = run([path, "--save", save, "--json", "--no-gate"], capsys)
    assert code == 0, err
    d = json.loads(out)
    assert d["n_train"] == round(0.77 * n)
    assert "all of" in d["saved"]["fitted_on"] and str(n) in d["saved"]["fitted_on"]
    assert json.loads(save.read_text())["fits"]["x"]["n"] == n


def test_clean_reports_for_rls_and_direct(tmp_path, capsys):
    path = tmp_path / "m.csv"
    write_motion_csv(path, np.arange(600) / RATE, simulate_table3(600, 6))
    code, out, _ = run([path, "--method", "ar-rls"], capsys)
    assert code == 0 and "()" not in out and "ols start, RLS" in out and "lambda" in out
    code, out, _ = run([path, "--method", "direct"], capsys)
    assert code == 0 and "largest root" not in out and "on past differences" in out
    code, out, _ = run([path, "--method", "ar"], capsys)
    assert "online gate: mix toward hold" in out and "mean: estimated" in out
