"""The wearable arm's planar kinematics with its build parameters (issue 11 item 6): where the
camera sees the two tags for given joint readings, the IK that puts the physical end-effector
on a target, and the end-effector recovered from the tags. The drawing's values make it the
paper's eq. 1 with the rack and pinion of `stabilizer.arm.kinematics` (NOMINAL_ARM); a calibration
(`stabilizer.arm.calibration`) gives an `ArmModel` with the as-built values.

Parameters (SI: m, rad), in vector order `PARAM_NAMES`:
  base_tag_x_m, base_tag_y_m   base tag centre minus the pan pivot (plane frame)
  pan_offset_rad               link angle minus the pan servo's reading (horn offset)
  ext_zero_m                   d3 at DoF-3 motor angle 0 minus the drawing's 0.33 m
  pinion_radius_m              rack travel per rad of the DoF-3 motor
  ee_tag_along_m               end-effector tag centre beyond the end-effector, along the link
  ee_tag_lateral_m             ... to the left of the link
Tags relative to each other (the base position cancels, so a moving wearer is fine):
  ee_tag - base_tag = -b + (L(phi) + e_along) u(a) + e_lateral u_perp(a),
  a = pan + pan_offset,  L(phi) = 0.33 m + ext_zero + r phi + EE_OFFSET_M  (planar reach).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stabilizer.arm.kinematics import (
    EE_OFFSET_M,
    EXTENSION_RANGE_M,
    PINION_RADIUS_M,
    START_EXT_MOTOR_RAD,
    START_PAN_RAD,
    start_end_effector,
    wrap_angle,
)
from stabilizer.interfaces import JointGoal

PARAM_NAMES = ("base_tag_x_m", "base_tag_y_m", "pan_offset_rad", "ext_zero_m", "pinion_radius_m",
               "ee_tag_along_m", "ee_tag_lateral_m")
NOMINAL_PARAMS = np.array([0.0, 0.0, 0.0, 0.0, PINION_RADIUS_M, 0.0, 0.0])
"""The drawing: tags on the pivot and on the end-effector, paper Table 1 and the 7 cm pinion."""
PARAM_UNITS = ("m", "m", "rad", "m", "m", "m", "m")


def _unit(a_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Link direction u(a) and its left normal u_perp(a), each (N,2)."""
    c, s = np.cos(a_rad), np.sin(a_rad)
    return np.stack([c, s], -1), np.stack([-s, c], -1)


def reach_m(params: np.ndarray, ext_motor_rad) -> np.ndarray:
    """Planar reach L (pivot to end-effector, m) at DoF-3 motor angles (rad)."""
    return EXTENSION_RANGE_M[0] + params[3] + params[4] * np.asarray(ext_motor_rad) + EE_OFFSET_M


def tag_offset_m(params: np.ndarray, pan_rad, ext_motor_rad) -> np.ndarray:
    """Predicted ee_tag - base_tag (N,2, m) at joint readings (pan rad, DoF-3 motor rad)."""
    u, n = _unit(np.asarray(pan_rad, float) + params[2])
    along = reach_m(params, ext_motor_rad) + params[5]
    return -params[:2] + along[..., None] * u + params[6] * n


def tag_offset_jacobian(params: np.ndarray, pan_rad, ext_motor_rad) -> np.ndarray:
    """d(ee_tag - base_tag) / d params, (N,2,7), analytic."""
    pan = np.atleast_1d(np.asarray(pan_rad, float))
    phi = np.atleast_1d(np.asarray(ext_motor_rad, float))
    u, n = _unit(pan + params[2])
    along = reach_m(params, phi) + params[5]
    j = np.zeros((len(pan), 2, len(PARAM_NAMES)))
    j[:, 0, 0] = j[:, 1, 1] = -1.0
    j[:, :, 2] = along[:, None] * n - params[6] * u
    j[:, :, 3] = u
    j[:, :, 4] = phi[:, None] * u
    j[:, :, 5] = u
    j[:, :, 6] = n
    return j


def end_effector_m(params: np.ndarray, base_tag_xy_m, pan_rad, ext_motor_rad) -> np.ndarray:
    """The physical end-effector (N,2, m) from the base tag position and the joint readings."""
    u, _ = _unit(np.asarray(pan_rad, float) + params[2])
    pivot = np.asarray(base_tag_xy_m, float) - params[:2]
    return pivot + reach_m(params, ext_motor_rad)[..., None] * u


@dataclass(frozen=True)
class ArmModel:
    """Planar kinematics with one parameter vector: what the loop uses for IK, its target and
    its measured end-effector (stabilizer.control.loop)."""

    params: np.ndarray
    source: str = "nominal"

    def pivot(self, base_tag_xy_m) -> np.ndarray:
        """Pan pivot (m) from the base tag's position."""
        return np.asarray(base_tag_xy_m, float) - self.params[:2]

    def start_end_effector(self, base_tag_xy_m) -> np.ndarray:
        """Where the end-effector is in the start pose (the loop's target): the model's forward
        kinematics of the start joints (the drawing's: eq. 1 with d3 mid-range)."""
        if np.array_equal(self.params, NOMINAL_PARAMS):
            return start_end_effector(base_tag_xy_m)
        return end_effector_m(self.params, base_tag_xy_m, START_PAN_RAD, START_EXT_MOTOR_RAD)

    def goal_for(self, base_tag_xy_m, ee_target_xy_m,
                 previous_pan_rad: float = START_PAN_RAD) -> JointGoal:
        """Motor goals (not yet clamped) that put the end-effector on the target."""
        d = np.asarray(ee_target_xy_m, float) - self.pivot(base_tag_xy_m)
        link = float(np.arctan2(d[1], d[0]))
        reach = float(np.hypot(d[0], d[1]))
        p = self.params
        ext = (reach - EE_OFFSET_M - EXTENSION_RANGE_M[0] - p[3]) / p[4]
        return JointGoal(wrap_angle(link - p[2], previous_pan_rad), float(ext))

    def end_effector_from_tags(self, ee_tag_xy_m, base_tag_xy_m) -> np.ndarray | None:
        """The end-effector point from the two tags (its tag's offset removed), None when a
        tag is missing. The link direction comes from the tags, not from the encoders."""
        p = self.params
        if ee_tag_xy_m is None or (p[5] == 0.0 and p[6] == 0.0):
            return ee_tag_xy_m
        if base_tag_xy_m is None:
            return None
        d = np.asarray(ee_tag_xy_m, float) - self.pivot(base_tag_xy_m)
        along = np.sqrt(max(float(d @ d) - p[6] ** 2, 0.0))
        link = float(np.arctan2(d[1], d[0]) - np.arctan2(p[6], along))
        u = np.array([np.cos(link), np.sin(link)])
        return self.pivot(base_tag_xy_m) + (along - p[5]) * u


NOMINAL_ARM = ArmModel(NOMINAL_PARAMS)
