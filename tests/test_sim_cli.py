"""`sim` CLI: step CSVs for sysid, recorded sessions, exit codes, determinism."""

import json

import numpy as np
import pytest

from predict.paper import PAPER_RATE_HZ
from sim.cli import main
from stabilizer.session.csv_table import read_csv
from stabilizer.session.reader import read_session


def run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_step_csv_and_refusal(tmp_path, capsys):
    f = tmp_path / "pan.csv"
    code, out, _ = run(capsys, "step", "--joint", "pan", "-o", str(f), "--json")
    assert code == 0
    summary = json.loads(out)
    d = read_csv(f, ("t", "u", "y"))
    assert summary["rows"] == len(d["t"]) and np.allclose(np.diff(d["t"]), 0.02)
    assert d["u"][0] == 0 and d["u"][-1] == pytest.approx(0.2)
    assert d["y"][-1] == pytest.approx(0.2, abs=2e-3)
    before = f.read_bytes()
    code, out, err = run(capsys, "step", "--joint", "pan", "-o", str(f))
    assert code == 2 and "exists" in err and err.count("\n") == 1 and out == ""
    code, *_ = run(capsys, "step", "--joint", "pan", "-o", str(f), "--force")
    assert code == 0 and f.read_bytes() == before          # same seed, same bytes


def test_camera_step_is_delayed(tmp_path, capsys):
    f = tmp_path / "cam.csv"
    code, *_ = run(capsys, "step", "--joint", "extension", "--sensor", "camera", "-o", str(f))
    assert code == 0
    d = read_csv(f, ("t", "u", "y"))
    assert np.allclose(np.diff(d["t"]), 1 / 26, atol=1e-3)
    t_step = d["t"][np.argmax(d["u"] > 0)]
    t_move = d["t"][np.argmax(d["y"] > 0.05)]
    assert 0.09 < t_move - t_step < 0.2          # ~73 ms transport + motor rise


@pytest.mark.parametrize("args, message", [
    (("step", "--joint", "elbow"), "elbow"),
    (("step", "--joint", "pan", "--amplitude", "0"), "amplitude"),
    (("step", "--joint", "extension", "--amplitude", "2.0"), "travel"),
    (("step", "--joint", "pan", "--sensor", "camera", "--rate", "500"), "--rate"),
    (("record", "--duration", "-1"), "duration"),
    (("record", "--motion", "nosuchfile.csv"), "nosuchfile"),
    (("record", "--step", "pan"), "JOINT:RAD"),
])
def test_bad_input_exit_2_one_line(tmp_path, capsys, args, message):
    code, out, err = run(capsys, *args, "-o", str(tmp_path / "x"))
    assert code == 2 and message in err and err.count("\n") == 1 and out == ""


def test_record_session_deterministic(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        code, out, _ = run(capsys, "record", "-o", str(d), "--duration", "1.5", "--seed", "4",
                           "--hold-motors", "--json")
        assert code == 0
    for name in ("truth.csv", "frames.csv", "motors.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes()
    s = read_session(a)
    frames = list(s.frames())
    assert len(frames) == len(s.frame_t_s) == json.loads(out)["frames"]
    assert s.meta.source == "sim" and s.meta.nominal_rate_hz == PAPER_RATE_HZ
    code, _, err = run(capsys, "record", "-o", str(a), "--duration", "1")
    assert code == 2 and "exists" in err
