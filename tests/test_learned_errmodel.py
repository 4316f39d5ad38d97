"""Error-compensation data and CLI (stabilizer.errmodel.model, `errmodel`): the session error is
ee - FK(base, goal) at the frame times, the feed-forward API, the CLI's exit codes; and the
learned motion predictors behind the Predictor interface and the predictor file."""

import json
import subprocess
import sys

import numpy as np
import pytest

from stabilizer.arm.kinematics import START_EXT_MOTOR_RAD, START_PAN_RAD, fk_planar, motor_to_reach
from stabilizer.errmodel.model import (
    FEATURES,
    ErrorFeedforward,
    ErrorModel,
    session_arrays,
    validation_shrink,
)
from stabilizer.session.meta import SessionMeta
from stabilizer.session.reader import read_session
from stabilizer.session.writer import SessionWriter

RATE = 26.0


def make_session(path, seed, n=300, motors=True):
    """Frames at 26 Hz, bus samples at 50 Hz; present joints lag the goals (first order), the
    end-effector sits at FK(base, present): a history-dependent error with a known value."""
    rng = np.random.default_rng(seed)
    meta = SessionMeta(frame_width=32, frame_height=24, camera_matrix=np.eye(3).tolist(),
                       tag_size_m=0.05, base_tag_id=0, ee_tag_id=1, nominal_rate_hz=RATE,
                       source="sim", plane_homography_px_to_m=np.eye(3).tolist())
    tb = np.arange(0, n / RATE, 0.02)
    f_hz, ph = rng.uniform(0.2, 1.0, (3, 2)), rng.uniform(0, 2 * np.pi, (3, 2))
    wave = np.sin(2 * np.pi * f_hz[None] * tb[:, None, None] + ph[None]).sum(axis=1) / 3
    goal = np.array([START_PAN_RAD, START_EXT_MOTOR_RAD]) + wave * [0.2, 0.5]
    present = goal.copy()
    for i in range(1, len(tb)):
        present[i] = present[i - 1] + 0.3 * (goal[i - 1] - present[i - 1])
    tf = np.arange(n) / RATE + 0.005
    truth = []
    with SessionWriter(path, meta) as w:
        for t in tf:
            k = int(np.searchsorted(tb, t, side="right") - 1)
            base = (0.01 * np.sin(t), 0.005 * np.cos(2 * t))
            ee = fk_planar(base, present[k, 0], motor_to_reach(present[k, 1]))
            want = ee - fk_planar(base, goal[k, 0], motor_to_reach(goal[k, 1]))
            w.add_frame(float(t), np.zeros((24, 32), np.uint8))
            w.add_truth(float(t), base, ee)
            truth.append(want)
        if motors:
            for t, g, p in zip(tb, goal, present):
                w.add_motors(float(t), g[0], p[0], g[1], p[1])
    return np.asarray(truth)


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    d = tmp_path_factory.mktemp("sessions")
    errs = {s: make_session(d / f"s{s}", s) for s in (1, 2, 3)}
    make_session(d / "nomotors", 4, n=60, motors=False)
    return d, errs


def _cli(*args):
    """`python -m stabilizer.app.errmodel_cli ARGS` in a subprocess (the real entry point)."""
    return subprocess.run([sys.executable, "-m", "stabilizer.app.errmodel_cli", *map(str, args)],
                          capture_output=True, text=True)


def _in_process(main, capsys, *args) -> subprocess.CompletedProcess:
    """A console script's main(ARGS) in this process, shaped like a subprocess result (the
    same exit code and streams; no interpreter start per call)."""
    capsys.readouterr()
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return subprocess.CompletedProcess(args, code, out, err)


def _errmodel(capsys, *args) -> subprocess.CompletedProcess:
    from stabilizer.app.errmodel_cli import main

    return _in_process(main, capsys, *args)


def test_session_error_is_ee_minus_fk_of_goal(sessions):
    d, errs = sessions
    t, f, e = session_arrays(read_session(d / "s1"))
    assert f.shape == (300, len(FEATURES))
    ok = np.isfinite(e).all(axis=1)
    assert ok[1:].all()
    np.testing.assert_allclose(e[ok], errs[1][ok], atol=2e-8)
    assert np.abs(errs[1]).max() > 1e-3  # a real, mm-size error


def test_errmodel_train_eval_and_refusals(sessions, tmp_path, capsys):
    d, _ = sessions
    out = tmp_path / "m.json"
    r = _cli("train", d / "s1", d / "s2", "--model", "linear", "--save", out, "--json")
    assert r.returncode == 0, r.stderr
    js = json.loads(r.stdout)
    tab = js["models"]["linear"]["table"]
    assert set(tab) == {"dx", "dy", "mean"}
    assert tab["mean"]["improvement_pct"] > 50, tab
    r = _errmodel(capsys, "eval", out, d / "s3", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["models"]["linear"]["table"]["mean"]["improvement_pct"] > 50
    # refusals: one line, exit 2
    for args in (("train", d / "s1", "--model", "linear", "--save", out),  # exists
                 ("eval", out, d / "nomotors"),  # no motors.csv
                 ("train", d / "s1", "--model", "all", "--save", tmp_path / "x.json")):
        r = _errmodel(capsys, *args)
        assert r.returncode == 2 and r.stderr.count("\n") == 1, (args, r.stderr)
    m = json.loads(out.read_text())
    m["features"] = m["features"][::-1]
    (tmp_path / "bad.json").write_text(json.dumps(m))
    r = _errmodel(capsys, "eval", tmp_path / "bad.json", d / "s3")
    assert r.returncode == 2 and "features" in r.stderr and r.stderr.count("\n") == 1


def test_feedforward_is_minus_the_predicted_error(sessions, tmp_path, capsys):
    d, _ = sessions
    out = tmp_path / "m.json"
    assert _errmodel(capsys, "train", d / "s1", "--model", "linear", "--save",
                     out).returncode == 0
    em = ErrorModel.read(out)
    s = read_session(d / "s2")
    _, f, _ = session_arrays(s)
    ff = ErrorFeedforward(em)
    m, tr = s.motors, s.truth
    rows = []
    for i, t in enumerate(tr["t"]):
        k = int(np.searchsorted(m["t"], t, side="right") - 1)
        c = ff.update(float(t), (m["goal_pan"][k], m["goal_ext"][k]),
                      (m["present_pan"][k], m["present_ext"][k]),
                      (tr["base_x"][i], tr["base_y"][i]))
        rows.append(f[i])
        if i < em.width - 1:
            assert np.array_equal(c, np.zeros(2))
    assert em.shrink.shape == (2,) and ((em.shrink >= 0) & (em.shrink <= 1)).all()
    np.testing.assert_allclose(c, -em.shrink * em.predict_error(np.asarray(rows[-em.width:])),
                               atol=1e-12)


def test_validation_shrink_is_the_least_squares_factor_clipped():
    rng = np.random.default_rng(0)
    pred = rng.standard_normal((200, 2))
    y = np.c_[0.5 * pred[:, 0], -pred[:, 1]]  # half the skill on x, anti-skill on y
    np.testing.assert_allclose(validation_shrink(y, pred), [0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(validation_shrink(3 * pred, pred), [1.0, 1.0])
    assert (validation_shrink(y, np.zeros_like(y)) == 0).all()


def test_learned_motion_predictor_file_round_trip(tmp_path):
    pytest.importorskip("torch")
    from predict import load_predictor, make_predictor
    from predict.analysis import stream_predictions
    from predict.io import read_predictor

    t = np.arange(400) / RATE
    xy = np.column_stack([0.05 * np.sin(1.3 * t), 0.03 * np.sin(0.7 * t + 1)])
    p = make_predictor("mlp", horizon=2)
    p.config.update({"epochs": 5, "mlp_hidden": (16,)})
    p.fit(xy, RATE)
    pr = stream_predictions(p, t, xy, 2)
    path = tmp_path / "p.json"
    path.write_text(json.dumps(p.to_dict()))
    q = read_predictor(path)
    assert q.name == "mlp"
    np.testing.assert_array_equal(stream_predictions(q, t, xy, 2), pr)
    assert np.isnan(q.predict(q.max_horizon + 1)).all()
    with pytest.raises(ValueError, match="no fitted model"):
        load_predictor({**p.to_dict(), "model": None})


class _StillWorld:
    """A base at rest, ideal camera, servos that reach their goal by the next frame."""

    def __init__(self, n, base=(0.01, -0.02)):
        self.n, self.base = n, np.asarray(base, float)
        self.pan, self.ext = START_PAN_RAD, START_EXT_MOTOR_RAD

    def frames(self):
        from stabilizer.interfaces import Frame, Observation

        for i in range(self.n):
            t = i / RATE
            ee = fk_planar(self.base, self.pan, motor_to_reach(self.ext))
            yield Frame(i, t, None, Observation(t, self.base, ee))

    def send(self, goal):
        self.pan, self.ext = goal.pan_rad, goal.ext_motor_rad

    def read(self):
        from stabilizer.interfaces import JointState

        return JointState(0.0, self.pan, self.ext)

    def close(self):
        pass


class _ConstantFeedforward:
    def __init__(self, c):
        self.c, self.calls = np.asarray(c, float), []

    def update(self, t_s, goal, present, base_xy_m):
        self.calls.append((t_s, goal, present, tuple(base_xy_m)))
        return self.c


def test_loop_aims_at_target_plus_the_feedforward_correction():
    from predict.base import make_predictor
    from stabilizer.control.loop import LoopConfig, run_loop

    world, ff = _StillWorld(12), _ConstantFeedforward([0.01, -0.005])

    class Tracker:
        def observe(self, frame):
            return frame.observation

    log = run_loop(world.frames(), Tracker(), make_predictor("hold", horizon=2), world,
                   LoopConfig(feedforward=ff), say=None)
    err = np.c_[log.column("err_dx"), log.column("err_dy")]
    np.testing.assert_allclose(err[2:], np.tile([0.01, -0.005], (10, 1)), atol=1e-12)
    np.testing.assert_allclose(err[:1], 0, atol=1e-12)  # no correction before the first goal
    t, goal, present, base = ff.calls[3]
    assert t == 3 / RATE and base == (0.01, -0.02)
    assert goal == (log.column("goal_pan")[3], log.column("goal_ext")[3]) == present


def test_loop_error_is_ee_minus_the_start_target(sessions):
    from stabilizer.arm.kinematics import start_end_effector
    from stabilizer.errmodel.model import LOOP_FEATURES

    d, _ = sessions
    s = read_session(d / "s1")
    t, f, e = session_arrays(s, "loop")
    tr = s.truth
    want = np.c_[tr["ee_x"], tr["ee_y"]] - start_end_effector((tr["base_x"][0], tr["base_y"][0]))
    ok = np.isfinite(e).all(axis=1)
    np.testing.assert_allclose(e[ok], want[ok], atol=1e-12)
    assert f.shape[1] == len(LOOP_FEATURES)
    np.testing.assert_allclose(f[ok, 0], tr["base_x"][ok] - tr["base_x"][0], atol=1e-12)
    i = np.flatnonzero(ok)[5]
    np.testing.assert_allclose(f[i, 2], (tr["base_x"][i] - tr["base_x"][i - 1])
                               / (t[i] - t[i - 1]), rtol=1e-9)


def _stabilize(*args):
    """`python -m stabilizer.app.stabilize_cli ARGS` in a subprocess (the real entry point)."""
    return subprocess.run([sys.executable, "-m", "stabilizer.app.stabilize_cli", *map(str, args)],
                          capture_output=True, text=True)


def _stabilize_here(capsys, *args) -> subprocess.CompletedProcess:
    from stabilizer.app.stabilize_cli import main

    return _in_process(main, capsys, *args)


def _constant_error_model_moves_the_end_effector_by_minus_it(trained, tmp_path, capsys):
    """A known model: the trained loop model with zero weights predicts its target mean c
    for every window, so the loop aims at target - c once the window is full: the error
    shifts by -c from the run without it (same seed), and not before."""
    from dataclasses import replace

    from predict.learned.model_file import WindowModel

    c_m = np.array([0.004, -0.003])
    wm = WindowModel.loads(trained.read_text())
    wm.weights = {k: np.zeros_like(v) for k, v in wm.weights.items()}
    wm.scaling = replace(wm.scaling, y_mean=c_m)
    wm.meta["shrink"] = [1.0, 1.0]
    constant = tmp_path / "constant.json"
    constant.write_text(wm.dumps())
    errors = []
    for extra in ((), ("--error-model", constant)):
        log = tmp_path / f"log{len(errors)}.csv"
        r = _stabilize_here(capsys, "--duration", 4.5, "--seed", 4, "--camera", "ideal",
                            "--log", log, *extra, "--json")
        assert r.returncode == 0, r.stderr
        assert json.loads(r.stdout)["error_model"] is bool(extra)
        table = np.genfromtxt(log, delimiter=",", names=True)
        errors.append(np.c_[table["err_dx"], table["err_dy"]])
    shift = errors[1] - errors[0]
    assert np.all(shift[:wm.width] == 0)          # no correction before the window is full
    settled = table["t"] >= 2.5                    # the servos have followed the new aim
    np.testing.assert_allclose(np.median(shift[settled], axis=0), -c_m, atol=6e-4)


def test_stabilize_error_model_records_checks_and_refuses(tmp_path, capsys):
    from stabilizer.control.predictor_choice import PredictionOptions
    from stabilizer.errmodel.model import controller_label, recorded_controller

    rec = tmp_path / "rec"
    r = _stabilize("--duration", 4, "--seed", 3, "--record", rec, "--json")
    assert r.returncode == 0, r.stderr
    default = PredictionOptions()
    label = controller_label("ar", 2, 2, "none", gate=default.gate, demean=default.demean)
    assert recorded_controller(read_session(rec).meta.notes) == label
    m = tmp_path / "loop.json"
    r = _errmodel(capsys, "train", rec, "--error", "loop", "--model", "linear", "--save", m,
                  "--json")
    assert r.returncode == 0, r.stderr
    meta = json.loads(m.read_text())["meta"]
    assert meta["controller"] == label and meta["rate_hz"] == RATE and meta["error"] == "loop"
    _constant_error_model_moves_the_end_effector_by_minus_it(m, tmp_path, capsys)
    tracking = tmp_path / "tracking.json"
    assert _errmodel(capsys, "train", rec, "--model", "linear", "--save",
                     tracking).returncode == 0
    (tmp_path / "bad.json").write_text("{}")
    for args, words in ((("--preview", "--error-model", m), ("shaper=preview", "shaper=none")),
                        (("--horizon", "3", "--error-model", m), ("horizon=3,3",)),
                        (("--no-gate", "--error-model", m), ("gate=off", "gate=on")),
                        (("--error-model", m, "--error-model", m), ("ff=",)),  # no stage 2
                        (("--error-model", tracking), ("--error loop",)),
                        (("--error-model", tmp_path / "bad.json"), ("bad.json",)),
                        (("--error-model", tmp_path / "none.json"), ("none.json",))):
        r = _stabilize_here(capsys, "--duration", 2, "--camera", "ideal", *args)
        assert r.returncode == 2 and r.stderr.count("\n") == 1, (args, r.stderr)
        assert all(w in r.stderr for w in words), (args, r.stderr)
    # The calibrated IK (--arm-calibration) is another controller: a nominal model is refused.
    from stabilizer.errmodel.model import ErrorModel, ErrorModelMismatch, loop_feedforward

    controller = dict(predict="ar", horizon_pan=2, horizon_ext=2, shaper="none",
                      gate=default.gate, demean=default.demean)
    assert loop_feedforward((ErrorModel.read(m),), RATE, **controller)[0] is not None
    with pytest.raises(ErrorModelMismatch, match="kinematics=calibrated"):
        loop_feedforward((ErrorModel.read(m),), RATE, **controller, calibrated=True)


def test_per_axis_horizons_and_the_servo_lead(sessions):
    from stabilizer.control.preview import ClosedLoopModel
    from stabilizer.errmodel.model import servo_horizons, session_windows

    slow = ClosedLoopModel(1.0, 1.0, 0.10, 0.5, delay_s=0.05)  # group delay 0.1 s + 0.05 s
    fast = ClosedLoopModel(1.0, 1.0, 0.02, 0.5)
    assert servo_horizons(20.0, fast, slow) == (1 + 0, 1 + 3)
    d, _ = sessions
    s = read_session(d / "s1")
    _, f, e = session_arrays(s, "loop")
    X, Y = session_windows([s], 5, (1, 4), "loop")
    # the first full window ends at row 4 (rows 0..4 finite): dx from row 5, dy from row 8
    np.testing.assert_array_equal(X[0], f[0:5])
    assert Y[0, 0] == e[5, 0] and Y[0, 1] == e[8, 1]
    assert len(X) == len(f) - 5 + 1 - 4
