"""`sim` needs no dynamixel-sdk: its commands run in a subprocess where the module is hidden
(`sys.modules['dynamixel_sdk'] = None` in a sitecustomize, so any import of it fails)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SIM = Path(sys.executable).parent / "sim"


@pytest.fixture
def no_sdk_env(tmp_path):
    shim = tmp_path / "shim"
    shim.mkdir()
    (shim / "sitecustomize.py").write_text("import sys\nsys.modules['dynamixel_sdk'] = None\n")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(shim), str(ROOT), env.get("PYTHONPATH", "")])
    return env


def _run(env, *args):
    return subprocess.run([str(SIM), *args], env=env, capture_output=True, text=True,
                          timeout=300)


def test_the_shim_hides_the_sdk(no_sdk_env):
    """Without this the other test could not fail: the hardware backend must not import."""
    proc = subprocess.run([sys.executable, "-c",
                           "from stabilizer.devices.dynamixel_bus import WaitingPortHandler"],
                          env=no_sdk_env, capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0 and "dynamixel_sdk" in proc.stderr


def test_sim_commands_without_the_sdk(no_sdk_env, tmp_path):
    for args in (["--help"], ["emulate", "--help"]):
        proc = _run(no_sdk_env, *args)
        assert proc.returncode == 0, proc.stderr
        assert "Usage: sim" in proc.stdout

    step_csv = tmp_path / "step.csv"
    proc = _run(no_sdk_env, "step", "--joint", "pan", "--duration", "2", "-o", str(step_csv),
                "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["rows"] == 100 and step_csv.exists()      # 2 s of the 50 Hz bus
    assert summary["final_y"] == pytest.approx(0.2, abs=2e-3)  # the 0.2 rad step settled

    session = tmp_path / "rec"
    proc = _run(no_sdk_env, "record", "-o", str(session), "--duration", "0.5", "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["frames"] == 13 and summary["faults"] == []  # 0.5 s at 26 Hz
    assert {"frames.csv", "motors.csv", "session.json"} <= {p.name for p in session.iterdir()}
