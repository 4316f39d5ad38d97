"""stabilizer.vision.homography against OpenCV's own projection (an independent implementation)."""

import cv2
import numpy as np

from stabilizer.vision.homography import apply_homography, plane_to_pixel_homography


def test_pose_homography_matches_cv2_project_points():
    k = np.array([[600.0, 0, 319.5], [0, 610.0, 239.5], [0, 0, 1]])
    rvec = np.array([3.0, 0.1, -0.05])
    tvec = np.array([0.02, -0.01, 1.4])
    plane = np.array([[0.0, 0.0], [0.1, -0.05], [-0.2, 0.15], [0.07, 0.3]])
    expected, _ = cv2.projectPoints(np.c_[plane, np.zeros(len(plane))], rvec, tvec, k, None)
    h = plane_to_pixel_homography(k, rvec, tvec)
    np.testing.assert_allclose(apply_homography(h, plane), expected[:, 0], atol=1e-9)
    np.testing.assert_allclose(apply_homography(np.linalg.inv(h), expected[:, 0]), plane,
                               atol=1e-12)


def test_single_point_and_projective_division():
    h = np.array([[2.0, 0, 1], [0, 3.0, -1], [0.5, 0, 1]])
    # x' = (2x + 1) / (0.5x + 1), y' = (3y - 1) / (0.5x + 1)
    assert np.allclose(apply_homography(h, np.array([2.0, 1.0])), [[2.5, 1.0]])
