"""The Protocol 2.0 bus server: the servos on one bus and the status packets they send back
for an instruction packet (`sim.protocol2`), with each reply's return delay. No I/O here: the
pty emulator and the loopback port (`sim.emulator`) carry the bytes.

Injected reply faults (dropped replies, corrupted CRCs) are consumed here, one per status
packet, so both transports show them alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import sim.protocol2 as p2
from sim.servo_registers import BusDevice
from stabilizer.dynamixel.control_table import (
    ADDR_FIRMWARE_VERSION,
    ADDR_MODEL_NUMBER,
    ADDR_RETURN_DELAY_TIME,
    DEFAULT_BAUD,
    ERR_ALERT,
    RETURN_DELAY_UNIT_S,
)


@dataclass
class Faults:
    """Pending injected faults. Counters are consumed by the next status packets sent."""

    drop_replies: int = 0
    corrupt_replies: int = 0
    dropped: int = 0
    corrupted: int = 0

    def take(self) -> str | None:
        """'drop', 'corrupt' or None for the next status packet."""
        if self.drop_replies > 0:
            self.drop_replies -= 1
            self.dropped += 1
            return "drop"
        if self.corrupt_replies > 0:
            self.corrupt_replies -= 1
            self.corrupted += 1
            return "corrupt"
        return None


class Bus:
    """The devices on one bus and their answers to instruction packets (no I/O here)."""

    def __init__(self, devices: dict[int, BusDevice], baud: int = DEFAULT_BAUD):
        self.devices = devices
        self.baud = baud
        self.faults = Faults()
        self.instructions = 0
        self.bad_instructions = 0

    def replies(self, packet: p2.Packet) -> list[tuple[float, bytes]]:
        """Status packets for one instruction, each with its return delay (s) before it."""
        self.instructions += 1
        try:
            accesses = p2.parse_accesses(packet)
        except ValueError:
            self.bad_instructions += 1
            dev = self.devices.get(packet.dxl_id)
            return [] if dev is None else [self._status(packet.dxl_id, p2.ERR_INSTRUCTION)]
        inst = packet.instruction
        out: list[tuple[float, bytes]] = []
        for acc in accesses:
            dev = self.devices.get(acc.dxl_id)
            if dev is None:
                continue
            if inst == p2.PING:
                data, err = dev.read(ADDR_MODEL_NUMBER, 2)
                fw, _ = dev.read(ADDR_FIRMWARE_VERSION, 1)
                out.append(self._status(acc.dxl_id, err, data + fw))
            elif inst in (p2.READ, p2.SYNC_READ, p2.BULK_READ):
                data, err = dev.read(acc.address, acc.length)
                out.append(self._status(acc.dxl_id, err, data))
            else:
                err = dev.write(acc.address, acc.data)
                if inst == p2.WRITE and packet.dxl_id != p2.BROADCAST_ID:
                    out.append(self._status(acc.dxl_id, err))
        return out

    def _status(self, dxl_id: int, error: int, params: bytes = b"") -> tuple[float, bytes]:
        dev = self.devices[dxl_id]
        if dev.hardware_error():
            error |= ERR_ALERT
        delay_s = dev.read(ADDR_RETURN_DELAY_TIME, 1)[0][0] * RETURN_DELAY_UNIT_S
        return delay_s, p2.encode_status(dxl_id, error, params)

    def step(self, dt_s: float) -> None:
        for dev in self.devices.values():
            dev.step(dt_s)
