"""Tracker conformance: the AprilTag library's own reference photos, and synthetic scenes
with a known camera (homography and IPPE_SQUARE pose paths)."""

from __future__ import annotations

import re
import threading

import cv2
import numpy as np
import pytest

from stabilizer.interfaces import Frame
from stabilizer.tracker import (
    LIBRARY_TO_OPENCV_PX,
    AprilTagTracker,
    CameraPosePlane,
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
    errors, missing = conformance_errors(folder, make_detector(refine_edges=False))
    assert missing == []
    assert len(errors) == 4 * 47
    assert np.median(errors) < 0.01


def test_decode_sharpening_reaches_the_c_struct():
    detector = make_detector(decode_sharpening=0.25)
    assert detector.tag_detector_ptr.contents.decode_sharpening == pytest.approx(0.25)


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


# --- synthetic scenes: an overhead pinhole camera looking at two tags on the table plane ---

K = np.array([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]])
TAG_SIZE_M = 0.04


def camera_pose(tilt_rad=0.15):
    """Plane -> camera: camera 0.9 m above the plane, looking down, slightly tilted."""
    r_down = np.diag([1.0, -1.0, -1.0])       # plane y forward = image up, z towards camera
    r_tilt, _ = cv2.Rodrigues(np.array([tilt_rad, 0.05, 0.02]))
    r = r_tilt @ r_down
    t = np.array([0.0, 0.1, 0.9])
    return r, t


def plane_to_pixel_h(r, t):
    """Homography of the z = 0 plane into OpenCV pixels: K [r1 r2 t]."""
    return K @ np.c_[r[:, 0], r[:, 1], t]


def tag_texture(tag_id, bit_px=12):
    """Canonical tag36h11 black square (8 x 8 bits) with a white margin of 2 bits."""
    aruco = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    marker = cv2.aruco.generateImageMarker(aruco, tag_id, 8 * bit_px, borderBits=1)
    return cv2.copyMakeBorder(marker, 2 * bit_px, 2 * bit_px, 2 * bit_px, 2 * bit_px,
                              cv2.BORDER_CONSTANT, value=255), bit_px


def render(tags_xy_m, ids, r, t, size=(640, 480), supersample=4):
    """Grey image of tags centred at tags_xy_m (m) on the plane: warped at 4x, area-averaged."""
    s = supersample
    # OpenCV convention at both scales: x_hi = s x + (s - 1) / 2
    to_hi = np.array([[s, 0, (s - 1) / 2], [0, s, (s - 1) / 2], [0, 0, 1]])
    hi_size = (size[0] * s, size[1] * s)
    image = np.full(hi_size[::-1], 255, np.uint8)
    h_plane = to_hi @ plane_to_pixel_h(r, t)
    for (x, y), tag_id in zip(tags_xy_m, ids, strict=True):
        tex, bit_px = tag_texture(tag_id)
        metres_per_px = TAG_SIZE_M / (8 * bit_px)
        c = (tex.shape[0] - 1) / 2  # texture centre in OpenCV convention
        # texture pixel (u, v) -> plane: u right = +x, v down = -y
        tex_to_plane = np.array([[metres_per_px, 0, x - c * metres_per_px],
                                 [0, -metres_per_px, y + c * metres_per_px], [0, 0, 1]])
        h = h_plane @ tex_to_plane
        mask = cv2.warpPerspective(np.full_like(tex, 255), h, hi_size, flags=cv2.INTER_NEAREST)
        warped = cv2.warpPerspective(tex, h, hi_size, flags=cv2.INTER_LINEAR)
        image = np.where(mask > 0, warped, image)
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA)


TRUE_XY = np.array([[0.03, 0.05], [-0.06, 0.21]])


def test_homography_plane_positions_to_submillimetre():
    r, t = camera_pose()
    image = render(TRUE_XY, (4, 9), r, t)
    plane = HomographyPlane(np.linalg.inv(plane_to_pixel_h(r, t)))
    obs = AprilTagTracker(plane, base_id=4, ee_id=9).observe(Frame(0, 1.5, image))
    assert obs.t_s == 1.5 and obs.seen_ids == (4, 9)
    np.testing.assert_allclose(obs.base_xy_m, TRUE_XY[0], atol=3e-4)
    np.testing.assert_allclose(obs.ee_xy_m, TRUE_XY[1], atol=3e-4)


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
