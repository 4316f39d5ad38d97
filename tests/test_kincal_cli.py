"""kincal CLI: fit / mc / compensate / report end to end on a synthetic as-built UR10, and the
bad-input contract (one line on stderr, exit 2; failed checks exit 3)."""

import json

import numpy as np
import pytest

from sysid.kincal import robots
from sysid.kincal.cli import main
from sysid.kincal.synth import as_built, measure, random_joints


def _write(path, q, xyz, header=None):
    cols = header or [f"q{i}" for i in range(1, q.shape[1] + 1)] + ["x", "y", "z"]
    rows = np.column_stack([q, xyz])
    path.write_text(",".join(cols) + "\n" + "\n".join(",".join(f"{v:.10g}" for v in r)
                                                      for r in rows) + "\n")
    return str(path)


@pytest.fixture(scope="module")
def robot():
    return as_built(robots.UR10, 0, field_amplitude_mm=0.05)


@pytest.fixture()
def data_csv(tmp_path, robot):
    poses = measure(robot, random_joints(160, 6, 1), 0.02, 2)
    return _write(tmp_path / "poses.csv", poses.q, poses.xyz_mm)


def _run(capsys, args):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_fit_mc_compensate_report_end_to_end(tmp_path, capsys, robot, data_csv):
    cal = str(tmp_path / "cal.json")
    code, out, err = _run(capsys, ["fit", data_csv, "--format", "csv", "--robot", "ur10",
                                   "--residual", "forest", "--split", "grouped:0.6",
                                   "--save", cal, "--json"])
    assert code == 0, err
    r = json.loads(out)
    for key in ("n_train", "n_test", "nominal", "calibrated", "compensated", "parameters",
                "identifiable", "unidentifiable", "condition_number", "converged"):
        assert key in r
    assert r["n_train"] + r["n_test"] == 160
    assert set(r["calibrated"]) == {"mean_mm", "rms_mm", "max_mm", "p95_mm"}
    assert r["calibrated"]["mean_mm"] < 0.1 < r["nominal"]["mean_mm"]
    assert {"name", "value", "std"} <= set(r["parameters"][0])
    test_csv = _write(tmp_path / "test.csv", random_joints(40, 6, 9),
                      robot.position(random_joints(40, 6, 9)))
    code, out, err = _run(capsys, ["mc", cal, "--poses", test_csv, "--draws", "2000",
                                   "--json"])
    assert code == 0, err
    m = json.loads(out)
    assert len(m["u_mm"]) == len(m["U_mm"]) == len(m["k"]) == 3 and "coverage" in m
    assert np.allclose(m["u_mm"], m["u_linearised_mm"], rtol=0.1)
    q_cmd = random_joints(20, 6, 11, span_rad=2.0)
    targets = _write(tmp_path / "targets.csv", q_cmd, robot.position(q_cmd) + 0.5)
    out_csv = tmp_path / "joints.csv"
    code, out, err = _run(capsys, ["compensate", cal, targets, "-o", str(out_csv),
                                   "--frame", "measurement", "--json"])
    assert code == 0, err
    c = json.loads(out)
    assert c["n_targets"] == 20 and c["us_per_target"] > 0
    got = np.loadtxt(out_csv, delimiter=",", skiprows=1)
    assert got.shape == (20, 7)
    landed = robot.position(got[:, :6])
    assert np.linalg.norm(landed - (robot.position(q_cmd) + 0.5), axis=1).mean() < 0.1
    png = tmp_path / "rep.png"
    code, out, err = _run(capsys, ["report", cal, "--plot", str(png)])
    assert code == 0, err
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert "tool_z" in out
    code, _, err = _run(capsys, ["report", cal, "--plot", str(png)])
    assert code == 2 and "exists" in err and err.count("\n") == 1


def _bad(capsys, args, expect_code=2, expect=None):
    code, _, err = _run(capsys, args)
    assert code == expect_code, err
    assert err.count("\n") == 1 and "Traceback" not in err
    if expect:
        assert expect in err
    return err


def test_bad_inputs_get_one_line_and_exit_2(tmp_path, capsys, robot, data_csv):
    poses = measure(robot, random_joints(60, 6, 3), 0.02, 4)
    _bad(capsys, ["fit", data_csv, "--format", "ipa"], expect="not an ipa")
    no_z = _write(tmp_path / "noz.csv", poses.q, poses.xyz_mm[:, :2],
                  [f"q{i}" for i in range(1, 7)] + ["x", "y"])
    _bad(capsys, ["fit", no_z, "--format", "csv"], expect="missing column")
    nan = tmp_path / "nan.csv"
    text = open(data_csv).read().splitlines()
    text[5] = ",".join(text[5].split(",")[:-1] + ["nan"])
    nan.write_text("\n".join(text) + "\n")
    _bad(capsys, ["fit", str(nan), "--format", "csv"], expect="not finite")
    metres = _write(tmp_path / "m.csv", poses.q, poses.xyz_mm / 1000)
    _bad(capsys, ["fit", metres, "--format", "csv"], expect="metres")
    degrees = _write(tmp_path / "deg.csv", np.degrees(poses.q), poses.xyz_mm)
    _bad(capsys, ["fit", degrees, "--format", "csv"], expect="degrees")
    few = _write(tmp_path / "few.csv", poses.q[:6], poses.xyz_mm[:6])
    _bad(capsys, ["fit", few, "--format", "csv"], expect="too few")
    _bad(capsys, ["fit", data_csv, "--format", "csv", "--robot", "nosuch"], expect="unknown")
    _bad(capsys, ["fit", data_csv, "--format", "csv", "--split", "half"], expect="split")
    _bad(capsys, ["fit", data_csv, "--format", "csv", "--prior", "nan"])
    existing = tmp_path / "cal.json"
    existing.write_text("{}")
    _bad(capsys, ["fit", data_csv, "--format", "csv", "--save", str(existing)], expect="exists")
    _bad(capsys, ["mc", str(existing)], expect="not a kincal calibration")
    _bad(capsys, ["mc", data_csv], expect="not a kincal calibration")


def test_ill_conditioned_fit_exits_3_and_writes_nothing(tmp_path, capsys, robot):
    q = np.array([0.3, -1.2, 1.4, -1.8, -1.5, 0.2]) + random_joints(60, 6, 8, span_rad=0.05)
    poses = measure(robot, q, 0.02, 9)
    path = _write(tmp_path / "narrow.csv", poses.q, poses.xyz_mm)
    cal = tmp_path / "cal.json"
    err = _bad(capsys, ["fit", path, "--format", "csv", "--save", str(cal)], 3,
               "ill-conditioned")
    assert err.startswith("kincal: failed:")
    assert not cal.exists()
    code, _, err = _run(capsys, ["fit", path, "--format", "csv", "--prior", "1",
                                 "--save", str(cal)])
    assert code == 0, err
    assert cal.exists()


@pytest.mark.parametrize("residual", ["forest-cv", "gp", "smooth+forest"])
def test_fit_auto_model_and_residual_variants_round_trip(tmp_path, capsys, robot, residual):
    poses = measure(robot, random_joints(240, 6, 21), 0.02, 22)
    data = _write(tmp_path / "poses.csv", poses.q, poses.xyz_mm)
    cal = str(tmp_path / "cal.json")
    code, out, err = _run(capsys, ["fit", data, "--format", "csv", "--model", "auto",
                                   "--residual", residual, "--split", "random:0.7",
                                   "--save", cal, "--json"])
    assert code == 0, err
    r = json.loads(out)
    assert r["model"] in r["model_cv_mm"] and len(r["model_cv_mm"]) == 4
    assert r["model_cv_mm"][r["model"]] == min(r["model_cv_mm"].values())
    if residual == "forest-cv":
        assert min(r["forest_cv_mm"].values()) > 0
    assert r["compensated"]["mean_mm"] < r["nominal"]["mean_mm"]
    # the saved file predicts what the fit scored: reload and score the same test poses
    from sysid.kincal import model_file
    f = model_file.load(cal)
    assert f.cal.options.harmonics == (2 if "harmonics" in r["model"] else 0)
    assert (f.residual.smooth is not None) == (residual == "smooth+forest")
    q_cmd = random_joints(10, 6, 23, span_rad=2.0)
    targets = _write(tmp_path / "targets.csv", q_cmd, robot.position(q_cmd) + 0.3)
    code, out, err = _run(capsys, ["compensate", cal, targets, "-o", str(tmp_path / "j.csv"),
                                   "--frame", "measurement", "--json"])
    assert code == 0, err
    got = np.loadtxt(tmp_path / "j.csv", delimiter=",", skiprows=1)
    landed = robot.position(got[:, :6])
    assert np.linalg.norm(landed - (robot.position(q_cmd) + 0.3), axis=1).mean() < 0.1


def test_fit_with_orientation_and_a_harmonic_prior_round_trips(tmp_path, capsys, shared_data):
    # the ipa D cubes with their measured probe orientation, order-4 harmonics under a prior:
    # the saved file rebuilds the same chain (tool rotation included) and predicts the same
    data = str(shared_data / "robot_accuracy/ipa/Series_D/measurements_iso_cubes.csv")
    cal = str(tmp_path / "cal.json")
    code, out, err = _run(capsys, ["fit", data, "--model", "geometric+gravity", "--harmonics",
                                   "4", "--harmonic-prior", "0.3", "--prior", "1",
                                   "--orientation-weight", "1", "--split", "random:0.5",
                                   "--save", cal, "--json"])
    assert code == 0, err
    r = json.loads(out)
    assert (r["harmonics"], r["harmonic_prior_sigma"], r["orientation_weight"]) == (4, 0.3, 1.0)
    names = [p["name"] for p in r["parameters"]]
    assert {"tool_rx", "tool_ry", "tool_rz", "h_theta1_cos4"} <= set(names)
    assert r["calibrated"]["mean_mm"] < 0.4 < r["nominal"]["mean_mm"]
    from sysid.kincal import model_file
    from sysid.kincal.data import load_ipa
    f = model_file.load(cal)
    assert f.cal.chain.names == names and f.cal.tool_alignment.shape == (3, 3)
    poses = load_ipa(data)
    scored = np.linalg.norm(f.cal.predict(poses.q) - poses.xyz_mm, axis=1)
    assert scored.mean() < 0.4


def test_orientation_and_harmonics_flags_refuse_what_they_cannot_do(capsys, data_csv):
    _bad(capsys, ["fit", data_csv, "--format", "csv", "--orientation-weight", "1"], 2,
         "no measured orientations")
    _bad(capsys, ["fit", data_csv, "--format", "csv", "--model", "auto", "--harmonics", "3"], 2,
         "--harmonics fixes the model")


def test_gp_residual_above_its_size_limit_is_bad_input(capsys, data_csv, monkeypatch):
    from sysid.kincal import residual_models as forest
    monkeypatch.setattr(forest, "GP_MAX_TRAIN", 100)  # the data file has 160 poses
    _bad(capsys, ["fit", data_csv, "--format", "csv", "--residual", "gp"],
         expect="offered up to 100")
