"""Camera: canonical tag bitmaps, rendering accuracy against pupil-apriltags, blur."""

import cv2
import numpy as np
import pytest

from sim.camera import PinholeCamera, TagRenderer, canonical_tag36h11
from stabilizer.vision.homography import apply_homography
from stabilizer.vision.tracker import SafeDetector


@pytest.fixture(scope="module")
def detector():
    return SafeDetector(families="tag36h11")


def test_canonical_bitmap_is_cv2_rotated_180():
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    raw = cv2.aruco.generateImageMarker(d, 7, 8, borderBits=1)
    ours = canonical_tag36h11(7)[16::16, 16::16][:8, :8] > 127
    assert np.array_equal(ours, np.rot90(raw, 2) > 127)
    assert not np.array_equal(ours, raw > 127)


def test_upright_tag_corners_in_canonical_order(detector):
    """AprilTag corner order for an upright canonical tag: bottom-left, bottom-right,
    top-right, top-left (image coordinates, y down)."""
    cam = PinholeCamera.overhead((0.0, 0.0))
    img = TagRenderer(cam, (3,), 0.08, 0.0, 0).render([[(3, 0.0, 0.0, 0.0)]])
    (det,) = detector.detect(img)
    c = det.corners
    assert c[0, 0] < c[1, 0] and c[0, 1] > c[3, 1]          # 0 left of 1, 0 below 3
    assert c[2, 0] > c[3, 0] and c[2, 1] < c[1, 1]


def test_rendered_positions_within_a_millimetre(detector):
    cam = PinholeCamera.overhead((0.0, 0.285))
    r = TagRenderer(cam, (0, 1), 0.08, 2.0, seed=1)
    rng = np.random.default_rng(2)
    errs = []
    for _ in range(20):
        b = rng.uniform(-0.25, 0.25, 2)
        e = np.array([0, 0.57]) + rng.uniform(-0.25, 0.25, 2)
        img = r.render([[(0, *b, 0.0), (1, *e, rng.uniform(-1, 1))]])
        found = {d.tag_id: apply_homography(cam.px_to_plane(), d.center - 0.5)[0]
                 for d in detector.detect(img)}
        assert set(found) == {0, 1}
        errs += [np.hypot(*(found[0] - b)), np.hypot(*(found[1] - e))]
    assert np.median(errs) < 1e-3


def test_blur_spreads_the_tag_along_its_motion():
    cam = PinholeCamera.overhead((0.0, 0.0))
    r = TagRenderer(cam, (0,), 0.08, 0.0, 0)
    sharp = r.render([[(0, 0.0, 0.0, 0.0)]]).astype(float)
    blurred = r.render([[(0, x, 0.0, 0.0)] for x in np.linspace(-0.01, 0.01, 9)]).astype(float)
    cols = lambda img: np.flatnonzero(np.abs(img - 120).sum(0) > 1)  # noqa: E731
    assert len(cols(blurred)) >= len(cols(sharp)) + 6       # ~7.6 px of travel
    assert np.abs(blurred - sharp).max() > 50


def test_homography_matches_projection():
    cam = PinholeCamera.overhead((0.1, 0.2))
    pts = np.array([[0.0, 0.0, 0.0], [0.3, -0.1, 0.0], [-0.2, 0.6, 0.0]])
    px, _ = cv2.projectPoints(pts, cam.rvec, cam.tvec, cam.camera_matrix, None)
    np.testing.assert_allclose(apply_homography(cam.px_to_plane(), px[:, 0]), pts[:, :2], atol=1e-9)
