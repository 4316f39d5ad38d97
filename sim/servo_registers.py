"""A simulated servo as the bus sees it: its Protocol 2.0 control table as bytes by address.

`ServoOnBus` puts the simulator's calibrated servo model (`sim.dynamixel.SimDynamixel`) behind
the `BusDevice` interface the bus server (`sim.bus_server`) talks to: reads and writes of any
length that may span several items, answered with status-packet error codes (docs/reference.md
§6), plus fixed values for the items the physics model does not keep (firmware version,
operating mode, ...). So the emulated servos respond exactly like the in-process simulator's.
"""

from __future__ import annotations

from typing import Protocol

import sim.protocol2 as p2
from sim.dynamixel import ControlTableError, SimDynamixel
from stabilizer.dynamixel.control_table import (
    ADDR_GOAL_POSITION,
    ADDR_TORQUE_ENABLE,
    ADDRESS,
    CONTROL_TABLE,
    EEPROM_END,
    FIRMWARE_ITEMS,
    TABLE_SIZE,
)

_FIRMWARE_VALUES = {"firmware_version": 41, "operating_mode": 3, "shutdown": 52, "led": 0,
                    "status_return_level": 2, "present_input_voltage": 120}
"""Values served for the items the physics model does not keep: firmware version, operating
mode (position), shutdown mask (overheating, shock, overload), LED, status return level
(reply to all), present input voltage (12.0 V)."""
_EXTRA_ITEMS = {a: (size, _FIRMWARE_VALUES[name], writable)
                for name, (a, size, writable) in FIRMWARE_ITEMS.items()}
"""address -> (size, value, writable) of those items."""


class BusDevice(Protocol):
    """One servo on the bus: its control table as bytes by address, advanced by step()."""

    def read(self, address: int, length: int) -> tuple[bytes, int]:
        """(data, error code) for a read of `length` bytes at `address`."""
        ...

    def write(self, address: int, data: bytes) -> int:
        """Apply a write; the error code (0 ok) goes back in the status packet."""
        ...

    def step(self, dt_s: float) -> None: ...

    def hardware_error(self) -> int: ...

    def raise_hardware_error(self, bits: int) -> None: ...


class ServoOnBus:
    """A SimDynamixel (sim.dynamixel) seen as bytes: reads and writes by address and length
    that may span several items, errors as status-packet error codes, and a log of every goal
    position a write tried to set (accepted or not), for the safety tests.

    As on the real firmware, a goal outside the position limits is refused with a data
    limit error (SimDynamixel alone would clamp it).
    """

    def __init__(self, servo: SimDynamixel):
        self.servo = servo
        self.extra = {a: v for a, (_, v, _) in _EXTRA_ITEMS.items()}
        self.goal_writes: list[int] = []
        self.rejected_goals = 0
        self.load_torque_Nm = 0.0
        """External load on the shaft, set by whatever world the servo is mounted in."""

    @property
    def position_tick(self) -> int:
        return self.servo.ticks()

    def register(self, address: int, size: int) -> int:
        """One item as an integer (test and report helper)."""
        return int.from_bytes(self.read(address, size)[0], "little",
                              signed=size == 4)

    def _items(self, address: int, length: int):
        """(address, size, kind) of the items in [address, address + length); kind 'sim',
        'extra' or None for a gap; raises ValueError if an item is cut."""
        out, a = [], address
        while a < address + length:
            if a in ADDRESS:
                size, kind = ADDRESS[a][1], "sim"
            elif a in _EXTRA_ITEMS:
                size, kind = _EXTRA_ITEMS[a][0], "extra"
            else:
                size, kind = 1, None
            if a + size > address + length:
                raise ValueError("partial item")
            out.append((a, size, kind))
            a += size
        return out

    def read(self, address: int, length: int) -> tuple[bytes, int]:
        if length < 1 or address + length > TABLE_SIZE:
            return b"", p2.ERR_ACCESS
        try:
            items = self._items(address, length)
        except ValueError:
            return b"", p2.ERR_DATA_LENGTH
        out = bytearray()
        for a, size, kind in items:
            value = (self.servo.read(a, size) if kind == "sim" else
                     self.extra[a] if kind == "extra" else 0)
            out += int(value).to_bytes(size, "little", signed=value < 0)
        return bytes(out), 0

    def write(self, address: int, data: bytes) -> int:
        try:
            items = self._items(address, len(data))
        except ValueError:
            return p2.ERR_DATA_LENGTH
        torque_on = self.servo["torque_enable"]
        for a, _size, kind in items:  # check everything first: a write is all or nothing
            writable = (CONTROL_TABLE[ADDRESS[a][0]][2] if kind == "sim" else
                        _EXTRA_ITEMS[a][2] if kind == "extra" else False)
            if not writable or (a < EEPROM_END and torque_on):
                return p2.ERR_ACCESS
        values = {a: int.from_bytes(data[a - address:a - address + size], "little",
                                    signed=size == 4) for a, size, _ in items}
        if ADDR_GOAL_POSITION in values:
            goal = values[ADDR_GOAL_POSITION]
            self.goal_writes.append(goal)
            if not self.servo["min_position_limit"] <= goal <= self.servo["max_position_limit"]:
                self.rejected_goals += 1
                return p2.ERR_DATA_LIMIT
        if values.get(ADDR_TORQUE_ENABLE) and self.hardware_error():
            return p2.ERR_RESULT_FAIL  # a servo in shutdown needs a reboot first
        for a, size, kind in items:
            if kind == "extra":
                self.extra[a] = values[a]
                continue
            try:
                self.servo.write(a, size, values[a])
            except ControlTableError:
                return p2.ERR_DATA_RANGE
        return 0

    def step(self, dt_s: float) -> None:
        self.servo.step(dt_s, self.load_torque_Nm)

    def hardware_error(self) -> int:
        return self.servo["hardware_error_status"]

    def raise_hardware_error(self, bits: int) -> None:
        """Set hardware error bits; as the firmware's shutdown does, torque goes off."""
        self.servo.fault(bits)  # the firmware path SimDynamixel itself uses on overload
