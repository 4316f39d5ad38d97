"""End to end on the simulator: `sim sweep --as-built` -> `stabilize-calibrate --arm` ->
`stabilize --arm-calibration`, scored against the seeded build and the simulator's truth;
the exit-code contract of each step."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim.as_built import as_built
from sim.cli import main as sim_main
from stabilizer.app.calibrate_cli import main as calibrate_main
from stabilizer.app.stabilize_cli import main as stabilize_main
from stabilizer.arm.model import PARAM_NAMES

BUILD = 3


def run(capsys, main, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("arm") / "sweep"
    assert sim_main(["sweep", "--poses", "14", "--as-built", str(BUILD), "--seed", "2",
                     "-o", str(out)]) == 0
    return out


def test_calibration_of_a_recorded_sweep(sweep_dir, tmp_path, capsys):
    arm = tmp_path / "arm.json"
    code, out, err = run(capsys, calibrate_main, "--arm", sweep_dir, "--save", arm, "--json",
                         "--draws", 2000)
    assert code == 0, err
    r = json.loads(out)
    assert r["n_poses"] >= 12 and r["condition_number"] < 100
    assert set(r["unidentifiable"]) == {"ee_tag_along_m", "ee_tag_lateral_m"}
    d = as_built(BUILD).as_dict()
    value = {p["name"]: p["value"] for p in r["parameters"]}
    assert value["pan_offset_rad"] == pytest.approx(d["pan_offset_rad"], abs=5e-4)
    assert value["pinion_radius_m"] == pytest.approx(d["pinion_radius_m"], abs=3e-4)
    assert value["base_tag_x_m"] == pytest.approx(d["base_tag_x_m"], abs=5e-4)
    # truth.csv: the end-effector from the base tag and the encoders
    assert r["truth"]["calibrated_mean_mm"] < 0.4 < 1.5 < r["truth"]["nominal_mean_mm"]
    u = r["uncertainty"]
    assert u["draws"] == 2000 and all(0 < v < 3e-4 for v in u["u_m"])
    saved = json.loads(arm.read_text())
    assert [p["name"] for p in saved["parameters"]] == list(PARAM_NAMES)
    # never overwrite without --force; the human report names the fixed parameters
    code, out, err = run(capsys, calibrate_main, "--arm", sweep_dir, "--save", arm)
    assert code == 2 and "exists" in err and err.count("\n") == 1 and out == ""
    code, out, _ = run(capsys, calibrate_main, "--arm", sweep_dir, "--save", arm, "--force",
                       "--residual", "forest", "--draws", 500)
    assert code == 0 and "fixed: ee_tag_along_m, ee_tag_lateral_m" in out
    assert "residual forest" in out

    # the closed loop, wearer still: the start pose is held with either kinematics, but only
    # the calibrated one knows where the end-effector is (its target is the true start point)
    runs = {}
    for label, extra in (("nominal", []), ("calibrated", ["--arm-calibration", arm])):
        code, out, err = run(capsys, stabilize_main, "--as-built", BUILD, "--motion", "none",
                             "--predict", "none", "--duration", 4, "--camera", "ideal",
                             "--json", *extra)
        assert code == 0, err
        runs[label] = json.loads(out)
        assert runs[label]["error_source"] == "truth"
    assert runs["calibrated"]["arm_kinematics"] == str(arm)
    for r in runs.values():
        assert r["mean_abs_dx_cm"] < 0.08 and r["mean_abs_dy_cm"] < 0.08   # base-tag noise
    assert runs["calibrated"]["target_error_mm"] < 0.5 < 1.5 < runs["nominal"]["target_error_mm"]


def test_bad_inputs_exit_2_with_one_line(sweep_dir, tmp_path, capsys):
    arm = tmp_path / "a.json"
    for args in (["--arm", tmp_path, "--save", arm],                 # not a session
                 ["--arm", sweep_dir, "frame.png", "--save", arm],    # mixed modes
                 ["--arm", sweep_dir, "--free", "nope"],
                 ["frame.png", "--out", arm]):                        # plane mode without tags
        code, out, err = run(capsys, calibrate_main, *args)
        assert code == 2 and err.count("\n") == 1 and out == "", (args, err)
    not_arm = sweep_dir / "session.json"
    for args in (["--arm-calibration", not_arm],
                 ["--arm-calibration", tmp_path / "missing.json"],
                 ["--as-built", 1, "--backend", "dynamixel"],
                 ["--arm-calibration", not_arm, "--preview"]):
        code, out, err = run(capsys, stabilize_main, "--duration", 2, *args)
        assert code == 2 and err.count("\n") == 1 and out == "", (args, err)
    assert "not an arm calibration file" in run(capsys, stabilize_main, "--duration", 2,
                                                "--arm-calibration", not_arm)[2]
    assert "missing.json: cannot read the arm calibration (No such file" in run(
        capsys, stabilize_main, "--duration", 2, "--arm-calibration", tmp_path / "missing.json")[2]


def test_stabilize_drives_a_sweep_on_its_backend(tmp_path, capsys):
    rec = tmp_path / "sweep"
    code, out, err = run(capsys, stabilize_main, "--arm-sweep", 6, "--motion", "none",
                         "--as-built", BUILD, "--seed", 4, "--record", rec, "--json")
    assert code == 0, err
    assert json.loads(out)["visited"] == 6
    from stabilizer.app.arm_calibrate_cli import track_still
    from stabilizer.arm.calibration import still_poses
    from stabilizer.arm.pose_sweep import sweep_poses
    from stabilizer.session.reader import read_session

    session = read_session(rec)
    poses = still_poses(session.motors, track_still(session), session.truth)
    goals = sweep_poses(6, 4)
    assert len(poses) >= 5
    # every still pose is one of the sweep's goals, read back by the encoders within ticks
    dist = np.abs(poses.pan_rad[:, None] - goals[None, :, 0]).min(axis=1)
    assert np.all(dist < 5 * 2 * np.pi / 4096)
    code, out, err = run(capsys, stabilize_main, "--arm-sweep", 6, "--duration", 2)
    assert code == 2 and "--record" in err
