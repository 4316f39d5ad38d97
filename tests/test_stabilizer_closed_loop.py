"""The closed loop on the embedded simulator (ideal camera, short runs): the error it reports
is the simulator's true end-effector error, prediction helps and the oracle helps more (by
margins measured on a seeded run), frame drops keep every goal finite and inside the limits,
and the CLI's --json, --log, --compare, --predictor and --record/--replay work end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest

from predict.base import make_predictor
from predict.predictors import LinearPredictor
from stabilizer.app.backends import BackendOptions, make_backend
from stabilizer.app.stabilize_cli import main
from stabilizer.arm import kinematics as kin
from stabilizer.control.loop import Horizon, LoopConfig, run_loop
from stabilizer.control.metrics import table4
from stabilizer.session.reader import read_session

RATE = 26.0


def run_json(capsys, *args):
    code = main([*args, "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


def test_compare_ar_beats_none_and_oracle_beats_ar(capsys):
    got = run_json(capsys, "--compare", "--camera", "ideal", "--duration", "30", "--seed", "1")
    runs = {r["predict"]: r for r in got["runs"]}
    assert set(runs) == {"none", "ar", "oracle"}
    # seed 1 (seeds 1-3 alike): AR(11) takes 15 % (x) and 8 % (y) off no prediction, the
    # oracle 19 % and 7 % off AR; asserted with about half of each margin
    for axis, ar_gain, oracle_gain in (("dx", 0.92, 0.90), ("dy", 0.96, 0.97)):
        k = f"mean_abs_{axis}_cm"
        assert runs["ar"][k] < ar_gain * runs["none"][k], (axis, runs)
        assert runs["oracle"][k] < oracle_gain * runs["ar"][k], (axis, runs)
    for ax in "xy":   # the reduction is AR's against no prediction, in percent
        k = f"mean_abs_d{ax}_cm"
        assert got[f"reduction_{ax}_pct"] == pytest.approx(
            100 * (1 - runs["ar"][k] / runs["none"][k]), rel=1e-9)
    keys = {"predict", "horizon", "duration_s", "frames", "mean_abs_dx_cm", "std_abs_dx_cm",
            "mean_abs_dy_cm", "std_abs_dy_cm", "dropped_frames", "clamped_setpoints",
            "realtime_factor"}
    assert keys <= set(runs["ar"])
    assert runs["ar"]["frames"] == pytest.approx(30 * 26, abs=2)


def test_the_reported_error_is_the_simulators_true_end_effector_error(capsys):
    """--predict none is the hold loop; its error, measured by the ideal camera (0.3 mm
    noise), is the simulator's true end-effector position minus the target at each frame."""
    got = run_json(capsys, "--predict", "none", "--camera", "ideal", "--duration", "12",
                   "--seed", "1")
    backend = make_backend(BackendOptions(camera="ideal", seed=1, duration_s=12.0))
    log = run_loop(backend.frames(), backend.tracker, make_predictor("hold"), backend.arm,
                   LoopConfig(Horizon(2, 2), ee_target_xy_m=backend.ee_target_xy_m), say=None)
    measured = np.c_[log.column("err_dx"), log.column("err_dy")]
    true = backend.ee_true_at(log.column("t")) - log.target_xy_m
    assert np.abs(measured - true).max() < 5 * 3e-4 * np.sqrt(2)    # 5 sigma of the noise
    m, m_true = table4(measured), table4(true)
    for k in ("mean_abs_dx_cm", "mean_abs_dy_cm"):
        assert got[k] == pytest.approx(m[k], rel=1e-12)
        assert got[k] == pytest.approx(m_true[k], abs=0.02)
        assert m_true[k] > 1.0          # the disturbance is cm-size: the match means something


def test_same_seed_same_result(capsys):
    a = run_json(capsys, "--camera", "ideal", "--duration", "8", "--seed", "5")
    b = run_json(capsys, "--camera", "ideal", "--duration", "8", "--seed", "5")
    for k in ("mean_abs_dx_cm", "mean_abs_dy_cm", "frames"):
        assert a[k] == b[k]


def read_log(path):
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    header = path.read_text().splitlines()[0].split(",")
    return {name: data[:, i] for i, name in enumerate(header)}


@pytest.mark.parametrize("drop, burst", [("0.2", "1"), ("0.2", "10")])
def test_frame_drops_run_to_the_end_within_limits(capsys, tmp_path, drop, burst):
    log = tmp_path / "log.csv"
    got = run_json(capsys, "--camera", "ideal", "--duration", "20", "--drop", drop,
                   "--burst", burst, "--log", str(log))
    assert got["frames"] == pytest.approx(20 * 26, abs=2)
    assert 0.12 * got["frames"] < got["dropped_frames"] < 0.3 * got["frames"]
    cols = read_log(log)
    sent = np.c_[cols["goal_pan"], cols["goal_ext"]][1:]
    assert np.all(np.isfinite(sent))
    lo, hi = kin.EXT_MOTOR_RANGE_RAD
    assert np.all((sent[:, 1] >= lo) & (sent[:, 1] <= hi))
    assert np.all(np.abs(sent[:, 0]) <= np.pi)
    # scored on the frames the camera saw: the log's finite errors
    err = np.c_[cols["err_dx"], cols["err_dy"]]
    seen = np.isfinite(err).all(axis=1)
    assert got["samples"] == seen.sum() < got["frames"]
    np.testing.assert_allclose([got["mean_abs_dx_cm"], got["mean_abs_dy_cm"]],
                               100 * np.abs(err[seen]).mean(axis=0), rtol=1e-9)
    # coasting over a fifth of the frames costs little: within 15 % of the run without drops
    # (seen: +4 %, or -2 % on the other axis)
    full = run_json(capsys, "--camera", "ideal", "--duration", "20")
    for k in ("mean_abs_dx_cm", "mean_abs_dy_cm"):
        assert got[k] < 1.15 * full[k], (k, got[k], full[k])


def test_record_then_replay_and_evaluate(capsys, tmp_path):
    session = tmp_path / "session"
    rec = run_json(capsys, "--predict", "none", "--camera", "render", "--duration", "6",
                   "--record", str(session))
    # the run's error, tracked from the rendered video, is the simulator's truth.csv error
    truth = read_session(session).truth
    ee = np.c_[truth["ee_x"], truth["ee_y"]]
    true = table4(ee - kin.start_end_effector((truth["base_x"][0], truth["base_y"][0])))
    ev = run_json(capsys, "--replay", str(session), "--evaluate")
    for k in ("mean_abs_dx_cm", "mean_abs_dy_cm"):
        assert true[k] > 1.0
        assert rec[k] == pytest.approx(true[k], rel=0.05)     # seen: 1.4 % and 2.2 %
        # the session's own recorded error, measured from its video, is the run's error
        assert ev[k] == pytest.approx(rec[k], rel=0.05)
    # its motion replayed under the same controller (ideal camera) gives the same error
    again = run_json(capsys, "--replay", str(session), "--predict", "none", "--camera", "ideal")
    for k in ("mean_abs_dx_cm", "mean_abs_dy_cm"):
        assert again[k] == pytest.approx(rec[k], rel=0.05)    # seen: 1.0 % and 0.2 %
    rep = run_json(capsys, "--replay", str(session), "--predict", "ar", "--fit-s", "2.5",
                   "--camera", "ideal")
    # the same frames, fitted on the first 2.5 s, which are run but not scored
    assert rep["frames"] == again["frames"] == pytest.approx(6 * RATE, abs=2)
    assert rep["scored_from_s"] == 2.5
    assert rep["samples"] == pytest.approx(rep["frames"] - 2.5 * 26, abs=2)


def test_horizon_auto_from_a_model_file_per_joint_preview_and_predictor_file(capsys, tmp_path):
    model = tmp_path / "ext.json"
    model.write_text(json.dumps({"num": [1273.4729], "den": [1, 27.112, 296.6156, 1273.4729],
                                 "delay_s": 0.07648}))
    got = run_json(capsys, "--camera", "ideal", "--duration", "5", "--horizon", "auto",
                   "--model", str(model))
    assert got["horizon"] == 2                       # ceil(76.48 ms * 26 Hz)
    got = run_json(capsys, "--camera", "ideal", "--duration", "5", "--horizon", "4,6",
                   "--preview")
    assert got["horizon"] == [4, 6] and got["preview"] is True
    rng = np.random.default_rng(0)
    walk = np.cumsum(rng.normal(0, 1e-3, (2000, 2)), axis=0)
    pfile = tmp_path / "pred.json"
    pfile.write_text(json.dumps(make_predictor("ar-ols").fit(walk, 26.0).to_dict()))
    got = run_json(capsys, "--camera", "ideal", "--duration", "5", "--predict", "ar-ols",
                   "--predictor", str(pfile))
    assert got["predict"] == "ar-ols"


def test_a_predictor_file_is_the_model_the_loop_runs(capsys, tmp_path):
    """A known model: AR(1) with coefficient 0 on deviations from the first sample predicts
    the first base position forever, so the (ungated) loop sends the start pose every tick."""
    pfile, log = tmp_path / "zero.json", tmp_path / "log.csv"
    pfile.write_text(json.dumps(LinearPredictor.from_coefs([0.0], [0.0], RATE,
                                                           (1e-6, 1e-6)).to_dict()))
    got = run_json(capsys, "--camera", "ideal", "--duration", "5", "--predict", "ar",
                   "--predictor", str(pfile), "--no-gate", "--log", str(log))
    cols = read_log(log)
    assert got["predict"] == "ar" and got["frames"] == len(cols["t"])
    # (the log keeps 8 decimals)
    np.testing.assert_allclose(cols["goal_pan"], kin.START_PAN_RAD, rtol=0, atol=1e-8)
    np.testing.assert_allclose(cols["goal_ext"], kin.START_EXT_MOTOR_RAD, rtol=0, atol=1e-8)
