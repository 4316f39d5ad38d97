"""Benchmark of `predict` on real-data rough edges; each figure is printed beside its
acceptance target.

1. The mean: simulated Table-3 AR(11) and an AR(6) of our choice (poles 0.9 e^{+-0.3i},
   0.8 e^{+-0.9i}, 0.7, -0.5), an offset added to every sample, 40 seeds each: the default
   `ar` BIC order against statsmodels' ar_select_order(trend="c", ic="bic", maxlag=20)
   (target >= 90 %), the paper convention beside it; the paper convention still reproduces
   Table 3 (order-11 Yule-Walker coefficient errors, BIC order in 9..13).
2. Kinect-like tracks (predict.synth: 15-40 ms steps, 10 % dropped frames, two pauses of
   20-40 s): `predict TRAIN --validate VAL --method M` for every method, 5 seed pairs: exit
   code, warning lines, NaN, validated `best` against hold (target <= 1.05 per axis).
3. Shrugs (../shared/data/motion/vicon_arm SHRUG*), each fitted on the other five
   recordings: the default (gated `ar`) against hold (target <= 1.05 per axis).
4. Arm raises (ABD*, FLX*), `--method best` fitted on the other five: pooled MAE against
   hold (target <= 0.5 per axis; before this change 0.71 / 0.96).

    .venv/bin/python benchmarks/predict_real_bench.py [--sections 1234] [--seeds 40]
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import tempfile
import time
import warnings
from pathlib import Path

import click
import numpy as np
from statsmodels.tsa.ar_model import ar_select_order

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from predict.ar import fit_ar  # noqa: E402
from predict.base import PREDICTORS, make_predictor  # noqa: E402
from predict.cli import main as predict_main  # noqa: E402
from predict.io import write_motion_csv  # noqa: E402
from predict.paper import N_TRAIN, PAPER_RATE_HZ, TABLE3, simulate_ar  # noqa: E402
from predict.synth import kinect_like  # noqa: E402

MOTION = Path(__file__).resolve().parents[2] / "shared" / "data" / "motion" / "vicon_arm"
OFFSET_M = 0.7  # added to every sample (an absolute position, as a tracker reports)
AR6_POLES = (0.9 * np.exp(0.3j), 0.9 * np.exp(-0.3j), 0.8 * np.exp(0.9j), 0.8 * np.exp(-0.9j),
             0.7, -0.5)
AR6 = tuple(float(c) for c in -np.real(np.poly(AR6_POLES))[1:])
MAX_ORDER = 20


def _verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def _cli(args: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = predict_main([str(a) for a in args])
    return code, out.getvalue(), err.getvalue()


def mean_section(seeds: int) -> None:
    print(f"== 1. The mean: BIC order vs statsmodels ar_select_order(trend='c', ic='bic'), "
          f"offset {OFFSET_M} m, {N_TRAIN} samples, {seeds} seeds")
    models = {"Table-3 AR(11) x": (TABLE3["x"]["coefs"], TABLE3["x"]["sigma2"]),
              "Table-3 AR(11) y": (TABLE3["y"]["coefs"], TABLE3["y"]["sigma2"]),
              "AR(6) (our choice)": (AR6, 1e-5)}
    for title, (a, s2) in models.items():
        agree = {"default": 0, "paper": 0}
        true_p = {"default": 0, "paper": 0}
        for seed in range(seeds):
            x = simulate_ar(a, s2, N_TRAIN, np.random.default_rng(5000 + seed)) + OFFSET_M
            sm = ar_select_order(x, MAX_ORDER, ic="bic", trend="c")
            p_sm = max(sm.ar_lags) if sm.ar_lags else 0
            for conv, dm in (("default", True), ("paper", False)):
                xy = np.column_stack([x, x])
                p = make_predictor("ar", demean=dm).fit(xy, PAPER_RATE_HZ).fits["x"].order
                agree[conv] += p == p_sm
                true_p[conv] += p == len(a)
        pct = {c: (100 * agree[c] / seeds, 100 * true_p[c] / seeds) for c in agree}
        print(f"  {title:20s} default `ar` = statsmodels in {agree['default']}/{seeds} = "
              f"{pct['default'][0]:5.1f}% (target >= 90 %) {_verdict(pct['default'][0] >= 90)}"
              f", true order {pct['default'][1]:5.1f}%;  paper convention "
              f"{pct['paper'][0]:5.1f}% / {pct['paper'][1]:5.1f}%")
    errs, in_band = [], 0
    for seed in range(seeds):
        x = simulate_ar(TABLE3["x"]["coefs"], TABLE3["x"]["sigma2"], N_TRAIN,
                        np.random.default_rng(seed))
        errs.append(fit_ar(x, 11, "yw", order=11, demean=False).coefs - TABLE3["x"]["coefs"])
        in_band += 9 <= fit_ar(x, MAX_ORDER, "yw", demean=False).order <= 13
    e = np.abs(np.asarray(errs))
    bias = np.abs(np.mean(errs, 0)).max()
    close, band = 100 * np.mean(e < 0.05), 100 * in_band / seeds
    print(f"  paper convention on Table 3 x (no offset): |bias| max {bias:.4f} (test bound 0.015)"
          f", coefficient errors within 0.05: {close:.1f}% "
          f"(test bound 90 %), BIC order in 9..13: {band:.0f}% (bound 90 %) "
          f"{_verdict(bias <= 0.015 and close >= 90 and band >= 90)}")


def kinect_section(pairs: int, tmp: Path) -> None:
    print(f"== 2. Kinect-like tracks, `predict TRAIN --validate VAL --method M`, {pairs} seed "
          "pairs")
    worst_best = [0.0, 0.0]
    bad: list[str] = []
    for s in range(pairs):
        paths = []
        for seed in (100 + s, 200 + s):
            t, xy = kinect_like(seed)
            path = tmp / f"kinect{seed}.csv"
            write_motion_csv(path, t, xy, f"Kinect-like, seed {seed}")
            paths.append(path)
        for m in (*PREDICTORS, "best"):
            t0 = time.time()
            code, out, err = _cli([paths[0], "--validate", paths[1], "--method", m, "--json"])
            lines = err.strip().splitlines()
            if code != 0:
                print(f"  pair {s} {m:10s} exit {code}: {err.strip()[:200]}")
                bad.append(f"pair {s} {m} exit {code}")
                continue
            v = json.loads(out)["validation"]
            nan = any(v[k] is None for k in ("mae_x_cm", "mae_y_cm"))
            rx, ry = v["mae_x_cm"] / v["hold_mae_x_cm"], v["mae_y_cm"] / v["hold_mae_y_cm"]
            if m == "best":
                worst_best = [max(worst_best[0], rx), max(worst_best[1], ry)]
            tb = any("Traceback" in ln for ln in lines)
            if nan or tb:
                bad.append(f"pair {s} {m}: {'NaN' if nan else 'traceback'}")
            chosen = f"  chosen {json.loads(out)['chosen']}" if m == "best" else ""
            print(f"  pair {s} {m:10s} exit {code}  {len(lines)} warning line(s)"
                  f"{' TRACEBACK' if tb else ''}  NaN {nan}  /hold {rx:.3f} {ry:.3f}  "
                  f"({time.time() - t0:.1f} s){chosen}")
        if s == 0:
            print("    warnings (pair 0, ar): " + " | ".join(
                _cli([paths[0], "--validate", paths[1]])[2].strip().splitlines()))
    runs = pairs * (len(PREDICTORS) + 1)
    print(f"  every method exit 0, no NaN, no traceback: {runs - len(bad)}/{runs} runs "
          f"{_verdict(not bad)}" + (f"  ({'; '.join(bad)})" if bad else ""))
    print(f"  validated best / hold, worst pair: x {worst_best[0]:.3f}  y {worst_best[1]:.3f} "
          f"(target <= 1.05 each) {_verdict(max(worst_best) <= 1.05)}")


def _recordings() -> list[Path]:
    return sorted(MOTION.glob("*.trc"))


def _pooled(rows: list[dict]) -> tuple[float, float]:
    n = np.array([r["n"] for r in rows], float)
    return tuple(float(np.sum(n * [r[f"mae_{a}_cm"] for r in rows]) /
                       np.sum(n * [r[f"hold_mae_{a}_cm"] for r in rows])) for a in "xy")


def shrug_section() -> None:
    recs = _recordings()
    print("== 3. Shrugs, each fitted on the other five recordings, `predict OTHERS --marker "
          "centelbow --validate F` (default: gated ar)")
    for extra, label in (([], "default (gated)"), (["--no-gate"], "--no-gate"),
                         (["--paper"], "--paper")):
        rows = []
        for f in (r for r in recs if r.stem.startswith("SHRUG")):
            others = [r for r in recs if r != f]
            code, out, err = _cli([*others, "--marker", "centelbow", "--validate", f, "--json",
                                   *extra])
            v = json.loads(out)["validation"]
            rows.append(v)
            print(f"  {label:16s} {f.stem}: /hold x {v['mae_x_cm'] / v['hold_mae_x_cm']:.3f}  "
                  f"y {v['mae_y_cm'] / v['hold_mae_y_cm']:.3f}  (exit {code})")
        rx, ry = _pooled(rows)
        print(f"  {label:16s} pooled /hold x {rx:.3f}  y {ry:.3f}"
              + ("  (target <= 1.05 per recording and axis)" if not extra else ""))


def raise_section() -> None:
    recs = _recordings()
    print("== 4. Arm raises, `predict OTHERS --marker centelbow --validate F --method best`")
    for extra, label in (([], "default"),):
        rows = []
        for f in (r for r in recs if r.stem.startswith(("ABD", "FLX"))):
            others = [r for r in recs if r != f]
            t0 = time.time()
            code, out, err = _cli([*others, "--marker", "centelbow", "--validate", f,
                                   "--method", "best", "--json", *extra])
            d = json.loads(out)
            v = d["validation"]
            rows.append(v)
            print(f"  {label:10s} {f.stem}: chosen {d['chosen']:10s} /hold x "
                  f"{v['mae_x_cm'] / v['hold_mae_x_cm']:.3f}  y "
                  f"{v['mae_y_cm'] / v['hold_mae_y_cm']:.3f}  ({time.time() - t0:.0f} s)")
        rx, ry = _pooled(rows)
        print(f"  {label:10s} pooled MAE / hold: x {rx:.3f}  y {ry:.3f}  (target <= 0.5 each; "
              "before 0.71 / 0.96)")


@click.command()
@click.option("--sections", default="1234", show_default=True)
@click.option("--seeds", default=40, show_default=True)
@click.option("--pairs", default=5, show_default=True)
def main(sections: str, seeds: int, pairs: int) -> None:
    warnings.simplefilter("ignore")
    t0, c0 = time.time(), time.process_time()
    with tempfile.TemporaryDirectory() as tmp:
        if "1" in sections:
            mean_section(seeds)
        if "2" in sections:
            kinect_section(pairs, Path(tmp))
        if "3" in sections and MOTION.is_dir():
            shrug_section()
        if "4" in sections and MOTION.is_dir():
            raise_section()
    print(f"(total {time.time() - t0:.0f} s wall, {time.process_time() - c0:.0f} s CPU)")


if __name__ == "__main__":
    main()
