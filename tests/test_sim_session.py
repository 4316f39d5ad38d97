"""Session format: lossless round trip, atomic no-overwrite writer, one-line validation."""

import json

import cv2
import numpy as np
import pytest

from stabilizer.session.csv_table import format_csv
from stabilizer.session.meta import SessionError, SessionMeta
from stabilizer.session.reader import read_session
from stabilizer.session.writer import SessionWriter
from stabilizer.vision.homography import apply_homography


def _meta(**kw) -> SessionMeta:
    k = [[500.0, 0, 31.5], [0, 500.0, 23.5], [0, 0, 1]]
    h = np.linalg.inv(np.array(k) @ np.array([[1, 0, 0], [0, -1, 0], [0, 0, 1.0]]))
    base = dict(frame_width=64, frame_height=48, camera_matrix=k, tag_size_m=0.03,
                base_tag_id=0, ee_tag_id=1, nominal_rate_hz=26.0, source="sim",
                plane_homography_px_to_m=h.tolist())
    base.update(kw)
    return SessionMeta(**base)


def _write(path, n=5, seed=0, force=False):
    rng = np.random.default_rng(seed)
    imgs = rng.integers(0, 256, size=(n, 48, 64), dtype=np.uint8)
    with SessionWriter(path, _meta(), force=force) as w:
        for i, img in enumerate(imgs):
            w.add_frame(i / 26.0, img)
            w.add_truth(i / 26.0, (0.1 * i, 0.2), (0.3, 0.4 + i))
            w.add_motors(i / 26.0, 1.5, 1.4, 2.0, 1.9)
    return imgs


def test_round_trip_is_lossless(tmp_path):
    imgs = _write(tmp_path / "s")
    s = read_session(tmp_path / "s")
    got = [f.image for f in s.frames()]
    assert len(got) == len(imgs)
    assert all(np.array_equal(a, b) for a, b in zip(got, imgs, strict=True))
    np.testing.assert_allclose(s.frame_t_s, np.arange(5) / 26.0, atol=1e-9)
    np.testing.assert_allclose(s.truth["ee_y"], 0.4 + np.arange(5))
    assert s.motors["present_ext"][0] == 1.9
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_refuses_overwrite_without_force(tmp_path):
    _write(tmp_path / "s", seed=0)
    with pytest.raises(SessionError, match="exists"):
        _write(tmp_path / "s", seed=1)
    imgs = _write(tmp_path / "s", seed=1, force=True)
    first = next(read_session(tmp_path / "s").frames()).image
    assert np.array_equal(first, imgs[0])


def test_failed_write_leaves_no_target(tmp_path):
    with pytest.raises(RuntimeError), SessionWriter(tmp_path / "s", _meta()) as w:
        w.add_frame(0.0, np.zeros((48, 64), np.uint8))
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("edit, message", [
    ({"source": "webcam"}, "source"),
    ({"format_version": 99}, "format_version"),
    ({"plane_homography_px_to_m": None}, "plane_homography_px_to_m or camera_pose"),
    ({"camera_matrix": [[1, 0], [0, 1]]}, "camera_matrix"),
    ({"ee_tag_id": 0}, "must differ"),
    ({"surprise": 1}, "unknown keys"),
])
def test_bad_metadata_is_one_line_error(tmp_path, edit, message):
    _write(tmp_path / "s")
    js = tmp_path / "s" / "session.json"
    data = json.loads(js.read_text())
    data.update(edit)
    js.write_text(json.dumps(data))
    with pytest.raises(SessionError, match=message) as err:
        read_session(tmp_path / "s")
    assert "\n" not in str(err.value)


def test_bad_frames_csv(tmp_path):
    _write(tmp_path / "s")
    (tmp_path / "s" / "frames.csv").write_text("frame,t\n0,0.0\n1,0.0\n")
    with pytest.raises(SessionError, match="strictly increase"):
        read_session(tmp_path / "s")
    (tmp_path / "s" / "frames.csv").write_text("frame,t\n0,0.0\n1,0.1\n")
    with pytest.raises(SessionError, match="frames.csv rows"):
        list(read_session(tmp_path / "s").frames())


def test_homography_from_camera_pose_matches_projection():
    k = np.array([[600.0, 0, 320], [0, 600, 240], [0, 0, 1]])
    rvec = np.array([np.pi, 0.0, 0.0])
    tvec = np.array([-0.05, 0.3, 0.9])
    meta = _meta(plane_homography_px_to_m=None, camera_pose={"rvec": rvec.tolist(),
                                                             "tvec": tvec.tolist()},
                 camera_matrix=k.tolist()).validate()
    plane = np.array([[0.0, 0.0, 0.0], [0.1, 0.4, 0.0], [-0.07, 0.2, 0.0]])
    px, _ = cv2.projectPoints(plane, rvec, tvec, k, None)
    np.testing.assert_allclose(apply_homography(meta.homography(), px[:, 0]), plane[:, :2],
                               atol=1e-9)


def test_csv_bytes_are_stable():
    rows = np.array([[0.1, 1 / 3], [2.0, -1e-7]])
    assert format_csv(["a", "b"], rows) == "a,b\n0.1,0.333333333\n2,-1e-07\n"
