"""The pty bus emulator spoken to by the real dynamixel-sdk: ping, read, write, sync and bulk
round trips, control-table rules, wire timing and baud mismatch, and the emulate CLI."""

import json
import subprocess
import sys
import time

import dynamixel_sdk as sdk
import numpy as np
import pytest

import sim.protocol2 as p2
import stabilizer.dynamixel.control_table as dxt
from sim.emulator import PtyEmulator, ScheduledFault, make_bus, wire_time_s
from stabilizer.devices.dynamixel_bus import DynamixelActuators, WaitingPortHandler
from stabilizer.interfaces import JointGoal
from tests.emulator_proc import start_emulator


@pytest.fixture
def bus_and_port():
    bus = make_bus([1, 2], ["mx64", "mx28"], baud=1_000_000, start_ticks=[3072, 1500])
    with PtyEmulator(bus) as emu:
        # The SDK's own PortHandler spins; this one waits in select (less GIL contention with
        # the emulator thread on a loaded machine), same bytes.
        port = WaitingPortHandler(emu.port)
        assert port.openPort() and port.setBaudRate(1_000_000)
        yield bus, emu, port, sdk.PacketHandler(2.0)
        port.closePort()


def test_ping_read_write_round_trips(bus_and_port):
    bus, emu, port, ph = bus_and_port
    assert ph.ping(port, 1)[:2] == (311, sdk.COMM_SUCCESS)
    assert ph.ping(port, 2)[:2] == (30, sdk.COMM_SUCCESS)
    t0 = time.monotonic()
    assert ph.ping(port, 9)[1] == sdk.COMM_RX_TIMEOUT  # a missing id times out
    assert 0.02 < time.monotonic() - t0 < 0.5
    assert ph.read4ByteTxRx(port, 1, dxt.ADDR_PRESENT_POSITION) == (3072, sdk.COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 2, dxt.ADDR_PROFILE_VELOCITY, 125) == (sdk.COMM_SUCCESS, 0)
    with emu.lock:
        assert bus.devices[2].register(dxt.ADDR_PROFILE_VELOCITY, 4) == 125
    # Control-table rules of the real servo: EEPROM locked under torque, read-only registers.
    assert ph.write1ByteTxRx(port, 1, dxt.ADDR_TORQUE_ENABLE, 1) == (sdk.COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, dxt.ADDR_MAX_POSITION_LIMIT, 3000)[1] == p2.ERR_ACCESS
    assert ph.write4ByteTxRx(port, 1, dxt.ADDR_PRESENT_POSITION, 5)[1] == p2.ERR_ACCESS
    assert ph.write2ByteTxRx(port, 1, dxt.ADDR_GOAL_POSITION, 5)[1] == p2.ERR_DATA_LENGTH
    assert ph.write4ByteTxRx(port, 1, dxt.ADDR_GOAL_POSITION, 5000)[1] == p2.ERR_DATA_LIMIT
    with emu.lock:
        assert bus.devices[1].rejected_goals == 1


def test_sync_and_bulk_round_trips_move_the_servos(bus_and_port):
    bus, emu, port, ph = bus_and_port
    for i in (1, 2):
        ph.write1ByteTxRx(port, i, dxt.ADDR_TORQUE_ENABLE, 1)
    sw = sdk.GroupSyncWrite(port, ph, dxt.ADDR_GOAL_POSITION, 4)
    sw.addParam(1, list((3172).to_bytes(4, "little")))
    sw.addParam(2, list((1400).to_bytes(4, "little")))
    assert sw.txPacket() == sdk.COMM_SUCCESS
    time.sleep(0.6)  # P loop Kp = 850/128 1/s: 98 % there after 0.6 s
    sr = sdk.GroupSyncRead(port, ph, dxt.ADDR_PRESENT_POSITION, 4)
    sr.addParam(1)
    sr.addParam(2)
    assert sr.txRxPacket() == sdk.COMM_SUCCESS
    got = [sr.getData(i, dxt.ADDR_PRESENT_POSITION, 4) for i in (1, 2)]
    assert abs(got[0] - 3172) <= 3 and abs(got[1] - 1400) <= 3
    br = sdk.GroupBulkRead(port, ph)
    br.addParam(1, dxt.ADDR_MODEL_NUMBER, 2)
    br.addParam(2, dxt.ADDR_GOAL_POSITION, 4)
    assert br.txRxPacket() == sdk.COMM_SUCCESS
    assert br.getData(1, dxt.ADDR_MODEL_NUMBER, 2) == 311
    assert br.getData(2, dxt.ADDR_GOAL_POSITION, 4) == 1400


def test_tick_timing_follows_baud_and_return_delay():
    """A backend tick at 57600 baud: sync write (24 bytes), sync read (16) and two replies
    (15 each, after 500 us return delay each) take at least their wire time, 13.2 ms."""
    bus = make_bus([1, 2], ["mx64", "mx28"], baud=57600, start_ticks=[3072, 1583])
    with PtyEmulator(bus) as emu:
        with DynamixelActuators(emu.port, baud=57600) as act:
            for _ in range(30):
                act.send(JointGoal(1.6, 0.9))
                act.read()
            rt = np.asarray(act.round_trips_s)
        expected = wire_time_s(24 + 16 + 2 * 15, 57600) + 2 * 500e-6
        # The wire time is a hard lower bound; the upper one only says "not absurd" (load).
        assert expected - 2e-4 <= rt.min() and np.median(rt) < expected + 25e-3
        # A client at the wrong baud rate hears nothing, as on a real bus.
        port = sdk.PortHandler(emu.port)
        assert port.openPort() and port.setBaudRate(1_000_000)
        assert sdk.PacketHandler(2.0).ping(port, 1)[1] == sdk.COMM_RX_TIMEOUT
        assert emu.stats.baud_mismatch == 1
        port.closePort()


def test_faults_drop_corrupt_overload(bus_and_port):
    bus, emu, port, ph = bus_and_port
    emu.inject(ScheduledFault("drop", 0, count=1))
    assert ph.ping(port, 1)[1] == sdk.COMM_RX_TIMEOUT
    assert ph.ping(port, 1)[1] == sdk.COMM_SUCCESS
    emu.inject(ScheduledFault("crc", 0, count=1))
    assert ph.ping(port, 1)[1] == sdk.COMM_RX_CORRUPT
    assert bus.faults.dropped == 1 and bus.faults.corrupted == 1
    ph.write1ByteTxRx(port, 2, dxt.ADDR_TORQUE_ENABLE, 1)
    emu.inject(ScheduledFault("overload", 0, dxl_id=2))
    value, result, error = ph.read1ByteTxRx(port, 2, dxt.ADDR_HARDWARE_ERROR)
    assert (value, result, error) == (dxt.ERR_OVERLOAD, sdk.COMM_SUCCESS, dxt.ERR_ALERT)
    assert ph.read1ByteTxRx(port, 2, dxt.ADDR_TORQUE_ENABLE)[0] == 0  # shutdown turned torque off
    assert ph.write1ByteTxRx(port, 2, dxt.ADDR_TORQUE_ENABLE, 1)[1] & 0x7F == p2.ERR_RESULT_FAIL


def test_scheduled_fault_parsing():
    assert ScheduledFault.parse("drop:1.5:3") == ScheduledFault("drop", 1.5, count=3)
    assert ScheduledFault.parse("overload:2:1") == ScheduledFault("overload", 2.0, dxl_id=1)
    for bad in ("drop", "melt:1", "crc:x", "drop:1:2:3"):
        with pytest.raises(ValueError):
            ScheduledFault.parse(bad)


def test_emulate_cli_serves_and_reports(tmp_path):
    link = tmp_path / "dxl"
    proc = start_emulator(link, "--baud", "1000000", "--duration", "1.5", "--json",
                          "--no-world")
    port = sdk.PortHandler(str(link))
    assert port.openPort() and port.setBaudRate(1_000_000)
    ph = sdk.PacketHandler(2.0)
    assert ph.ping(port, 1)[:2] == (311, sdk.COMM_SUCCESS)
    assert ph.write1ByteTxRx(port, 1, dxt.ADDR_TORQUE_ENABLE, 1) == (sdk.COMM_SUCCESS, 0)
    port.closePort()
    out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    summary = json.loads(out)
    assert summary["packets_in"] == 2 and summary["servos"]["1"]["torque"] == 1
    assert summary["servos"]["1"]["position_tick"] == 3072  # the arm's start pose
    assert not link.exists()


@pytest.mark.parametrize("args, message", [
    (["--ids", "1,2", "--models", "mx64"], "2 ids but 1 models"),
    (["--baud", "12345"], "not a Dynamixel rate"),
    (["--fault", "melt:1"], "bad fault"),
    (["--models", "mx64,xl320"], "unknown model"),
])
def test_emulate_cli_bad_input_exits_2(tmp_path, args, message):
    proc = subprocess.run([sys.executable, "-m", "sim.emulator_cli", "--link",
                           str(tmp_path / "dxl"), "--no-world", *args],
                          capture_output=True, text=True, timeout=20)
    assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr
