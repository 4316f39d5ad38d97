"""sysid on servo-like records, its acceptance figures: robustness, speed, delay-interval honesty.

Run from the project root:  python benchmarks/sysid_real_bench.py [--quick] [--part 1|2|3]
Records come from ``sysid.synth.servo_record`` (its docstring describes the generator).
Each figure is printed beside its target with PASS/FAIL:

1. 50 seeds, slew limit active on the large steps: ``sysid --poles 3 --json`` (the CLI, end
   to end, one process per record) returns a stable model in 50/50, each under 10 s wall;
   CPU per record (user + sys of the child) <= 4 s.  The delay-free step characteristics
   are compared with the generating model's on the same generator with the slew limit not
   active (``slew_per_s=inf``, everything else as in 1: quantisation, jitter, 1 kHz, five
   up/down steps of two sizes): within 5 % relative for every characteristic.  The MX-28
   loop's overshoot is 0.49 % (0.1-0.3 degrees on these steps, under one 0.35-degree
   quantum), so its relative error is also shown under the absolute rule "or within 0.05
   percentage points", and the DoF-1 generator (MX-64 pan, 10.8 % overshoot) is run too.
2. Delay 95 % interval coverage over 100 records with AR(1) noise (rho 0.9 per sample,
   no slew, no quantisation) >= 90 %, beside the same figure with white noise on the same
   100 records' design; and on records of five identical 60-degree steps with the slew
   limit active (which the linear model lacks), the share of steps whose own interval
   contains the whole-record estimate >= 80 %.
3. Fit time against record length (2-160 s at 1 kHz, one up/down pulse per 4 s): CPU of
   ``identify`` in process; it must grow at most linearly (CPU per record second at the
   longest record <= 1.2 x that at the shortest, and at each step up in length).  The short
   records (2 and 5 s, too short to decimate) are fitted on a regular-grid resampling; on
   10 seeds (3 with --quick) their delay spread (std over seeds) and misfit (1 - NRMSE
   fit) must be within 10 % of the exact irregular-grid fit's (``resample=False``).

CPU figures are the portable ones on a loaded machine; wall times are printed beside them.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import click
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sysid import IdentificationFailed, IdentifyOptions, ModelStructure, identify  # noqa: E402
from sysid.paper import DOF1_DEN  # noqa: E402
from sysid.stepinfo import step_info  # noqa: E402
from sysid.synth import SERVO_DEN, SERVO_NUM, SERVO_SENSOR, ServoPlant, servo_record  # noqa: E402

DELAY_S = 0.010  # servo_record's default delay
KEYS = ("rise_time_s", "settling_time_s", "overshoot_pct", "peak_time_s", "bandwidth_hz")
MAX_WALL_S = 10.0
MAX_CPU_S = 4.0
OVERSHOOT_ABS_PP = 0.05


def _verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def _write(path: Path, t, u, y) -> None:
    np.savetxt(path, np.c_[t, u, y], delimiter=",", header="t,u,y", comments="", fmt="%.9g")


def _child_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def robustness(seeds: int) -> None:
    print(f"1. servo records (1 kHz +/-0.3 ms, 20 s, 5 up/down steps of 20/60 deg, "
          f"slew 120 deg/s, 1024 ticks/turn), {seeds} seeds, `sysid --poles 3 --json`")
    stable, walls, cpus, fails = 0, [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(seeds):
            path = Path(tmp) / f"servo{seed}.csv"
            _write(path, *servo_record(seed))
            t0, c0 = time.perf_counter(), _child_cpu_s()
            res = subprocess.run([sys.executable, "-m", "sysid.cli", str(path), "--poles", "3",
                                  "--json"], capture_output=True, text=True, cwd=ROOT)
            walls.append(time.perf_counter() - t0)
            cpus.append(_child_cpu_s() - c0)
            if res.returncode != 0:
                fails.append(f"seed {seed}: exit {res.returncode}: {res.stderr.strip()}")
                continue
            d = json.loads(res.stdout)
            stable += all(p[0] < 0 for p in d["poles"])
    walls, cpus = np.array(walls), np.array(cpus)
    print(f"   stable model: {stable}/{seeds}   (target {seeds}/{seeds}) "
          f"{_verdict(stable == seeds)}")
    print(f"   wall per record (CLI end to end): median {np.median(walls):.2f} s, max "
          f"{walls.max():.2f} s; under {MAX_WALL_S:g} s: {np.sum(walls < MAX_WALL_S)}/{seeds}"
          f"   (target all) {_verdict(bool(np.all(walls < MAX_WALL_S)))}")
    print(f"   CPU per record (user+sys): median {np.median(cpus):.2f} s, max {cpus.max():.2f} s"
          f"   (target <= {MAX_CPU_S:g} s each) {_verdict(bool(np.all(cpus <= MAX_CPU_S)))}")
    for f in fails:
        print(f"   failure: {f}")
    _characteristics(seeds, "MX-28 loop (the generator of 1, paper Table 2 DoF 3)", SERVO_NUM,
                     SERVO_DEN, absolute_overshoot=True)
    den1 = np.array(DOF1_DEN)
    _characteristics(seeds, "MX-64 loop (paper Table 2 DoF 1, pan)", den1[-1:], den1,
                     absolute_overshoot=False)


def _characteristics(seeds: int, title: str, num, den, absolute_overshoot: bool) -> None:
    """Step characteristics of ``identify`` on no-slew records against the generating model."""
    truth = step_info(num, den)
    errs = {k: [] for k in KEYS}
    strict = loose = 0
    cpu = []
    for seed in range(seeds):
        t, u, y = servo_record(seed, servo=ServoPlant(num=num, den=den, slew_deg_per_s=np.inf))
        c0 = time.process_time()
        try:
            si = identify(t, u, y, ModelStructure(n_poles=3)).step_info
        except IdentificationFailed as exc:
            print(f"   no-slew seed {seed}: failed: {exc}")
            continue
        finally:
            cpu.append(time.process_time() - c0)
        good_strict = good_loose = True
        for k in KEYS:
            a, b = getattr(si, k), getattr(truth, k)
            if a is None or b is None:
                same = a is None and b is None
                good_strict &= same
                good_loose &= same
                continue
            rel = abs(a - b) / abs(b)
            errs[k].append((a - b) / abs(b))
            good_strict &= rel <= 0.05
            good_loose &= rel <= 0.05 or (k == "overshoot_pct" and abs(a - b) <= OVERSHOOT_ABS_PP)
        strict += good_strict
        loose += good_loose
    print(f"   {title}, slew limit not active, {seeds} seeds (CPU median "
          f"{np.median(cpu):.2f} s per fit):")
    print(f"     every characteristic within 5 % relative: {strict}/{seeds}   "
          f"(target {seeds}/{seeds}) {_verdict(strict == seeds)}")
    if absolute_overshoot:
        print(f"     same, overshoot within 5 % or {OVERSHOOT_ABS_PP} percentage points: "
              f"{loose}/{seeds}   (the weaker rule) {_verdict(loose == seeds)}")
    for k in KEYS:
        v = np.array(errs[k]) if errs[k] else np.array([np.nan])
        inside = int(np.sum(np.abs(v) <= 0.05))
        print(f"     {k:16} truth {getattr(truth, k):8.4f}  within 5 %: {inside}/{v.size}  "
              f"max |err| {100 * np.abs(v).max():6.2f} %  mean err {100 * np.mean(v):+6.2f} %")


def _covers(seeds: int, rho: float) -> tuple[int, int, list[float]]:
    hits, n, widths = 0, 0, []
    for seed in range(seeds):
        t, u, y = servo_record(1000 + seed, servo=ServoPlant(slew_deg_per_s=np.inf),
                               sensor=replace(SERVO_SENSOR, noise_std=0.5, quantum=0.0, ar_rho=rho))
        n += 1
        try:
            m = identify(t, u, y, ModelStructure(n_poles=3))
        except IdentificationFailed:
            continue
        lo, hi = m.delay_ci_s
        hits += lo <= DELAY_S <= hi
        widths.append(hi - lo)
    return hits, n, widths


def coverage(seeds: int, step_seeds: int) -> None:
    print(f"\n2. delay 95 % interval, {seeds} records each (no slew, no quantisation, "
          "0.5 deg noise, true delay 10 ms)")
    c0 = time.process_time()
    for rho, label in ((0.9, "AR(1) rho 0.9"), (0.0, "white")):
        hits, n, widths = _covers(seeds, rho)
        pct = 100 * hits / n
        target = (f"   (target >= 90 %) {_verdict(pct >= 90)}" if rho
                  else "   (for comparison; nominal 95 %)")
        print(f"   {label:14}: covers the truth in {hits}/{n} = {pct:.0f} %, "
              f"median width {1e3 * np.median(widths):.2f} ms{target}")
    inside, total = 0, 0
    for seed in range(step_seeds):
        t, u, y = servo_record(2000 + seed, sizes_deg=(60.0,))
        whole = identify(t, u, y, ModelStructure(n_poles=3)).delay_s
        slot = t[-1] / 5.5
        for i in range(5):
            sel = (t >= (i + 0.25) * slot) & (t < (i + 1.25) * slot)
            total += 1
            try:
                m = identify(t[sel], u[sel], y[sel], ModelStructure(n_poles=3))
            except IdentificationFailed:
                continue
            inside += m.delay_ci_s[0] <= whole <= m.delay_ci_s[1]
    pct = 100 * inside / total
    print(f"   five identical 60 deg steps, slew 120 deg/s not in the model, {step_seeds} "
          f"records: per-step interval contains the whole-record estimate for {inside}/"
          f"{total} = {pct:.0f} % of steps   (target >= 80 %) {_verdict(pct >= 80)}")
    print(f"   (part 2: {time.process_time() - c0:.0f} s CPU)")


def _short_accuracy(durations: tuple[float, ...], seeds: int) -> None:
    """Delay spread and fit of the regular-grid resampling against the exact irregular path."""
    print(f"   accuracy on the short records ({seeds} seeds each): resampled onto the regular "
          "grid vs the exact per-interval discretisation (identify(resample=False))")
    for dur in durations:
        got = {True: ([], [], []), False: ([], [], [])}
        for seed in range(seeds):
            t, u, y = servo_record(3000 + seed, duration_s=dur, n_steps=max(1, round(dur / 4)))
            for resample, (delays, fits, cpu) in got.items():
                c0 = time.process_time()
                try:
                    m = identify(t, u, y, ModelStructure(n_poles=3),
                                 options=IdentifyOptions(resample=resample))
                except IdentificationFailed as exc:
                    print(f"   {dur:g} s seed {seed} resample={resample}: failed: {exc}")
                    continue
                finally:
                    cpu.append(time.process_time() - c0)
                delays.append(m.delay_s)
                fits.append(m.fit_nrmse)
        (d_new, f_new, c_new), (d_old, f_old, c_old) = got[True], got[False]
        spread = np.std(d_new) / np.std(d_old)
        misfit = (1 - np.mean(f_new)) / (1 - np.mean(f_old))
        shift = abs(np.mean(d_new) - np.mean(d_old)) / np.std(d_old)
        paired = (np.sqrt(np.mean((np.array(d_new) - np.array(d_old)) ** 2)) / np.std(d_old)
                  if len(d_new) == len(d_old) else np.nan)
        ok = len(d_new) == len(d_old) == seeds and spread <= 1.1 and misfit <= 1.1
        print(f"   {dur:5.0f} s: delay mean {1e3 * np.mean(d_new):.2f} vs "
              f"{1e3 * np.mean(d_old):.2f} ms (shift {shift:.2f} std), "
              f"std {1e3 * np.std(d_new):.3f} vs "
              f"{1e3 * np.std(d_old):.3f} ms (ratio {spread:.2f}; same-seed RMS difference "
              f"{paired:.2f} std), 1 - fit {1 - np.mean(f_new):.4f}"
              f" vs {1 - np.mean(f_old):.4f} (ratio {misfit:.2f}), CPU median "
              f"{np.median(c_new):.2f} vs {np.median(c_old):.2f} s   (target: both ratios <= 1.1)"
              f" {_verdict(ok)}")


def scaling(durations: tuple[float, ...], seeds: int, accuracy_seeds: int) -> None:
    print(f"\n3. fit time against record length (1 kHz, one pulse per 4 s, slew and "
          f"quantisation as in 1), CPU of identify() in process, median of {seeds} seeds")
    per_s = []
    for dur in durations:
        cpu, wall = [], []
        for seed in range(seeds):
            t, u, y = servo_record(3000 + seed, duration_s=dur, n_steps=max(1, round(dur / 4)))
            c0, w0 = time.process_time(), time.perf_counter()
            try:
                m = identify(t, u, y, ModelStructure(n_poles=3))
            except IdentificationFailed as exc:
                print(f"   {dur:g} s seed {seed}: failed: {exc}")
            cpu.append(time.process_time() - c0)
            wall.append(time.perf_counter() - w0)
        med = float(np.median(cpu))
        per_s.append(med / dur)
        print(f"   {dur:5.0f} s, {t.size:6d} samples: CPU {med:5.2f} s  "
              f"({1e3 * med / dur:5.1f} ms per record second; wall {np.median(wall):5.2f} s; "
              f"bins of {m.decimation} samples)")
    ratio = per_s[-1] / per_s[0]
    print(f"   CPU per record second, longest / shortest: {ratio:.2f}   (target <= 1.2: at most "
          f"linear growth) {_verdict(ratio <= 1.2)}")
    doubling = [b / a for a, b in zip(per_s[:-1], per_s[1:], strict=True)]
    print("   CPU per record second, each step up in length: "
          + " ".join(f"{r:.2f}" for r in doubling)
          + f"   (<= 1.2 each: a longer record costs at most proportionally more, with 20 % "
          f"margin) {_verdict(max(doubling) <= 1.2)}")
    _short_accuracy(tuple(d for d in durations if d <= 5.0), accuracy_seeds)


@click.command()
@click.option("--quick", is_flag=True, help="Few seeds (development).")
@click.option("--part", type=click.Choice(["all", "1", "2", "3"]), default="all",
              show_default=True)
@click.option("--coverage-runs", type=int, default=100, show_default=True)
@click.option("--step-records", type=int, default=10, show_default=True)
def main(quick: bool, part: str, coverage_runs: int, step_records: int) -> None:
    """Print the sysid acceptance figures on servo-like records."""
    t0, c0 = time.perf_counter(), time.process_time()
    if part in ("all", "1"):
        robustness(5 if quick else 50)
    if part in ("all", "2"):
        coverage(10 if quick else coverage_runs, 2 if quick else step_records)
    if part in ("all", "3"):
        scaling((2.0, 5.0, 10.0, 20.0, 40.0, 80.0, 160.0), 1 if quick else 3, 3 if quick else 10)
    print(f"\n(total {time.perf_counter() - t0:.0f} s wall, {time.process_time() - c0:.0f} s "
          f"CPU in process, {_child_cpu_s():.0f} s CPU in CLI children)")


if __name__ == "__main__":
    main()
