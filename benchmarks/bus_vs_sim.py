"""Acceptance: the emulated arm stabilized through the Dynamixel bus vs the in-process simulator.

Starts `sim emulate` (pymunk world, servos on a pty, camera on a socket) in one process and
`stabilize --backend dynamixel` against it in another, then `stabilize --backend sim` with
the same seed; prints both Table-4 means, their ratio, the bus round trip per tick and the
emulator's torque state after the run.

    python benchmarks/bus_vs_sim.py --duration 60 --seed 0 [--predict ar] [--baud 1000000]
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--predict", default="ar")
    ap.add_argument("--baud", type=int, default=1_000_000)
    ap.add_argument("--camera", choices=["ideal", "render"], default="ideal")
    a = ap.parse_args()
    py = sys.executable
    with tempfile.TemporaryDirectory() as tmp:
        link, sock = Path(tmp) / "dxl", Path(tmp) / "cam.sock"
        emu = subprocess.Popen([py, "-m", "sim.emulator_cli", "--link", str(link),
                                "--camera-link", str(sock), "--duration", str(a.duration),
                                "--seed", str(a.seed), "--camera", a.camera, "--baud",
                                str(a.baud), "--json"], stdout=subprocess.PIPE, text=True)
        while not sock.exists():
            if emu.poll() is not None:
                print("emulator did not start", file=sys.stderr)
                return 3
            time.sleep(0.05)
        common = ["--duration", str(a.duration), "--seed", str(a.seed), "--predict", a.predict,
                  "--json"]
        bus = subprocess.run([py, "-m", "stabilizer.app.stabilize_cli", "--backend", "dynamixel",
                              "--port", str(link), "--baud", str(a.baud), "--camera-device",
                              f"stream:{sock}", *common], capture_output=True, text=True)
        emu.send_signal(signal.SIGTERM)  # the session is over (or never started)
        emu_out, _ = emu.communicate(timeout=60)
    if bus.returncode != 0:
        print(f"stabilize --backend dynamixel failed ({bus.returncode}): {bus.stderr.strip()}")
        return 3
    sim = subprocess.run([py, "-m", "stabilizer.app.stabilize_cli", "--backend", "sim", "--camera",
                          a.camera, *common], capture_output=True, text=True, check=True)
    b, s, e = json.loads(bus.stdout), json.loads(sim.stdout), json.loads(emu_out)
    print(f"{'':<22}{'mean |dx| cm':>14}{'mean |dy| cm':>14}{'frames':>8}")
    for name, r in (("dynamixel (emulated)", b), ("sim (in-process)", s)):
        print(f"{name:<22}{r['mean_abs_dx_cm']:>14.3f}{r['mean_abs_dy_cm']:>14.3f}"
              f"{r['frames']:>8d}")
    rx = b["mean_abs_dx_cm"] / s["mean_abs_dx_cm"]
    ry = b["mean_abs_dy_cm"] / s["mean_abs_dy_cm"]
    print(f"ratio bus/sim: dx {rx:.3f}, dy {ry:.3f} (acceptance: within 0.9..1.1)")
    bs = b["bus"]
    print(f"bus round trip per tick at {a.baud} baud: median {bs['median_ms']:.2f} ms, p95 "
          f"{bs['p95_ms']:.2f} ms, max {bs['max_ms']:.2f} ms, retries {bs['retries']}")
    print(f"emulator after exit: torque {[v['torque'] for v in e['servos'].values()]}, "
          f"rejected goals {[v['rejected_goals'] for v in e['servos'].values()]}, "
          f"truth mean |dx| {e['truth_mean_abs_dx_cm']:.3f} cm, |dy| "
          f"{e['truth_mean_abs_dy_cm']:.3f} cm")
    return 0 if 0.9 <= rx <= 1.1 and 0.9 <= ry <= 1.1 else 3


if __name__ == "__main__":
    sys.exit(main())
