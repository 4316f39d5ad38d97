"""The online skill gate in the closed loop: on by default in `stabilize`, one gain per axis
pooled over the horizons a controller asks, a useless prediction is gated back to the
controller's no-prediction limit (plain feedback for --preview), --paper is the paper's bare
fit; and the rough edges: a short shipped session replays with default flags, the .trc
syntax, --mpc's unused horizon, a motion shorter than --duration, the oracle's wording."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from predict.base import make_predictor
from predict.gate import GatedPredictor
from predict.io import write_motion_csv
from stabilizer.app.backends import BackendOptions, make_backend, training_series
from stabilizer.app.stabilize_cli import main
from stabilizer.control.loop import Horizon, LoopConfig, run_loop
from stabilizer.control.metrics import table4
from stabilizer.control.mpc import MPCShaper
from stabilizer.control.predictor_choice import PredictionOptions, build_predictor
from stabilizer.control.preview import EXT_MODEL, PAN_MODEL, LagAwareShaper
from stabilizer.session.reader import read_session

ROOT = Path(__file__).resolve().parents[1]
RATE = 26.0


def run(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


class OffsetPredictor:
    """Hold plus a fixed increment per horizon (known, so the gate's slope is computable)."""

    name = "offset"
    rate_hz = RATE
    OFFSETS_M = {2: (0.004, -0.002), 4: (0.009, 0.003)}

    def reset(self):
        self.last = None

    def update(self, t_s, xy_m):
        self.last = np.asarray(xy_m, float)

    def predict(self, k):
        return self.last + np.array(self.OFFSETS_M[k])


def test_gate_uses_one_gain_pooled_over_every_horizon():
    rng = np.random.default_rng(2)
    n = 300
    drift = np.array([0.001, 0.0003])  # the offsets are partly right: 0 < slope < 1
    xy = np.cumsum(rng.normal(0, 0.001, (n, 2)) + drift, axis=0)
    got = {}
    for z in (0.0, 1.0):  # no prior: the stream's slope, bare and at its lower bound
        g = GatedPredictor(OffsetPredictor(), RATE, prior_s=0.0, confidence_z=z)
        g.reset()
        for i in range(n):
            g.update(i / RATE, xy[i])
            g.predict(2), g.predict(4)
        got[z] = g.gains(2)
        assert g.gains(4) == g.gains(2)
    lam = np.exp(-1 / (g.tau_s * RATE))
    n_eff = np.sum(lam ** np.arange(n - 2)) / 3       # k = 2 scored n - 2 frames; mean k 3
    for ax in range(2):   # forgetting-weighted least-squares slope, both horizons pooled
        dz, dp, w = [], [], []
        for k, off in OffsetPredictor.OFFSETS_M.items():
            j = np.arange(n - k)                      # made at j, scored at j + k
            w.append(lam ** (n - 1 - (j + k)))
            dz.append(xy[j + k, ax] - xy[j, ax])
            dp.append(np.full(n - k, off[ax]))
        dz, dp, w = map(np.concatenate, (dz, dp, w))
        r = np.sum(w * dz * dp) / np.sum(w * dp**2)
        se = np.sqrt(np.sum(w * (dz - r * dp) ** 2) / np.sum(w * dp**2) / (n_eff - 1))
        assert got[0.0][ax] == pytest.approx(np.clip(r, 0, 1), rel=1e-9)
        assert got[1.0][ax] == pytest.approx(np.clip(r - se, 0, 1), rel=1e-9)
    for ax in range(2):
        assert 0 < got[1.0][ax] < got[0.0][ax] < 1   # the case is inside the clip


class NoisyIncrement:
    """A useless predictor: hold plus noise independent of the motion (seeded)."""

    name = "noisy"
    rate_hz = RATE

    def __init__(self, scale_m):
        self.scale_m = scale_m

    def reset(self):
        self.rng, self.last = np.random.default_rng(0), None

    def update(self, t_s, xy_m):
        if xy_m is not None and not np.isnan(xy_m).any():
            self.last = np.asarray(xy_m, float)

    def predict(self, k):
        return self.last + self.rng.normal(0, self.scale_m, 2)


def loop_error_cm(predictor, shaper, horizon, seed=3, duration_s=40.0):
    backend = make_backend(BackendOptions(camera="ideal", seed=seed, duration_s=duration_s))
    config = LoopConfig(horizon, shaper=shaper(backend.frame_period_s),
                        ee_target_xy_m=backend.ee_target_xy_m)
    log = run_loop(backend.frames(), backend.tracker, predictor, backend.arm, config, say=None)
    m = table4(np.c_[log.column("err_dx"), log.column("err_dy")])
    return np.array([m["mean_abs_dx_cm"], m["mean_abs_dy_cm"]])


def preview(period):
    return LagAwareShaper(PAN_MODEL, EXT_MODEL, period)


def mpc(period):
    return MPCShaper(PAN_MODEL, EXT_MODEL, period)


@pytest.mark.parametrize("shaper, horizon", [(preview, Horizon(4, 6)), (mpc, Horizon(0, 0))])
def test_a_useless_prediction_is_gated_to_the_controllers_no_prediction_limit(shaper, horizon):
    hold = loop_error_cm(make_predictor("hold"), shaper, horizon)
    raw = loop_error_cm(NoisyIncrement(0.01), shaper, horizon)
    gated = loop_error_cm(GatedPredictor(NoisyIncrement(0.01), RATE), shaper, horizon)
    assert np.all(gated < 1.05 * hold), (gated, hold)  # the gate takes the noise away
    if shaper is preview:  # --mpc averages the noise over 14 frames; --preview amplifies it
        assert np.all(raw > 1.3 * hold), (raw, hold)


def test_preview_with_a_hold_prediction_is_plain_feedback():
    plain = loop_error_cm(make_predictor("hold"), lambda period: None, Horizon(4, 6))
    shaped = loop_error_cm(make_predictor("hold"), preview, Horizon(4, 6))
    np.testing.assert_allclose(shaped, plain, rtol=1e-12)


def test_default_is_gated_and_paper_is_the_bare_paper_fit(capsys):
    args = ("--camera", "ideal", "--duration", "12", "--seed", "4", "--json")
    default = json.loads(run(capsys, *args)[1])
    paper = json.loads(run(capsys, *args, "--paper")[1])
    bare = json.loads(run(capsys, *args, "--no-gate")[1])
    assert default["prediction"]["gate"]["mode"] == "mix toward hold"
    assert paper["prediction"] == {"gate": None, "demean": False}
    assert bare["prediction"]["gate"] is None
    # --paper = the paper's fit run bare: Yule-Walker, no mean removed, no gate
    options = BackendOptions(camera="ideal", seed=4, duration_s=12.0)
    training, rate, options, _ = training_series(options, 30.0)
    backend = make_backend(options)
    p = make_predictor("ar", demean=False).fit(training, rate)
    log = run_loop(backend.frames(), backend.tracker, p, backend.arm,
                   LoopConfig(Horizon(2, 2), ee_target_xy_m=backend.ee_target_xy_m), say=None)
    m = table4(np.c_[log.column("err_dx"), log.column("err_dy")])
    assert paper["mean_abs_dx_cm"] == pytest.approx(m["mean_abs_dx_cm"], rel=1e-12)
    assert paper["mean_abs_dy_cm"] == pytest.approx(m["mean_abs_dy_cm"], rel=1e-12)
    assert default["mean_abs_dx_cm"] != paper["mean_abs_dx_cm"]
    assert "online gate (mix toward hold" in run(capsys, *args[:-1])[1].splitlines()[0]
    assert "no online gate" in run(capsys, *args[:-1], "--paper")[1].splitlines()[0]


def test_oracle_and_none_are_never_gated_and_files_follow_the_flag(tmp_path):
    opts = dict(frame_period_s=1 / RATE, base_true_m=lambda t: np.zeros(2))
    assert not isinstance(build_predictor("oracle", (2,), None, None, **opts), GatedPredictor)
    assert build_predictor("none", (2,), None, None, **opts).name == "hold"
    training = np.cumsum(np.random.default_rng(1).normal(0, 1e-3, (600, 2)), axis=0)
    path = tmp_path / "ar.json"
    path.write_text(json.dumps(make_predictor("ar", gate=True).fit(training, RATE).to_dict()))
    on = build_predictor("ar", (2,), None, None, predictor_file=path, **opts)
    off = build_predictor("ar", (2,), None, None, predictor_file=path,
                          options=PredictionOptions(gate=False), **opts)
    assert isinstance(on, GatedPredictor) and not isinstance(off, GatedPredictor)
    assert off.name == "ar"


def test_a_short_shipped_session_replays_with_default_flags(capsys):
    session = ROOT / "recordings" / "sim_ext_step_camera"
    code, out, err = run(capsys, "--replay", session, "--json")
    assert code == 0, err
    got = json.loads(out)
    assert "too short" in err and "AR(11)" in err and "Traceback" not in err
    assert got["scored_from_s"] == 0.0 and got["duration_s"] == pytest.approx(3.96, abs=0.05)
    # the session's truth.csv: the base never moves, so the loop holds the end-effector at
    # its target to the tracker's accuracy (seen: 0.26 mm and 0.45 mm)
    truth = read_session(session).truth
    assert np.ptp(truth["base_x"]) == np.ptp(truth["base_y"]) == 0
    assert got["mean_abs_dx_cm"] < 0.1 and got["mean_abs_dy_cm"] < 0.1
    code, out, _ = run(capsys, "--replay", session)
    assert code == 0 and "fitted on 3604 samples of the simulator's AR(11) motion" in out


def test_trc_motion_without_marker_gives_the_spec_syntax(capsys, tmp_path):
    trc = tmp_path / "walk.trc"
    trc.write_text("PathFileType\t4\t(X/Y/Z)\twalk.trc\n")
    code, out, err = run(capsys, "--motion", trc)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert f"{trc}:MARKER" in err and "--marker" not in err


def test_mpc_json_has_no_horizon(capsys):
    code, out, err = run(capsys, "--mpc", "--camera", "ideal", "--duration", "3", "--json")
    assert code == 0, err
    got = json.loads(out)
    assert got["mpc"] is True
    assert got["horizon"] is None and got["horizon_pan"] is None and got["horizon_ext"] is None


def test_a_motion_shorter_than_duration_is_said(capsys, tmp_path):
    path = tmp_path / "m.csv"
    t = np.arange(0, 9.0, 1 / RATE)
    write_motion_csv(path, t, np.c_[0.01 * np.sin(t), 0.01 * np.cos(2 * t)])
    code, out, err = run(capsys, "--motion", path, "--camera", "ideal", "--duration", "60",
                         "--json")
    assert code == 0, err
    lines = [ln for ln in err.splitlines() if "--duration" in ln]
    assert len(lines) == 1 and "not after --duration 60 s" in lines[0]
    said_s = float(lines[0].split("ends after ")[1].split(" s")[0])
    got = json.loads(out)
    assert said_s == pytest.approx(t[-1], abs=0.05)
    assert got["duration_s"] == pytest.approx(said_s, abs=1.5 / RATE)  # the frames it ran


def test_the_oracle_is_described_as_what_it_is(capsys):
    code, out, _ = run(capsys, "--help")
    assert code == 0 and "not a bound" in " ".join(out.split())
