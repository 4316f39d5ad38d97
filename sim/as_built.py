"""The "as-built" wearable arm of the simulator: a seeded build whose geometry is not the
drawing's, so that a calibration has something to find.

Seeded errors (drawn by `as_built(seed)`; the nominal arm is `None` everywhere):
  - pan horn offset: the link points `pan_offset_rad` away from the servo's pan angle;
  - tag offset: the base tag's centre sits `base_tag_xy_m` (plane frame; the forearm does not
    turn in the planar task) from the pan pivot (stuck on the strap by hand);
  - pinion radius: the rack moves `pinion_radius_m` per rad of the DoF-3 motor (drawing:
    `stabilizer.arm.kinematics.PINION_RADIUS_M`);
  - extension zero: d3 at motor angle 0 is the drawing's (`EXTENSION_RANGE_M[0]`) plus
    `ext_zero_m`;
and two effects the geometric model cannot represent:
  - pan backlash: a dead band of `backlash_rad` (total play) between the servo and the link;
  - lens distortion: radial, `distortion_k1` on normalised image coordinates, which the
    camera's plane homography (session.json) does not know about.

The end-effector tag sits on the end-effector point by its mounting jig (`ee_tag_lateral_m`
exists for other studies; `as_built` leaves it 0): a camera pose sweep cannot separate its
offset from the arm's geometry. Along the link it moves the tag exactly as the extension zero
does (the calibration's pivoted QR names one of them unidentifiable); across the link it
differs from the horn offset only through the 0.51-0.63 m lever, so over a pose sweep the two
are nearly collinear. So on a real arm it is measured on the part, not identified. truth.csv
keeps the pivot (base) and the physical end-effector point, never the tags.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stabilizer.arm.kinematics import PINION_RADIUS_M

PAN_OFFSET_MAX_RAD = math.radians(0.5)
"""Horn offset: +/-0.5 deg, +/-5 mm at the 0.57 m reach (one spline tooth of a horn is 15 deg:
the error is a mounting tolerance, not a tooth)."""
BASE_TAG_MAX_M = 0.003
"""Base tag centre +/-3 mm (each axis) off the pivot."""
PINION_RADIUS_REL_MAX = 0.01
"""Pinion pitch radius +/-1 %: +/-1.2 mm over the 12 cm travel."""
EXT_ZERO_MAX_M = 0.002
"""Extension zero +/-2 mm: the rack's position when the DoF-3 motor reads 0."""
BACKLASH_RAD = (2e-4, 6e-4)
"""Pan backlash, total play: 0.2-0.6 mrad (+/-0.06-0.17 mm at the reach)."""
DISTORTION_K1 = (0.005, 0.02)
"""|k1| of the residual radial distortion, either sign: up to ~0.3 mm in the plane where the
arm sweeps (0.2-0.35 m from the optical axis)."""


@dataclass(frozen=True)
class AsBuilt:
    """The true geometry of one build (m, rad) and its unmodelled effects."""

    seed: int
    pan_offset_rad: float
    base_tag_xy_m: tuple[float, float]
    ee_tag_lateral_m: float
    pinion_radius_m: float
    ext_zero_m: float
    backlash_rad: float
    distortion_k1: float

    def as_dict(self) -> dict:
        """JSON form (the benchmark and tests compare a calibration against it)."""
        return {"seed": self.seed, "pan_offset_rad": self.pan_offset_rad,
                "base_tag_x_m": self.base_tag_xy_m[0], "base_tag_y_m": self.base_tag_xy_m[1],
                "ee_tag_lateral_m": self.ee_tag_lateral_m,
                "pinion_radius_m": self.pinion_radius_m, "ext_zero_m": self.ext_zero_m,
                "backlash_rad": self.backlash_rad, "distortion_k1": self.distortion_k1}


def as_built(seed: int) -> AsBuilt:
    """The as-built arm of a seed: every error uniform within its tolerance above."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 11]))
    u = lambda m: float(rng.uniform(-m, m))  # noqa: E731
    k1 = float(rng.uniform(*DISTORTION_K1)) * (1.0 if rng.random() < 0.5 else -1.0)
    return AsBuilt(seed=seed, pan_offset_rad=u(PAN_OFFSET_MAX_RAD),
                   base_tag_xy_m=(u(BASE_TAG_MAX_M), u(BASE_TAG_MAX_M)),
                   ee_tag_lateral_m=0.0,
                   pinion_radius_m=PINION_RADIUS_M * (1.0 + u(PINION_RADIUS_REL_MAX)),
                   ext_zero_m=u(EXT_ZERO_MAX_M),
                   backlash_rad=float(rng.uniform(*BACKLASH_RAD)), distortion_k1=k1)


def backlash(link_rad: float, motor_rad: float, play_rad: float) -> float:
    """Dead-band play: the link stays put until the motor pushes it from one side of the band."""
    # link = clip(link, motor - play / 2, motor + play / 2)
    half = 0.5 * play_rad
    return min(max(link_rad, motor_rad - half), motor_rad + half)


def base_tag_position(built: AsBuilt, base_xy_m: np.ndarray) -> np.ndarray:
    """Where the base tag centre is (plane m, (N,2)) for the true pivot (N,2)."""
    return np.atleast_2d(base_xy_m) + np.asarray(built.base_tag_xy_m)


def tag_positions(built: AsBuilt, base_xy_m: np.ndarray, ee_xy_m: np.ndarray,
                  link_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where the base and end-effector tag centres are (plane m, (N,2)) for the true pivot,
    end-effector point and link angle (N,)."""
    a = np.atleast_1d(link_rad)
    left = np.stack([-np.sin(a), np.cos(a)], -1)
    return (base_tag_position(built, base_xy_m),
            np.atleast_2d(ee_xy_m) + built.ee_tag_lateral_m * left)


def distorted_plane(xy_m: np.ndarray, plane_to_px: np.ndarray, camera_matrix: np.ndarray,
                    k1: float) -> np.ndarray:
    """Where a camera with radial distortion k1 shows plane points (N,2) when its image is
    read through the undistorted plane homography: plane -> pixel -> distorted pixel -> plane.
    A tag a few pixels wide moves as a whole (the distortion's change across it is below a
    hundredth of a pixel), so the renderer draws it at this apparent position."""
    xy = np.atleast_2d(np.asarray(xy_m, float))
    if k1 == 0.0:
        return xy
    h = plane_to_px @ np.c_[xy, np.ones(len(xy))].T
    px = (h[:2] / h[2]).T
    f = np.array([camera_matrix[0][0], camera_matrix[1][1]])
    c = np.array([camera_matrix[0][2], camera_matrix[1][2]])
    # normalised image coordinates n = (p - c) / f; radial distortion n_d = n (1 + k1 |n|^2)
    n = (px - c) / f
    r2 = np.sum(n * n, axis=1, keepdims=True)
    px_d = c + f * n * (1.0 + k1 * r2)
    back = np.linalg.solve(plane_to_px, np.c_[px_d, np.ones(len(px_d))].T)
    return (back[:2] / back[2]).T
