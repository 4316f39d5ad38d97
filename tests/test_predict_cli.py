"""The `predict` CLI: JSON contract, Table-3 reproduction, bad inputs (exit 2, one line),
failed checks (exit 3), --save / --force, gaps and irregular timestamps."""

import json

import numpy as np
import pytest

from predict import load_predictor
from predict.base import available_predictors
from predict.cli import main
from predict.io import write_motion_csv
from predict.paper import N_TRAIN, N_VALIDATION, PAPER_RATE_HZ, TABLE3, simulate_table3
from tests.test_startup import heavy_among

KEYS = {"method", "horizon", "order", "coefficients", "sigma2", "bic", "stationary",
        "validation"}
VKEYS = {"mae_x_cm", "mae_y_cm", "std_x_cm", "std_y_cm", "hold_mae_x_cm", "hold_mae_y_cm"}


def run(args, capsys):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def sim_csv(tmp_path_factory):
    n = N_TRAIN + N_VALIDATION
    path = tmp_path_factory.mktemp("sim") / "table3.csv"
    write_motion_csv(path, np.arange(n) / PAPER_RATE_HZ, simulate_table3(n, 0) + [0.1, 0.4],
                     "Table 3 AR(11), seed 0")
    return path


def small_csv(tmp_path, n=300, seed=1, name="m.csv"):
    path = tmp_path / name
    write_motion_csv(path, np.arange(n) / PAPER_RATE_HZ, simulate_table3(n, seed))
    return path


def test_json_reproduces_table3(sim_csv, capsys):
    split = N_TRAIN / (N_TRAIN + N_VALIDATION)
    code, out, err = run([sim_csv, "--json", "--order", "11", "--split", split, "--paper"],
                         capsys)
    assert code == 0, err
    d = json.loads(out)
    assert KEYS <= d.keys() and VKEYS <= d["validation"].keys()
    assert d["method"] == "ar" and d["horizon"] == 2 and d["n_train"] == N_TRAIN
    assert d["order"] == {"x": 11, "y": 11}
    for ax in "xy":
        a = np.asarray(d["coefficients"][ax])
        # 4 asymptotic standard errors (0.026 for A2..A10 at N = 3604): see test_predict_sim
        assert np.abs(a - TABLE3[ax]["coefs"]).max() < 0.11
        # Yule-Walker's tapered autocovariance inflates sigma^2 of the near-unit-root y
        # model (largest root 0.971) by 5-20 %; x (0.9505) is recovered within 5 %
        assert d["sigma2"][ax] == pytest.approx(TABLE3[ax]["sigma2"], rel=0.05 if ax == "x"
                                                else 0.2)
        assert d["stationary"][ax]
    assert np.abs(np.asarray(d["coefficients"]["x"]) - TABLE3["x"]["coefs"]).mean() < 0.03
    v = d["validation"]
    assert v["mae_x_cm"] < v["hold_mae_x_cm"] and v["mae_y_cm"] < v["hold_mae_y_cm"]
    assert len(d["bic"]["x"]) == 20


def test_human_table_has_table3_layout(sim_csv, capsys):
    code, out, _ = run([sim_csv, "--split", 0.7744], capsys)
    assert code == 0
    assert "A1 " in out and "sigma^2" in out and "ADF x" in out and "hold" in out


def test_method_all_and_save(tmp_path, capsys):
    save = tmp_path / "pred.json"
    code, out, err = run([small_csv(tmp_path, n=800), "--json", "--method", "all", "--save", save,
                          "--plot", tmp_path / "f14.png", "--acf-plot", tmp_path / "f13.png"],
                         capsys)
    assert code == 0, err
    d = json.loads(out)
    assert set(d["methods"]) == set(available_predictors())  # learned ones with torch
    for e in d["methods"].values():
        assert KEYS <= e.keys() and VKEYS <= e["validation"].keys()
    assert d["chosen"] in available_predictors()
    p = load_predictor(json.loads(save.read_text()))
    assert p.name == d["chosen"]
    assert (tmp_path / "f14.png").stat().st_size > 10000
    assert (tmp_path / "f13.png").stat().st_size > 10000
    # never overwrite without --force
    before = save.read_text()
    code, out, err = run([tmp_path / "m.csv", "--save", save], capsys)
    assert code == 2 and "--force" in err and out == "" and save.read_text() == before
    code, _, err = run([tmp_path / "m.csv", "--save", save, "--force", "--method", "hold"],
                       capsys)
    assert code == 0 and json.loads(save.read_text())["name"] == "hold"


def _bad_inputs(tmp_path):
    good = small_csv(tmp_path)
    cols = tmp_path / "cols.csv"
    cols.write_text("t,x,z\n0,1,2\n")
    text = tmp_path / "text.csv"
    text.write_text("t,x,y\n0,1,2\n0.04,abc,2\n")
    binary = tmp_path / "bin.csv"
    binary.write_bytes(b"\xff\xfe\x00\x81" * 100)
    few = small_csv(tmp_path, n=15, name="few.csv")
    const = tmp_path / "const.csv"
    write_motion_csv(const, np.arange(200) / 26, np.column_stack([np.ones(200),
                                                                  np.linspace(0, 1, 200)]))
    back = tmp_path / "back.csv"
    back.write_text("t,x,y\n0,0,0\n0.04,0.1,0.2\n0.02,0.3,0.1\n")
    trc = tmp_path / "m.trc"
    trc.write_text("PathFileType\t4\t(X/Y/Z)\tm.trc\nDataRate\tCameraRate\tNumFrames\tNumMarkers"
                   "\tUnits\n100\t100\t3\t1\tmm\nFrame#\tTime\tknee\t\t\n\t\tX1\tY1\tZ1\n"
                   "0\t0\t1\t2\t3\n")
    return {
        "missing file": [tmp_path / "nope.csv"],
        "unreadable file": [binary],
        "missing columns": [cols],
        "not a number": [text],
        "too few samples": [few],
        "constant series": [const],
        "time going back": [back],
        "trc without marker": [trc],
        "trc unknown marker": [trc, "--marker", "centelbow"],
        "session dir without truth": [tmp_path],
        "order too large": [good, "--order", 80],
        "bad split": [good, "--split", 1.5],
        "bad method": [good, "--method", "oracle"],
        "bad horizon": [good, "--horizon", 0],
        "not an integer": [good, "--horizon", "two"],
        "no file": [],
    }


def test_every_bad_input_is_one_line_exit_2(tmp_path, capsys):
    messages = {}
    for what, args in _bad_inputs(tmp_path).items():
        code, out, err = run(args, capsys)
        assert code == 2, (what, code, err)
        assert out == "", what
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("predict: error: "), (what, err)
        assert "Traceback" not in err
        messages[what] = lines[0]
    assert "column(s) y" in messages["missing columns"]
    assert "constant" in messages["constant series"]
    assert "centelbow" in messages["trc unknown marker"] and "knee" in messages[
        "trc unknown marker"]


def test_gaps_are_reported_and_coasted(tmp_path, capsys):
    n = 600
    xy = simulate_table3(n, 3)
    xy[100:104] = np.nan
    xy[500:520] = np.nan
    path = tmp_path / "gaps.csv"
    write_motion_csv(path, np.arange(n) / 26, xy)
    code, out, err = run([path, "--json", "--method", "all"], capsys)
    assert code == 0, err
    d = json.loads(out)
    assert d["gaps"]["missing"] == 24 and d["gaps"]["gaps"] == 2
    assert "missing samples" in err
    for e in d["methods"].values():
        assert all(np.isfinite(v) for k, v in e["validation"].items() if k.endswith("_cm"))


def test_irregular_timestamps_are_resampled_with_a_warning(tmp_path, capsys):
    n = 900
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.006, 0.014, n))  # ~100 Hz with jitter
    xy = simulate_table3(n, 4)
    path = tmp_path / "jitter.csv"
    write_motion_csv(path, t, xy)
    code, out, err = run([path, "--json", "--rate", 26], capsys)
    assert code == 0 and "irregular" in err
    d = json.loads(out)
    assert d["rate_hz"] == 26 and d["n_train"] + d["n_validation"] == pytest.approx(
        (t[-1] - t[0]) * 26, abs=2)


def test_failed_checks_exit_3(tmp_path, capsys, monkeypatch):
    import predict.predictors as pp
    from predict.ar import ARFitError

    def broken(*a, **k):
        raise ARFitError("no usable AR model: yw AR(3) unstable (largest root modulus 1.2)")

    monkeypatch.setattr(pp, "fit_ar", broken)
    code, out, err = run([small_csv(tmp_path), "--method", "ar"], capsys)
    assert code == 3 and "unstable" in err and "Traceback" not in err


def test_read_predictor_file(tmp_path, capsys):
    from clikit import BadInput
    from predict.io import read_predictor

    save = tmp_path / "p.json"
    code, _, err = run([small_csv(tmp_path), "--save", save], capsys)
    assert code == 0, err
    p = read_predictor(save)
    assert p.name == "ar"
    (tmp_path / "bad.json").write_text('{"format": "other"}')
    with pytest.raises(BadInput, match="not a predictor file"):
        read_predictor(tmp_path / "bad.json")


def test_unstable_yule_walker_is_reported_not_used(tmp_path, capsys):
    # one smooth raise and return per coordinate: adjusted Yule-Walker goes unstable
    n = 400
    t = np.arange(n) / 26
    rng = np.random.default_rng(3)
    bump = 0.1 * (1 - np.cos(2 * np.pi * np.arange(n) / 300))
    xy = np.column_stack([bump, 0.5 * bump]) + rng.normal(0, 1e-4, (n, 2))
    path = tmp_path / "raise.csv"
    write_motion_csv(path, t, xy)
    code, out, err = run([path, "--json", "--adjusted", "--no-demean"], capsys)
    assert code == 0
    d = json.loads(out)
    for ax in "xy":
        assert d["fallback"][ax] and "unstable" in d["fallback"][ax]
        assert d["estimator"][ax] in ("burg", "ols") and d["stationary"][ax]
    assert "warning: ar x: yw" in err


def _imported_by(code: str) -> tuple[list[str], list[str]]:
    """(heavy modules, predictor modules) in sys.modules after running code in a fresh
    interpreter (the heavy ones of tests/test_startup.py)."""
    import subprocess
    import sys

    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    modules = json.loads(r.stdout.strip().splitlines()[-1])
    return heavy_among(modules), [m for m in modules if m.startswith("predict.")]


def test_the_registry_imports_a_predictor_only_when_built():
    heavy, ours = _imported_by("import predict\nfrom predict import make_predictor, "
                               "load_predictor, read_predictor, PREDICTORS, GatedPredictor\n"
                               "make_predictor('ar', gate=True)")
    assert heavy == [] and "predict.kalman" not in ours, (heavy, ours)
    heavy, _ = _imported_by("from predict import make_predictor\nmake_predictor('kalman-cv')")
    assert "filterpy" in heavy and "statsmodels" in heavy
