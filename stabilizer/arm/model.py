"""The wearable arm's planar kinematics with its build parameters: where the camera sees the
two tags for given joint readings (the forward map a calibration fits, with its analytic
Jacobian), the IK that puts the physical end-effector on a target, and the end-effector
recovered from the tags. The drawing's values make it the paper's eq. 1 with the rack and
pinion of `stabilizer.arm.kinematics` (NOMINAL_ARM); a calibration from a pose sweep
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

Worked example (the start pose on the drawing's arm: pan pi/2, 6/7 rad of DoF-3 motor, so
d3 = 0.39 m and the reach 0.57 m; the tags then sit 0.57 m apart along +y):

    >>> [round(float(v), 4) for v in tag_offset_m(NOMINAL_PARAMS, np.pi / 2, 6 / 7)]
    [0.0, 0.57]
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
    """Planar reach L (pivot to end-effector, m) at DoF-3 motor angles (rad).

    L = 0.33 m + ext_zero + r phi + 0.18 m; the drawing's arm at 6/7 rad:

    >>> round(float(reach_m(NOMINAL_PARAMS, 6 / 7)), 4)
    0.57
    """
    # L(phi) = d3_min + ext_zero + r phi + d4 + a6
    return EXTENSION_RANGE_M[0] + params[3] + params[4] * np.asarray(ext_motor_rad) + EE_OFFSET_M


def tag_offset_m(params: np.ndarray, pan_rad, ext_motor_rad) -> np.ndarray:
    """Predicted ee_tag - base_tag (N,2, m) at joint readings (pan rad, DoF-3 motor rad)."""
    # ee_tag - base_tag = -b + (L(phi) + e_along) u(a) + e_lateral u_perp(a)
    u, n = _unit(np.asarray(pan_rad, float) + params[2])
    along = reach_m(params, ext_motor_rad) + params[5]
    return -params[:2] + along[..., None] * u + params[6] * n


def tag_offset_jacobian(params: np.ndarray, pan_rad, ext_motor_rad) -> np.ndarray:
    """d(ee_tag - base_tag) / d params, (N,2,7), analytic: -I for the base tag,
    (L + e_along) u_perp - e_lateral u for the pan offset, u for the extension zero and the
    along offset, phi u for the pinion radius, u_perp for the lateral offset. At the start
    pose (u = +y) a horn offset of 1 mrad moves the tag 0.57 mm along -x:

    >>> j = tag_offset_jacobian(NOMINAL_PARAMS, np.pi / 2, 6 / 7)
    >>> [round(float(v), 4) for v in j[0, :, 2]]
    [-0.57, 0.0]
    """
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
    """The physical end-effector (N,2, m) from the base tag position and the joint readings.

    E = base_tag - b + L(phi) u(a); the start pose of the drawing's arm from a base tag at
    (0.02, -0.01) m:

    >>> [round(float(v), 4) for v in end_effector_m(NOMINAL_PARAMS, (0.02, -0.01), np.pi / 2,
    ...                                              6 / 7)]
    [0.02, 0.56]
    """
    u, _ = _unit(np.asarray(pan_rad, float) + params[2])
    pivot = np.asarray(base_tag_xy_m, float) - params[:2]
    return pivot + reach_m(params, ext_motor_rad)[..., None] * u


def end_effector_jacobian(params: np.ndarray, pan_rad, ext_motor_rad) -> np.ndarray:
    """d(end-effector - base tag) / d params, (N,2,7), analytic: -I for the base tag,
    L u_perp for the pan offset, u for the extension zero, phi u for the pinion radius, zero
    for the end-effector tag's offsets (the end-effector is not the tag). At the start pose a
    pinion 1 mm larger moves the end-effector 6/7 mm along +y:

    >>> j = end_effector_jacobian(NOMINAL_PARAMS, np.pi / 2, 6 / 7)
    >>> [round(float(v), 4) for v in j[0, :, 4]]
    [0.0, 0.8571]
    """
    pan = np.atleast_1d(np.asarray(pan_rad, float))
    phi = np.atleast_1d(np.asarray(ext_motor_rad, float))
    u, n = _unit(pan + params[2])
    j = np.zeros((len(pan), 2, len(PARAM_NAMES)))
    # dE/db = -I, dE/da = L u_perp, dE/d ext_zero = u, dE/dr = phi u
    j[:, 0, 0] = j[:, 1, 1] = -1.0
    j[:, :, 2] = reach_m(params, phi)[:, None] * n
    j[:, :, 3] = u
    j[:, :, 4] = phi[:, None] * u
    return j


@dataclass(frozen=True)
class ArmModel:
    """Planar kinematics with one parameter vector: what the loop uses for IK, its target and
    its measured end-effector (stabilizer.control.loop)."""

    params: np.ndarray
    source: str = "nominal"

    def pivot(self, base_tag_xy_m) -> np.ndarray:
        """Pan pivot (m) from the base tag's position: base_tag - b (the drawing's arm: the
        tag is on the pivot).

        >>> NOMINAL_ARM.pivot((0.02, -0.01)).tolist()
        [0.02, -0.01]
        """
        return np.asarray(base_tag_xy_m, float) - self.params[:2]

    def start_end_effector(self, base_tag_xy_m) -> np.ndarray:
        """Where the end-effector is in the start pose (the loop's target): the model's forward
        kinematics of the start joints (the drawing's: eq. 1 with d3 mid-range, 0.57 m along
        +y of the pivot).

        >>> [round(float(v), 4) for v in NOMINAL_ARM.start_end_effector((0.0, 0.0))]
        [0.0, 0.57]
        """
        if np.array_equal(self.params, NOMINAL_PARAMS):
            return start_end_effector(base_tag_xy_m)
        return end_effector_m(self.params, base_tag_xy_m, START_PAN_RAD, START_EXT_MOTOR_RAD)

    def goal_for(self, base_tag_xy_m, ee_target_xy_m,
                 previous_pan_rad: float = START_PAN_RAD) -> JointGoal:
        """Motor goals (not yet clamped) that put the end-effector on the target: eq. 1 from
        the pivot, the pan less the horn offset, the reach through the rack and pinion.

        >>> goal = NOMINAL_ARM.goal_for((0.0, 0.0), (0.0, 0.57))
        >>> round(float(goal.pan_rad), 4), round(goal.ext_motor_rad, 4)
        (1.5708, 0.8571)
        """
        d = np.asarray(ee_target_xy_m, float) - self.pivot(base_tag_xy_m)
        link = float(np.arctan2(d[1], d[0]))
        reach = float(np.hypot(d[0], d[1]))
        p = self.params
        ext = (reach - EE_OFFSET_M - EXTENSION_RANGE_M[0] - p[3]) / p[4]
        return JointGoal(wrap_angle(link - p[2], previous_pan_rad), float(ext))

    def end_effector_from_tags(self, ee_tag_xy_m, base_tag_xy_m) -> np.ndarray | None:
        """The end-effector point from the two tags (its tag's offset removed), None when a
        tag is missing. The link direction comes from the tags, not from the encoders. An
        end-effector tag 5 mm beyond the end-effector, start pose:

        >>> arm = ArmModel(np.array([0.0, 0.0, 0.0, 0.0, 0.07, 0.005, 0.0]))
        >>> [round(float(v), 4) for v in arm.end_effector_from_tags((0.0, 0.575), (0.0, 0.0))]
        [0.0, 0.57]
        """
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
