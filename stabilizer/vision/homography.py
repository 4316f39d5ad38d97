"""Plane homographies as pure math over numpy arrays (OpenCV pixel convention: the centre
of the top-left pixel at (0, 0)): applying one to pixels, and the one a camera pose gives."""

from __future__ import annotations

import cv2
import numpy as np


def apply_homography(h: np.ndarray, points_px: np.ndarray) -> np.ndarray:
    """Projective map of (n, 2) points through the 3x3 homography h (x' ~ h [x, 1])."""
    pts = np.atleast_2d(np.asarray(points_px, dtype=float))
    p = np.c_[pts, np.ones(len(pts))] @ np.asarray(h, float).T
    return p[:, :2] / p[:, 2:3]


def plane_to_pixel_homography(camera_matrix, rvec, tvec) -> np.ndarray:
    """Plane metres (z = 0) -> image pixels, K [r1 r2 t], for the plane frame's pose in the
    camera frame (OpenCV rvec, tvec)."""
    rot, _ = cv2.Rodrigues(np.asarray(rvec, dtype=float))
    t = np.asarray(tvec, dtype=float)
    return np.asarray(camera_matrix, dtype=float) @ np.column_stack([rot[:, 0], rot[:, 1], t])
