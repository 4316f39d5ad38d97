"""Overhead pinhole camera and AprilTag renderer: 640x480 grey frames of the two tag36h11
markers at their true plane poses, sensor noise, optional motion blur.

Geometry: the camera looks straight down on the plane (x right, y forward, z up), so image
u grows with x and v with -y. Orbbec Astra-like intrinsics (f = 570 px) from 1.5 m give
~2.6 mm per pixel: the whole arm (base to end-effector 0.57 m) plus about +/-30 cm of wearer
motion (the AR(11) models reach +/-25 cm in a minute) fit the 480-pixel height; 8 cm tags
are ~30 px wide.

Rendering only touches the tags' regions: each tag is warped from a canonical bitmap into a
4x supersampled patch of its bounding box and area-averaged down (anti-aliased edges, exact
pixel-centre convention of OpenCV), then composited over a flat background. Motion blur
averages such renders over sub-instants of the exposure. Noise comes from a seeded bank
sampled at a random offset per frame (a fresh Gaussian field per frame costs more than the
rest of the frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from stabilizer.vision.homography import plane_to_pixel_homography

FRAME_SIZE_WH = (640, 480)
FOCAL_PX = 570.0
HEIGHT_M = 1.5
SUPERSAMPLE = 4
CELL_PX = 16
"""Canonical bitmap resolution: pixels per tag cell."""

BACKGROUND_GREY = 120
BLACK_GREY = 25
WHITE_GREY = 230


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics K and the pose of the plane frame in the camera frame (OpenCV rvec, tvec)."""

    camera_matrix: np.ndarray
    rvec: np.ndarray
    tvec: np.ndarray
    size_wh: tuple[int, int] = FRAME_SIZE_WH

    @classmethod
    def overhead(cls, centre_xy_m, height_m: float = HEIGHT_M, focal_px: float = FOCAL_PX,
                 size_wh: tuple[int, int] = FRAME_SIZE_WH) -> PinholeCamera:
        """Camera at height_m above centre_xy_m looking straight down (image up = +y)."""
        w, h = size_wh
        # K = [[f, 0, c_u], [0, f, c_v], [0, 0, 1]], principal point at the image centre
        k = np.array([[focal_px, 0, (w - 1) / 2], [0, focal_px, (h - 1) / 2], [0, 0, 1.0]])
        # R maps plane axes to camera axes: x -> x, y -> -y (image up), z -> -z (looking down)
        rot = np.diag([1.0, -1.0, -1.0])
        centre = np.array([centre_xy_m[0], centre_xy_m[1], height_m])
        rvec, _ = cv2.Rodrigues(rot)
        # t = -R C for the camera centre C: x_cam = R x_plane + t
        return cls(k, rvec.ravel(), -rot @ centre, size_wh)

    def plane_to_px(self) -> np.ndarray:
        """Homography plane metres (z = 0) -> image pixels."""
        # s [u, v, 1]^T = K [r1 r2 t] [x, y, 1]^T  (the pinhole projection of a z = 0 point)
        return plane_to_pixel_homography(self.camera_matrix, self.rvec, self.tvec)

    def px_to_plane(self) -> np.ndarray:
        """Homography image pixels -> plane metres."""
        return np.linalg.inv(self.plane_to_px())


def canonical_tag36h11(tag_id: int) -> np.ndarray:
    """Canonical AprilRobotics tag36h11 image (10 x 10 cells, white quiet border), CELL_PX per
    cell. cv2.aruco draws these rotated 180 degrees (docs/reference.md §7): undo it."""
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    marker = cv2.aruco.generateImageMarker(dictionary, tag_id, 8 * CELL_PX, borderBits=1)
    marker = np.rot90(marker, 2)
    img = np.full((10 * CELL_PX, 10 * CELL_PX), 255, np.uint8)
    img[CELL_PX:9 * CELL_PX, CELL_PX:9 * CELL_PX] = marker
    return np.where(img > 127, WHITE_GREY, BLACK_GREY).astype(np.float32)


def tag_plane_homography(centre_xy_m, yaw_rad: float, tag_size_m: float) -> np.ndarray:
    """Canonical bitmap pixels (OpenCV centres) -> plane metres for a tag lying on the plane.
    tag_size_m is the black square's edge (8 of the 10 cells); bitmap 'up' points along
    yaw + 90 deg (yaw 0: up = +y)."""
    n = 10 * CELL_PX
    s = 1.25 * tag_size_m / n                       # metres per bitmap pixel
    c, si = math.cos(yaw_rad), math.sin(yaw_rad)
    # bitmap (bx, by) -> tag local (X, Y) = s * (bx + 0.5 - n/2, -(by + 0.5 - n/2))
    to_local = np.array([[s, 0, s * (0.5 - n / 2)], [0, -s, -s * (0.5 - n / 2)], [0, 0, 1]])
    to_plane = np.array([[c, -si, centre_xy_m[0]], [si, c, centre_xy_m[1]], [0, 0, 1]])
    return to_plane @ to_local


class TagRenderer:
    """Renders frames of the scene; one instance per camera (holds bitmaps and noise bank)."""

    def __init__(self, camera: PinholeCamera, tag_ids: tuple[int, ...], tag_size_m: float,
                 noise_grey: float, seed: int):
        self.camera = camera
        self.tag_size_m = tag_size_m
        self.bitmaps = {i: canonical_tag36h11(i) for i in tag_ids}
        self._h_plane = camera.plane_to_px()
        w, h = camera.size_wh
        self.background = np.full((h, w), BACKGROUND_GREY, np.float32)
        self.noise_grey = noise_grey
        self._rng = np.random.default_rng(seed)
        pad = 64
        self._bank = (self._rng.normal(0.0, noise_grey, (h + pad, w + pad)).astype(np.float32)
                      if noise_grey > 0 else None)

    def render(self, poses: list[list[tuple[int, float, float, float]]]) -> np.ndarray:
        """Grey uint8 frame. poses: one list per exposure sub-instant of (tag_id, x_m, y_m,
        yaw_rad); the frame is their average (motion blur), plus sensor noise."""
        img = self.background.copy()
        h_img, w_img = img.shape
        n_sub = len(poses)
        for tag_index in range(len(poses[0])):
            tag_id = poses[0][tag_index][0]
            homs = [self._h_plane @ tag_plane_homography(p[tag_index][1:3], p[tag_index][3],
                                                         self.tag_size_m) for p in poses]
            n = 10 * CELL_PX
            corners = np.array([[-0.5, -0.5, 1], [n - 0.5, -0.5, 1], [n - 0.5, n - 0.5, 1],
                                [-0.5, n - 0.5, 1]]).T
            pts = np.hstack([(hm @ corners)[:2] / (hm @ corners)[2] for hm in homs])
            u0 = max(int(math.floor(pts[0].min())) - 1, 0)
            v0 = max(int(math.floor(pts[1].min())) - 1, 0)
            u1 = min(int(math.ceil(pts[0].max())) + 2, w_img)
            v1 = min(int(math.ceil(pts[1].max())) + 2, h_img)
            if u1 <= u0 or v1 <= v0:
                continue                             # tag outside the frame
            ss = SUPERSAMPLE
            # image pixel u = u0 - 0.5 + (i + 0.5) / ss for supersampled patch pixel i
            img_from_patch = np.array([[1 / ss, 0, u0 - 0.5 + 0.5 / ss],
                                       [0, 1 / ss, v0 - 0.5 + 0.5 / ss], [0, 0, 1]])
            patch_from_img = np.linalg.inv(img_from_patch)
            size = ((u1 - u0) * ss, (v1 - v0) * ss)
            acc_tag = np.zeros((size[1], size[0]), np.float32)
            acc_mask = np.zeros_like(acc_tag)
            ones = np.ones_like(self.bitmaps[tag_id])
            for hm in homs:
                m = patch_from_img @ hm
                acc_tag += cv2.warpPerspective(self.bitmaps[tag_id], m, size,
                                               flags=cv2.INTER_LINEAR)
                acc_mask += cv2.warpPerspective(ones, m, size, flags=cv2.INTER_LINEAR)
            small = (u1 - u0, v1 - v0)
            tag = cv2.resize(acc_tag, small, interpolation=cv2.INTER_AREA) / n_sub
            mask = cv2.resize(acc_mask, small, interpolation=cv2.INTER_AREA) / n_sub
            roi = img[v0:v1, u0:u1]
            roi *= 1.0 - mask
            roi += tag
        if self._bank is not None:
            dv, du = self._rng.integers(0, 64, 2)
            img += self._bank[dv:dv + h_img, du:du + w_img]
        return np.clip(img + 0.5, 0, 255).astype(np.uint8)
