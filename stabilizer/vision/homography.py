"""Plane homographies as pure math over numpy arrays (OpenCV pixel convention: the centre
of the top-left pixel at (0, 0)): applying one to pixels, and the one a camera pose gives.

A camera 1 m straight above the plane (focal length 500 px, principal point (320, 240))
sees the plane point (0.1, 0.2) m at pixel (370, 340), and the inverse maps it back:

    >>> import numpy as np
    >>> k = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])
    >>> h = plane_to_pixel_homography(k, rvec=[0.0, 0.0, 0.0], tvec=[0.0, 0.0, 1.0])
    >>> apply_homography(h, [[0.1, 0.2]]).round(9).tolist()
    [[370.0, 340.0]]
    >>> apply_homography(np.linalg.inv(h), [[370.0, 340.0]]).round(9).tolist()
    [[0.1, 0.2]]
"""

from __future__ import annotations

import numpy as np


def apply_homography(h: np.ndarray, points_px: np.ndarray) -> np.ndarray:
    """Projective map of (n, 2) points through the 3x3 homography h (x' ~ h [x, 1])."""
    pts = np.atleast_2d(np.asarray(points_px, dtype=float))
    # [u, v, w]^T = h [x, y, 1]^T for every point (rows)
    p = np.c_[pts, np.ones(len(pts))] @ np.asarray(h, float).T
    # x' = (u / w, v / w)
    return p[:, :2] / p[:, 2:3]


def plane_to_pixel_homography(camera_matrix, rvec, tvec) -> np.ndarray:
    """Plane metres (z = 0) -> image pixels, K [r1 r2 t], for the plane frame's pose in the
    camera frame (OpenCV rvec, tvec)."""
    import cv2  # slow to import; only a pose needs it

    rot, _ = cv2.Rodrigues(np.asarray(rvec, dtype=float))
    t = np.asarray(tvec, dtype=float)
    # p ~ K (R [x, y, 0]^T + t) = K [r1 r2 t] [x, y, 1]^T: the plane's z column drops out
    return np.asarray(camera_matrix, dtype=float) @ np.column_stack([rot[:, 0], rot[:, 1], t])
