"""Planar kinematics of the wearable arm: the paper's 2-D IK (eq. 1), the rack-and-pinion
extension, joint and speed limits (docs/reference.md §1).

Angles in rad, lengths in m. The plane frame is the overhead camera's: x right, y forward;
the start pose has the arm along +y (Theta1 = pi/2).
"""

from __future__ import annotations

import numpy as np

from stabilizer.interfaces import JointGoal

PINION_RADIUS_M = 0.07
"""Rack and pinion: L3 changes by 7 cm per rad of the DoF-3 motor."""

EXTENSION_RANGE_M = (0.33, 0.45)
"""DH d3 range of the prismatic DoF-3 (paper Table 1): 12 cm of travel."""

EE_OFFSET_M = 0.045 + 0.135
"""Wrist d4 plus end-effector a6, straight wrist: planar reach = d3 + 0.18 m (max 0.63 m)."""

PAN_RANGE_RAD = (-np.pi, np.pi)
PAN_SPEED_LIMIT_RAD_S = 1.1
EXT_SPEED_LIMIT_RAD_S = 3.0
"""Motor speed limits of the paper (DoF-1, DoF-3 motor), keeping torque under 20 % of rating."""

START_PAN_RAD = np.pi / 2
START_D3_M = 0.5 * (EXTENSION_RANGE_M[0] + EXTENSION_RANGE_M[1])


def ik_planar(base_xy_m, ee_xy_m) -> tuple[float, float]:
    """Paper eq. 1: (Theta1, L3) that put the end-effector at ee_xy_m from base_xy_m."""
    dx = ee_xy_m[0] - base_xy_m[0]
    dy = ee_xy_m[1] - base_xy_m[1]
    return float(np.arctan2(dy, dx)), float(np.hypot(dx, dy))


def fk_planar(base_xy_m, theta1_rad: float, l3_m: float) -> np.ndarray:
    """Inverse of eq. 1: end-effector position for pan Theta1 and planar reach L3."""
    return np.array([base_xy_m[0] + l3_m * np.cos(theta1_rad),
                     base_xy_m[1] + l3_m * np.sin(theta1_rad)])


def reach_to_motor(l3_m: float) -> float:
    """Rack and pinion: planar reach L3 (m) -> DoF-3 motor angle (rad, 0 at d3 = 0.33 m)."""
    return (l3_m - EE_OFFSET_M - EXTENSION_RANGE_M[0]) / PINION_RADIUS_M


def motor_to_reach(ext_motor_rad: float) -> float:
    """Rack and pinion: DoF-3 motor angle (rad) -> planar reach L3 (m)."""
    return EXTENSION_RANGE_M[0] + EE_OFFSET_M + PINION_RADIUS_M * ext_motor_rad


EXT_MOTOR_RANGE_RAD = (0.0, (EXTENSION_RANGE_M[1] - EXTENSION_RANGE_M[0]) / PINION_RADIUS_M)
START_EXT_MOTOR_RAD = (START_D3_M - EXTENSION_RANGE_M[0]) / PINION_RADIUS_M


def start_end_effector(base_xy_m) -> np.ndarray:
    """End-effector position of the start pose (arm along +y, extension mid-range)."""
    return fk_planar(base_xy_m, START_PAN_RAD, START_D3_M + EE_OFFSET_M)


def wrap_angle(angle_rad: float, reference_rad: float) -> float:
    """The angle equivalent to angle_rad (mod 2 pi) that is nearest to reference_rad."""
    return reference_rad + (angle_rad - reference_rad + np.pi) % (2 * np.pi) - np.pi


def clamp_goal(goal: JointGoal) -> tuple[JointGoal, bool]:
    """Clamp a goal into the joint limits; also say whether it had to be clamped."""
    pan = float(np.clip(goal.pan_rad, *PAN_RANGE_RAD))
    ext = float(np.clip(goal.ext_motor_rad, *EXT_MOTOR_RANGE_RAD))
    return JointGoal(pan, ext), (pan != goal.pan_rad or ext != goal.ext_motor_rad)


def goal_for(base_xy_m, ee_target_xy_m, previous_pan_rad: float = START_PAN_RAD) -> JointGoal:
    """Eq. 1 mapped to motor goals (not yet clamped): pan unwrapped near the previous pan."""
    theta1, l3 = ik_planar(base_xy_m, ee_target_xy_m)
    return JointGoal(wrap_angle(theta1, previous_pan_rad), reach_to_motor(l3))


DH_TABLE = (
    # (d (m), a (m), alpha (rad)) of paper Table 1; theta is the joint variable except DoF-3.
    (-0.08, 0.0, np.pi / 2),     # DoF-1 pan
    (0.0, 0.0, np.pi / 2),       # DoF-2 pitch
    (None, 0.0, 0.0),            # DoF-3 prismatic, theta = 180 deg, d = d3
    (0.045, 0.0, np.pi / 2),     # DoF-4 wrist rotation
    (0.0, 0.0, np.pi / 2),       # DoF-5 wrist pitch
    (0.0, 0.135, 0.0),           # end-effector
)
PLANAR_PITCH_RAD = np.pi / 2
PLANAR_WRIST_PITCH_RAD = np.pi / 2
"""DoF-2 and DoF-5 angles of the planar task (arm level, wrist straight)."""


def dh_transform(theta_rad: float, d_m: float, a_m: float, alpha_rad: float) -> np.ndarray:
    """Standard Denavit-Hartenberg link transform Rz(theta) Tz(d) Tx(a) Rx(alpha), 4x4."""
    ct, st, ca, sa = np.cos(theta_rad), np.sin(theta_rad), np.cos(alpha_rad), np.sin(alpha_rad)
    return np.array([[ct, -st * ca, st * sa, a_m * ct],
                     [st, ct * ca, -ct * sa, a_m * st],
                     [0.0, sa, ca, d_m],
                     [0.0, 0.0, 0.0, 1.0]])


def fk_dh(theta1_rad: float, theta2_rad: float, d3_m: float, theta4_rad: float,
          theta5_rad: float) -> np.ndarray:
    """Forward kinematics of the 5-DoF arm (paper Table 1): end-effector pose in the base frame."""
    thetas = (theta1_rad, theta2_rad, np.pi, theta4_rad, theta5_rad, 0.0)
    pose = np.eye(4)
    for theta, (d, a, alpha) in zip(thetas, DH_TABLE, strict=True):
        pose = pose @ dh_transform(theta, d3_m if d is None else d, a, alpha)
    return pose
