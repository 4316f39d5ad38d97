"""Actuators on real Dynamixel servos (MX-64 pan, MX-28 extension) through dynamixel-sdk,
Protocol 2.0, e.g. over a ROBOTIS U2D2 adapter.

Per tick: one GroupSyncWrite of both goal positions, one GroupSyncRead of both present
positions (status error bytes kept, so a hardware alert is seen the same tick), and every
`error_poll_every` ticks a GroupSyncRead of the hardware error status. Safe by
construction:
- a goal is clamped to the joint limits, mapped to ticks, and asserted inside the
  servo's position limits before it is encoded; the same limits are written to the servos'
  own min/max position registers, so a servo would refuse a stray goal too;
- a timeout or corrupt reply is retried `retries` times, then the servos are stopped and
  `BusFault` carries a one-line reason; a hardware error (overload, ...) stops at once;
- torque goes off in close(), called on normal exit, on any exception and on Ctrl-C or
  SIGTERM (context manager or the caller's finally; SIGTERM is turned into
  KeyboardInterrupt from construction until close()).

The only module that imports dynamixel-sdk, where it is used (`WaitingPortHandler` is built
on first use): importing this module, e.g. for `BusFault`, stays cheap and works without the
SDK installed.
"""

from __future__ import annotations

import functools
import select
import signal
import termios
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from clikit import BadInput
from stabilizer.arm.joint_maps import EXT_MAP, PAN_MAP
from stabilizer.arm.kinematics import EXT_SPEED_LIMIT_RAD_S, PAN_SPEED_LIMIT_RAD_S, clamp_goal
from stabilizer.dynamixel.control_table import (
    ADDR_GOAL_POSITION,
    ADDR_HARDWARE_ERROR,
    ADDR_MAX_POSITION_LIMIT,
    ADDR_MIN_POSITION_LIMIT,
    ADDR_PRESENT_POSITION,
    ADDR_PROFILE_VELOCITY,
    ADDR_TORQUE_ENABLE,
    DEFAULT_BAUD,
    ERR_ALERT,
    MODEL_NUMBERS,
    PROTOCOL1_MODEL_NUMBERS,
    JointMap,
    decode_hardware_error,
    profile_velocity_units,
)
from stabilizer.interfaces import JointGoal, JointState

DRAIN_S = 0.02
"""Wait before a retry for a late reply to arrive and be flushed (longer than any servo's
return delay plus a USB latency-timer period)."""


PORT_IO_ERRORS = (OSError, termios.error)
"""What pyserial raises when the port goes away mid-run (unplugged adapter: SerialException,
an OSError; a vanished pty: termios.error from the attribute calls)."""


class PortError(BadInput):
    """The --port cannot be used as a serial port (missing, not a tty): bad input, exit 2."""


class BusFault(RuntimeError):
    """The bus or a servo failed past its retries; the message is the one-line reason."""


def encode_goal(goal: JointGoal, maps: tuple[JointMap, JointMap] = (PAN_MAP, EXT_MAP)
                ) -> tuple[int, int]:
    """Goal (rad) -> (pan tick, extension tick): clamped to joint limits, asserted in range.

    The assertion is the last line of defence: nothing reaches the encoder unless it lies in
    the tick limits that were also written to the servos' position-limit registers.
    """
    if not (np.isfinite(goal.pan_rad) and np.isfinite(goal.ext_motor_rad)):
        raise ValueError(f"non-finite goal {goal}")
    clamped, _ = clamp_goal(goal)
    ticks = (maps[0].to_tick(clamped.pan_rad), maps[1].to_tick(clamped.ext_motor_rad))
    for tick, m in zip(ticks, maps, strict=True):
        lo, hi = m.tick_limits()
        assert lo <= tick <= hi, f"goal tick {tick} outside {lo}..{hi}"
    return ticks


@dataclass(frozen=True)
class ServoSpec:
    """One configured servo: bus id, model, joint map and speed limit."""

    name: str
    dxl_id: int
    model: str
    joint: JointMap
    speed_limit_rad_s: float


def default_servos(ids: tuple[int, int] = (1, 2),
                   models: tuple[str, str] = ("mx64", "mx28")) -> tuple[ServoSpec, ServoSpec]:
    """The paper's arm: pan on an MX-64 (1.1 rad/s), extension on an MX-28 (3.0 rad/s)."""
    for m in models:
        if m not in MODEL_NUMBERS:
            raise ValueError(f"unknown model {m!r} (known: {', '.join(MODEL_NUMBERS)})")
    if len(set(ids)) != 2:
        raise ValueError(f"pan and extension need two different ids, got {ids}")
    return (ServoSpec("pan", ids[0], models[0], PAN_MAP, PAN_SPEED_LIMIT_RAD_S),
            ServoSpec("extension", ids[1], models[1], EXT_MAP, EXT_SPEED_LIMIT_RAD_S))


def _comm_text(result: int) -> str:
    import dynamixel_sdk as sdk

    text = {sdk.COMM_RX_TIMEOUT: "no reply (timeout)", sdk.COMM_RX_CORRUPT: "corrupt reply (CRC)",
            sdk.COMM_TX_FAIL: "transmit failed", sdk.COMM_PORT_BUSY: "port busy"}
    return text.get(result, f"communication error {result}")


@functools.cache
def _waiting_port_handler_class() -> type:
    """WaitingPortHandler, built on first use (it subclasses the SDK's PortHandler)."""
    import dynamixel_sdk as sdk

    class WaitingPortHandler(sdk.PortHandler):
        """The SDK's PortHandler, but a read with nothing to read waits up to 1 ms in select()
        instead of spinning: replies arrive as fast (select wakes on the first byte), the SDK's
        timeout checks still run every millisecond, and a CPU core is not burnt per
        transaction."""

        def readPort(self, length):  # noqa: N802 - the SDK's name
            if self.ser.in_waiting == 0:
                select.select([self.ser.fileno()], [], [], 0.001)
            return self.ser.read(length)

    WaitingPortHandler.__module__ = __name__
    WaitingPortHandler.__qualname__ = "WaitingPortHandler"
    return WaitingPortHandler


def __getattr__(name: str):
    # PEP 562: `from stabilizer.devices.dynamixel_bus import WaitingPortHandler` builds it then.
    if name == "WaitingPortHandler":
        return _waiting_port_handler_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class DynamixelActuators:
    """Actuators (stabilizer.interfaces) on two Dynamixels; use as a context manager.

    `port_handler` may be any object with the SDK PortHandler API (tests pass one wired
    straight to the emulator); by default the SDK opens `port` (e.g. /dev/ttyUSB0).
    """

    def __init__(self, port: str, baud: int = DEFAULT_BAUD,
                 servos: tuple[ServoSpec, ...] | None = None, retries: int = 3,
                 error_poll_every: int = 25, clock: Callable[[], float] = time.monotonic,
                 port_handler=None):
        import dynamixel_sdk as sdk

        self.servos = servos or default_servos()
        self.retries = retries
        self.error_poll_every = error_poll_every
        self.clock = clock
        self.port = port_handler or _waiting_port_handler_class()(port)
        self.ph = sdk.PacketHandler(2.0)
        self.round_trips_s: list[float] = []
        self.retried = 0
        self.ticks = 0
        self.fault: str | None = None
        self.unacknowledged_torque_off: list[int] = []
        """Ids whose torque-off write got no reply at close (the broadcast still went out)."""
        self._closed = False
        self._old_sigterm = None
        self._tick_start_s: float | None = None
        self._open(port, baud)
        self._sync_write = sdk.GroupSyncWrite(self.port, self.ph, ADDR_GOAL_POSITION, 4)
        self._sync_read = sdk.GroupSyncRead(self.port, self.ph, ADDR_PRESENT_POSITION, 4)
        self._error_read = sdk.GroupSyncRead(self.port, self.ph, ADDR_HARDWARE_ERROR, 1)
        for s in self.servos:
            self._sync_read.addParam(s.dxl_id)
            self._error_read.addParam(s.dxl_id)
        if threading.current_thread() is threading.main_thread():
            # From here on a plain `kill` also ends in close(): torque off.
            self._old_sigterm = signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
        try:
            self._configure()
        except PORT_IO_ERRORS as exc:
            self._port_lost(exc)
        except BaseException:
            self.close()
            raise

    # -- setup ---------------------------------------------------------------------------
    def _open(self, port: str, baud: int) -> None:
        try:
            opened = self.port.openPort()
        except Exception as exc:  # pyserial raises SerialException/OSError with a long text
            raise PortError(f"--port {port}: cannot open as a serial port: "
                            f"{str(exc).splitlines()[0]}") from None
        if not opened:
            raise PortError(f"--port {port}: cannot open as a serial port")
        if not self.port.setBaudRate(baud):
            self.port.closePort()
            raise BusFault(f"baud rate {baud} not supported by dynamixel-sdk on {port}")

    def _configure(self) -> None:
        """Ping and model-check each servo, write position limits and profile velocity,
        enable torque holding the present position."""
        for s in self.servos:
            model, result, _ = self._retry(lambda s=s: self.ph.ping(self.port, s.dxl_id),
                                           s, "ping")
            if model != MODEL_NUMBERS[s.model]:
                hint = (f" (that is {PROTOCOL1_MODEL_NUMBERS[model]} with Protocol 1.0 firmware)"
                        if model in PROTOCOL1_MODEL_NUMBERS else "")
                raise BusFault(f"servo {s.dxl_id} ({s.name}) is model {model}{hint}, expected "
                               f"{s.model} ({MODEL_NUMBERS[s.model]})")
            self._write(s, ADDR_TORQUE_ENABLE, 1, 0)
            status = self._read(s, ADDR_HARDWARE_ERROR, 1)
            if status:
                names = ", ".join(decode_hardware_error(status))
                raise BusFault(f"servo {s.dxl_id} ({s.name}) reports hardware error {names}; "
                               "power-cycle or reboot it")
            lo, hi = s.joint.tick_limits()
            # EEPROM: only rewritten when different, to spare the flash.
            if self._read(s, ADDR_MIN_POSITION_LIMIT, 4) != lo:
                self._write(s, ADDR_MIN_POSITION_LIMIT, 4, lo)
            if self._read(s, ADDR_MAX_POSITION_LIMIT, 4) != hi:
                self._write(s, ADDR_MAX_POSITION_LIMIT, 4, hi)
            self._write(s, ADDR_PROFILE_VELOCITY, 4, profile_velocity_units(s.speed_limit_rad_s))
            present = self._read(s, ADDR_PRESENT_POSITION, 4)
            if not lo <= present <= hi:
                raise BusFault(f"servo {s.dxl_id} ({s.name}) is at tick {present}, outside its "
                               f"joint limits {lo}..{hi}; move it by hand with torque off")
            self._write(s, ADDR_GOAL_POSITION, 4, present)
        for s in self.servos:
            self._write(s, ADDR_TORQUE_ENABLE, 1, 1)

    def _retry(self, op, s: ServoSpec, what: str):
        """Run an SDK transaction returning (..., result, error) up to 1 + retries times."""
        import dynamixel_sdk as sdk

        for attempt in range(self.retries + 1):
            out = op()
            result, error = out[-2], out[-1]
            if result == sdk.COMM_SUCCESS:
                if error & 0x7F:
                    raise BusFault(f"servo {s.dxl_id} ({s.name}) refused {what}: "
                                   f"{self.ph.getRxPacketError(error).split('] ')[-1]}")
                return out
            if attempt < self.retries:
                self._drain()
        raise BusFault(f"servo {s.dxl_id} ({s.name}): {_comm_text(result)} to {what} "
                       f"after {self.retries + 1} tries")

    def _drain(self) -> None:
        """Before a retry: free the port, let a late reply land, and discard it. The SDK
        matches replies by id only, so a late status would otherwise answer the next request."""
        self.retried += 1
        self.port.is_using = False
        time.sleep(DRAIN_S)
        self.port.clearPort()

    def _status(self, dxl_id: int, length: int) -> tuple[bytes, int, int]:
        """Receive the status packet of dxl_id carrying `length` data bytes: (data, result,
        error). The SDK matches replies by id only; a late reply to an earlier request (other
        length) is skipped here instead of being taken for this one."""
        import dynamixel_sdk as sdk

        while True:
            rx, result = self.ph.rxPacket(self.port, False)
            if result != sdk.COMM_SUCCESS:
                return b"", result, 0
            if rx[4] == dxl_id and rx[7] == 0x55 and rx[5] | (rx[6] << 8) == length + 4:
                return bytes(rx[9:9 + length]), result, rx[8]

    def _write(self, s: ServoSpec, address: int, size: int, value: int) -> None:
        import dynamixel_sdk as sdk

        data = list(int(value).to_bytes(size, "little", signed=value < 0))

        def op():
            result = self.ph.writeTxOnly(self.port, s.dxl_id, address, size, data)
            if result != sdk.COMM_SUCCESS:
                return b"", result, 0
            self.port.setPacketTimeout(11)
            return self._status(s.dxl_id, 0)

        self._retry(op, s, f"write at {address}")

    def _read(self, s: ServoSpec, address: int, size: int) -> int:
        import dynamixel_sdk as sdk

        def op():
            result = self.ph.readTx(self.port, s.dxl_id, address, size)
            if result != sdk.COMM_SUCCESS:
                return b"", result, 0
            return self._status(s.dxl_id, size)

        data, _, _ = self._retry(op, s, f"read at {address}")
        return int.from_bytes(data, "little", signed=size == 4)

    # -- the Actuators interface ---------------------------------------------------------
    def send(self, goal: JointGoal) -> None:
        """One GroupSyncWrite of both goal positions (clamped, range-asserted)."""
        self._check_running()
        try:
            self._send(goal)
        except PORT_IO_ERRORS as exc:
            self._port_lost(exc)

    def read(self) -> JointState:
        """One GroupSyncRead of present positions; alerts and polled errors stop the servos."""
        self._check_running()
        try:
            return self._read_state()
        except PORT_IO_ERRORS as exc:
            self._port_lost(exc)

    def _port_lost(self, exc: BaseException):
        """The serial port failed mid-run: try torque off anyway, raise a one-line BusFault
        that says whether the servos acknowledged it."""
        text = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
        self.fault = f"serial port I/O error ({text})"
        self.close()
        if self.unacknowledged_torque_off:
            ids = ", ".join(map(str, self.unacknowledged_torque_off))
            raise BusFault(f"{self.fault}; torque off NOT confirmed on servo(s) {ids}: the bus "
                           "does not answer, switch the arm's power off")
        raise BusFault(self.fault)

    def _send(self, goal: JointGoal) -> None:
        import dynamixel_sdk as sdk

        ticks = encode_goal(goal, tuple(s.joint for s in self.servos))
        self._tick_start_s = time.perf_counter()
        self._sync_write.clearParam()
        for s, tick in zip(self.servos, ticks, strict=True):
            self._sync_write.addParam(s.dxl_id, list(int(tick).to_bytes(4, "little")))
        for attempt in range(self.retries + 1):
            result = self._sync_write.txPacket()
            if result == sdk.COMM_SUCCESS:
                return
            if attempt < self.retries:
                self._drain()
        self._stop(f"sync write of goals: {_comm_text(result)} after {self.retries + 1} tries")

    def _read_state(self) -> JointState:
        positions, alerts = self._sync_read_positions()
        if self._tick_start_s is not None:  # a tick = the goals' write + this read
            self.round_trips_s.append(time.perf_counter() - self._tick_start_s)
            self._tick_start_s = None
        self.ticks += 1
        if alerts or (self.error_poll_every and self.ticks % self.error_poll_every == 0):
            self._poll_hardware_errors()
        pan, ext = (s.joint.to_rad(p) for s, p in zip(self.servos, positions, strict=True))
        return JointState(self.clock(), pan, ext, None)

    def _sync_read_positions(self) -> tuple[list[int], bool]:
        import dynamixel_sdk as sdk

        last = ""
        for attempt in range(self.retries + 1):
            result = self._sync_read.txPacket()
            values, alerts, failed = [], False, None
            if result == sdk.COMM_SUCCESS:
                for s in self.servos:
                    # Our own receive keeps the status error byte (GroupSyncRead.rxPacket
                    # drops it) and checks the reply's length.
                    data, result, error = self._status(s.dxl_id, 4)
                    if result != sdk.COMM_SUCCESS:
                        failed = s
                        break
                    alerts |= bool(error & ERR_ALERT)
                    values.append(int.from_bytes(bytes(data), "little", signed=True))
            if failed is None and result == sdk.COMM_SUCCESS:
                return values, alerts
            who = f"servo {failed.dxl_id} ({failed.name})" if failed else "sync read"
            last = f"{who}: {_comm_text(result)} to sync read of positions"
            if attempt < self.retries:
                self._drain()
        self._stop(f"{last} after {self.retries + 1} tries")

    def _poll_hardware_errors(self) -> None:
        import dynamixel_sdk as sdk

        for attempt in range(self.retries + 1):
            statuses = []
            result = self._error_read.txPacket()
            for s in self.servos:
                if result != sdk.COMM_SUCCESS:
                    break
                data, result, _ = self._status(s.dxl_id, 1)
                statuses.append(data[0] if data else 0)
            if result == sdk.COMM_SUCCESS:
                break
            if attempt < self.retries:
                self._drain()
        else:
            self._stop(f"hardware error poll: {_comm_text(result)} after {self.retries + 1} tries")
        for s, status in zip(self.servos, statuses, strict=True):
            if status:
                self._stop(f"servo {s.dxl_id} ({s.name}) hardware error: "
                           f"{', '.join(decode_hardware_error(status))}")

    def _check_running(self) -> None:
        if self.fault is not None:
            raise BusFault(self.fault)
        if self._closed:
            raise BusFault("actuators are closed")

    def _stop(self, reason: str):
        """Turn torque off and raise BusFault(reason)."""
        self.fault = reason
        self.close()
        raise BusFault(reason)

    def round_trip_stats_ms(self) -> dict[str, float]:
        """Median, 95th percentile and max bus round trip per tick (write + read), ms."""
        if not self.round_trips_s:
            return {"ticks": 0}
        rt = np.asarray(self.round_trips_s) * 1e3
        return {"ticks": len(rt), "reads": self.ticks, "median_ms": float(np.median(rt)),
                "p95_ms": float(np.percentile(rt, 95)), "max_ms": float(rt.max()),
                "retries": self.retried}

    # -- shutdown ------------------------------------------------------------------------
    def close(self) -> None:
        """Torque off on every servo (broadcast, then acknowledged per id), close the port.

        Idempotent; Ctrl-C is held off while it runs so torque-off cannot be interrupted.
        """
        if self._closed:
            return
        self._closed = True
        main = threading.current_thread() is threading.main_thread()
        old_int = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:
            self._torque_off()
        finally:
            if main:
                signal.signal(signal.SIGINT, old_int)
            self._restore_sigterm()

    def _torque_off(self) -> None:
        """Broadcast torque off, then confirm it per id; a dead port confirms nothing."""
        import dynamixel_sdk as sdk

        confirmed: set[int] = set()
        try:
            self.port.is_using = False  # an interrupted transaction may have left it set
            off = sdk.GroupSyncWrite(self.port, self.ph, ADDR_TORQUE_ENABLE, 1)
            for s in self.servos:
                off.addParam(s.dxl_id, [0])
            off.txPacket()
            for s in self.servos:
                for _ in range(self.retries + 1):
                    self.port.is_using = False
                    result, _ = self.ph.write1ByteTxRx(self.port, s.dxl_id, ADDR_TORQUE_ENABLE, 0)
                    if result == sdk.COMM_SUCCESS:
                        confirmed.add(s.dxl_id)
                        break
                else:
                    self.unacknowledged_torque_off.append(s.dxl_id)
        except PORT_IO_ERRORS:
            done = set(self.unacknowledged_torque_off) | confirmed
            self.unacknowledged_torque_off += [s.dxl_id for s in self.servos
                                               if s.dxl_id not in done]
        try:
            self.port.closePort()
        except PORT_IO_ERRORS:
            pass  # already gone

    def __enter__(self) -> DynamixelActuators:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _restore_sigterm(self) -> None:
        if self._old_sigterm is not None:
            signal.signal(signal.SIGTERM, self._old_sigterm)
            self._old_sigterm = None


def _raise_keyboard_interrupt(signum, frame):
    """SIGTERM behaves like Ctrl-C while the servos are live, so close() runs."""
    raise KeyboardInterrupt(f"signal {signum}")
