"""End to end in separate processes: `sim emulate` (pymunk world, servos on a pty, camera on a
socket) and `stabilize --backend dynamixel`. Faults end in exit 3 with the reason and torque
off on both emulated servos; the emulated arm stabilizes like the in-process simulator; a
session recorded from a video file opened as a camera evaluates to the live run's numbers."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.bus_util import default_sigint
from tests.emulator_proc import start_emulator
from tests.stabilizer_scene import write_session

PY = sys.executable


def _emulator(tmp_path, *args):
    link, sock = tmp_path / "dxl", tmp_path / "cam.sock"
    wait_for = (sock,) if "--camera-link" in args else ()
    proc = start_emulator(link, "--baud", "1000000", "--json", *args, wait_for=wait_for)
    return proc, link, sock


def _stop(proc) -> dict:
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=20)
    # the summary is printed, then the emulator exits as an interrupted command
    assert proc.returncode == 130 and err.splitlines()[-1] == "sim emulate: interrupted", err
    return json.loads(out)


def _stabilize(*args, timeout=120):
    return subprocess.run([PY, "-m", "stabilizer.app.stabilize_cli", *args], capture_output=True,
                          text=True, timeout=timeout)


@pytest.mark.parametrize("fault, reason", [
    ("drop:1.0:100000", "stopped, torque off: servo 1 (pan): no reply (timeout) to sync read "
                        "of positions after 4 tries"),
    ("crc:1.0:100000", "stopped, torque off: servo 1 (pan): corrupt reply (CRC) to sync read "
                       "of positions after 4 tries"),
    ("overload:1.0:2", "stopped, torque off: servo 2 (extension) hardware error: overload"),
])
def test_fault_exits_3_with_reason_and_torque_off(tmp_path, fault, reason):
    emu, link, sock = _emulator(tmp_path, "--camera-link", str(tmp_path / "cam.sock"),
                                "--duration", "20", "--fault", fault)
    run = _stabilize("--backend", "dynamixel", "--port", str(link), "--baud", "1000000",
                     "--camera-device", f"stream:{sock}", "--duration", "20",
                     "--predict", "none", "--json")
    summary = _stop(emu)
    assert run.returncode == 3 and run.stdout == ""
    assert run.stderr.strip().splitlines() == [f"stabilize: {reason}"]
    assert [s["torque"] for s in summary["servos"].values()] == [0, 0]
    assert summary["frames_sent"] > 10  # it ran before the fault
    if fault.startswith("overload"):
        assert summary["servos"]["2"]["hardware_error"] == 32


def test_missing_servo_and_bad_options_are_reported(tmp_path):
    emu, link, sock = _emulator(tmp_path, "--no-world", "--ids", "1,3", "--models", "mx64,mx28")
    run = _stabilize("--backend", "dynamixel", "--port", str(link), "--baud", "1000000",
                     "--camera-device", "stream:/nonexistent.sock")
    assert run.returncode == 2 and "no camera stream" in run.stderr
    session = tmp_path / "s"
    write_session(session, n=5)
    run = _stabilize("--backend", "dynamixel", "--port", str(link), "--baud", "1000000",
                     "--camera-device", str(session / "video.mkv"), "--calibration",
                     str(session / "session.json"))
    summary = _stop(emu)
    assert run.returncode == 3
    assert run.stderr.strip() == ("stabilize: stopped, torque off: servo 2 (extension): no "
                                  "reply (timeout) to ping after 4 tries")
    assert summary["servos"]["1"]["torque"] == 0
    run = _stabilize("--backend", "dynamixel", "--camera-device", "0")
    assert run.returncode == 2 and "needs --port" in run.stderr


@pytest.mark.slow
def test_emulated_arm_stabilizes_like_the_simulator(tmp_path):
    """10 s, same seed: mean |dx|, |dy| through the bus within 10 % of the in-process sim.
    (The 60 s acceptance figure comes from benchmarks/bus_vs_sim.py.)"""
    emu, link, sock = _emulator(tmp_path, "--camera-link", str(tmp_path / "cam.sock"),
                                "--duration", "10", "--seed", "3")
    common = ["--duration", "10", "--seed", "3", "--predict", "ar", "--json"]
    bus = _stabilize("--backend", "dynamixel", "--port", str(link), "--baud", "1000000",
                     "--camera-device", f"stream:{sock}", *common)
    summary = _stop(emu)
    sim = _stabilize("--backend", "sim", "--camera", "ideal", *common)
    assert bus.returncode == 0 and sim.returncode == 0, bus.stderr + sim.stderr
    b, s = json.loads(bus.stdout), json.loads(sim.stdout)
    assert b["frames"] == s["frames"] == 260
    for key in ("mean_abs_dx_cm", "mean_abs_dy_cm"):
        assert b[key] == pytest.approx(s[key], rel=0.10)
    assert b["bus"]["ticks"] == 260 and b["bus"]["median_ms"] < 20
    assert [v["torque"] for v in summary["servos"].values()] == [0, 0]
    assert all(v["rejected_goals"] == 0 for v in summary["servos"].values())


@pytest.mark.slow
def test_video_file_as_camera_records_a_session_that_evaluates_the_same(tmp_path):
    source = tmp_path / "source"
    write_session(source, n=60)
    emu, link, _ = _emulator(tmp_path, "--no-world")
    rec = tmp_path / "live"
    live = _stabilize("--backend", "dynamixel", "--port", str(link), "--baud", "1000000",
                      "--camera-device", str(source / "video.mkv"), "--calibration",
                      str(source / "session.json"), "--record", str(rec), "--predict", "none",
                      "--json")
    summary = _stop(emu)
    assert live.returncode == 0, live.stderr
    replay = _stabilize("--replay", str(rec), "--evaluate", "--json")
    assert replay.returncode == 0, replay.stderr
    a, b = json.loads(live.stdout), json.loads(replay.stdout)
    assert a["frames"] == b["frames"] == 60
    for key in ("mean_abs_dx_cm", "std_abs_dx_cm", "mean_abs_dy_cm", "std_abs_dy_cm"):
        assert a[key] == b[key]
    # The scene's end-effector wobbles 1 cm in x: mean |dx| = 2/pi cm over whole periods.
    assert 0.4 < a["mean_abs_dx_cm"] < 0.9 and a["mean_abs_dy_cm"] < 0.1
    assert (rec / "motors.csv").is_file() and json.loads(
        (rec / "session.json").read_text())["source"] == "camera"
    assert summary["servos"]["1"]["goal_writes"] >= 60
    assert [v["torque"] for v in summary["servos"].values()] == [0, 0]
    again = _stabilize("--backend", "dynamixel", "--port", str(link), "--camera-device",
                       str(source / "video.mkv"), "--calibration", str(source / "session.json"),
                       "--record", str(rec))
    assert again.returncode == 2 and "exists" in again.stderr


def _wait_for_open(proc: subprocess.Popen, link: Path, timeout_s: float = 90.0) -> None:
    """Return once proc holds the pty behind link open (it has imported and opened the bus)."""
    device = os.path.realpath(link)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            fds = os.listdir(f"/proc/{proc.pid}/fd")
            if any(os.path.realpath(f"/proc/{proc.pid}/fd/{fd}") == device for fd in fds):
                return
        except OSError:
            pass
        time.sleep(0.1)
    raise AssertionError(f"stabilize did not open {device} within {timeout_s} s")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_or_kill_of_stabilize_turns_torque_off(tmp_path, sig):
    emu, link, sock = _emulator(tmp_path, "--camera-link", str(tmp_path / "cam.sock"),
                                "--duration", "30")
    run = subprocess.Popen([PY, "-m", "stabilizer.app.stabilize_cli", "--backend", "dynamixel",
                            "--port", str(link), "--baud", "1000000", "--camera-device",
                            f"stream:{sock}", "--duration", "30", "--predict", "none"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           preexec_fn=default_sigint)
    _wait_for_open(run, link)  # imports take seconds on a loaded machine: wait for the port
    time.sleep(2.0)  # a few seconds of loop
    assert run.poll() is None
    run.send_signal(sig)
    _, err = run.communicate(timeout=20)
    summary = _stop(emu)
    assert run.returncode == 130 and err.strip().splitlines()[-1] == "stabilize: interrupted"
    assert summary["frames_sent"] > 10
    assert [s["torque"] for s in summary["servos"].values()] == [0, 0]
