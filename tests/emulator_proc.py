"""Start `sim emulate` in a subprocess and wait until it serves (shared by the bus tests).

A fresh virtual environment compiles every module on first import, so a cold start on a
loaded CI machine can take many seconds: wait for the link itself, not a fixed time."""

import subprocess
import sys
import time


def start_emulator(link, *args, wait_for=(), timeout_s: float = 90.0) -> subprocess.Popen:
    """`sim emulate --link LINK ARGS...`, returned once LINK (and every path in wait_for)
    exists; fails with the emulator's stderr if it exits or does not start in time."""
    proc = subprocess.Popen([sys.executable, "-m", "sim.emulator_cli", "--link", str(link),
                             *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        if link.is_symlink() and all(p.exists() for p in wait_for):
            return proc
        time.sleep(0.02)
    proc.kill()
    raise AssertionError(f"emulator did not start: {proc.communicate()[1].strip()}")
