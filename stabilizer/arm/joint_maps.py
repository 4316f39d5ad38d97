"""The wearable arm's joints on its Dynamixel servos: joint angle <-> servo tick maps and the
paper's speed limits as profile-velocity registers (docs/reference.md §1, §6)."""

from __future__ import annotations

from stabilizer.arm.kinematics import (
    EXT_MOTOR_RANGE_RAD,
    EXT_SPEED_LIMIT_RAD_S,
    PAN_RANGE_RAD,
    PAN_SPEED_LIMIT_RAD_S,
)
from stabilizer.dynamixel.control_table import TICKS_PER_REV, JointMap, profile_velocity_units

PROFILE_VELOCITY_LIMITS = (profile_velocity_units(PAN_SPEED_LIMIT_RAD_S),
                           profile_velocity_units(EXT_SPEED_LIMIT_RAD_S))
"""Profile velocity registers (pan, extension) of the paper's speed limits."""


PAN_MAP = JointMap(zero_tick=TICKS_PER_REV // 2, range_rad=PAN_RANGE_RAD)
"""Pan: the mid tick = Theta1 0 (arm along +x), the start pose Theta1 = pi/2 a quarter turn
on; the joint range (-pi, pi) is one full turn."""
EXT_MAP = JointMap(zero_tick=TICKS_PER_REV // 4, range_rad=EXT_MOTOR_RANGE_RAD)
"""Extension motor: a quarter turn = d3 at its minimum, 0.33 m; the 12 cm of travel spans about
1118 ticks."""
