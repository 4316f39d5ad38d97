"""Planar kinematics of the wearable arm: the paper's 2-D IK (eq. 1), the rack-and-pinion
extension, joint and speed limits (docs/reference.md §1).

Angles in rad, lengths in m. The plane frame is the overhead camera's: x right, y forward;
the start pose has the arm along +y (Theta1 = pi/2). The lengths come from the paper's
Table 1, whose one home is `sysid.kincal.robots.WEARABLE_TABLE1` (its forward kinematics:
`sysid.kincal.chain.fk` of `robots.WEARABLE`); with the arm level and the wrist straight the
5-DoF chain is the planar one here: reach L3 = d3 + d4 + a6.

Worked example (the start pose): base at the origin, Theta1 = pi/2, d3 = 0.39 m mid-travel,
so the end-effector is 0.39 + 0.18 = 0.57 m along +y:

    >>> [round(float(v), 4) for v in start_end_effector((0.0, 0.0))]
    [0.0, 0.57]
"""

from __future__ import annotations

import numpy as np

from stabilizer.interfaces import JointGoal
from sysid.kincal.robots import WEARABLE_D3_RANGE_M, WEARABLE_TABLE1

PINION_RADIUS_M = 0.07
"""Rack and pinion: L3 changes by 7 cm per rad of the DoF-3 motor."""

EXTENSION_RANGE_M = WEARABLE_D3_RANGE_M
"""DH d3 range of the prismatic DoF-3 (paper Table 1): 12 cm of travel."""

EE_OFFSET_M = WEARABLE_TABLE1[3].d_m + WEARABLE_TABLE1[5].a_m
"""Wrist d4 plus end-effector a6 (Table 1), straight wrist: planar reach = d3 + 0.18 m (max
0.63 m)."""

PAN_RANGE_RAD = (-np.pi, np.pi)
PAN_SPEED_LIMIT_RAD_S = 1.1
EXT_SPEED_LIMIT_RAD_S = 3.0
"""Motor speed limits of the paper (DoF-1, DoF-3 motor), keeping torque under 20 % of rating."""

START_PAN_RAD = np.pi / 2
START_D3_M = 0.5 * (EXTENSION_RANGE_M[0] + EXTENSION_RANGE_M[1])


def ik_planar(base_xy_m, ee_xy_m) -> tuple[float, float]:
    """Paper eq. 1: (Theta1, L3) that put the end-effector at ee_xy_m from base_xy_m.

    Theta1 = atan2(y_E - y_B, x_E - x_B),  L3 = |E - B|. The start pose's end-effector,
    0.57 m along +y of a base at the origin:

    >>> theta1, l3 = ik_planar((0.0, 0.0), (0.0, 0.57))
    >>> round(theta1, 4), round(l3, 4)
    (1.5708, 0.57)
    """
    dx = ee_xy_m[0] - base_xy_m[0]
    dy = ee_xy_m[1] - base_xy_m[1]
    return float(np.arctan2(dy, dx)), float(np.hypot(dx, dy))


def fk_planar(base_xy_m, theta1_rad: float, l3_m: float) -> np.ndarray:
    """Inverse of eq. 1: end-effector position for pan Theta1 and planar reach L3.

    E = B + L3 (cos Theta1, sin Theta1). The start pose (Theta1 = pi/2, L3 = 0.57 m) from a
    base at (0.1, 0.2) m:

    >>> [round(float(v), 4) for v in fk_planar((0.1, 0.2), np.pi / 2, 0.57)]
    [0.1, 0.77]
    """
    return np.array([base_xy_m[0] + l3_m * np.cos(theta1_rad),
                     base_xy_m[1] + l3_m * np.sin(theta1_rad)])


def reach_to_motor(l3_m: float) -> float:
    """Rack and pinion: planar reach L3 (m) -> DoF-3 motor angle (rad, 0 at d3 = 0.33 m).

    phi = (L3 - 0.18 m - 0.33 m) / r. The start pose's 0.57 m (d3 = 0.39 m) is 6 cm of rack,
    6/7 rad of the 7 cm pinion:

    >>> round(reach_to_motor(0.57), 4)
    0.8571
    """
    return (l3_m - EE_OFFSET_M - EXTENSION_RANGE_M[0]) / PINION_RADIUS_M


def motor_to_reach(ext_motor_rad: float) -> float:
    """Rack and pinion: DoF-3 motor angle (rad) -> planar reach L3 (m).

    L3 = 0.33 m + 0.18 m + r phi: 0.51 m at the lower stop, 0.57 m at 6/7 rad:

    >>> round(motor_to_reach(0.0), 4), round(motor_to_reach(6 / 7), 4)
    (0.51, 0.57)
    """
    return EXTENSION_RANGE_M[0] + EE_OFFSET_M + PINION_RADIUS_M * ext_motor_rad


EXT_MOTOR_RANGE_RAD = (0.0, (EXTENSION_RANGE_M[1] - EXTENSION_RANGE_M[0]) / PINION_RADIUS_M)
START_EXT_MOTOR_RAD = (START_D3_M - EXTENSION_RANGE_M[0]) / PINION_RADIUS_M


def start_end_effector(base_xy_m) -> np.ndarray:
    """End-effector position of the start pose (arm along +y, extension mid-range): the base
    plus (0, d3 + 0.18 m) with d3 = 0.39 m.

    >>> [round(float(v), 4) for v in start_end_effector((0.02, -0.01))]
    [0.02, 0.56]
    """
    return fk_planar(base_xy_m, START_PAN_RAD, START_D3_M + EE_OFFSET_M)


def wrap_angle(angle_rad: float, reference_rad: float) -> float:
    """The angle equivalent to angle_rad (mod 2 pi) that is nearest to reference_rad.

    The start pan pi/2 seen as -3 pi/2 comes back to pi/2; -pi + 0.1 near pi - 0.1 is
    pi + 0.1 (the pan keeps turning instead of unwinding a full turn):

    >>> round(wrap_angle(-3 * np.pi / 2, np.pi / 2), 4), round(wrap_angle(-np.pi + 0.1, 3.0), 4)
    (1.5708, 3.2416)
    """
    return reference_rad + (angle_rad - reference_rad + np.pi) % (2 * np.pi) - np.pi


def clamp_goal(goal: JointGoal) -> tuple[JointGoal, bool]:
    """Clamp a goal into the joint limits; also say whether it had to be clamped.

    The extension's 12 cm of rack is 12/7 rad of motor: a goal of 2 rad stops at 1.7143:

    >>> goal, clamped = clamp_goal(JointGoal(np.pi / 2, 2.0))
    >>> round(goal.pan_rad, 4), round(goal.ext_motor_rad, 4), clamped
    (1.5708, 1.7143, True)
    """
    pan = float(np.clip(goal.pan_rad, *PAN_RANGE_RAD))
    ext = float(np.clip(goal.ext_motor_rad, *EXT_MOTOR_RANGE_RAD))
    return JointGoal(pan, ext), (pan != goal.pan_rad or ext != goal.ext_motor_rad)


def goal_for(base_xy_m, ee_target_xy_m, previous_pan_rad: float = START_PAN_RAD) -> JointGoal:
    """Eq. 1 mapped to motor goals (not yet clamped): pan unwrapped near the previous pan.

    The start pose's end-effector (0, 0.57) m from a base at the origin is Theta1 = pi/2 and
    6/7 rad of the DoF-3 motor (d3 = 0.39 m):

    >>> goal = goal_for((0.0, 0.0), (0.0, 0.57))
    >>> round(goal.pan_rad, 4), round(goal.ext_motor_rad, 4)
    (1.5708, 0.8571)
    """
    theta1, l3 = ik_planar(base_xy_m, ee_target_xy_m)
    return JointGoal(wrap_angle(theta1, previous_pan_rad), reach_to_motor(l3))
