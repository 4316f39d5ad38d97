"""A Dynamixel bus emulated at the byte level, as a client reaches it: on a Linux
pseudo-terminal (`PtyEmulator`) or straight through the dynamixel-sdk's port API
(`LoopbackPort`); `make_bus` assembles a bus of free-standing simulated servos.

The real dynamixel-sdk opens the pty's slave side like a U2D2 serial port; the emulator
answers on the master side with the status packets of the bus server (`sim.bus_server`).
Replies leave after the wire time of the instruction at the bus baud rate, the servo's return
delay time and the reply's own wire time, so the bus round trip the backend measures is the
one real hardware would give. Faults are injected on a schedule: dropped replies, corrupted
CRCs, an overload in the hardware error status (which, as on the real servo, also turns
torque off).
"""

from __future__ import annotations

import math
import os
import select
import sys
import termios
import threading
import time
import tty
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import sim.protocol2 as p2
from sim.bus_server import Bus
from sim.dynamixel import MX28, MX64, SimDynamixel
from sim.servo_registers import BusDevice, ServoOnBus
from stabilizer.dynamixel.control_table import (
    BAUD_RATES,
    DEFAULT_BAUD,
    ERR_OVERLOAD,
    POSITION_MODE_TICKS,
    RAD_PER_TICK,
    TICKS_PER_REV,
)

MODELS = {"mx64": MX64, "mx28": MX28}
"""Servo models a bus can hold, by the names of `control_table.MODEL_NUMBERS`."""


@dataclass(frozen=True)
class ScheduledFault:
    """A fault armed at `at_s` seconds after the emulator starts: kind drop|crc|overload;
    `count` replies for drop/crc, the servo id for overload."""

    kind: str
    at_s: float
    count: int = 1
    dxl_id: int = 1

    @staticmethod
    def parse(text: str) -> ScheduledFault:
        """'drop:T[:N]', 'crc:T[:N]' or 'overload:T[:ID]' (T in s)."""
        parts = text.split(":")
        if parts[0] not in ("drop", "crc", "overload") or not 2 <= len(parts) <= 3:
            raise ValueError(f"bad fault {text!r}: use drop:T[:N], crc:T[:N] or overload:T[:ID]")
        try:
            at_s, n = float(parts[1]), int(parts[2]) if len(parts) == 3 else 1
        except ValueError as exc:
            raise ValueError(f"bad fault {text!r}: T must be seconds, N/ID an integer") from exc
        if not math.isfinite(at_s) or at_s < 0:
            raise ValueError(f"bad fault {text!r}: T must be finite seconds >= 0")
        if parts[0] == "overload" and not 0 <= n <= p2.MAX_ID:
            raise ValueError(f"bad fault {text!r}: ID must be a servo id 0..{p2.MAX_ID}")
        if parts[0] != "overload" and n < 1:
            raise ValueError(f"bad fault {text!r}: N must be at least 1 reply")
        if parts[0] == "overload":
            return ScheduledFault("overload", at_s, dxl_id=n)
        return ScheduledFault(parts[0], at_s, count=n)


def wire_time_s(n_bytes: int, baud: int) -> float:
    """Time on the wire of n bytes at `baud` (8N1: 10 bits per byte)."""
    return 10.0 * n_bytes / baud


_TERMIOS_BAUD = {getattr(termios, f"B{b}"): b for b in
                 (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600,
                  1000000, 1152000, 2000000, 2500000, 3000000, 3500000, 4000000)
                 if hasattr(termios, f"B{b}")}


@dataclass
class EmulatorStats:
    """Counters a test or the CLI reports: packets in/out, bad CRCs in, baud mismatches."""

    packets_in: int = 0
    replies_out: int = 0
    crc_errors_in: int = 0
    baud_mismatch: int = 0


class PtyEmulator:
    """Serves a Bus on a pty; the slave path (and an optional symlink to it) is the 'port'.

    Runs in a background thread (start/stop) or in the foreground (serve). Servos advance in
    real time, stepped at `physics_dt_s` between packets.
    """

    def __init__(self, bus: Bus, link: Path | None = None, faults: list[ScheduledFault] = (),
                 physics_dt_s: float = 0.001, world=None):
        self.bus = bus
        self.world = world
        """Optional sim.emulator_world.WorldSession: owns time (advance) and extra sockets."""
        self.linger_s = 3.0
        """With a world: keep serving this long after its session ends (torque-off writes)."""
        self.link = Path(link) if link else None
        self.schedule = sorted(faults, key=lambda f: f.at_s)
        self.physics_dt_s = physics_dt_s
        self.stats = EmulatorStats()
        self.lock = threading.Lock()
        """Held while the bus is touched; tests take it to inspect control tables."""
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo of our replies before the client configures it
        self.port = os.ttyname(self._slave)
        if self.link is not None:
            self.link.symlink_to(self.port)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t_sim_s = 0.0
        self._t0_s = time.monotonic()
        self._line_free_s = 0.0

    # -- lifetime ------------------------------------------------------------------------
    def start(self) -> PtyEmulator:
        """Serve from a thread of this process (tests). The SDK busy-polls the port holding
        the GIL; a 0.1 ms switch interval (restored by stop) keeps replies on time."""
        self._old_switch_s = sys.getswitchinterval()
        sys.setswitchinterval(1e-4)
        self._thread = threading.Thread(target=self.serve, name="dxl-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            sys.setswitchinterval(self._old_switch_s)
            self._thread = None
        self.close()

    def close(self) -> None:
        if self.world is not None:
            self.world.close()
        if self.link is not None and self.link.is_symlink():
            self.link.unlink()
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self._master = self._slave = -1

    def __enter__(self) -> PtyEmulator:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def elapsed_s(self) -> float:
        return time.monotonic() - self._t0_s

    # -- the serving loop ----------------------------------------------------------------
    def serve(self, duration_s: float | None = None) -> None:
        """Answer instruction packets until stop() (or duration_s)."""
        buf = b""
        self._t0_s = time.monotonic()
        while not self._stop.is_set():
            if duration_s is not None and self.elapsed_s() >= duration_s:
                break
            if self.world is not None and self.world.done(self.linger_s):
                break
            self._advance()
            extra = self.world.fds() if self.world is not None else []
            timeout = self.physics_dt_s
            if self.world is not None and self.world.timeout_s() is not None:
                timeout = min(timeout, self.world.timeout_s())
            ready, _, _ = select.select([self._master, *extra], [], [], timeout)
            if self.world is not None:
                with self.lock:
                    for sock in ready:
                        if sock is not self._master:
                            self.world.on_readable(sock)
                    self.world.emit_due()
            if self._master not in ready:
                continue
            try:
                chunk = os.read(self._master, 4096)
            except OSError:
                break
            t_rx = time.monotonic()
            buf += chunk
            while True:
                try:
                    packet, used = p2.decode_stream(buf)
                except p2.CrcError as exc:
                    self.stats.crc_errors_in += 1
                    buf = buf[exc.args[1]:]
                    continue
                buf = buf[used:]
                if packet is None:
                    break
                self._answer(packet, used, t_rx)

    def _advance(self) -> None:
        """Step the servos up to wall time; arm scheduled faults that are due."""
        now_s = self.elapsed_s()
        fault_s = now_s if self.world is None else self.world.elapsed_s()
        with self.lock:
            while self.schedule and fault_s is not None and self.schedule[0].at_s <= fault_s:
                self.inject(self.schedule.pop(0))
            if self.world is not None:
                self.world.advance()
                return
            while self._t_sim_s + self.physics_dt_s <= now_s:
                self.bus.step(self.physics_dt_s)
                self._t_sim_s += self.physics_dt_s

    def inject(self, fault: ScheduledFault) -> None:
        """Apply a fault now (tests call this directly, the CLI through the schedule)."""
        if fault.kind == "drop":
            self.bus.faults.drop_replies += fault.count
        elif fault.kind == "crc":
            self.bus.faults.corrupt_replies += fault.count
        else:
            self.bus.devices[fault.dxl_id].raise_hardware_error(ERR_OVERLOAD)

    def host_baud(self) -> int | None:
        """The baud rate the client set on its side of the pty (None if not a standard one)."""
        return _TERMIOS_BAUD.get(termios.tcgetattr(self._master)[4])

    def _answer(self, packet: p2.Packet, n_bytes: int, t_rx: float) -> None:
        self.stats.packets_in += 1
        self._advance()
        with self.lock:
            replies = self.bus.replies(packet)
            fates = [self.bus.faults.take() for _ in replies]
        # The pty delivers instantly; the wire does not: the instruction occupies the line
        # after whatever is still on it, then each reply follows its return delay.
        due = max(t_rx, self._line_free_s) + wire_time_s(n_bytes, self.bus.baud)
        self._line_free_s = due
        if not replies:
            return
        if self.host_baud() != self.bus.baud:
            self.stats.baud_mismatch += 1  # real servos would see only framing errors
            return
        pending = deque(zip(replies, fates, strict=True))
        while pending:
            (delay_s, frame), fate = pending.popleft()
            due += delay_s + wire_time_s(len(frame), self.bus.baud)
            _sleep_until(due)
            if fate == "drop":
                continue
            if fate == "corrupt":
                frame = frame[:-1] + bytes([frame[-1] ^ 0x5A])
            try:
                os.write(self._master, frame)
            except OSError:
                return
            self.stats.replies_out += 1
        self._line_free_s = due


def _sleep_until(t_s: float) -> None:
    """Sleep to a monotonic deadline, spinning the last 0.3 ms for sub-ms accuracy."""
    while True:
        left = t_s - time.monotonic()
        if left <= 0:
            return
        time.sleep(left - 3e-4 if left > 6e-4 else 0)


def make_bus(ids: list[int], models: list[str], baud: int = DEFAULT_BAUD,
             start_ticks: list[int] | None = None, physics_dt_s: float = 0.001) -> Bus:
    """A bus of simulated servos with the given ids, models (mx64|mx28) and start ticks."""
    if len(ids) != len(models):
        raise ValueError(f"{len(ids)} ids but {len(models)} models")
    if len(set(ids)) != len(ids) or not all(0 <= i <= p2.MAX_ID for i in ids):
        raise ValueError(f"ids must be distinct and in 0..{p2.MAX_ID}: {ids}")
    if baud not in BAUD_RATES.values():
        raise ValueError(f"baud {baud} is not a Dynamixel rate ({sorted(BAUD_RATES.values())})")
    start_ticks = start_ticks or [TICKS_PER_REV // 2] * len(ids)
    devices: dict[int, BusDevice] = {}
    for i, m, tick in zip(ids, models, start_ticks, strict=True):
        if m not in MODELS:
            raise ValueError(f"unknown model {m!r} (known: {', '.join(MODELS)})")
        servo = SimDynamixel(MODELS[m], i, theta0_rad=tick * RAD_PER_TICK)
        servo["baud_rate"] = next(k for k, v in BAUD_RATES.items() if v == baud)
        # Position mode, as shipped: goals outside one turn are refused.
        servo["min_position_limit"], servo["max_position_limit"] = POSITION_MODE_TICKS
        servo.step(physics_dt_s)  # torque off: state unchanged, discretisation cached now
        devices[i] = ServoOnBus(servo)
    return Bus(devices, baud)


class LoopbackPort:
    """The dynamixel-sdk PortHandler API wired straight to a Bus: no pty, no wire time.

    For fast tests of the real SDK and backend code (10^5 ticks in seconds); a missing reply
    times out at once instead of after ~34 ms. Faults apply as on the pty.
    """

    def __init__(self, bus: Bus, baud: int | None = None):
        self.bus = bus
        self.baudrate = baud or bus.baud
        self.is_open = False
        self.is_using = False
        self.tx_time_per_byte = 0.0
        self._rx = bytearray()
        self._tx = b""

    def openPort(self) -> bool:  # noqa: N802 - the SDK's names
        self.is_open = True
        return True

    def closePort(self) -> None:  # noqa: N802
        self.is_open = False

    def clearPort(self) -> None:  # noqa: N802
        self._rx.clear()

    def setBaudRate(self, baud: int) -> bool:  # noqa: N802
        self.baudrate = baud
        return True

    def getBaudRate(self) -> int:  # noqa: N802
        return self.baudrate

    def getBytesAvailable(self) -> int:  # noqa: N802
        return len(self._rx)

    def readPort(self, length: int) -> bytes:  # noqa: N802
        out = bytes(self._rx[:length])
        del self._rx[:length]
        return out

    def writePort(self, packet) -> int:  # noqa: N802
        data = self._tx + bytes(packet)
        packet_, used = p2.decode_stream(data)
        self._tx = data[used:]
        if packet_ is not None and self.baudrate == self.bus.baud:
            for _, frame in self.bus.replies(packet_):
                fate = self.bus.faults.take()
                if fate == "drop":
                    continue
                if fate == "corrupt":
                    frame = frame[:-1] + bytes([frame[-1] ^ 0x5A])
                self._rx += frame
        return len(packet)

    def setPacketTimeout(self, packet_length) -> None:  # noqa: N802
        pass

    def setPacketTimeoutMillis(self, msec) -> None:  # noqa: N802
        pass

    def isPacketTimeout(self) -> bool:  # noqa: N802
        return not self._rx

    def getCurrentTime(self) -> float:  # noqa: N802
        return time.monotonic() * 1e3

    def getTimeSinceStart(self) -> float:  # noqa: N802
        return 0.0
