"""The pixel-to-plane homography fitted to AprilTags laid at known plane positions: what
`stabilize-calibrate` stores in session.json as `plane_homography_px_to_m`.

The plane frame is the one the tracker reports in (x right, y forward, metres) at the height
the arm's tags move in. The fit is the direct linear transform over every tag centre (least
squares, no RANSAC): with four tags it is exact and unchecked, with five or more it is
over-determined and a mismeasured tag shows in its residual instead of being dropped.

Worked example: four tags at the corners of a 50 x 37.5 cm rectangle, seen by a camera
looking down at a slant (the far tags closer together in the image). OpenCV fits in single
precision, so the example's positions are exact in float32 (tape-measured millimetres leave
a residual of about 1e-8 m instead):

    >>> plane_m = np.array([[-0.25, 0.0], [0.25, 0.0], [0.25, 0.375], [-0.25, 0.375]])
    >>> centres_px = np.array([[120.0, 400.0], [520.0, 410.0], [470.0, 90.0], [160.0, 80.0]])
    >>> h, residual_m = fit_plane_homography(centres_px, plane_m)
    >>> bool(np.abs(apply_homography(h, centres_px) - plane_m).max() < 1e-9)
    True
    >>> bool(residual_m.max() < 1e-9)
    True
    >>> [round(float(v), 4) for v in apply_homography(h, [[320.0, 240.0]])[0]]  # image centre
    [0.0026, 0.1696]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from clikit import BadInput
from stabilizer.vision.homography import apply_homography
from stabilizer.vision.tracker import detect_tags, make_detector

MIN_TAGS = 4
"""A plane homography has 8 degrees of freedom: four tag centres (two equations each)."""


class PlaneFitError(BadInput):
    """Too few known tags in view, or tag centres that fix no homography (one line)."""


@dataclass(frozen=True)
class PlaneFit:
    """A fitted plane homography (plane ~ H [px, 1]), the ids of the known tags it used
    (sorted), the known tags not seen, and each used tag's residual (m)."""

    homography: np.ndarray
    ids: list[int]
    missing: list[int]
    residual_m: np.ndarray

    @property
    def checked(self) -> bool:
        """More tags than the fit needs: the residual says how well they agree."""
        return len(self.ids) > MIN_TAGS


def fit_plane_homography(centres_px: np.ndarray, plane_xy_m: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
    """DLT homography H with plane ~ H [px, 1] over all (n, 2) centres, n >= 4; returns
    (H, residual per tag in m)."""
    if len(centres_px) < MIN_TAGS:
        raise PlaneFitError(f"need at least {MIN_TAGS} known tags in view, found "
                            f"{len(centres_px)}")
    # method 0: plain least squares over all points (a mismeasured tag stays visible)
    import cv2  # only when fitting: `stabilize-calibrate --help` needs MIN_TAGS alone

    h, _ = cv2.findHomography(np.asarray(centres_px, float), np.asarray(plane_xy_m, float), 0)
    if h is None:
        raise PlaneFitError("tag centres are degenerate (collinear?); spread them out")
    # r_i = || H(px_i) - xy_i ||
    residual = np.linalg.norm(apply_homography(h, centres_px) - plane_xy_m, axis=1)
    return h, residual


def fit_plane_from_image(image: np.ndarray, known_m: dict[int, tuple[float, float]],
                         family: str = "tag36h11") -> PlaneFit:
    """Detect the known tags (id -> plane centre, m) in a grey image and fit the homography
    to the ones seen."""
    found = {d.tag_id: d for d in detect_tags(make_detector(family), image)}
    ids = sorted(set(found) & set(known_m))
    missing = sorted(set(known_m) - set(found))
    px = np.array([found[i].centre_px for i in ids]).reshape(-1, 2)
    xy = np.array([known_m[i] for i in ids], float).reshape(-1, 2)
    h, residual = fit_plane_homography(px, xy)
    return PlaneFit(h, ids, missing, residual)


def default_camera_matrix(width: int, height: int) -> list[list[float]]:
    """Pinhole guess K (f = width px, about 53 deg horizontal field, principal point at the
    image centre) for session.json when no intrinsics are known; the homography does not
    use it."""
    return [[float(width), 0.0, (width - 1) / 2], [0.0, float(width), (height - 1) / 2],
            [0.0, 0.0, 1.0]]
