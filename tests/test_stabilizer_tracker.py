"""Tracker conformance: the AprilTag library's own reference photos, and synthetic scenes
with a known camera (homography and IPPE_SQUARE pose paths)."""

from __future__ import annotations

import re
import threading
from dataclasses import replace

import cv2
import numpy as np
import pytest
from stabilizer_scene import TAG_SIZE_M, K, camera_pose, plane_to_pixel_h, render

from stabilizer.interfaces import Frame
from stabilizer.vision.tracker import (
    FULL_RESOLUTION,
    LIBRARY_TO_OPENCV_PX,
    AprilTagTracker,
    CameraPosePlane,
    DetectorSettings,
    HomographyPlane,
    TrackerConfigError,
    detect_tags,
    make_detector,
)


def read_reference(path):
    """AprilRobotics reference file: `id, (x y), (x y), (x y), (x y)` per line."""
    rows = []
    for line in path.read_text().splitlines():
        if line.strip():
            numbers = [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?", line)]
            rows.append((int(numbers[0]), np.array(numbers[1:9]).reshape(4, 2)))
    return rows


def conformance_errors(folder, detector):
    """Per-corner errors (px, library convention) of each reference tag, and misses."""
    errors, missing = [], []
    for image_path in sorted(folder.glob("*.jpg")):
        image = cv2.imread(str(image_path), cv2.IMREAD_GRAYSCALE)
        found = detect_tags(detector, image)
        for tag_id, ref in read_reference(image_path.with_suffix(".txt")):
            candidates = [d.corners_px - LIBRARY_TO_OPENCV_PX for d in found if d.tag_id == tag_id]
            best = min(candidates, key=lambda c: np.abs(c - ref).max(), default=None)
            if best is None or np.abs(best - ref).max() > 1.0:
                missing.append((image_path.name, tag_id))
            else:
                errors.extend(np.linalg.norm(best - ref, axis=1))
    return np.array(errors), missing


def test_reference_photos_every_tag_found_corners_match(shared_data):
    folder = shared_data / "apriltag" / "aprilrobotics"
    detector = make_detector(settings=replace(FULL_RESOLUTION, refine_edges=False))
    errors, missing = conformance_errors(folder, detector)
    assert missing == []
    assert len(errors) == 4 * 47
    assert np.median(errors) < 0.01


def test_decode_sharpening_reaches_the_c_struct():
    detector = make_detector(settings=replace(FULL_RESOLUTION, decode_sharpening=0.25))
    assert detector.tag_detector_ptr.contents.decode_sharpening == pytest.approx(0.25)


def test_detector_settings_reach_the_c_struct():
    plane = HomographyPlane(np.eye(3))
    for settings in (DetectorSettings(), DetectorSettings(quad_decimate=1.0, quad_sigma_px=0.0,
                                                          refine_edges=False,
                                                          decode_sharpening=0.5)):
        detector = AprilTagTracker(plane, 4, 9, settings=settings).detector()
        c = detector.tag_detector_ptr.contents      # valid while `detector` lives
        assert (c.quad_decimate, c.quad_sigma, bool(c.refine_edges), c.decode_sharpening) == \
            pytest.approx((settings.quad_decimate, settings.quad_sigma_px, settings.refine_edges,
                           settings.decode_sharpening))


def test_one_family_per_detector_and_known_ids():
    with pytest.raises(TrackerConfigError, match="one family"):
        make_detector("tag36h11 tag25h9")
    with pytest.raises(TrackerConfigError, match="unknown tag family"):
        make_detector("tag99h1")
    plane = HomographyPlane(np.eye(3))
    with pytest.raises(TrackerConfigError, match="unknown tag id 587"):
        AprilTagTracker(plane, base_id=587, ee_id=1)
    with pytest.raises(TrackerConfigError, match="must differ"):
        AprilTagTracker(plane, base_id=3, ee_id=3)


TRUE_XY = np.array([[0.03, 0.05], [-0.06, 0.21]])


def test_homography_plane_positions_to_submillimetre():
    r, t = camera_pose()
    image = render(TRUE_XY, (4, 9), r, t)
    plane = HomographyPlane(np.linalg.inv(plane_to_pixel_h(r, t)))
    obs = AprilTagTracker(plane, base_id=4, ee_id=9).observe(Frame(0, 1.5, image))
    assert obs.t_s == 1.5 and obs.seen_ids == (4, 9)
    np.testing.assert_allclose(obs.base_xy_m, TRUE_XY[0], atol=3e-4)
    np.testing.assert_allclose(obs.ee_xy_m, TRUE_XY[1], atol=3e-4)


def test_decodes_past_max_hamming_bits_count_as_not_seen():
    r, t = camera_pose()
    image = render(TRUE_XY, (4, 9), r, t)
    plane = HomographyPlane(np.linalg.inv(plane_to_pixel_h(r, t)))
    strict = AprilTagTracker(plane, 4, 9, settings=DetectorSettings(max_hamming_bits=-1))
    obs = strict.observe(Frame(0, 0.0, image))     # every decode has >= 0 corrected bits
    assert obs.base_xy_m is None and obs.ee_xy_m is None and obs.seen_ids == ()


def test_camera_pose_plane_ippe_square_matches():
    r, t = camera_pose()
    image = render(TRUE_XY, (4, 9), r, t)
    plane = CameraPosePlane(K, np.zeros(5), r, t, TAG_SIZE_M)
    obs = AprilTagTracker(plane, base_id=4, ee_id=9).observe(Frame(0, 0.0, image))
    np.testing.assert_allclose(obs.base_xy_m, TRUE_XY[0], atol=2e-3)
    np.testing.assert_allclose(obs.ee_xy_m, TRUE_XY[1], atol=2e-3)


def test_missing_and_foreign_tags():
    r, t = camera_pose()
    image = render(TRUE_XY, (4, 12), r, t)           # ee tag absent, a foreign id 12 instead
    plane = HomographyPlane(np.linalg.inv(plane_to_pixel_h(r, t)))
    obs = AprilTagTracker(plane, base_id=4, ee_id=9).observe(Frame(0, 0.0, image))
    assert obs.ee_xy_m is None and obs.seen_ids == (4, 12)
    assert obs.base_xy_m is not None
    blank = AprilTagTracker(plane, 4, 9).observe(Frame(1, 0.1, np.full((480, 640), 255, np.uint8)))
    assert blank.base_xy_m is None and blank.ee_xy_m is None and blank.seen_ids == ()


def test_ideal_frames_pass_their_observation_through():
    from stabilizer.interfaces import Observation
    tracker = AprilTagTracker(HomographyPlane(np.eye(3)), 0, 1)
    o = Observation(0.2, np.array([0.0, 0.0]), None)
    assert tracker.observe(Frame(3, 0.2, None, o)) is o


def test_one_detector_per_thread():
    tracker = AprilTagTracker(HomographyPlane(np.eye(3)), 0, 1)
    detectors = []
    threads = [threading.Thread(target=lambda: detectors.append(tracker.detector()))
               for _ in range(2)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert detectors[0] is not detectors[1]
    assert tracker.detector() is tracker.detector()


def test_detector_destroyed_before_its_families():
    # pupil-apriltags frees the families first, then apriltag_detector_destroy walks them
    # (use after free, an intermittent segfault); SafeDetector reverses the order.
    calls = []

    class Recorder:
        def __getattr__(self, name):
            def fn(*args):
                calls.append(name)
            return fn

    detector = make_detector()
    real_libc, detector.libc = detector.libc, Recorder()
    try:
        detector.__del__()
    finally:
        detector.libc = real_libc
    assert calls == ["apriltag_detector_destroy", "tag36h11_destroy"]
    assert detector.tag_detector_ptr is None
