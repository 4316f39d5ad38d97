"""The closed loop on the embedded simulator (ideal camera, short runs): prediction helps,
the oracle bounds it, faults keep every goal finite and inside the limits, and the CLI's
--json, --log, --compare and --record/--replay work end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("sim.backend", reason="sim.backend (branch sim) not merged yet")

from stabilizer.app.stabilize_cli import main  # noqa: E402
from stabilizer.arm import kinematics as kin  # noqa: E402


def run_json(capsys, *args):
    code = main([*args, "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


def test_compare_ar_beats_none_and_oracle_beats_ar(capsys):
    got = run_json(capsys, "--compare", "--camera", "ideal", "--duration", "30", "--seed", "1")
    runs = {r["predict"]: r for r in got["runs"]}
    assert set(runs) == {"none", "ar", "oracle"}
    for axis in ("dx", "dy"):
        k = f"mean_abs_{axis}_cm"
        assert runs["oracle"][k] < runs["ar"][k] < runs["none"][k]
    assert got["reduction_x_pct"] > 0 and got["reduction_y_pct"] > 0
    keys = {"predict", "horizon", "duration_s", "frames", "mean_abs_dx_cm", "std_abs_dx_cm",
            "mean_abs_dy_cm", "std_abs_dy_cm", "dropped_frames", "clamped_setpoints",
            "realtime_factor"}
    assert keys <= set(runs["ar"])
    assert runs["ar"]["frames"] == pytest.approx(30 * 26, abs=2)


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
    assert np.isfinite(got["mean_abs_dx_cm"])


def test_record_then_replay_and_evaluate(capsys, tmp_path):
    session = tmp_path / "session"
    rec = run_json(capsys, "--predict", "none", "--camera", "render", "--duration", "6",
                   "--record", str(session))
    ev = run_json(capsys, "--replay", str(session), "--evaluate")
    # the session's own recorded error, measured from its video, is the run's error
    assert ev["mean_abs_dx_cm"] == pytest.approx(rec["mean_abs_dx_cm"], rel=0.15, abs=0.05)
    rep = run_json(capsys, "--replay", str(session), "--predict", "ar", "--fit-s", "2.5",
                   "--camera", "ideal")
    assert rep["frames"] > 50 and np.isfinite(rep["mean_abs_dx_cm"])
    # fitted on the first 2.5 s, which are run but not scored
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
    from predict.base import make_predictor
    rng = np.random.default_rng(0)
    walk = np.cumsum(rng.normal(0, 1e-3, (2000, 2)), axis=0)
    pfile = tmp_path / "pred.json"
    pfile.write_text(json.dumps(make_predictor("ar-ols").fit(walk, 26.0).to_dict()))
    got = run_json(capsys, "--camera", "ideal", "--duration", "5", "--predict", "ar-ols",
                   "--predictor", str(pfile))
    assert got["predict"] == "ar-ols" and np.isfinite(got["mean_abs_dx_cm"])
