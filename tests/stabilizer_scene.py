"""Synthetic overhead scenes with exact ground truth: a pinhole camera over the table plane
and tag36h11 tags rendered at known plane positions (4x supersampled, area-averaged)."""

from __future__ import annotations

import cv2
import numpy as np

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




def write_session(target, n=80, rate_hz=26.0, ee_wobble_m=0.01, base_id=0, ee_id=1):
    """A recorded session of a moving base and an end-effector wobbling by ee_wobble_m in x;
    returns the true end-effector x offsets from its start (m)."""
    from stabilizer.session.meta import SessionMeta
    from stabilizer.session.writer import SessionWriter

    r, t = camera_pose(0.0)
    h = plane_to_pixel_h(r, t)
    meta = SessionMeta(frame_width=640, frame_height=480, camera_matrix=K.tolist(),
                       tag_size_m=TAG_SIZE_M, base_tag_id=base_id, ee_tag_id=ee_id,
                       nominal_rate_hz=rate_hz, source="camera",
                       plane_homography_px_to_m=np.linalg.inv(h).tolist())
    times = np.arange(n) / rate_hz
    dx = ee_wobble_m * np.sin(2 * np.pi * 0.7 * times)
    with SessionWriter(target, meta) as w:
        for ti, dxi in zip(times, dx, strict=True):
            base = (0.02 * np.sin(2 * np.pi * 0.5 * ti), -0.05)
            ee = (dxi, 0.12)
            w.add_frame(float(ti), render([base, ee], (base_id, ee_id), r, t))
    return dx
