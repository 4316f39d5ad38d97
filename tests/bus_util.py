"""Shared helpers of the bus tests: the two-servo emulated bus at the start pose, on a pty."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager

import stabilizer.dynamixel.control_table as dxt
from sim.emulator import PtyEmulator, make_bus
from stabilizer.arm.joint_maps import EXT_MAP, PAN_MAP
from stabilizer.arm.kinematics import START_EXT_MOTOR_RAD, START_PAN_RAD

BAUD = 1_000_000
START = [PAN_MAP.to_tick(START_PAN_RAD), EXT_MAP.to_tick(START_EXT_MOTOR_RAD)]


@contextmanager
def emulated_bus() -> Iterator[PtyEmulator]:
    """The pan MX-64 (id 1) and extension MX-28 (id 2) at the start pose, served on a pty."""
    with PtyEmulator(make_bus([1, 2], ["mx64", "mx28"], baud=BAUD, start_ticks=START)) as e:
        yield e


def torque_enables(e: PtyEmulator) -> list[int]:
    """Torque Enable of every emulated servo, read under the emulator's lock."""
    with e.lock:
        return [d.register(dxt.ADDR_TORQUE_ENABLE, 1) for d in e.bus.devices.values()]


def default_sigint() -> None:
    """Popen preexec_fn: SIGINT back to its default, as at a terminal. A shell that runs the
    suite in the background starts it with SIGINT ignored, the child inherits that, and a
    Ctrl-C test would then wait for an interrupt that never comes."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
