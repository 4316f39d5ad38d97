"""Window regression core without torch (predict.learned.window_data, predict.learned.model_file):
windows, the linear floor, the model file and its feature check; the NIST UR5 reader on a
synthetic fixture written in the data set's layout; torch stays out of every import of the
project."""

import subprocess
import sys

import numpy as np
import pytest

from predict.learned.model_file import WindowModel, fit_linear
from predict.learned.window_data import FeatureMismatch, chrono_split, mae_table, windows
from stabilizer.errmodel.nist_log import (
    COLUMNS,
    format_line,
    pose_error,
    read_nist,
    transformer_dataset,
    ur5_fk,
)


def test_windows_skip_nan_and_align_targets():
    f = np.arange(20, dtype=float)[:, None]
    f[7] = np.nan
    X, Y, ends = windows(f, f * 10, 3, 2)
    # windows touching row 7 are dropped; targets are 2 rows after the window's end
    assert not any(e - 2 <= 7 <= e for e in ends)
    np.testing.assert_array_equal(X[:, -1, 0] * 10 + 20, Y[:, 0])
    assert ends[0] == 2 and ends[-1] == 17


def test_chrono_split_is_70_15_15_in_order():
    a, b, c = chrono_split(1000)
    assert (a.start, a.stop, b.stop, c.stop) == (0, 700, 850, 1000)


def test_linear_recovers_a_linear_window_rule_and_round_trips():
    rng = np.random.default_rng(1)
    f = rng.standard_normal((3000, 2))
    y = 0.5 * f[:, :1] - 0.25 * np.roll(f[:, 1:], 2)  # a rule on the current and a lagged row
    X, Y, _ = windows(f, y, 4, 0)
    m = fit_linear(X, Y, ("a", "b"), ("y",), 0)
    _, _, te = chrono_split(len(X))
    assert np.max(np.abs(m.predict(X[te]) - Y[te])) < 1e-3
    m2 = WindowModel.loads(m.dumps())
    assert m2.dumps() == m.dumps()
    np.testing.assert_allclose(m2.predict(X[te]), m.predict(X[te]), rtol=0, atol=1e-6)
    t = mae_table(Y[te], m.predict(X[te]), ("y",))
    assert t["y"]["improvement_pct"] > 99


def test_feature_mismatch_is_refused():
    rng = np.random.default_rng(2)
    X, Y, _ = windows(rng.standard_normal((200, 2)), rng.standard_normal((200, 1)), 5, 0)
    m = fit_linear(X, Y, ("a", "b"), ("y",), 0)
    with pytest.raises(FeatureMismatch, match="missing"):
        m.check_features(("a", "c"))
    with pytest.raises(FeatureMismatch, match="order"):
        m.check_features(("b", "a"))
    with pytest.raises(FeatureMismatch, match="window"):
        m.check_features(("a", "b"), width=6)
    with pytest.raises(FeatureMismatch):
        m.predict(np.zeros((3, 5, 3)))


# ---------------------------------------------------------------- NIST UR5 logs

def _fixture(path, n=50, degrees=False, seed=0):
    """A log in the NIST layout: no header, timestamp and 12 bracketed groups of 6."""
    rng = np.random.default_rng(seed)
    rows = rng.standard_normal((n, len(COLUMNS))) * 0.3
    rows[:, 0] = np.arange(n) * 0.008
    q = np.cumsum(rng.standard_normal((n, 6)) * 0.01, axis=0) + [0, -1.5, 1.5, -1.5, -1.5, 0]
    rows[:, 1:7] = q  # q_target
    rows[:, 31:37] = q + 1e-4 * rng.standard_normal((n, 6))  # q_actual
    written = rows.copy()
    if degrees:
        for g in (0, 1, 2, 5, 6):  # q_target, qd_target, qdd_target, q_actual, qd_actual
            written[:, 1 + 6 * g: 7 + 6 * g] = np.rad2deg(rows[:, 1 + 6 * g: 7 + 6 * g])
    path.write_text("\n".join(format_line(r) for r in written) + "\n")
    return rows


def test_nist_fixture_round_trips(tmp_path):
    rows = _fixture(tmp_path / "log.csv")
    text = (tmp_path / "log.csv").read_text()
    assert not text[0].isalpha() and text.splitlines()[0].count("[") == 12
    log = read_nist(tmp_path / "log.csv")
    assert log.angle_unit == "rad"
    # the data set's layout: a timestamp, then 12 groups of 6 (q_actual is the 6th group)
    assert (COLUMNS[0], COLUMNS[31], COLUMNS[55], COLUMNS[-1]) == (
        "Timestamp", "q_actual_1", "Tool_vector_actual_x", "TCP_force_rz")
    got = np.column_stack([log.columns[c] for c in COLUMNS])
    np.testing.assert_array_equal(got, rows)
    feats, err = transformer_dataset(log)
    assert feats.shape == (50, 36) and err.shape == (50, 6)


def test_nist_degrees_detected_and_converted(tmp_path):
    rows = _fixture(tmp_path / "deg.csv", degrees=True)
    log = read_nist(tmp_path / "deg.csv")
    assert log.angle_unit == "deg"
    np.testing.assert_allclose(log.group("q_target"), rows[:, 1:7], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(log.group("qd_target"), rows[:, 7:13], rtol=1e-12, atol=1e-12)
    # currents are not angles: untouched
    np.testing.assert_array_equal(log.group("I_target"), rows[:, 19:25])


def test_nist_malformed_line_reported_with_number(tmp_path):
    _fixture(tmp_path / "bad.csv", n=10)
    lines = (tmp_path / "bad.csv").read_text().splitlines()
    lines[6] = lines[6].rsplit("[", 1)[0]  # line 7 loses its last group
    (tmp_path / "bad.csv").write_text("\n".join(lines) + "\n")
    from stabilizer.errmodel.nist_log import NistFormatError

    with pytest.raises(NistFormatError, match=r"bad\.csv:7: .*11 group"):
        read_nist(tmp_path / "bad.csv")
    r = subprocess.run([sys.executable, "-m", "stabilizer.app.errmodel_cli", "nist",
                        str(tmp_path / "bad.csv"), "--model", "linear"],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "bad.csv:7" in r.stderr, r.stderr


def test_ur5_fk_home_and_pose_error():
    # all joints zero: the standard DH UR5 lies along -x: x = a2 + a3, y = -(d4 + d6),
    # z = d1 - d5
    T = ur5_fk(np.zeros((1, 6)))[0]
    np.testing.assert_allclose(T[:3, 3], [-0.425 - 0.39225, -0.10915 - 0.0823,
                                          0.089159 - 0.09465], atol=1e-12)
    q = np.array([[0.1, -1.2, 1.0, -0.5, 0.3, 0.2]])
    dq = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 1e-3]])
    e = pose_error(q + dq, q)
    # the last joint only turns the tool about its own z: no position change, |rot| = 1 mrad
    np.testing.assert_allclose(e[0, :3], 0, atol=1e-12)
    assert np.linalg.norm(e[0, 3:]) == pytest.approx(1e-3, rel=1e-9)


def test_torch_not_imported_by_the_project_or_method_all():
    code = ("import sys; import predict, predict.cli, predict.learned.model_file, "
            "stabilizer.app.errmodel_cli, stabilizer.errmodel.model, predict.learned_predictor; "
            "print('torch' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "False", r.stderr


def test_learned_method_without_torch_is_one_line_exit_2(tmp_path):
    t = np.arange(120) / 26.0
    (tmp_path / "m.csv").write_text("t,x,y\n" + "\n".join(
        f"{a:.6f},{0.01 * np.sin(a):.6f},{0.01 * np.cos(2 * a):.6f}" for a in t) + "\n")
    # an import hook that makes torch absent, as in a venv without the extra
    code = ("import sys\n"
            "class NoTorch:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name == 'torch' or name.startswith('torch.'):\n"
            "            raise ModuleNotFoundError(\"No module named 'torch'\")\n"
            "sys.meta_path.insert(0, NoTorch())\n"
            "from predict.cli import main\n"
            f"sys.exit(main([{str(tmp_path / 'm.csv')!r}, '--method', 'transformer']))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "learned" in r.stderr and "torch==2.13.0" in r.stderr
    code = code.replace("'transformer'", "'all'")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "transformer, mlp skipped" in r.stderr


def test_errmodel_nist_one_command_on_the_fixture(tmp_path):
    _fixture(tmp_path / "a.csv", n=400, degrees=True)
    r = subprocess.run([sys.executable, "-m", "stabilizer.app.errmodel_cli", "nist",
                        str(tmp_path / "a.csv"), "--model", "linear", "--width", "10", "--json",
                        "--save", str(tmp_path / "m.json")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    import json

    d = json.loads(r.stdout)
    assert d["features"][0] == "q_target_1" and len(d["features"]) == 36
    assert set(d["models"]["linear"]["table"]) == {"dx", "dy", "dz", "drx", "dry", "drz", "mean"}
    assert "joint angles in deg" in r.stderr
    r = subprocess.run([sys.executable, "-m", "stabilizer.app.errmodel_cli", "nist-eval",
                        str(tmp_path / "m.json"), str(tmp_path / "a.csv")],
                       capture_output=True, text=True)
    assert r.returncode == 0 and "drz" in r.stdout, r.stderr
