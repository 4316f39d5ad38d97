"""Live-camera FrameSource over OpenCV (a video file opened as a camera) and the plane
calibration from tags at known positions, against a synthetic scene with exact truth."""

import json
import time

import cv2
import numpy as np
import pytest

from stabilizer.app.calibrate_cli import main
from stabilizer.devices.camera_live import CameraError, CameraFrames
from stabilizer.session.reader import read_session
from stabilizer.vision.homography import apply_homography
from stabilizer.vision.plane_fit import fit_plane_homography
from tests.stabilizer_scene import camera_pose, plane_to_pixel_h, render, write_session

KNOWN = {2: (-0.25, -0.05), 3: (0.25, -0.05), 4: (0.25, 0.3), 5: (-0.25, 0.3), 6: (0.0, 0.12),
         7: (0.12, 0.2)}


def test_video_file_as_camera_gives_the_recorded_frames_and_driver_times(tmp_path):
    write_session(tmp_path / "s", n=30)
    session = read_session(tmp_path / "s")
    cam = CameraFrames(str(tmp_path / "s" / "video.mkv"), pace=False)
    frames = list(cam.frames())
    assert cam.size_wh == (640, 480) and cam.timestamps == "driver"
    assert len(frames) == 30
    for f, g in zip(frames, session.frames(), strict=True):
        assert np.array_equal(f.image, g.image)  # lossless, grey
    # Matroska keeps millisecond timestamps: the driver's times are the recorded ones to 1 ms.
    t = np.array([f.t_s for f in frames])
    assert np.allclose(t, session.frame_t_s - session.frame_t_s[0], atol=1e-3)
    assert len(list(CameraFrames(str(tmp_path / "s" / "video.mkv"), pace=False,
                                 max_frames=5).frames())) == 5
    with pytest.raises(CameraError, match="no such video file"):
        CameraFrames(str(tmp_path / "missing.mkv"))


def test_file_camera_is_paced_in_real_time(tmp_path):
    write_session(tmp_path / "s", n=14)
    t0 = time.monotonic()
    frames = list(CameraFrames(str(tmp_path / "s" / "video.mkv")).frames())
    assert time.monotonic() - t0 >= frames[-1].t_s - 0.01 >= 0.45


def test_homography_fit_recovers_a_known_plane_map():
    r, t = camera_pose(0.15)
    px_to_plane = np.linalg.inv(plane_to_pixel_h(r, t))
    plane = np.array(list(KNOWN.values()))
    px = apply_homography(np.linalg.inv(px_to_plane), plane)
    h, residual = fit_plane_homography(px, plane)
    assert residual.max() < 1e-6  # metres: sub-micron, float conditioning of the DLT
    grid = np.array([[x, y] for x in (-0.2, 0, 0.2) for y in (0, 0.2)])
    grid_px = apply_homography(np.linalg.inv(px_to_plane), grid)
    assert np.abs(apply_homography(h, grid_px) - grid).max() < 1e-6


def _scene_png(tmp_path, shift_tag=None):
    r, t = camera_pose(0.15)
    image = render(list(KNOWN.values()), list(KNOWN), r, t)
    path = tmp_path / "table.png"
    cv2.imwrite(str(path), image)
    return path, np.linalg.inv(plane_to_pixel_h(r, t))


def test_calibrate_from_a_rendered_frame(tmp_path, capsys):
    png, truth = _scene_png(tmp_path)
    out = tmp_path / "calib.json"
    args = [str(png), "--out", str(out), "--json", "--base-id", "0", "--ee-id", "1"]
    tags = [f"--tag={i}:{x},{y}" for i, (x, y) in KNOWN.items()]
    assert main(args + tags) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["tags_used"] == sorted(KNOWN) and report["max_residual_mm"] < 0.5
    h = np.asarray(json.loads(out.read_text())["plane_homography_px_to_m"])
    probe = np.array([[100.0, 100.0], [320.0, 240.0], [540.0, 400.0]])
    assert np.abs(apply_homography(h, probe) - apply_homography(truth, probe)).max() < 5e-4
    assert main(args + tags) == 2  # never overwritten without --force
    # A tag measured 2 cm off fails the residual check (exit 3), nothing is written.
    bad = [f"--tag={i}:{x + (0.02 if i == 4 else 0)},{y}" for i, (x, y) in KNOWN.items()]
    assert main([str(png), "--out", str(tmp_path / "bad.json")] + bad) == 3
    assert not (tmp_path / "bad.json").exists()
    # Fewer than four known tags in view is bad input.
    assert main([str(png), "--out", str(tmp_path / "few.json")] + tags[:3]) == 2
