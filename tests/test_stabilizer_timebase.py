"""One timebase: a session the simulator records at 30 Hz replays at 30 Hz, the
auto horizon is ceil(tau_d / T) at 30 Hz, and a predictor fitted at 26 Hz is refused."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from predict.base import make_predictor
from predict.paper import PAPER_RATE_HZ, simulate_table3
from sim.backend import SimConfig
from sim.runs import record_session
from stabilizer.app.stabilize_cli import main
from stabilizer.control.loop import LOG_COLUMNS
from stabilizer.control.predictor_choice import PredictorChoiceError, check_rate
from stabilizer.session.reader import read_session
from sysid.model_file import model_file_from_dict
from sysid.paper import DOF3_DEN, TABLE2, TAU_D_S
from sysid.stepinfo import horizon_steps

RATE_HZ = 30.0


@pytest.fixture(scope="module")
def session_30hz(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "session30"
    cfg = SimConfig(motion="ar", seed=3, camera="render", duration_s=8.0,
                    camera_rate_hz=RATE_HZ, camera_phase_s=0.0)
    record_session(path, cfg, hold_motors=True, step=None, force=False)
    return path


@pytest.fixture(scope="module")
def model_26hz(tmp_path_factory):
    """A sysid model file of the extension, identified for a 26 Hz camera (k = 2 there)."""
    path = tmp_path_factory.mktemp("model") / "ext.json"
    path.write_text(json.dumps({"num": [TABLE2["MX-28"][2]], "den": list(DOF3_DEN),
                                "delay_s": TAU_D_S, "camera_rate_hz": 26.0,
                                "horizon_steps": 2}))
    return path


def run(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def test_recorded_session_is_at_30_hz(session_30hz):
    s = read_session(session_30hz)
    assert s.meta.nominal_rate_hz == RATE_HZ
    assert np.diff(s.frame_t_s) == pytest.approx(1 / RATE_HZ, abs=1e-6)


def test_replay_runs_at_the_session_rate_with_its_horizon(capsys, session_30hz, model_26hz,
                                                         tmp_path):
    log = tmp_path / "log.csv"
    code, out, err = run(capsys, "--replay", session_30hz, "--camera", "ideal", "--horizon",
                         "auto", "--model", model_26hz, "--log", log, "--json")
    assert code == 0, err
    got = json.loads(out)
    # 76.48 ms at 30 Hz is 2.29 frames: k = 3 (at 26 Hz it would be 1.99 frames: k = 2)
    assert got["horizon"] == 3 == math.ceil(TAU_D_S * RATE_HZ)
    rows = np.loadtxt(log, delimiter=",", skiprows=1)
    t = rows[:, LOG_COLUMNS.index("t")]
    assert len(t) > 100
    assert np.diff(t) == pytest.approx(1 / RATE_HZ, abs=2e-8)   # the CSV keeps 8 digits


def test_predictor_fitted_at_26_hz_is_refused_on_a_30_hz_session(capsys, session_30hz,
                                                                 tmp_path):
    pfile = tmp_path / "ar26.json"
    p = make_predictor("ar").fit(simulate_table3(3604, 0), PAPER_RATE_HZ)
    pfile.write_text(json.dumps(p.to_dict()))
    code, out, err = run(capsys, "--replay", session_30hz, "--camera", "ideal", "--predictor",
                         pfile, "--json")
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "fitted at 26 Hz" in err and "30 Hz" in err, err


def test_rate_check_and_model_horizon_at_a_rate():
    check_rate(26.0, 1 / 26.0, "p")
    check_rate(29.97, 1 / 30.0, "p")                   # within 0.5 %: the same timebase
    with pytest.raises(PredictorChoiceError, match="fitted at 26 Hz"):
        check_rate(26.0, 1 / 30.0, "p")
    f = model_file_from_dict({"num": [1.0], "den": [1.0, 1.0], "delay_s": TAU_D_S,
                              "camera_rate_hz": 26.0, "horizon_steps": 2})
    assert f.horizon_at(26.0) == 2 and f.horizon_at(30.0) == 3 and f.horizon_at(52.0) == 4
    assert horizon_steps(TAU_D_S, 26.0) == 2 and horizon_steps(0.0, 26.0) == 0
    assert horizon_steps(2 / 26.0, 26.0) == 2           # an exact multiple is not rounded up


def test_a_live_camera_at_another_rate_than_its_calibration_is_refused(capsys, tmp_path):
    """A video recorded at 30 Hz played as the camera, with a calibration for 26 Hz."""
    from stabilizer_scene import write_session

    video = tmp_path / "v30"
    write_session(video, n=10, rate_hz=RATE_HZ)
    meta = json.loads((video / "session.json").read_text())
    meta["nominal_rate_hz"] = 26.0
    cal = tmp_path / "cal26.json"
    cal.write_text(json.dumps(meta))
    code, out, err = run(capsys, "--backend", "dynamixel", "--port", tmp_path / "no-bus",
                         "--camera-device", video / meta["video"], "--calibration", cal)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "runs at 30 Hz" in err and "26 Hz" in err, err
