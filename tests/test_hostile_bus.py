"""The hardware path under hostile conditions, on the emulated bus: a --port that
is no serial port is bad input (PortError, exit 2); the port failing mid-run ends as every
bus fault does, one line and torque off where the bus still answers, and says so when it
cannot confirm torque off."""

from __future__ import annotations

import termios

import pytest

from clikit import BadInput
from stabilizer.arm.kinematics import START_EXT_MOTOR_RAD, START_PAN_RAD
from stabilizer.devices.dynamixel_bus import BusFault, DynamixelActuators, PortError
from stabilizer.interfaces import JointGoal
from tests.bus_util import BAUD, emulated_bus, torque_enables

GOAL = JointGoal(START_PAN_RAD, START_EXT_MOTOR_RAD)


@pytest.fixture
def emu():
    with emulated_bus() as e:
        yield e


@pytest.mark.parametrize("port", ["/dev/null", "/nonexistent/ttyUSB9"])
def test_a_port_that_is_no_serial_port_is_bad_input(port):
    with pytest.raises(PortError) as err:
        DynamixelActuators(port, baud=BAUD)
    assert isinstance(err.value, BadInput)
    assert str(err.value).startswith(f"--port {port}: cannot open as a serial port")
    assert "\n" not in str(err.value)


class _Fails:
    """Wraps a pyserial method: raises exc on the first `times` calls, then passes through."""

    def __init__(self, fn, exc, times):
        self.fn, self.exc, self.times = fn, exc, times

    def __call__(self, *a, **k):
        if self.times:
            self.times -= 1
            raise self.exc
        return self.fn(*a, **k)


def test_port_vanishing_mid_run_torque_state_unknown(emu):
    act = DynamixelActuators(emu.port, baud=BAUD)
    with pytest.raises(BusFault) as err, act:
        act.send(GOAL)
        act.read()
        ser = act.port.ser
        ser.write = _Fails(ser.write, termios.error(5, "Input/output error"), 10**9)
        act.send(GOAL)
    msg = str(err.value)
    assert msg.startswith("serial port I/O error") and "\n" not in msg
    assert "torque off NOT confirmed on servo(s) 1, 2" in msg
    assert act.unacknowledged_torque_off == [1, 2]
    assert torque_enables(emu) == [1, 1]  # nothing reached the servos: the message says so


def test_port_io_error_once_torque_off_confirmed(emu):
    act = DynamixelActuators(emu.port, baud=BAUD)
    with pytest.raises(BusFault) as err, act:
        act.send(GOAL)
        act.read()
        ser = act.port.ser
        ser.read = _Fails(ser.read, OSError(5, "Input/output error"), 1)
        act.read()
    assert str(err.value) == "serial port I/O error ([Errno 5] Input/output error)"
    assert act.unacknowledged_torque_off == []
    assert torque_enables(emu) == [0, 0]
