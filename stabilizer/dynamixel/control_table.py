"""Dynamixel MX-64 / MX-28 facts, Protocol 2.0 (docs/reference.md §6), as pure data: the
control table, model numbers, hardware error bits, units and the generic joint <-> tick map
(the arm's own maps: `stabilizer.arm.joint_maps`).

No dynamixel-sdk here: the simulator, the bus emulator and the hardware backend all import
this module, and only the hardware backend needs the SDK.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# name: (address, size, writable, eeprom)
CONTROL_TABLE: dict[str, tuple[int, int, bool, bool]] = {
    "model_number": (0, 2, False, True),
    "id": (7, 1, True, True),
    "baud_rate": (8, 1, True, True),
    "return_delay_time": (9, 1, True, True),
    "temperature_limit": (31, 1, True, True),
    "max_position_limit": (48, 4, True, True),
    "min_position_limit": (52, 4, True, True),
    "torque_enable": (64, 1, True, False),
    "hardware_error_status": (70, 1, False, False),
    "position_d_gain": (80, 2, True, False),
    "position_i_gain": (82, 2, True, False),
    "position_p_gain": (84, 2, True, False),
    "profile_velocity": (112, 4, True, False),
    "goal_position": (116, 4, True, False),
    "moving": (122, 1, False, False),
    "present_current": (126, 2, False, False),
    "present_velocity": (128, 4, False, False),
    "present_position": (132, 4, False, False),
    "present_temperature": (146, 1, False, False),
}
"""The items the servo model keeps (sim.dynamixel.SimDynamixel)."""

FIRMWARE_ITEMS: dict[str, tuple[int, int, bool]] = {
    "firmware_version": (6, 1, False),
    "operating_mode": (11, 1, True),
    "shutdown": (63, 1, True),
    "led": (65, 1, True),
    "status_return_level": (68, 1, True),
    "present_input_voltage": (144, 2, False),
}
"""name: (address, size, writable) of items the servo model does not keep (the emulator
serves fixed values for them)."""

ADDRESS = {addr: (name, size, w, e) for name, (addr, size, w, e) in CONTROL_TABLE.items()}
"""address -> (name, size, writable, eeprom) of the CONTROL_TABLE items."""
TABLE_SIZE = max(a + s for a, s, *_ in (*CONTROL_TABLE.values(), *FIRMWARE_ITEMS.values()))
"""Bytes of the control table up to its last item (present temperature)."""
EEPROM_END = CONTROL_TABLE["torque_enable"][0]
"""Items below this address are EEPROM, locked while torque is enabled."""

ADDR_MODEL_NUMBER = CONTROL_TABLE["model_number"][0]
ADDR_FIRMWARE_VERSION = FIRMWARE_ITEMS["firmware_version"][0]
ADDR_RETURN_DELAY_TIME = CONTROL_TABLE["return_delay_time"][0]
ADDR_MAX_POSITION_LIMIT = CONTROL_TABLE["max_position_limit"][0]
ADDR_MIN_POSITION_LIMIT = CONTROL_TABLE["min_position_limit"][0]
ADDR_TORQUE_ENABLE = CONTROL_TABLE["torque_enable"][0]
ADDR_HARDWARE_ERROR = CONTROL_TABLE["hardware_error_status"][0]
ADDR_PROFILE_VELOCITY = CONTROL_TABLE["profile_velocity"][0]
ADDR_GOAL_POSITION = CONTROL_TABLE["goal_position"][0]
ADDR_PRESENT_POSITION = CONTROL_TABLE["present_position"][0]

MODEL_NUMBERS = {"mx64": 311, "mx28": 30}
PROTOCOL1_MODEL_NUMBERS = {310: "mx64", 29: "mx28"}
"""Model numbers the same servos report with Protocol 1.0 firmware."""

BAUD_RATES = {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000,
              6: 4_000_000, 7: 4_500_000}
"""Baud rate register value -> bits per second."""
DEFAULT_BAUD = BAUD_RATES[1]
"""The servos' baud rate as shipped (register value 1), bits per second."""
RETURN_DELAY_UNIT_S = 2e-6
"""Return delay time register unit."""

ERR_ALERT = 0x80
"""Alert flag in a status packet's error byte: the servo has a hardware error."""

ERR_INPUT_VOLTAGE = 1 << 0
ERR_OVERHEATING = 1 << 2
ERR_MOTOR_ENCODER = 1 << 3
ERR_ELECTRICAL_SHOCK = 1 << 4
ERR_OVERLOAD = 1 << 5
HARDWARE_ERRORS = {ERR_INPUT_VOLTAGE: "input voltage", ERR_OVERHEATING: "overheating",
                   ERR_MOTOR_ENCODER: "motor encoder", ERR_ELECTRICAL_SHOCK: "electrical shock",
                   ERR_OVERLOAD: "overload"}
"""Hardware error status bits -> names."""

TICKS_PER_REV = 4096
RAD_PER_TICK = 2 * math.pi / TICKS_PER_REV
TICKS_PER_RAD = TICKS_PER_REV / (2 * math.pi)
POSITION_MODE_TICKS = (0, TICKS_PER_REV - 1)
"""Goal positions a servo in position mode (as shipped) accepts: one turn."""
RPM_PER_VELOCITY_UNIT = 0.229
"""Profile / present velocity unit (rpm)."""
RAD_S_PER_VELOCITY_UNIT = RPM_PER_VELOCITY_UNIT * 2 * math.pi / 60


def decode_hardware_error(status: int) -> list[str]:
    """Names of the bits set in a hardware error status byte (unknown bits as 'bit N')."""
    names = [name for bit, name in HARDWARE_ERRORS.items() if status & bit]
    names += [f"bit {b}" for b in range(8) if status & (1 << b) and (1 << b) not in HARDWARE_ERRORS]
    return names


def profile_velocity_units(speed_rad_s: float) -> int:
    """Profile velocity register value for a speed limit: rad/s -> rpm / RPM_PER_VELOCITY_UNIT."""
    return int(round(speed_rad_s * 60.0 / (2 * np.pi) / RPM_PER_VELOCITY_UNIT))


@dataclass(frozen=True)
class JointMap:
    """Joint angle (rad) <-> servo ticks: tick = zero_tick + sign * rad / RAD_PER_TICK, with
    the joint limits (rad) turned into tick limits inside the position-mode range."""

    zero_tick: int
    range_rad: tuple[float, float]
    sign: int = 1

    @property
    def zero_shaft_rad(self) -> float:
        """Extended-position shaft angle (tick * RAD_PER_TICK) at joint angle 0."""
        return self.zero_tick * RAD_PER_TICK

    def tick_limits(self) -> tuple[int, int]:
        """Inclusive tick range that corresponds to the joint limits (and fits one turn)."""
        a, b = (self.zero_tick + self.sign * r * TICKS_PER_REV / (2 * np.pi)
                for r in self.range_rad)
        lo, hi = int(np.ceil(min(a, b))), int(np.floor(max(a, b)))
        return max(lo, POSITION_MODE_TICKS[0]), min(hi, POSITION_MODE_TICKS[1])

    def nearest_tick(self, angle_rad: float) -> int:
        """Nearest tick, unclamped (extended-position semantics)."""
        return int(round(self.zero_tick + self.sign * angle_rad * TICKS_PER_REV / (2 * np.pi)))

    def to_tick(self, angle_rad: float) -> int:
        """Nearest tick inside the tick limits."""
        lo, hi = self.tick_limits()
        return int(np.clip(self.nearest_tick(angle_rad), lo, hi))

    def to_rad(self, tick: int) -> float:
        return self.sign * (tick - self.zero_tick) * 2 * np.pi / TICKS_PER_REV
