"""sysid on servo-like records (issue 10 acceptance): robustness, speed, delay-interval honesty.

Run from the project root:  python benchmarks/sysid_real_bench.py [--quick]
Records come from ``sysid.synth.servo_record`` (its docstring describes the generator).
Each figure is printed beside its target:

1. 50 seeds, slew limit active on the large steps: ``sysid --poles 3 --json`` (the CLI, end
   to end) returns a stable model in 50/50, each under 10 s.  The delay-free step
   characteristics are compared with the generating model's on the same generator with the
   slew limit not active (``slew_per_s=inf``, everything else as in 1: quantisation,
   jitter, 1 kHz, five up/down steps of two sizes): within 5 % for every characteristic
   (overshoot, a 0.49 % quantity, within 5 % relative or 0.05 percentage points).
2. Delay 95 % interval coverage over 100 records with AR(1) noise (rho 0.9 per sample,
   no slew, no quantisation) >= 90 %, beside the same figure with white noise; and on
   records of five identical 60-degree steps with the slew limit active (which the linear
   model lacks), the share of steps whose own interval contains the whole-record
   estimate >= 80 %.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import click
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sysid import IdentificationFailed, identify  # noqa: E402
from sysid.stepinfo import step_info  # noqa: E402
from sysid.synth import SERVO_DEN, SERVO_NUM, servo_record  # noqa: E402

DELAY_S = 0.010  # servo_record's default delay
KEYS = ("rise_time_s", "settling_time_s", "overshoot_pct", "peak_time_s", "bandwidth_hz")


def _write(path: Path, t, u, y) -> None:
    np.savetxt(path, np.c_[t, u, y], delimiter=",", header="t,u,y", comments="", fmt="%.9g")


def robustness(seeds: int) -> None:
    print(f"1. servo records (1 kHz +/-0.3 ms, 20 s, 5 up/down steps of 20/60 deg, "
          f"slew 120 deg/s, 1024 ticks/turn), {seeds} seeds, `sysid --poles 3 --json`")
    stable, times, fails = 0, [], []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(seeds):
            path = Path(tmp) / f"servo{seed}.csv"
            _write(path, *servo_record(seed))
            t0 = time.perf_counter()
            res = subprocess.run([sys.executable, "-m", "sysid.cli", str(path), "--poles", "3",
                                  "--json"], capture_output=True, text=True, cwd=ROOT)
            times.append(time.perf_counter() - t0)
            if res.returncode != 0:
                fails.append(f"seed {seed}: exit {res.returncode}: {res.stderr.strip()}")
                continue
            d = json.loads(res.stdout)
            stable += all(p[0] < 0 for p in d["poles"])
    times = np.array(times)
    print(f"   stable model: {stable}/{seeds}   (target {seeds}/{seeds})")
    print(f"   time per record (CLI end to end): median {np.median(times):.2f} s, max "
          f"{times.max():.2f} s   (target < 10 s each); under 10 s: "
          f"{np.sum(times < 10)}/{seeds}")
    for f in fails:
        print(f"   failure: {f}")
    truth = step_info(SERVO_NUM, SERVO_DEN)
    errs = {k: [] for k in KEYS}
    ok = 0
    for seed in range(seeds):
        t, u, y = servo_record(seed, slew_per_s=np.inf)
        try:
            si = identify(t, u, y, n_poles=3).step_info
        except IdentificationFailed as exc:
            print(f"   no-slew seed {seed}: failed: {exc}")
            continue
        good = True
        for k in KEYS:
            a, b = getattr(si, k), getattr(truth, k)
            if a is None or b is None:
                good &= a is None and b is None
                continue
            rel = abs(a - b) / abs(b)
            errs[k].append(rel)
            good &= rel <= 0.05 or (k == "overshoot_pct" and abs(a - b) <= 0.05)
        ok += good
    print(f"   slew limit not active (slew inf): all characteristics within 5 % in {ok}/{seeds}"
          f"   (target {seeds}/{seeds}); max relative error per characteristic:")
    for k in KEYS:
        v = np.array(errs[k]) if errs[k] else np.array([np.nan])
        print(f"     {k:16} truth {getattr(truth, k):8.4f}  max {100 * v.max():6.2f} %  "
              f"median {100 * np.median(v):6.2f} %")


def _covers(seeds: int, rho: float) -> tuple[int, int, list[float]]:
    hits, n, widths = 0, 0, []
    for seed in range(seeds):
        t, u, y = servo_record(1000 + seed, slew_per_s=np.inf, quantum=0.0, noise_std=0.5,
                               ar_rho=rho)
        n += 1
        try:
            m = identify(t, u, y, n_poles=3)
        except IdentificationFailed:
            continue
        lo, hi = m.delay_ci_s
        hits += lo <= DELAY_S <= hi
        widths.append(hi - lo)
    return hits, n, widths


def coverage(seeds: int, step_seeds: int) -> None:
    print(f"\n2. delay 95 % interval, {seeds} records each (no slew, no quantisation, "
          "0.5 deg noise, true delay 10 ms)")
    for rho, label in ((0.9, "AR(1) rho 0.9"), (0.0, "white")):
        hits, n, widths = _covers(seeds, rho)
        target = "   (target >= 90 %)" if rho else "   (for comparison)"
        print(f"   {label:14}: covers the truth in {hits}/{n} = {100 * hits / n:.0f} %, "
              f"median width {1e3 * np.median(widths):.2f} ms{target}")
    inside, total = 0, 0
    for seed in range(step_seeds):
        t, u, y = servo_record(2000 + seed, sizes=(60.0,))
        whole = identify(t, u, y, n_poles=3).delay_s
        slot = t[-1] / 5.5
        for i in range(5):
            sel = (t >= (i + 0.25) * slot) & (t < (i + 1.25) * slot)
            total += 1
            try:
                m = identify(t[sel], u[sel], y[sel], n_poles=3)
            except IdentificationFailed:
                continue
            inside += m.delay_ci_s[0] <= whole <= m.delay_ci_s[1]
    print(f"   five identical 60 deg steps, slew 120 deg/s not in the model, {step_seeds} "
          f"records: per-step interval contains the whole-record estimate for {inside}/"
          f"{total} = {100 * inside / total:.0f} % of steps   (target >= 80 %)")


@click.command()
@click.option("--quick", is_flag=True, help="Few seeds (development).")
@click.option("--part", type=click.Choice(["all", "1", "2"]), default="all", show_default=True)
@click.option("--coverage-runs", type=int, default=100, show_default=True)
@click.option("--step-records", type=int, default=10, show_default=True)
def main(quick: bool, part: str, coverage_runs: int, step_records: int) -> None:
    """Print the issue-10 sysid acceptance figures."""
    if part in ("all", "1"):
        robustness(5 if quick else 50)
    if part in ("all", "2"):
        coverage(10 if quick else coverage_runs, 2 if quick else step_records)


if __name__ == "__main__":
    main()
