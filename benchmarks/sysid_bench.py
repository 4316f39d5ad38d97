"""sysid benchmark: Rao–Garnier Monte Carlo, CONTSID delay demos, fit times (seeded).

Run from the project root:  python benchmarks/sysid_bench.py [--runs 100] [--quick]
Prints the Monte Carlo table beside docs/reference.md §5, the two CONTSID delay demos and
median fit times for 600- and 7161-sample records (library call and the CLI end to end).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import click
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from predict.paper import PAPER_RATE_HZ  # noqa: E402
from sysid import (  # noqa: E402
    DelaySearch,
    IdentificationFailed,
    IdentifyOptions,
    ModelStructure,
    identify,
)
from sysid.paper import DOF1_DEN, DOF3_DEN, TAU_D_S  # noqa: E402
from sysid.srivc import StopRule, srivc  # noqa: E402
from sysid.synth import (  # noqa: E402
    RAO_GARNIER_DEN,
    RAO_GARNIER_NUM,
    Sensor,
    prbs,
    step_record,
    zoh_response,
)

NAMES = ["a1", "a2", "a3", "a4", "b0", "b1"]
TRUE = np.r_[RAO_GARNIER_DEN[1:], RAO_GARNIER_NUM]
REF = {  # docs/reference.md §5: mean, std at 10 dB and 0 dB
    10: ([5.0035, 408.04, 416.15, 1598.95, -6402.7, 1621.7], [0.062, 1.21, 4.13, 9.45, 44.7, 76.2]),
    0: ([5.010, 408.15, 416.56, 1597.1, -6409, 1667], [0.196, 3.84, 13.1, 29.7, 142, 240]),
}


def rao_garnier(runs: int) -> None:
    u = prbs(10, 7)
    ts = 0.01
    t = np.arange(u.size) * ts
    x = zoh_response(RAO_GARNIER_NUM, RAO_GARNIER_DEN, u, ts)
    print(f"Rao–Garnier Monte Carlo ({runs} runs, 7161 samples, PRBS 10 stages hold 7, "
          "SRIVC tol 1e-6)")
    for snr in (10, 0):
        sigma = np.sqrt(x.var() / 10 ** (snr / 10))
        est, its, conv = [], [], 0
        for seed in range(runs):
            e = np.random.default_rng(1000 * snr + seed).standard_normal(x.size) * sigma
            r = srivc(t, u, x + e, 4, 1, stop=StopRule(tol=1e-6))
            est.append(np.r_[r.den[1:], r.num])
            its.append(r.iterations)
            conv += r.converged
        est = np.array(est)
        mean, std = est.mean(0), est.std(0, ddof=1)
        rmean, rstd = REF[snr]
        print(f"\n  SNR {snr} dB: converged {conv}/{runs}, iterations max {max(its)}, "
              f"median {int(np.median(its))}")
        print(f"  {'par':4} {'true':>8} | {'mean':>10} {'std':>8} | {'ref mean':>10} {'ref std':>8}"
              f" | {'|bias|/std':>10} {'std/ref':>8}")
        for i, name in enumerate(NAMES):
            print(f"  {name:4} {TRUE[i]:8g} | {mean[i]:10.4f} {std[i]:8.3f} | {rmean[i]:10g} "
                  f"{rstd[i]:8g} | {abs(mean[i] - TRUE[i]) / std[i]:10.3f} "
                  f"{std[i] / rstd[i]:8.3f}")


def contsid_demos(runs: int) -> None:
    print("\nCONTSID delay demos (Ts = 0.1 s, SNR 15 dB, true delay 8 s, grid 40 over "
          "[0, 20] s + Gauss–Newton)")
    demos = [("12 e^-8s/(s^2+4s+4), PRBS(8, 20)", [12.0], [1.0, 4.0, 4.0], 20),
             ("(-4s+0.5) e^-8s/(s^2+s+4), PRBS(8, 5)", [-4.0, 0.5], [1.0, 1.0, 4.0], 5)]
    for label, num, den, hold in demos:
        u = prbs(8, hold)
        t = np.arange(u.size) * 0.1
        x = zoh_response(num, den, u, 0.1, delay_samples=80)
        sigma = np.sqrt(x.var() / 10**1.5)
        taus, covered, times = [], 0, []
        for seed in range(runs):
            y = x + np.random.default_rng(seed).standard_normal(x.size) * sigma
            t0 = time.perf_counter()
            m = identify(t, u, y, ModelStructure(n_poles=2, n_zeros=len(num) - 1),
                         delay=DelaySearch(max_delay_s=20.0),
                         options=IdentifyOptions(subtract_rest=False))
            times.append(time.perf_counter() - t0)
            taus.append(m.delay_s)
            covered += m.delay_ci_s[0] <= 8.0 <= m.delay_ci_s[1]
        taus = np.array(taus)
        print(f"  {label}: {u.size} samples, {runs} runs: delay mean {taus.mean():.4f} s, "
              f"max |error| {np.max(np.abs(taus - 8.0)):.4f} s, 95 % CI covers 8 s in "
              f"{covered}/{runs}, last model num {np.round(m.num, 3)} den {np.round(m.den, 3)}, "
              f"median time {np.median(times):.2f} s")


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def fit_times(repeats: int) -> None:
    print(f"\nFit times (median of {repeats}; wall clock on this shared machine)")
    records = {}
    for n in (600, 7161):
        duration = (n - 1) / 200.0
        steps = tuple((s, lvl) for s, lvl in zip(np.arange(0.5, duration, 3.0),
                                                 np.tile([1.0, 0.0], 100), strict=False))
        records[n] = step_record(DOF3_DEN, Sensor(rate_hz=200, noise_std=0.005),
                                 duration_s=duration, steps=steps, delay_s=TAU_D_S, seed=1)
    u = prbs(10, 7)
    t_rg = np.arange(u.size) * 0.01
    y_rg = zoh_response(RAO_GARNIER_NUM, RAO_GARNIER_DEN, u, 0.01)
    y_rg = y_rg + np.random.default_rng(3).standard_normal(u.size) * np.sqrt(y_rg.var() / 10)
    rows = []
    for n, (t, uu, y) in records.items():
        rows.append((f"identify, delay auto, {n} samples (DoF-3 steps, 200 Hz)",
                     _median_time(lambda t=t, uu=uu, y=y: identify(t, uu, y), repeats)))
    rows.append(("srivc, known delay, 7161 samples (Rao–Garnier 10 dB)",
                 _median_time(lambda: srivc(t_rg, u, y_rg, 4, 1), repeats)))
    with tempfile.TemporaryDirectory() as tmp:
        for n, (t, uu, y) in records.items():
            path = Path(tmp) / f"step{n}.csv"
            np.savetxt(path, np.c_[t, uu, y], delimiter=",", header="t,u,y", comments="")
            cmd = [sys.executable, "-m", "sysid.cli", str(path), "--json"]

            def cli(cmd=cmd):
                subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)

            rows.append((f"CLI `sysid step.csv --json` end to end, {n} samples",
                         _median_time(cli, repeats)))
    start = [sys.executable, "-c", "import sysid.cli"]
    rows.append(("startup only: `python -c 'import sysid.cli'` (numpy, click)",
                 _median_time(lambda: subprocess.run(start, check=True, cwd=ROOT), repeats)))
    for label, sec in rows:
        print(f"  {label:62} {sec:7.3f} s")
    print(f"  ratio 7161/600 samples (identify): {rows[1][1] / rows[0][1]:.2f}; "
          f"7161-sample identify vs the 2 s target: {rows[1][1] / 2.0:.2f}; "
          f"7161-sample CLI vs the 2 s target: {rows[4][1] / 2.0:.2f}")


def acceptance(runs: int) -> None:
    """The delay acceptance figures on seeded simulated records (same as the tests)."""
    print(f"\nDelay acceptance ({runs} seeded runs each)")
    cases = (("DoF-1", DOF1_DEN, 0.2, 0.0213), ("DoF-3", DOF3_DEN, 1.0, TAU_D_S))
    for name, den, step, tau in cases:
        err = []
        for seed in range(runs):
            t, u, y = step_record(den, Sensor(rate_hz=200, noise_std=0.005 * step), duration_s=4.0,
                                  steps=((0.5, step), (2.5, 0.0)), delay_s=tau, seed=seed)
            err.append(identify(t, u, y).delay_s - tau)
        err = np.abs(err)
        print(f"  encoder 200 Hz, 0.5 % noise, {name}, tau {1e3 * tau:.2f} ms: |error| < 2 ms in "
              f"{np.sum(err < 0.002)}/{runs}, median |error| {1e3 * np.median(err):.3f} ms, "
              f"max {1e3 * err.max():.3f} ms")
    t, u, y = step_record(DOF3_DEN, Sensor(rate_hz=200, noise_std=0.005), duration_s=4.0, seed=100)
    enc = identify(t, u, y, delay=None)
    fixed, horizons, covered, fails, free_err, widths = [], [], 0, [], [], []
    for seed in range(runs):
        t, u, y = step_record(DOF3_DEN,
                              Sensor(rate_hz=PAPER_RATE_HZ, jitter_s=0.004, noise_std=0.02),
                              duration_s=3.0, steps=((0.5, 1.0),), delay_s=TAU_D_S, seed=seed)
        m = identify(t, u, y, dynamics=enc, camera_rate_hz=PAPER_RATE_HZ)
        fixed.append(m.delay_s - TAU_D_S)
        horizons.append(m.horizon_steps)
        try:
            mf = identify(t, u, y, camera_rate_hz=PAPER_RATE_HZ)
        except IdentificationFailed as exc:
            fails.append(str(exc))
            continue
        covered += mf.delay_ci_s[0] <= TAU_D_S <= mf.delay_ci_s[1]
        free_err.append(mf.delay_s - TAU_D_S)
        widths.append(mf.delay_ci_s[1] - mf.delay_ci_s[0])
    fixed = np.array(fixed)
    print(f"  camera {PAPER_RATE_HZ:g} Hz +/-4 ms jitter, 2 % noise, one step, --dynamics from "
          f"encoder: |error| < 6 ms in {np.sum(np.abs(fixed) < 0.006)}/{runs}, mean error "
          f"{1e3 * fixed.mean():+.2f} ms, std {1e3 * fixed.std():.2f} ms; horizon_steps 2 in "
          f"{horizons.count(2)}/{runs}, 3 in {horizons.count(3)}/{runs}")
    print(f"  same records, dynamics free: 95 % interval covers the truth in {covered}/{runs} "
          f"(failures counted as misses), {len(fails)} reported failures (exit 3), median "
          f"width {1e3 * np.median(widths):.1f} ms, "
          f"delay error std {1e3 * np.std(free_err):.1f} ms")
    for f in fails:
        print(f"    failure: {f}")


@click.command()
@click.option("--runs", default=100, show_default=True, help="Rao–Garnier Monte Carlo runs.")
@click.option("--demo-runs", default=10, show_default=True, help="Seeds per CONTSID demo.")
@click.option("--repeats", default=5, show_default=True, help="Repeats per timing.")
@click.option("--acceptance-runs", default=50, show_default=True,
              help="Seeded runs per delay acceptance figure (0 to skip).")
def main(runs: int, demo_runs: int, repeats: int, acceptance_runs: int) -> None:
    """Print the sysid accuracy and speed figures."""
    rao_garnier(runs)
    contsid_demos(demo_runs)
    fit_times(repeats)
    if acceptance_runs:
        acceptance(acceptance_runs)


if __name__ == "__main__":
    main()
