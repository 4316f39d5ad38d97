"""Session outputs under hostile conditions: --force replaces only a session the tool
wrote, never the user's directory or file; sessions get the permissions the umask gives; an
interrupted `sim record` (SIGINT, SIGTERM) exits 130 with one line and leaves nothing."""

from __future__ import annotations

import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hostile_util import SESSION, snapshot

from stabilizer.session.meta import SessionError, SessionMeta
from stabilizer.session.reader import read_session
from stabilizer.session.writer import SessionWriter, check_replaceable

BIN = Path(sys.executable).parent


def _meta() -> SessionMeta:
    return SessionMeta.from_dict(json.loads((SESSION / "session.json").read_text()))


def _write(target: Path, force: bool = False, n: int = 3) -> Path:
    meta = _meta()
    with SessionWriter(target, meta, force=force) as w:
        for i in range(n):
            w.add_frame(i / 26.0, np.full((meta.frame_height, meta.frame_width), 40 * i,
                                          np.uint8))
    return target


def test_force_refuses_a_user_directory_and_keeps_it(tmp_path):
    user = tmp_path / "thesis"
    user.mkdir()
    (user / "thesis.txt").write_text("four years")
    before = snapshot(tmp_path)
    with pytest.raises(SessionError, match="not a session directory.*thesis.txt"):
        _write(user, force=True)
    assert snapshot(tmp_path) == before


def test_force_refuses_a_file_and_a_session_with_extra_files(tmp_path):
    f = tmp_path / "notes.txt"
    f.write_text("keep")
    with pytest.raises(SessionError, match="not a directory"):
        _write(f, force=True)
    sess = tmp_path / "s"
    shutil.copytree(SESSION, sess)
    (sess / "my_notes.md").write_text("mine")
    before = snapshot(tmp_path)
    with pytest.raises(SessionError, match="my_notes.md"):
        _write(sess, force=True)
    assert snapshot(tmp_path) == before
    (sess / "my_notes.md").unlink()
    (sess / "session.json").write_text("{}")  # a session.json that is not one
    with pytest.raises(SessionError, match="not a valid session"):
        _write(sess, force=True)
    assert (sess / "video.mkv").exists() and f.read_text() == "keep"


def test_force_replaces_a_session_it_wrote(tmp_path):
    target = _write(tmp_path / "s", n=2)
    assert len(read_session(target).frame_t_s) == 2
    with pytest.raises(SessionError, match="--force"):
        _write(target, n=4)
    _write(target, force=True, n=4)
    assert len(read_session(target).frame_t_s) == 4
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s"]  # no temporary left
    empty = tmp_path / "empty"
    empty.mkdir()
    check_replaceable(empty)  # nothing in it to lose


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_session_permissions_follow_the_umask(tmp_path, mask):
    old = os.umask(mask)
    try:
        target = _write(tmp_path / "s")
    finally:
        os.umask(old)
    assert stat.S_IMODE(target.stat().st_mode) == 0o777 & ~mask
    for p in target.iterdir():
        assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~mask, p.name


def test_aborted_writer_leaves_nothing(tmp_path):
    meta = _meta()
    with pytest.raises(KeyboardInterrupt), SessionWriter(tmp_path / "s", meta) as w:
        w.add_frame(0.0, np.zeros((meta.frame_height, meta.frame_width), np.uint8))
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


RECORDERS = {"sim": ["sim", "record", "--duration", "120", "--motion", "sines", "-o"],
             "stabilize": ["stabilize", "--duration", "120", "--record"]}


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("prog", list(RECORDERS))
def test_interrupted_recording_exits_130_and_leaves_nothing(tmp_path, sig, prog):
    (tmp_path / "keep.txt").write_text("x")
    exe, *args = RECORDERS[prog]
    proc = subprocess.Popen([str(BIN / exe), *args, str(tmp_path / "rec")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not any(p.name.startswith(".rec.") for p in tmp_path.iterdir()):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    time.sleep(0.5)  # well inside the frame loop
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == [f"{prog}: interrupted"], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt"]


def test_truncated_video_gives_no_ffmpeg_noise(tmp_path):
    sess = tmp_path / "s"
    shutil.copytree(SESSION, sess)
    video = sess / "video.mkv"
    with open(video, "r+b") as fh:
        fh.truncate(video.stat().st_size // 2)
    code = ("from stabilizer.session.reader import read_session\n"
            "from stabilizer.session.meta import SessionError\n"
            f"s = read_session({str(sess)!r})\n"
            "try:\n    sum(1 for _ in s.frames())\n"
            "except SessionError as e:\n    print(e)\n")
    env = {k: v for k, v in os.environ.items() if k != "OPENCV_FFMPEG_LOGLEVEL"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, env=env)
    assert "frames but frames.csv has" in out.stdout
    assert out.stderr == "", out.stderr


@pytest.mark.parametrize("over, says", [
    ({"base_tag_id": True, "ee_tag_id": False}, "base_tag_id must be an integer, got True"),
    ({"format_version": "1"}, "format_version must be an integer, got '1'"),
    ({"format_version": 2}, "unsupported session format_version 2"),
    ({"ee_tag_id": -1}, "tag ids must be >= 0"),
    ({"nominal_rate_hz": "26"}, "nominal_rate_hz must be a number"),
    ({"plane_homography_px_to_m": [[1, 0, 0], [0, 1, 0], [0, 0, None]]},
     "plane_homography_px_to_m must hold finite numbers"),
    ({"plane_homography_px_to_m": [[1, 0], [0, 1]]},
     "plane_homography_px_to_m must be an array of shape (3, 3), got shape (2, 2)"),
])
def test_session_json_fields_refused_with_field_and_reason(over, says):
    d = json.loads((SESSION / "session.json").read_text())
    d.update(over)
    with pytest.raises(SessionError) as err:
        SessionMeta.from_dict(d)
    assert says in str(err.value), str(err.value)
