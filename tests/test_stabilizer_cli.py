"""The `stabilize` CLI: bad input gives one line and exit 2; --evaluate measures a recorded
session's own error against its known truth; outputs are never overwritten without --force."""

from __future__ import annotations

import json

import numpy as np
import pytest
from stabilizer_scene import write_session

from stabilizer.app.stabilize_cli import main


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    path = tmp_path_factory.mktemp("s") / "session"
    dx = write_session(path)
    return path, dx


def run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(capsys, *args, match):
    code, out, err = run(capsys, *args)
    assert code == 2, (code, out, err)
    assert out == ""
    assert err.count("\n") == 1 and match in err and "Traceback" not in err, err
    return err


def test_evaluate_recorded_session_matches_truth(capsys, session):
    path, dx = session
    code, out, _ = run(capsys, "--replay", str(path), "--evaluate", "--json")
    assert code == 0
    got = json.loads(out)
    assert got["frames"] == len(dx) and got["dropped_frames"] == 0
    assert got["mean_abs_dx_cm"] == pytest.approx(np.mean(np.abs(dx - dx[0])) * 100, abs=0.02)
    assert got["mean_abs_dy_cm"] < 0.02


def test_bad_inputs_one_line_exit_2(capsys, session, tmp_path):
    path, _ = session
    one_line_error(capsys, "--predict", "crystal-ball", match="--predict")
    one_line_error(capsys, "--horizon", "two", match="--horizon")
    one_line_error(capsys, "--horizon", "auto", "--duration", "1", match="needs --model")
    one_line_error(capsys, "--no-such-flag", match="No such option")
    one_line_error(capsys, "--evaluate", match="needs --replay")
    one_line_error(capsys, "--mpc", "--preview", match="choose one")
    one_line_error(capsys, "--replay", str(tmp_path / "nothing"), match="not a session")
    empty = tmp_path / "empty"
    empty.mkdir()
    one_line_error(capsys, "--replay", str(empty), match="no session.json")
    bad_model = tmp_path / "model.json"
    bad_model.write_text("{not json")
    one_line_error(capsys, "--model", str(bad_model), match="invalid JSON")
    one_line_error(capsys, "--model", str(tmp_path / "none.json"), match="cannot read")
    one_line_error(capsys, "--scale", "huge", match="--scale")
    one_line_error(capsys, "--duration", "-1", match="--duration")
    one_line_error(capsys, "--drop", "1.5", match="--drop")
    bad_pred = tmp_path / "pred.json"
    bad_pred.write_text('{"format": "nope"}')
    one_line_error(capsys, "--predictor", str(bad_pred), "--camera", "ideal", "--duration", "1",
                   match="not a usable predictor file")
    one_line_error(capsys, "--camera", "ideal", "--duration", "1", "--record",
                   str(tmp_path / "rec"), match="needs image frames")
    assert not (tmp_path / "rec").exists()
    one_line_error(capsys, "--motion", str(tmp_path / "missing.csv"), match="missing.csv")


def copy_session(src, dst):
    import shutil
    shutil.copytree(src, dst)
    return dst


def test_malformed_session_json_unreadable_video_unknown_ids(capsys, session, tmp_path):
    path, _ = session
    s = copy_session(path, tmp_path / "malformed")
    (s / "session.json").write_text('{"frame_width": 640,')
    one_line_error(capsys, "--replay", str(s), "--evaluate", match="invalid JSON")

    s = copy_session(path, tmp_path / "missingkey")
    meta = json.loads((s / "session.json").read_text())
    del meta["camera_matrix"]
    (s / "session.json").write_text(json.dumps(meta))
    one_line_error(capsys, "--replay", str(s), "--evaluate", match="session.json")

    s = copy_session(path, tmp_path / "video")
    (s / "video.mkv").write_bytes(b"this is not a video")
    one_line_error(capsys, "--replay", str(s), "--evaluate", match="video")

    for base_id, match in ((600, "unknown tag id 600"), (7, "base tag id 7")):
        s = copy_session(path, tmp_path / f"ids{base_id}")
        meta = json.loads((s / "session.json").read_text())
        meta["base_tag_id"] = base_id
        (s / "session.json").write_text(json.dumps(meta))
        err = one_line_error(capsys, "--replay", str(s), "--evaluate", match=match)
        if base_id == 7:
            assert "tag ids seen: 0, 1" in err


def test_outputs_not_overwritten_without_force(capsys, session, tmp_path):
    path, _ = session
    for flag in ("--log", "--plot", "--record"):
        existing = tmp_path / f"out{flag}"
        existing.write_text("precious")
        one_line_error(capsys, "--replay", str(path), "--evaluate", flag, str(existing),
                       match="is a file" if flag == "--record" else "use --force")
        assert existing.read_text() == "precious"
    plot = tmp_path / "out--plot"
    code, _, _ = run(capsys, "--replay", str(path), "--evaluate", "--plot", str(plot), "--force")
    assert code == 0 and plot.read_bytes()[:4] == b"\x89PNG"


def test_help(capsys):
    code, out, _ = run(capsys, "--help")
    assert code == 0 and "--compare" in out and "--preview" in out and "--replay" in out


def test_mpc_json_marks_the_controller_and_never_clamps(capsys):
    code, out, _ = run(capsys, "--mpc", "--camera", "ideal", "--duration", "4", "--json")
    assert code == 0
    got = json.loads(out)
    assert got["mpc"] is True and got["preview"] is False and got["predict"] == "ar"
    assert got["clamped_setpoints"] == 0                  # MPC goals are inside the limits
    assert np.isfinite(got["mean_abs_dy_cm"])
