"""MCAP export and import of recorded camera sessions: the file passes the
`mcap` package's reader with a Foxglove schema on every channel and the session's clock on
every message; read back, it is the same session (metadata, frame times, pixels, motors,
truth) and tracks and evaluates to the same numbers as the directory; the CLI keeps the
contract (one-line errors, exit 2 / 3, no overwrite without --force, nothing left on failure).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer as RawWriter
from mcap_protobuf.decoder import DecoderFactory

from stabilizer.app.export_cli import main
from stabilizer.control.metrics import table4
from stabilizer.session import mcap_export
from stabilizer.session import mcap_layout as L
from stabilizer.session.mcap_export import export_session
from stabilizer.session.mcap_import import McapSession, open_session, read_mcap_session
from stabilizer.session.meta import SessionError
from stabilizer.session.reader import read_session
from stabilizer.session.tag_track import recorded_errors, track_session
from stabilizer.vision.tracker import detect_tags, make_detector

SESSION = Path(__file__).resolve().parents[1] / "recordings" / "sim_ext_step_camera"

SCHEMAS = {
    L.IMAGE_TOPIC: "foxglove.CompressedImage",
    L.CALIBRATION_TOPIC: "foxglove.CameraCalibration",
    L.TAGS_TOPIC: "foxglove.ImageAnnotations",
    L.TRACKED_BASE_TOPIC: "foxglove.Point3InFrame",
    L.TRACKED_EE_TOPIC: "foxglove.Point3InFrame",
    L.TRACKED_ERROR_TOPIC: "foxglove.Vector3",
    L.TF_TOPIC: "foxglove.FrameTransforms",
    L.JOINT_STATES_TOPIC: "foxglove.JointStates",
    L.GOALS_TOPIC: "foxglove.JointStates",
    L.TRUTH_BASE_TOPIC: "foxglove.Point3InFrame",
    L.TRUTH_EE_TOPIC: "foxglove.Point3InFrame",
    L.TRUTH_ERROR_TOPIC: "foxglove.Vector3",
}


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """(directory session, exported MCAP path, export summary)."""
    out = tmp_path_factory.mktemp("mcap") / "run.mcap"
    session = read_session(SESSION)
    return session, out, export_session(session, out)


@pytest.fixture(scope="module")
def decoded(exported):
    """Every message of the file decoded through the schemas stored in it, by topic."""
    _, path, _ = exported
    by_topic: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, proto in reader.iter_decoded_messages(log_time_order=True):
            by_topic.setdefault(channel.topic, []).append((schema, channel, message, proto))
    return by_topic


def _csv(name: str) -> np.ndarray:
    """A session CSV read independently of the project's readers."""
    return np.loadtxt(SESSION / name, delimiter=",", skiprows=1, ndmin=2)


def test_every_channel_has_a_foxglove_protobuf_schema(exported, decoded):
    _, path, summary = exported
    with open(path, "rb") as f:
        s = make_reader(f).get_summary()
    assert {c.topic for c in s.channels.values()} == set(SCHEMAS)
    for channel in s.channels.values():
        schema = s.schemas[channel.schema_id]
        assert schema.name == SCHEMAS[channel.topic], channel.topic
        assert schema.encoding == "protobuf" and channel.message_encoding == "protobuf"
        assert len(schema.data) > 0  # the descriptor set travels in the file
    assert {t: len(v) for t, v in decoded.items()} == summary.topics
    frames, motors, truth = _csv("frames.csv"), _csv("motors.csv"), _csv("truth.csv")
    assert summary.topics[L.IMAGE_TOPIC] == summary.topics[L.TAGS_TOPIC] == len(frames)
    assert summary.topics[L.JOINT_STATES_TOPIC] == summary.topics[L.GOALS_TOPIC] == len(motors)
    assert summary.topics[L.TRUTH_EE_TOPIC] == len(truth)
    assert path.stat().st_size == summary.bytes


def test_messages_carry_the_session_clock(exported, decoded):
    frames, motors = _csv("frames.csv"), _csv("motors.csv")
    img = decoded[L.IMAGE_TOPIC]
    assert [m.log_time for _, _, m, _ in img] == [round(t * 1e9) for t in frames[:, 1]]
    for _, _, m, p in img:
        assert m.publish_time == m.log_time
        assert p.timestamp.seconds * 10**9 + p.timestamp.nanos == m.log_time
        assert p.format == "png" and p.frame_id == L.CAMERA_FRAME
    joints = decoded[L.JOINT_STATES_TOPIC]
    assert [m.log_time for _, _, m, _ in joints] == [round(t * 1e9) for t in motors[:, 0]]
    assert [[j.position for j in p.joints] for *_, p in joints] == motors[:, [2, 4]].tolist()
    goals = decoded[L.GOALS_TOPIC]
    assert [[j.position for j in p.joints] for *_, p in goals] == motors[:, [1, 3]].tolist()


def test_truth_positions_and_errors(decoded):
    truth = _csv("truth.csv")
    ee = [(p.point.x, p.point.y) for *_, p in decoded[L.TRUTH_EE_TOPIC]]
    assert np.array_equal(ee, truth[:, 3:5])
    err = np.array([(p.x, p.y) for *_, p in decoded[L.TRUTH_ERROR_TOPIC]])
    assert np.allclose(err, truth[:, 3:5] - truth[0, 3:5], atol=1e-15, rtol=0)
    assert np.max(np.abs(err[:, 1])) > 0.05  # the extension step moves the end-effector


def test_tag_annotations_sit_on_the_detected_tag_centres(exported, decoded):
    session, _, _ = exported
    detector = make_detector(session.meta.tag_family)
    names = {session.meta.base_tag_id: "base", session.meta.ee_tag_id: "ee"}
    for (*_, image), (*_, ann) in zip(decoded[L.IMAGE_TOPIC][::10], decoded[L.TAGS_TOPIC][::10]):
        grey = cv2.imdecode(np.frombuffer(image.data, np.uint8), cv2.IMREAD_UNCHANGED)
        found = {d.tag_id: d for d in detect_tags(detector, grey)}
        assert len(ann.circles) == 2
        for circle, text in zip(ann.circles, ann.texts):
            tag_id = int(text.text.split()[1])
            assert text.text.split()[0] == names[tag_id]
            d = found[tag_id]
            centre = np.array([circle.position.x, circle.position.y]) - 0.5  # Foxglove origin
            # the tracker's (blurred, decimated) detection against a full-resolution one
            assert np.hypot(*(centre - d.centre_px)) < 0.3  # 0.71 without the 0.5 px shift
            side_px = np.mean(np.hypot(*(np.roll(d.corners_px, 1, 0) - d.corners_px).T))
            assert circle.diameter == pytest.approx(side_px, rel=0.02)


def test_round_trip_is_the_same_session(exported):
    session, path, _ = exported
    back = read_mcap_session(path)
    assert isinstance(back, McapSession) and back.path == path
    assert back.meta == session.meta
    assert np.array_equal(back.frame_t_s, session.frame_t_s)
    for table, again in ((session.motors, back.motors), (session.truth, back.truth)):
        assert list(again) == list(table)
        for column in table:
            assert np.array_equal(again[column], table[column]), column
    n = 0
    for a, b in zip(session.frames(), back.frames(), strict=True):
        assert (a.index, a.t_s) == (b.index, b.t_s)
        assert b.image.dtype == np.uint8 and np.array_equal(a.image, b.image)
        n += 1
    assert n == len(_csv("frames.csv"))


def test_tracking_and_evaluate_equal_the_directory(exported, capsys):
    session, path, _ = exported
    a, b = track_session(session), track_session(open_session(path))
    assert np.array_equal(a.t_s, b.t_s)
    assert np.array_equal(a.base_xy_m, b.base_xy_m, equal_nan=True)
    assert np.array_equal(a.ee_xy_m, b.ee_xy_m, equal_nan=True)
    assert a.seen_ids == b.seen_ids
    from stabilizer.app.stabilize_cli import main as stabilize
    assert stabilize(["--replay", str(SESSION), "--evaluate", "--json"]) == 0
    directory = json.loads(capsys.readouterr().out)
    imported = table4(recorded_errors(b))
    for key in ("mean_abs_dx_cm", "std_abs_dx_cm", "mean_abs_dy_cm", "std_abs_dy_cm"):
        assert imported[key] == directory[key], key
    assert directory["frames"] == len(b.t_s)
    assert stabilize(["--replay", str(path), "--evaluate", "--json"]) == 0
    replayed = json.loads(capsys.readouterr().out)
    assert {k: v for k, v in replayed.items() if k != "session"} == \
        {k: v for k, v in directory.items() if k != "session"}


def test_replay_of_the_mcap_drives_the_arm_like_the_directory(exported, capsys):
    _, path, _ = exported
    from stabilizer.app.stabilize_cli import main as stabilize

    runs = []
    for source in (SESSION, path):
        assert stabilize(["--replay", str(source), "--predict", "none", "--camera", "ideal",
                          "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        runs.append({k: v for k, v in out.items() if k not in ("session", "realtime_factor")})
    assert runs[0] == runs[1]


def test_open_session_dispatches_by_path(exported, tmp_path):
    _, path, _ = exported
    assert type(open_session(SESSION)).__name__ == "Session"
    assert isinstance(open_session(path), McapSession)
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(SessionError, match="not a readable MCAP"):
        open_session(junk)
    foreign = tmp_path / "foreign.mcap"
    with open(foreign, "wb") as f:
        w = RawWriter(f)
        w.start()
        w.finish()
    with pytest.raises(SessionError, match="no session.json attachment"):
        read_mcap_session(foreign)
    with pytest.raises(SessionError, match="no such MCAP file"):
        read_mcap_session(tmp_path / "missing.mcap")


def test_export_is_deterministic_for_any_thread_count(exported, tmp_path):
    session, path, _ = exported
    one = tmp_path / "one.mcap"
    export_session(session, one, threads=1)
    assert one.read_bytes() == path.read_bytes()


def test_reexport_of_an_import_is_the_same_data(exported, tmp_path):
    session, path, first = exported
    again = export_session(read_mcap_session(path), tmp_path / "again.mcap")
    assert again.topics == first.topics
    back = read_mcap_session(again.path)
    assert back.meta == session.meta and np.array_equal(back.frame_t_s, session.frame_t_s)


# ---------------------------------------------------------------- the CLI contract

def _one_line_error(capsys, *argv, code=2, match=""):
    assert main(list(argv)) == code
    out, err = capsys.readouterr()
    assert out == "" and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert match in err, err
    return err


def test_cli_writes_json_and_refuses_to_overwrite(capsys, tmp_path):
    out = tmp_path / "run.mcap"
    assert main([str(SESSION), "-o", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["frames"] == len(_csv("frames.csv")) and report["bytes"] == out.stat().st_size
    before = out.read_bytes()
    _one_line_error(capsys, str(SESSION), "-o", str(out), match="use --force")
    assert out.read_bytes() == before
    assert main([str(SESSION), "-o", str(out), "--force"]) == 0
    assert "/camera/image" in capsys.readouterr().out
    assert read_mcap_session(out).meta == read_session(SESSION).meta
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mcap"]


def test_cli_bad_input_exit_2(capsys, tmp_path):
    out = str(tmp_path / "x.mcap")
    _one_line_error(capsys, str(tmp_path / "nothing"), "-o", out, match="not a session")
    _one_line_error(capsys, str(tmp_path), "-o", out, match="no session.json")
    _one_line_error(capsys, str(SESSION), "-o", str(tmp_path / "no" / "x.mcap"),
                    match="does not exist")
    a_file = tmp_path / "file"
    a_file.write_text("")
    _one_line_error(capsys, str(SESSION), "-o", str(a_file / "x.mcap"), match="not a directory")
    _one_line_error(capsys, str(SESSION), "-o", str(tmp_path), match="is a directory")
    _one_line_error(capsys, str(SESSION), match="Missing option")
    _one_line_error(capsys, str(SESSION), "-o", out, "--log", str(tmp_path / "none.csv"),
                    match="no such file")
    broken = tmp_path / "broken"
    shutil.copytree(SESSION, broken)
    (broken / "session.json").write_text('{"frame_width": 640,')
    _one_line_error(capsys, str(broken), "-o", out, match="invalid JSON")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken", "file"]


def test_failure_while_writing_leaves_nothing(capsys, tmp_path, monkeypatch):
    calls = []

    def corrupting_png(image):
        calls.append(1)
        image = image.copy()
        if len(calls) > 50:  # halfway through the frames, a frame that does not round-trip
            image[0, 0] ^= 1
        return cv2.imencode(".png", image)[1].tobytes()

    monkeypatch.setattr(mcap_export, "encode_png", corrupting_png)
    _one_line_error(capsys, str(SESSION), "-o", str(tmp_path / "run.mcap"), code=3,
                    match="same pixels")
    assert 51 <= len(calls) < len(_csv("frames.csv"))  # stopped soon after, a few in flight
    assert list(tmp_path.iterdir()) == []


def test_loop_log_adds_predictions_goals_and_errors(capsys, tmp_path):
    from stabilizer.app.stabilize_cli import main as stabilize
    rec, log = tmp_path / "rec", tmp_path / "log.csv"
    assert stabilize(["--duration", "1", "--record", str(rec), "--log", str(log)]) == 0
    capsys.readouterr()
    out = tmp_path / "run.mcap"
    assert main([str(rec), "-o", str(out), "--log", str(log), "--json"]) == 0
    topics = json.loads(capsys.readouterr().out)["topics"]
    table = np.genfromtxt(log, delimiter=",", names=True)
    with open(out, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        pan = [(m.log_time, p.point.x, p.point.y) for _, _, m, p in reader.iter_decoded_messages(
            topics=[L.LOOP_PRED_PAN_TOPIC], log_time_order=True)]
        names = [a.name for a in reader.iter_attachments()]
    seen = np.isfinite(table["pred_pan_x"])
    assert seen.sum() > 10 and topics[L.LOOP_PRED_PAN_TOPIC] == seen.sum()
    predicted = np.c_[table["pred_pan_x"], table["pred_pan_y"]][seen]
    assert np.array_equal([p[1:] for p in pan], predicted)
    assert [p[0] for p in pan] == [round(t * 1e9) for t in table["t"][seen]]
    assert topics[L.LOOP_ERROR_TOPIC] == np.isfinite(table["err_dx"]).sum()
    assert topics[L.LOOP_GOALS_TOPIC] == len(table)
    assert L.LOOP_LOG_ATTACHMENT in names
    # a log of another run (times past the session's end) is refused
    shifted = tmp_path / "late.csv"
    lines = log.read_text().splitlines()
    shifted.write_text("\n".join([lines[0]] + [
        ",".join([str(float(r.split(",")[0]) + 100)] + r.split(",")[1:]) for r in lines[1:]]))
    _one_line_error(capsys, str(rec), "-o", str(tmp_path / "late.mcap"), "--log", str(shifted),
                    match="do not overlap")


def test_damaged_files_are_one_line_session_errors(exported, tmp_path):
    _, path, _ = exported
    data = path.read_bytes()
    corrupt = bytearray(data)
    corrupt[len(data) // 2: len(data) // 2 + 64] = bytes(64)  # inside a compressed chunk
    for name, content in (("half", data[: len(data) // 2]), ("tail", data[:-8]),
                          ("corrupt", bytes(corrupt))):
        bad = tmp_path / f"{name}.mcap"
        bad.write_bytes(content)
        with pytest.raises(SessionError) as info:
            for _ in read_mcap_session(bad).frames():
                pass
        assert str(bad) in str(info.value) and "\n" not in str(info.value)


def test_camera_session_without_truth_motors_or_pose(tmp_path):
    """A real-camera style session: homography only, no motors.csv, no truth.csv."""
    bare = tmp_path / "bare"
    shutil.copytree(SESSION, bare)
    (bare / "truth.csv").unlink()
    (bare / "motors.csv").unlink()
    meta = json.loads((bare / "session.json").read_text())
    meta.update(camera_pose=None, source="camera")
    (bare / "session.json").write_text(json.dumps(meta))
    summary = export_session(read_session(bare), tmp_path / "bare.mcap")
    assert not any(t.startswith(("/truth", "/motors")) for t in summary.topics)
    assert summary.topics[L.TF_TOPIC] == summary.frames  # no camera transform without a pose
    back = read_mcap_session(summary.path)
    assert back.motors is None and back.truth is None and back.meta == read_session(bare).meta
