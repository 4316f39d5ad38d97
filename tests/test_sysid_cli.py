"""The sysid CLI contract: exit codes, one-line errors, --json keys, --save, --force."""

import contextlib
import io
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from sysid.cli import main
from sysid.model_file import Model
from sysid.paper import DOF3_DEN, TAU_D_S
from sysid.synth import Sensor, step_record

JSON_KEYS = {"num", "den", "poles", "zeros", "delay_s", "delay_ci_s", "fit_nrmse",
             "sample_rate_hz", "horizon_steps", "iterations", "converged", "step_info"}
STEP_KEYS = {"rise_time_s", "settling_time_s", "overshoot_pct", "peak_time_s", "bandwidth_hz"}


def _write(path: Path, t, u, y, header="t,u,y", comment="# simulated step\n"):
    rows = "\n".join(f"{float(a)!r},{float(b)!r},{float(c)!r}"
                     for a, b, c in zip(t, u, y, strict=True))
    path.write_text(f"{comment}{header}\n{rows}\n")
    return path


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    t, u, y = step_record(DOF3_DEN, Sensor(rate_hz=200, noise_std=0.005), duration_s=2.5,
                          steps=((0.4, 1.0),), delay_s=TAU_D_S, seed=5)
    return _write(tmp_path_factory.mktemp("rec") / "step.csv", t, u, y)


def run(args):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    return SimpleNamespace(exit_code=code, stdout=out.getvalue(), stderr=err.getvalue())


def _one_line_error(res, code=2):
    assert res.exit_code == code, (res.exit_code, res.stdout, res.stderr)
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert "Traceback" not in res.stderr
    return lines[0]


def test_json_output_has_the_contract_keys(record):
    res = run([record, "--json", "--camera-rate", "26"])
    assert res.exit_code == 0, res.stderr
    d = json.loads(res.stdout)  # exactly one JSON object on stdout
    assert JSON_KEYS <= d.keys()
    assert STEP_KEYS == d["step_info"].keys()
    assert abs(d["delay_s"] - TAU_D_S) < 0.002
    lo, hi = d["delay_ci_s"]
    assert lo < d["delay_s"] < hi
    assert d["horizon_steps"] == int(np.ceil(d["delay_s"] * 26 - 1e-9))
    assert d["sample_rate_hz"] == pytest.approx(200.0)
    assert len(d["poles"]) == 3 and d["zeros"] == []


def test_human_output_reads_like_the_paper(record):
    res = run([record, "--delay", "none"])
    assert res.exit_code == 0
    for text in ("P(s) =", "s^3", "tau_d", "NRMSE fit", "rise time (s)", "settling time (s)",
                 "overshoot (%)", "peak time (s)", "bandwidth (Hz)", "horizon k"):
        assert text in res.stdout


def test_save_writes_the_model_file_and_refuses_to_overwrite(record, tmp_path):
    target = tmp_path / "model.json"
    res = run([record, "--json", "--save", target])
    assert res.exit_code == 0
    saved = json.loads(target.read_text())
    assert saved == json.loads(res.stdout)
    m = Model.from_json(target.read_text())
    np.testing.assert_allclose(m.den, saved["den"])
    assert JSON_KEYS <= saved.keys()
    before = target.read_text()
    line = _one_line_error(run([record, "--save", target]))
    assert "--force" in line and target.read_text() == before
    assert run([record, "--delay", "none", "--save", target, "--force"]).exit_code == 0
    assert json.loads(target.read_text())["delay_s"] == 0.0


def test_dynamics_from_a_saved_model(record, tmp_path):
    t, u, y = step_record(DOF3_DEN, Sensor(rate_hz=200, noise_std=0.005), duration_s=2.5,
                          steps=((0.4, 1.0),), seed=8)
    encoder = _write(tmp_path / "encoder.csv", t, u, y)
    target = tmp_path / "enc.json"
    assert run([encoder, "--delay", "none", "--save", target]).exit_code == 0
    res = run([record, "--dynamics", target, "--json"])
    assert res.exit_code == 0, res.stderr
    d = json.loads(res.stdout)
    assert abs(d["delay_s"] - TAU_D_S) < 0.003
    enc = json.loads(target.read_text())
    np.testing.assert_allclose(d["den"], enc["den"])


def test_plot_is_written(record, tmp_path):
    png = tmp_path / "fit.png"
    assert run([record, "--delay", "none", "--plot", png]).exit_code == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_column_flags_and_rest_shift_warning(tmp_path):
    t, u, y = step_record(DOF3_DEN, Sensor(rate_hz=200, noise_std=0.005), duration_s=2.5,
                          steps=((0.4, 1.0),), seed=6)
    shifted = _write(tmp_path / "s.csv", t, u + 0.5, y + 0.5, header="time,cmd,pos")
    plain = _write(tmp_path / "p.csv", t, u, y)
    a = run([shifted, "--t-col", "time", "--u-col", "cmd", "--y-col", "pos", "--json",
             "--delay", "none"])
    b = run([plain, "--json", "--delay", "none"])
    assert a.exit_code == 0 and b.exit_code == 0
    assert "not at rest" in a.stderr and "not at rest" not in b.stderr
    np.testing.assert_allclose(json.loads(a.stdout)["den"], json.loads(b.stdout)["den"],
                               rtol=1e-3)


def _ok_columns(n=40):
    t = np.arange(n) * 0.01
    u = (t > 0.1).astype(float)
    return t, u, u * 0.9


BAD_FILES = {
    "no header": lambda p: p.write_text("\n".join(f"{i * 0.01},1,1" for i in range(40))),
    "missing column": lambda p: _write(p, *_ok_columns(), header="t,u,z"),
    "few samples": lambda p: _write(p, *_ok_columns(12)),
    "nan": lambda p: p.write_text("t,u,y\n" + "\n".join(
        f"{i * 0.01},{float(i > 5)},{'nan' if i == 20 else 0.5}" for i in range(40))),
    "inf": lambda p: p.write_text("t,u,y\n" + "\n".join(
        f"{i * 0.01},{float(i > 5)},{'inf' if i == 20 else 0.5}" for i in range(40))),
    "not a number": lambda p: p.write_text("t,u,y\n" + "\n".join(
        f"{i * 0.01},{float(i > 5)},{'abc' if i == 7 else 0.5}" for i in range(40))),
    "ragged row": lambda p: p.write_text("t,u,y\n" + "\n".join(
        f"{i * 0.01},{float(i > 5)}" + ("" if i == 9 else ",0.5") for i in range(40))),
    "time repeats": lambda p: _write(p, np.r_[0.0, 0.0, np.arange(2, 40) * 0.01],
                                     *_ok_columns()[1:]),
    "time decreases": lambda p: _write(p, np.arange(40)[::-1] * 0.01, *_ok_columns()[1:]),
    "constant input": lambda p: _write(p, np.arange(40) * 0.01, np.ones(40), np.ones(40)),
    "empty": lambda p: p.write_text("# only a comment\n"),
    "binary": lambda p: p.write_bytes(b"\xff\xfe\x00\x81garbage\x00"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_files_exit_2_with_one_line(case, tmp_path):
    p = tmp_path / "bad.csv"
    BAD_FILES[case](p)
    line = _one_line_error(run([p]))
    assert line.startswith("sysid: error:")


@pytest.mark.parametrize("args", [
    ["missing.csv"],
    ["."],
    ["{rec}", "--zeros", "3"],
    ["{rec}", "--poles", "abc"],
    ["{rec}", "--delay", "soon"],
    ["{rec}", "--delay", "-0.1"],
    ["{rec}", "--max-delay", "0"],
    ["{rec}", "--camera-rate", "-26"],
    ["{rec}", "--dynamics", "nope.json"],
    ["{rec}", "--no-such-flag"],
    [],
])
def test_bad_arguments_exit_2_with_one_line(args, record, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _one_line_error(run([a.format(rec=record) for a in args]))


def test_bad_dynamics_files(record, tmp_path):
    notjson = tmp_path / "a.json"
    notjson.write_text("{ not json")
    nopoles = tmp_path / "b.json"
    nopoles.write_text('{"gain": 1}')
    for p in (notjson, nopoles):
        assert "--dynamics" in _one_line_error(run([record, "--dynamics", p]))


def test_unstable_data_exit_3_with_one_line(tmp_path):
    t = np.arange(0, 3, 0.01)
    u = (t >= 0.5).astype(float)
    y = np.where(t >= 0.5, np.exp(1.5 * (t - 0.5)) - 1.0, 0.0)
    p = _write(tmp_path / "runaway.csv", t, u, y)
    line = _one_line_error(run([p, "--poles", "1"]), code=3)
    assert line.startswith("sysid: failed:")


def test_help_and_console_entry_point():
    assert run(["--help"]).exit_code == 0
    proc = subprocess.run([sys.executable, "-m", "sysid.cli", "missing.csv"],
                          capture_output=True, text=True, cwd=Path(__file__).parents[1])
    assert proc.returncode == 2 and proc.stdout == ""
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
