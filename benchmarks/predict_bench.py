"""Benchmark of the `predict` subsystem; prints figures and ratios measured in one run.

1. Simulation study on the paper's Table 3 AR(11) models (3604 train / 1050 validation per
   seed): BIC-selected orders, coefficient errors (against the asymptotic standard errors),
   each method's 2-step MAE beside the true model's and the theoretical optimum.
2. Real Vicon elbow recordings (../shared/data/motion), resampled to 26 Hz, leave one
   recording out: each method's 2-step MAE and reduction against hold, pooled over the arm
   raises (ABD*, FLX*) and over the shrugs (SHRUG*), and the method chosen per fold.
3. update + predict(2) time per tick (median of single ticks), p = 11.

    /work/venv/bin/python benchmarks/predict_bench.py [--seeds 100] [--heavy-seeds 20]
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import click
import numpy as np
from statsmodels.tsa.arima_process import ArmaProcess
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from predict.analysis import leave_one_out, validate  # noqa: E402
from predict.ar import fit_ar  # noqa: E402
from predict.base import PREDICTORS, make_predictor  # noqa: E402
from predict.io import read_motion, resample  # noqa: E402
from predict.paper import N_TRAIN, N_VALIDATION, PAPER_RATE_HZ, TABLE3, simulate_table3  # noqa
from predict.predictors import LinearPredictor  # noqa: E402
from predict.stream import dot  # noqa: E402

HEAVY = ("kalman-cv", "kalman-ca", "ar-rls")  # seconds to fit: run on fewer seeds
MOTION = Path(__file__).resolve().parents[2] / "shared" / "data" / "motion" / "vicon_arm"
K = 2


def theory(ax: str) -> dict:
    """Asymptotic SE of AR(11) estimates (sigma^2 Gamma^-1 / N) and the optimal 2-step error."""
    a = np.asarray(TABLE3[ax]["coefs"])
    s2 = TABLE3[ax]["sigma2"]
    acov = ArmaProcess(np.r_[1, -a], [1]).acovf(len(a) + 1) * s2
    G = np.array([[acov[abs(i - j)] for j in range(len(a))] for i in range(len(a))])
    se = np.sqrt(np.diag(s2 * np.linalg.inv(G) / N_TRAIN))
    rmse = np.sqrt(s2 * (1 + a[0] ** 2))
    return {"se": se, "rmse_cm": 100 * rmse, "mae_cm": 100 * rmse * np.sqrt(2 / np.pi)}


def simulation(seeds: int, heavy_seeds: int, bar: bool) -> None:
    n = N_TRAIN + N_VALIDATION
    t = np.arange(n) / PAPER_RATE_HZ
    orders = {"x": [], "y": []}
    cerr = {"x": [], "y": []}
    mae: dict[str, list] = {m: [] for m in ("true", *PREDICTORS)}
    true_on_heavy = []
    true = LinearPredictor.from_coefs(TABLE3["x"]["coefs"], TABLE3["y"]["coefs"], PAPER_RATE_HZ)
    for seed in tqdm(range(seeds), desc="simulation", disable=not bar, file=sys.stderr):
        xy = simulate_table3(n, seed)
        train = xy[:N_TRAIN]
        vt = validate(true, t, xy, K, N_TRAIN)
        mae["true"].append((vt["mae_x_cm"], vt["mae_y_cm"]))
        if seed < heavy_seeds:
            true_on_heavy.append((vt["mae_x_cm"], vt["mae_y_cm"]))
        for m in PREDICTORS:
            if m in HEAVY and seed >= heavy_seeds:
                continue
            p = make_predictor(m, horizon=K).fit(train, PAPER_RATE_HZ)
            v = validate(p, t, xy, K, N_TRAIN)
            assert v["finite"], (m, seed)
            mae[m].append((v["mae_x_cm"], v["mae_y_cm"]))
            if m == "ar":
                for ax in "xy":
                    orders[ax].append(p.fits[ax].order)
        for i, ax in enumerate("xy"):
            f = fit_ar(train[:, i], 11, "yw", order=11)
            cerr[ax].append(f.coefs - np.asarray(TABLE3[ax]["coefs"]))

    print(f"== 1. Simulated Table-3 AR(11), {N_TRAIN} train / {N_VALIDATION} validation, "
          f"{seeds} seeds ({heavy_seeds} for {', '.join(HEAVY)})")
    for ax in "xy":
        o = np.asarray(orders[ax])
        hist = ", ".join(f"p={p}: {np.mean(o == p) * 100:.0f}%" for p in np.unique(o))
        print(f"  BIC order {ax}: {hist}; in 9..13: {np.mean((o >= 9) & (o <= 13)) * 100:.0f}%")
    print("  Yule-Walker AR(11) coefficient errors (fitted - Table 3):")
    for ax in "xy":
        e = np.asarray(cerr[ax])
        th = theory(ax)
        print(f"    {ax}: |mean error| max {np.abs(e.mean(0)).max():.4f}; Monte Carlo SE "
              f"{e.std(0).min():.4f}-{e.std(0).max():.4f} (asymptotic {th['se'].min():.4f}-"
              f"{th['se'].max():.4f}); per-seed max |error| median "
              f"{np.median(np.abs(e).max(1)):.4f}"
              f"; all 11 within 0.05 in {np.mean(np.abs(e).max(1) < 0.05) * 100:.0f}% of seeds;"
              f" coefficient errors within 0.05: {np.mean(np.abs(e) < 0.05) * 100:.1f}%")
    tx, ty = theory("x"), theory("y")
    print(f"  2-step MAE (cm), mean over seeds; theoretical optimum sigma^2(1+A1^2): "
          f"MAE {tx['mae_cm']:.3f} / {ty['mae_cm']:.3f} (RMSE {tx['rmse_cm']:.3f} / "
          f"{ty['rmse_cm']:.3f})")
    true_all = np.asarray(mae["true"])
    print(f"    {'method':10s} {'MAE x':>7s} {'MAE y':>7s}  {'/true x':>7s} {'/true y':>7s}  "
          f"seeds >2% worse than true (x / y)")
    for m, v in mae.items():
        v = np.asarray(v)
        ref = true_all[: len(v)]
        r = v / ref
        print(f"    {m:10s} {v[:, 0].mean():7.3f} {v[:, 1].mean():7.3f}  {r[:, 0].mean():7.4f} "
              f"{r[:, 1].mean():7.4f}  {np.mean(r[:, 0] > 1.02) * 100:4.0f}% / "
              f"{np.mean(r[:, 1] > 1.02) * 100:.0f}%   (n={len(v)})")


def real(bar: bool) -> None:
    if not MOTION.is_dir():
        print(f"== 2. Real recordings: skipped ({MOTION} not found)")
        return
    recs = {}
    for f in sorted(MOTION.glob("*.trc")):
        m = resample(read_motion(f, "centelbow"), PAPER_RATE_HZ)
        recs[f.stem] = (m.t_s, m.xy_m)
    groups = {"arm raises (ABD*, FLX*)": [n for n in recs if n.startswith(("ABD", "FLX"))],
              "shrugs (SHRUG*)": [n for n in recs if n.startswith("SHRUG")]}
    methods = [m for m in PREDICTORS if m != "hold"]
    print("== 2. Vicon elbow marker 'centelbow' (plane X-Z), 26 Hz, 2-step, "
          "leave one recording out")
    for title, names in tqdm(groups.items(), desc="real", disable=not bar, file=sys.stderr):
        r = leave_one_out({n: recs[n] for n in names}, PAPER_RATE_HZ, K, methods)
        print(f"  {title}: {', '.join(names)}")
        print(f"    {'method':10s} {'MAE x':>7s} {'MAE y':>7s}  {'reduction x':>11s} "
              f"{'reduction y':>11s}  finite")
        for m, s in r["stats"].items():
            print(f"    {m:10s} {s['mae_x_cm']:7.3f} {s['mae_y_cm']:7.3f}  "
                  f"{(1 - s['ratio_x']) * 100:+10.1f}% {(1 - s['ratio_y']) * 100:+10.1f}%  "
                  f"{s['finite']}")
        print(f"    chosen per fold (inner validation on training folds): {r['chosen']}")


def timing() -> None:
    xy = simulate_table3(4000, 123)
    print("== 3. update + predict(2) per tick, median of single ticks (2 x 2000 ticks)")
    for m in PREDICTORS:
        kw = {"order": 11} if m in ("ar", "ar-burg", "ar-ols", "ar-rls") else {}
        p = make_predictor(m, horizon=K, **kw).fit(xy[:2000], PAPER_RATE_HZ)
        p.reset()
        ticks = []
        for rep in range(2):
            for i in range(2000):
                z = xy[2000 + i]
                t0 = time.perf_counter_ns()
                p.update(i / PAPER_RATE_HZ + rep * 100, z)
                p.predict(K)
                ticks.append(time.perf_counter_ns() - t0)
        ticks = np.asarray(ticks[200:]) / 1e3
        order = getattr(p, "fits", {}).get("x")
        print(f"  {m:10s} median {np.median(ticks):6.2f} us   p99 {np.percentile(ticks, 99):6.2f}"
              f" us   {f'p = {order.order}' if order else ''}")
    w = tuple(np.linspace(0.1, 1, 11))
    h = list(np.linspace(0, 1, 11))
    wa, ha = np.asarray(w), np.asarray(h)
    n = 20000
    t0 = time.perf_counter()
    for _ in range(n):
        h.insert(0, 0.5)
        h.pop()
        dot(w, h)
    t_py = (time.perf_counter() - t0) / n * 1e6
    t0 = time.perf_counter()
    for _ in range(n):
        ha = np.roll(ha, 1)
        ha[0] = 0.5
        float(wa @ ha)
    t_np = (time.perf_counter() - t0) / n * 1e6
    print(f"  AR(11) history push + dot: pure Python {t_py:.2f} us vs numpy {t_np:.2f} us "
          f"(numpy / Python = {t_np / t_py:.1f}x)")


@click.command()
@click.option("--seeds", default=100, show_default=True)
@click.option("--heavy-seeds", default=20, show_default=True,
              help="Seeds for the methods that take seconds to fit (Kalman MLE, RLS lambda).")
@click.option("--skip-sim", is_flag=True)
def main(seeds: int, heavy_seeds: int, skip_sim: bool) -> None:
    warnings.simplefilter("ignore")
    bar = sys.stderr.isatty()
    t0 = time.time()
    if not skip_sim:
        simulation(seeds, min(heavy_seeds, seeds), bar)
    real(bar)
    timing()
    print(f"(total {time.time() - t0:.0f} s)")


if __name__ == "__main__":
    main()
