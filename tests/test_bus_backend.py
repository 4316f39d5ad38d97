"""DynamixelActuators end to end over a pty with the real dynamixel-sdk: setup registers,
closed loop over the bus, and every injected fault ending as documented (retry, then torque
off on both emulated servos and a BusFault with a one-line reason)."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import stabilizer.dynamixel.control_table as dxt
from sim.emulator import ScheduledFault
from stabilizer.arm.joint_maps import EXT_MAP, PAN_MAP, PROFILE_VELOCITY_LIMITS
from stabilizer.arm.kinematics import START_EXT_MOTOR_RAD, START_PAN_RAD
from stabilizer.devices.dynamixel_bus import (
    BusFault,
    DynamixelActuators,
    PortError,
    default_servos,
)
from stabilizer.dynamixel.control_table import decode_hardware_error, profile_velocity_units
from stabilizer.interfaces import JointGoal
from tests.bus_util import BAUD, default_sigint, emulated_bus, torque_enables
from tests.emulator_proc import start_emulator


@pytest.fixture
def emu():
    with emulated_bus() as e:
        yield e


def _reg(e, dxl_id, address, size=4) -> int:
    with e.lock:
        return e.bus.devices[dxl_id].register(address, size)


def test_register_values_and_decoding():
    assert profile_velocity_units(1.1) == 46 and profile_velocity_units(3.0) == 125  # REF §6
    assert decode_hardware_error(0x20) == ["overload"]
    assert decode_hardware_error(0x25) == ["input voltage", "overheating", "overload"]
    assert PAN_MAP.to_tick(START_PAN_RAD) == 3072
    assert PAN_MAP.tick_limits() == (0, 4095) and EXT_MAP.tick_limits() == (1024, 2141)
    assert PROFILE_VELOCITY_LIMITS == (46, 125)


def test_control_table_matches_the_reference():
    """docs/reference.md §6, typed here independently of stabilizer.dynamixel.control_table."""
    items = {"model_number": (0, 2), "baud_rate": (8, 1), "return_delay_time": (9, 1),
             "torque_enable": (64, 1), "hardware_error_status": (70, 1),
             "position_p_gain": (84, 2), "position_i_gain": (82, 2), "position_d_gain": (80, 2),
             "profile_velocity": (112, 4), "goal_position": (116, 4),
             "present_current": (126, 2), "present_position": (132, 4),
             "present_temperature": (146, 1)}
    for name, (addr, size) in items.items():
        assert dxt.CONTROL_TABLE[name][:2] == (addr, size), name
        assert dxt.ADDRESS[addr][:2] == (name, size)
    assert (dxt.ADDR_GOAL_POSITION, dxt.ADDR_PRESENT_POSITION, dxt.ADDR_TORQUE_ENABLE,
            dxt.ADDR_HARDWARE_ERROR) == (116, 132, 64, 70)
    assert dxt.EEPROM_END == 64 and dxt.TABLE_SIZE == 147
    assert all(e == (a < 64) for a, _, _, e in dxt.CONTROL_TABLE.values())
    assert dxt.MODEL_NUMBERS == {"mx64": 311, "mx28": 30}
    assert dxt.PROTOCOL1_MODEL_NUMBERS == {310: "mx64", 29: "mx28"}
    assert (dxt.ERR_OVERLOAD, dxt.ERR_OVERHEATING, dxt.ERR_ALERT) == (0x20, 0x04, 0x80)
    assert dxt.BAUD_RATES[1] == 57600 and dxt.BAUD_RATES[3] == 1_000_000
    assert dxt.RAD_PER_TICK * 4096 == pytest.approx(2 * np.pi, rel=1e-15)
    assert dxt.RAD_S_PER_VELOCITY_UNIT == pytest.approx(0.229 * 2 * np.pi / 60, rel=1e-15)


def test_joint_maps_round_trip():
    """Both maps: tick = zero + rad * 4096 / 2 pi, inverse exact on ticks, clamped in to_tick."""
    for m, zero in ((PAN_MAP, 2048), (EXT_MAP, 1024)):
        for tick in (0, 17, 1024, 2048, 3071, 4095):
            assert m.nearest_tick(m.to_rad(tick)) == tick
            assert m.to_rad(tick) == pytest.approx((tick - zero) * 2 * np.pi / 4096, abs=1e-15)
        assert m.zero_shaft_rad == pytest.approx(zero * 2 * np.pi / 4096, rel=1e-15)
    assert PAN_MAP.nearest_tick(np.pi) == 4096 and PAN_MAP.to_tick(np.pi) == 4095
    assert EXT_MAP.nearest_tick(-0.1) < 1024 and EXT_MAP.to_tick(-0.1) == 1024


def test_setup_and_closed_loop_over_the_bus(emu):
    with DynamixelActuators(emu.port, baud=BAUD) as act:
        assert torque_enables(emu) == [1, 1]
        pv = dxt.ADDR_PROFILE_VELOCITY
        assert _reg(emu, 1, pv) == 46 and _reg(emu, 2, pv) == 125
        assert (_reg(emu, 2, dxt.ADDR_MIN_POSITION_LIMIT),
                _reg(emu, 2, dxt.ADDR_MAX_POSITION_LIMIT)) == (1024, 2141)
        goal = JointGoal(START_PAN_RAD + 0.2, START_EXT_MOTOR_RAD - 0.5)
        t_end = time.monotonic() + 1.2
        while time.monotonic() < t_end:
            act.send(goal)
            state = act.read()
            time.sleep(0.02)
        # 0.2 rad at 1.1 rad/s and 0.5 rad at 3 rad/s are both done well within 1.2 s.
        assert state.pan_rad == pytest.approx(goal.pan_rad, abs=2 * np.pi / 4096 * 2)
        assert state.ext_motor_rad == pytest.approx(goal.ext_motor_rad, abs=2 * np.pi / 4096 * 2)
        stats = act.round_trip_stats_ms()
        assert stats["ticks"] > 20 and 0 < stats["median_ms"] < 30
    assert torque_enables(emu) == [0, 0]


def test_goal_outside_limits_is_clamped_before_the_wire(emu):
    with DynamixelActuators(emu.port, baud=BAUD) as act:
        act.send(JointGoal(50.0, -7.0))
        act.read()
    with emu.lock:
        assert emu.bus.devices[1].goal_writes[-1] == 4095
        assert emu.bus.devices[2].goal_writes[-1] == 1024
        assert all(d.rejected_goals == 0 for d in emu.bus.devices.values())


@pytest.mark.parametrize("kind, count, retries", [
    ("drop", 1, 1), ("crc", 1, 1),
    ("drop", 3, 2),  # a sync read loses both replies, then the retry loses the first
])
def test_few_bad_replies_are_retried(emu, kind, count, retries):
    with DynamixelActuators(emu.port, baud=BAUD, retries=3) as act:
        emu.inject(ScheduledFault(kind, 0, count=count))
        for _ in range(5):
            act.send(JointGoal(START_PAN_RAD, START_EXT_MOTOR_RAD))
            act.read()
        # (a loaded machine can add a spurious timeout, never remove an injected one)
        assert act.retried >= retries and act.fault is None and torque_enables(emu) == [1, 1]
    assert torque_enables(emu) == [0, 0]


@pytest.mark.parametrize("kind, reason", [
    ("drop", "servo 1 (pan): no reply (timeout) to sync read of positions after 4 tries"),
    ("crc", "servo 1 (pan): corrupt reply (CRC) to sync read of positions after 4 tries"),
])
def test_persistent_bad_replies_stop_with_torque_off(emu, kind, reason):
    act = DynamixelActuators(emu.port, baud=BAUD, retries=3)
    with pytest.raises(BusFault) as err, act:
        act.send(JointGoal(START_PAN_RAD, START_EXT_MOTOR_RAD))
        act.read()
        emu.inject(ScheduledFault(kind, 0, count=10_000))
        for _ in range(3):
            act.send(JointGoal(START_PAN_RAD, START_EXT_MOTOR_RAD))
            act.read()
    assert str(err.value) == reason and "\n" not in str(err.value)
    # Replies were lost, instructions were not: the broadcast torque-off reached both servos.
    assert torque_enables(emu) == [0, 0]
    assert act.unacknowledged_torque_off == [1, 2]


def test_overload_stops_at_once_with_torque_off(emu):
    act = DynamixelActuators(emu.port, baud=BAUD)
    with pytest.raises(BusFault) as err, act:
        act.send(JointGoal(START_PAN_RAD, START_EXT_MOTOR_RAD))
        act.read()
        emu.inject(ScheduledFault("overload", 0, dxl_id=2))
        act.send(JointGoal(START_PAN_RAD, START_EXT_MOTOR_RAD))
        act.read()
        pytest.fail("the alert bit in the sync read reply must stop the same tick")
    assert str(err.value) == "servo 2 (extension) hardware error: overload"
    assert torque_enables(emu) == [0, 0]


def test_exception_in_user_code_turns_torque_off(emu):
    with pytest.raises(ZeroDivisionError), DynamixelActuators(emu.port, baud=BAUD) as act:
        act.send(JointGoal(START_PAN_RAD, START_EXT_MOTOR_RAD))
        assert torque_enables(emu) == [1, 1]
        _ = 1 / 0
    assert torque_enables(emu) == [0, 0]


def test_wrong_model_or_missing_servo_refused_beforetorque_enables(emu):
    with pytest.raises(BusFault, match=r"servo 1 \(pan\) is model 311, expected mx28 \(30\)"):
        DynamixelActuators(emu.port, baud=BAUD, servos=default_servos((1, 2), ("mx28", "mx28")))
    with pytest.raises(BusFault, match=r"servo 3 \(extension\): no reply \(timeout\) to ping"):
        DynamixelActuators(emu.port, baud=BAUD, servos=default_servos((1, 3)))
    assert torque_enables(emu) == [0, 0]
    with pytest.raises(PortError, match="--port /nonexistent/tty: cannot open"):
        DynamixelActuators("/nonexistent/tty")  # bad input (exit 2), not a bus fault


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_and_sigterm_turn_torque_off(emu, sig):
    script = textwrap.dedent(f"""
        import time
        from stabilizer.devices.dynamixel_bus import DynamixelActuators
        from stabilizer.arm.kinematics import JointGoal
        with DynamixelActuators({emu.port!r}, baud={BAUD}) as act:
            print("running", flush=True)
            while True:
                act.send(JointGoal(1.6, 0.9))
                act.read()
                time.sleep(0.01)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=os.getcwd(),
                            preexec_fn=default_sigint)
    assert proc.stdout.readline().strip() == "running"
    time.sleep(0.2)
    assert torque_enables(emu) == [1, 1]
    proc.send_signal(sig)
    proc.communicate(timeout=10)
    assert proc.returncode != 0 and torque_enables(emu) == [0, 0]


def test_cli_scheduled_overload_ends_with_torque_off(tmp_path):
    """The emulator process injects the fault from its command line; the report shows it."""
    link = tmp_path / "dxl"
    proc = start_emulator(link, "--baud", BAUD, "--duration", "2.5", "--json",
                          "--fault", "overload:0.8:1")
    with pytest.raises(BusFault, match=r"servo 1 \(pan\) hardware error: overload"), \
            DynamixelActuators(str(link), baud=BAUD) as act:
        for _ in range(200):
            act.send(JointGoal(START_PAN_RAD, START_EXT_MOTOR_RAD))
            act.read()
            time.sleep(0.02)
    out, _ = proc.communicate(timeout=10)
    servos = json.loads(out)["servos"]
    assert [servos[i]["torque"] for i in ("1", "2")] == [0, 0]
    assert servos["1"]["hardware_error"] == dxt.ERR_OVERLOAD
