"""Benchmark of the learned window models (windowed Transformer error compensation,
docs/reference.md §9): every acceptance figure except the closed-loop
`stabilize --error-model` one, in one run.

1. Determinism: the same seed twice -> byte-identical model files and predictions.
(The closed-loop `stabilize --error-model` figure is benchmarks/error_model_bench.py.)
2. Synthetic window problem (backlash + first-order lag on random joint motion): the share
   of the explainable variance recovered by linear, MLP, Transformer (target >= 90 %, beat
   linear).
3. Error compensation on simulated closed-loop sessions (`stabilize --record`, sim backend):
   train on seeds TRAIN, test on seeds TEST; the error-compensation Tables 1-2 layout for
   linear, MLP, Transformer. Cost: training on one 60 s session (wall and CPU seconds),
   inference per tick (median of single calls).
4. Motion: Vicon arm raises (ABD*, FLX*), leave one recording out, 2-step MAE of
   transformer and mlp beside hold, ar, kalman-cv (target <= 0.6 x hold); the method `best`
   picks per fold by inner validation on the training folds.
5. NIST loader on a synthetic fixture: round trip, degree detection, malformed line.
6. Set-up: torch version, CUDA build or not, venv size.

    .venv/bin/python benchmarks/learned_bench.py [--sessions DIR] [--threads 1]
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import click
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from predict.analysis import leave_one_out  # noqa: E402
from predict.io import read_motion, resample  # noqa: E402
from predict.learned.model_file import WindowData, fit_window_model  # noqa: E402
from predict.learned.window_data import (  # noqa: E402
    backlash_lag_problem,
    chrono_split,
    explained_variance,
    mae_table,
    windows,
)
from predict.paper import PAPER_RATE_HZ  # noqa: E402
from stabilizer.errmodel.model import (  # noqa: E402
    FEATURES,
    PURPOSE,
    TARGETS,
    WIDTH,
    ErrorModel,
    session_windows,
)
from stabilizer.errmodel.nist_log import COLUMNS, format_line, read_nist  # noqa: E402
from stabilizer.session.reader import read_session  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MOTION = ROOT.parent / "shared" / "data" / "motion" / "vicon_arm"
TRAIN = {1: 60.0, 2: 60.0}
TEST = {11: 40.0, 12: 40.0}
HORIZON = 2


def session(folder: Path, seed: int, duration_s: float) -> Path:
    """A closed-loop sim session recorded by `stabilize --record` (made once, then reused)."""
    path = folder / f"loop_seed{seed}"
    if not path.is_dir():
        subprocess.run([sys.executable, "-m", "stabilizer.app.stabilize_cli", "--duration",
                        str(duration_s), "--seed", str(seed), "--record", str(path), "--json"],
                       check=True, stdout=subprocess.DEVNULL)
    return path


def determinism(threads: int) -> None:
    f, e, _ = backlash_lag_problem(1500, 0)
    X, Y, _ = windows(f, e, 16, 0)
    names = (("q0", "q1", "v0", "v1"), ("e0", "e1"))
    print("== 1. Determinism (same seed twice, CPU)")
    for kind in ("transformer", "mlp"):
        cfg = {"epochs": 5, "threads": threads}
        a = fit_window_model(kind, WindowData(X, Y, *names, 0), seed=7, config=cfg)
        b = fit_window_model(kind, WindowData(X, Y, *names, 0), seed=7, config=cfg)
        same_file = a.dumps() == b.dumps()
        same_pred = a.predict(X).tobytes() == b.predict(X).tobytes()
        print(f"  {kind:11s} model files identical: {same_file} ({len(a.dumps())} bytes); "
              f"predictions identical: {same_pred}   [target: both True]")


def synthetic(threads: int) -> None:
    f, e, clean = backlash_lag_problem(4000, 0)
    X, Y, ends = windows(f, e, 16, 0)
    _, _, te = chrono_split(len(X))
    ev_max = explained_variance(Y[te], clean[ends][te])
    print("== 2. Synthetic window problem: backlash 0.3 + lag 2 steps, 10 % noise, window 16, "
          f"test part {te.stop - te.start} windows; explainable variance {ev_max:.4f}")
    cfg = {"d_model": 32, "heads": 2, "layers": 1, "ff": 64, "dropout": 0.0,
           "mlp_hidden": (64, 64), "epochs": 60, "threads": threads}
    for kind in ("linear", "mlp", "transformer"):
        m = fit_window_model(kind, WindowData(X, Y, ("q0", "q1", "v0", "v1"), ("e0", "e1"), 0),
                             seed=0, config=cfg)
        ev = explained_variance(Y[te], m.predict(X[te]))
        print(f"  {kind:11s} explained variance {ev:.4f} = {100 * ev / ev_max:5.1f} % of the "
              "explainable   [target transformer >= 90 % and > linear]")
    print("  (the same problem at the source's full size, d_model 128 x 2 layers, is not run "
          "here)")


def compensation(folder: Path, threads: int) -> None:
    train = [read_session(session(folder, s, d)) for s, d in TRAIN.items()]
    test = [read_session(session(folder, s, d)) for s, d in TEST.items()]
    X, Y = session_windows(train, WIDTH, HORIZON)
    Xt, Yt = session_windows(test, WIDTH, HORIZON)
    print(f"== 3. Error compensation, closed-loop sim sessions (stabilize --record, predict ar, "
          f"k = {HORIZON}): train seeds {list(TRAIN)} ({len(X)} windows, chronological 70/15 "
          f"for fit/early stopping), test seeds {list(TEST)} ({len(Xt)} windows); "
          f"window {WIDTH} frames x {len(FEATURES)} features; error = ee - FK(base, goal), mm")
    print(f"    {'model':11s} {'axis':5s} {'before':>9s} {'after':>9s} {'improvement':>12s}")
    fitted = {}
    for kind in ("linear", "mlp", "transformer"):
        m = fit_window_model(kind, WindowData(X, Y, FEATURES, TARGETS, HORIZON), seed=0,
                             config={"threads": threads}, meta={"purpose": PURPOSE})
        fitted[kind] = m
        t = mae_table(Yt, m.predict(Xt), TARGETS)
        for ax, r in t.items():
            print(f"    {kind:11s} {ax:5s} {1e3 * r['before']:9.3f} {1e3 * r['after']:9.3f} "
                  f"{r['improvement_pct']:+11.2f} %")
        if kind != "linear":
            print(f"    {'':11s} epochs run {m.training['epochs_run']}, best "
                  f"{m.training['best_epoch']}")
    print("  windowed Transformer error compensation (UR5 logs): mean MAE improvement "
          "Transformer 39.93 % (Table 2), "
          "MLP 16.71 % (Table 1)")
    print("  closed loop `stabilize --error-model`: benchmarks/error_model_bench.py (the loop "
          "error, not this tracking error)")

    one = read_session(session(folder, 1, TRAIN[1]))
    X1, Y1 = session_windows([one], WIDTH, HORIZON)
    print(f"  cost: training on the 60 s session ({len(X1)} windows), {threads} torch thread(s), "
          f"machine load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores:")
    for kind in ("mlp", "transformer"):
        w0, c0 = time.perf_counter(), time.process_time()
        m = fit_window_model(kind, WindowData(X1, Y1, FEATURES, TARGETS, HORIZON), seed=0,
                             config={"threads": threads}, meta={"purpose": PURPOSE})
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        print(f"    {kind:11s} wall {wall:6.1f} s, CPU {cpu:6.1f} s, {m.training['epochs_run']} "
              "epochs   [target < 120 s on 2 cores]")
    for kind, m in fitted.items():
        em = ErrorModel(m)
        w = Xt[0]
        em.predict_error(w)  # build the module once
        ts = []
        for i in range(300):
            t0 = time.perf_counter()
            em.predict_error(Xt[i % len(Xt)])
            ts.append(time.perf_counter() - t0)
        print(f"    inference {kind:11s} median {1e3 * np.median(ts):.3f} ms, 95th pct "
              f"{1e3 * np.percentile(ts, 95):.3f} ms per tick   [target < 2 ms]")


def motion() -> None:
    if not MOTION.is_dir():
        print(f"== 4. Motion: skipped ({MOTION} not found)")
        return
    recs = {}
    for f in sorted(MOTION.glob("*.trc")):
        if f.stem.startswith(("ABD", "FLX")):
            m = resample(read_motion(f, "centelbow"), PAPER_RATE_HZ)
            recs[f.stem] = (m.t_s, m.xy_m)
    methods = ["ar", "kalman-cv", "transformer", "mlp"]
    r = leave_one_out(recs, PAPER_RATE_HZ, 2, methods)
    print(f"== 4. Motion: Vicon arm raises {', '.join(recs)} (centelbow, 26 Hz), leave one "
          "recording out, 2-step MAE pooled (cm)")
    for m, s in r["stats"].items():
        tgt = "   [target <= 0.6 x hold]" if m in ("transformer", "mlp") else ""
        print(f"    {m:11s} MAE x {s['mae_x_cm']:6.3f}  y {s['mae_y_cm']:6.3f}   x hold "
              f"{s['ratio_x']:.3f} / {s['ratio_y']:.3f}  finite {s['finite']}{tgt}")
    print(f"    best per fold (inner validation on the training folds, hold included): "
          f"{r['chosen']}")


def nist() -> None:
    rng = np.random.default_rng(0)
    rows = rng.standard_normal((200, len(COLUMNS)))
    rows[:, 0] = np.arange(200) * 0.008
    print("== 5. NIST UR5 loader (synthetic fixture in the data set's layout)")
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "log.csv"
        p.write_text("\n".join(format_line(r) for r in rows) + "\n")
        log = read_nist(p)
        got = np.column_stack([log.columns[c] for c in COLUMNS])
        print(f"  round trip: {len(COLUMNS)} columns, {len(rows)} lines, exact: "
              f"{np.array_equal(got, rows)}, unit {log.angle_unit}   [target exact, rad]")
        deg = rows.copy()
        deg[:, 1:7] *= 180.0  # joint angles beyond 2 pi: degrees
        p.write_text("\n".join(format_line(r) for r in deg) + "\n")
        print(f"  degree file detected as: {read_nist(p).angle_unit}   [target deg]")
        lines = p.read_text().splitlines()
        lines[41] = lines[41].replace("[", "", 1)
        p.write_text("\n".join(lines) + "\n")
        r = subprocess.run([sys.executable, "-m", "stabilizer.app.errmodel_cli", "nist", str(p)],
                           capture_output=True, text=True)
        print(f"  malformed line 42: exit {r.returncode}, stderr {r.stderr.strip()!r}   "
              "[target exit 2, names line 42]")


def setup() -> None:
    import torch

    venv = Path(sys.prefix)
    size = subprocess.run(["du", "-sm", str(venv)], capture_output=True, text=True).stdout.split()
    nvidia = subprocess.run([sys.executable, "-m", "pip", "list"], capture_output=True,
                            text=True).stdout.lower().count("nvidia")
    print(f"== 6. Set-up: torch {torch.__version__}, CUDA build: {torch.version.cuda}, "
          f"nvidia packages: {nvidia}; venv {venv} {size[0] if size else '?'} MiB")


@click.command()
@click.option("--sessions", type=click.Path(path_type=Path), default=None,
              help="Folder for the recorded sessions (kept between runs).")
@click.option("--threads", type=int, default=1, show_default=True)
def main(sessions, threads):
    import torch

    torch.set_num_threads(threads)
    folder = sessions or Path(tempfile.gettempdir()) / "learned_bench_sessions"
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    determinism(threads)
    synthetic(threads)
    compensation(folder, threads)
    motion()
    nist()
    setup()
    print(f"total {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
