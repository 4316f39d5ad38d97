"""Acceptance measurements of `stabilize`: the closed loop against the paper, the
configuration search, real recordings, the online gate, replays and the tracker. Prints
figures and ratios.

    python benchmarks/stabilize_bench.py paper     # --compare --predict ar --horizon 2, 120 s
    python benchmarks/stabilize_bench.py search    # configuration grid (tuning seed, ideal camera)
    python benchmarks/stabilize_bench.py best      # best configuration, 5 seeds x 120 s
    python benchmarks/stabilize_bench.py real      # real arm recordings, leave-one-out fits
    python benchmarks/stabilize_bench.py gate      # the same, paper (gate off) vs default (gated)
    python benchmarks/stabilize_bench.py replay    # replay of every session in recordings/
    python benchmarks/stabilize_bench.py tracker   # reference photos: corner error, ms/frame
    python benchmarks/stabilize_bench.py bound     # why y stops near 15 %: floors and splits

Tuning (search) uses seed 1000 and its own training realisation; the 5 evaluation seeds
(0..4) are never used for choosing the configuration.
"""

from __future__ import annotations

import argparse
import contextlib
import glob
import io
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from stabilizer.app.backends import FOV_HALF_M, BackendOptions, training_series  # noqa: E402
from stabilizer.app.runs import NONE_SPEC, RunSpec, Setup, run_spec  # noqa: E402
from stabilizer.control.loop import LOG_COLUMNS, Horizon  # noqa: E402
from stabilizer.control.metrics import gap_closed_pct, reach_floor, reduction_pct  # noqa: E402
from stabilizer.control.predictor_choice import PredictionOptions  # noqa: E402
from stabilizer.sweep import grid  # noqa: E402
from stabilizer.sweep.cli import sweep_results  # noqa: E402

SHARED = ROOT.parent / "shared" / "data"

BEST = dict(predict="ar", horizon_pan=4, horizon_ext=6, preview=True)
"""Chosen by `search` on the tuning seed 1000 (ideal camera, 60 s): per-joint horizons near
the servo lags (pan 4, extension 6 frames) with the lag-aware preview. Re-checked on tuning
seeds 1000-1002 (ideal camera, 120 s) against `--mpc` (stabilizer.control.mpc): MPC x 33.1 % / y
13.5 %, this x 31.3 % / y 14.3 %; y, the axis short of 25 %, keeps this one (see `bound`).
(The MPC figures are from its earlier fixed 83.5 ms lead; it now leads by the model's tau_d.)"""


def best_spec() -> RunSpec:
    return RunSpec(BEST["predict"], Horizon(BEST["horizon_pan"], BEST["horizon_ext"]),
                   BEST["preview"])


def quiet_run(spec, options, training, rate, drop=(0.0, 1), prediction=PredictionOptions()):
    with contextlib.redirect_stderr(io.StringIO()):
        return run_spec(spec, Setup(options, training, rate, drop=drop, prediction=prediction))


def cli_json(args):
    proc = subprocess.run([sys.executable, "-m", "stabilizer.app.stabilize_cli", *args, "--json"],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, (proc.returncode, proc.stderr)
    return json.loads(proc.stdout)


def paper(args):
    cmd = ["--compare", "--predict", "ar", "--horizon", "2", "--duration", str(args.duration),
           "--seed", str(args.seed)]
    t0 = time.perf_counter()
    got = cli_json(cmd)
    wall = time.perf_counter() - t0
    print(f"stabilize {' '.join(cmd)}   ({wall:.0f} s wall)")
    for r in got["runs"]:
        print(f"  {r['predict']:<8} |dx| {r['mean_abs_dx_cm']:.3f} +/- {r['std_abs_dx_cm']:.3f} cm"
              f"   |dy| {r['mean_abs_dy_cm']:.3f} +/- {r['std_abs_dy_cm']:.3f} cm   "
              f"clamped {r['clamped_setpoints']}  RT {r['realtime_factor']:.1f}x")
    print(f"  reduction ar vs none: x {got['reduction_x_pct']:.1f} %  "
          f"y {got['reduction_y_pct']:.1f} %   (paper {got['paper_reduction_x_pct']} % / "
          f"{got['paper_reduction_y_pct']} %)")
    print(f"  oracle k=2 reduction: x {got['oracle_reduction_x_pct']:.1f} %  "
          f"y {got['oracle_reduction_y_pct']:.1f} %")


def search(args):
    """The configuration grid as `stabilize` cells of a grid of runs (stabilizer.sweep, Dask): the
    same runs as run_spec over the tuning seed's options (ar11: a separate training
    realisation, so the CLI's default fit equals training_series(options, 30.0))."""
    def cell(predict, hp, he, preview=False):
        return grid.make_cell(predict, f"{hp},{he}", "preview" if preview else "ik", "ideal",
                              1000, ("motion", "ar11"), str(args.duration))

    configs = [(p, hp, he, pv) for p in args.predictors.split(",")
               for hp in range(2, 6) for he in range(2, 9) for pv in (False, True)
               if not (pv and (hp > 3 or he > 4))]
    oracles = ((2, 2), (3, 5), (4, 6), (5, 8))
    none_cell = grid.make_cell("none", "0", "ik", "ideal", 1000, ("motion", "ar11"),
                               str(args.duration))
    cells = [none_cell, *(cell(*c) for c in configs), *(cell("oracle", *o) for o in oracles)]
    results = sweep_results(cells, workers=args.workers)
    none = results[none_cell.key]
    rows = []
    for (p, hp, he, pv), c in zip(configs, cells[1:1 + len(configs)], strict=True):
        r = results[c.key]
        rx = reduction_pct(none["mean_abs_dx_cm"], r["mean_abs_dx_cm"])
        ry = reduction_pct(none["mean_abs_dy_cm"], r["mean_abs_dy_cm"])
        rows.append((min(rx, ry), rx, ry, p, hp, he, pv))
    for o_h, c in zip(oracles, cells[1 + len(configs):], strict=True):
        r = results[c.key]
        print(f"oracle k={o_h}: x {reduction_pct(none['mean_abs_dx_cm'], r['mean_abs_dx_cm']):.1f}"
              f" %  y {reduction_pct(none['mean_abs_dy_cm'], r['mean_abs_dy_cm']):.1f} %")
    rows.sort(reverse=True)
    print(f"none: |dx| {none['mean_abs_dx_cm']:.3f} cm |dy| {none['mean_abs_dy_cm']:.3f} cm")
    print("min-red  red_x  red_y  predictor  k_pan k_ext preview")
    for row in rows[:25]:
        print(f"{row[0]:7.1f} {row[1]:6.1f} {row[2]:6.1f}  {row[3]:<10} {row[4]:5d} {row[5]:5d} "
              f"{row[6]}")


def _triple(spec_best):
    return [NONE_SPEC, spec_best,
            RunSpec("oracle", spec_best.horizon, spec_best.preview, spec_best.mpc)]


def _report(name, per_seed):
    """per_seed: list of dicts none/best/oracle -> run dict; averages of reductions."""
    red = {a: [] for a in ("x", "y")}
    ored = {a: [] for a in ("x", "y")}
    for runs in per_seed:
        for a in ("x", "y"):
            k = f"mean_abs_d{a}_cm"
            red[a].append(reduction_pct(runs["none"][k], runs["best"][k]))
            ored[a].append(reduction_pct(runs["none"][k], runs["oracle"][k]))
    mean = {a: float(np.mean(red[a])) for a in red}
    omean = {a: float(np.mean(ored[a])) for a in ored}
    per_x = ", ".join(f"{v:.1f}" for v in red["x"])
    per_y = ", ".join(f"{v:.1f}" for v in red["y"])
    per_x = ", ".join(f"{v:.1f}" for v in red["x"])
    per_y = ", ".join(f"{v:.1f}" for v in red["y"])
    print(f"{name}: mean reduction x {mean['x']:.1f} %  y {mean['y']:.1f} %   "
          f"(per run x {per_x}; y {per_y})")
    print(f"{name}: oracle reduction x {omean['x']:.1f} %  y {omean['y']:.1f} %;  gap closed "
          f"x {100 * mean['x'] / omean['x']:.0f} %  y {100 * mean['y'] / omean['y']:.0f} %")
    sat = [runs["best"]["extension_saturated"] for runs in per_seed]
    clamp = [runs["best"]["clamped_setpoints"] for runs in per_seed]
    frames = [runs["best"]["frames"] for runs in per_seed]
    print(f"{name}: extension saturated {sum(sat)} of {sum(frames)} ticks, clamped setpoints "
          f"{sum(clamp)} (none: {sum(r['none']['clamped_setpoints'] for r in per_seed)})")


MPC = RunSpec("ar", Horizon(0, 0), False, mpc=True)
ORACLE_MPC = RunSpec("oracle", Horizon(0, 0), False, mpc=True)


def best(args):
    spec = best_spec()
    print(f"best: {spec}; {args.camera} camera, {args.duration:g} s, seeds 0..{args.seeds - 1}")
    print("  also: ar --mpc and oracle --mpc (the tighter oracle bound)")
    per_seed, per_mpc = [], []
    for seed in range(args.seeds):
        options = BackendOptions(camera=args.camera, seed=seed, duration_s=args.duration)
        training, rate, options, _ = training_series(options, 30.0)
        specs = (*_triple(spec), MPC, ORACLE_MPC)
        runs = dict(zip(("none", "best", "oracle", "mpc", "oracle-mpc"),
                        (quiet_run(s, options, training, rate) for s in specs), strict=True))
        per_seed.append({n: runs[n] for n in ("none", "best", "oracle")})
        per_mpc.append({"none": runs["none"], "best": runs["mpc"], "oracle": runs["oracle-mpc"]})
        print(f"  seed {seed}: " + "  ".join(
            f"{n} |dx| {r['mean_abs_dx_cm']:.3f} |dy| {r['mean_abs_dy_cm']:.3f}"
            for n, r in runs.items()) + f"  RT {runs['best']['realtime_factor']:.1f}x")
    _report("ar11 sim", per_seed)
    _report("ar11 sim, ar --mpc vs oracle --mpc", per_mpc)
    # the best configuration against the tightest oracle bound
    _report("ar11 sim, best vs oracle --mpc",
            [{"none": a["none"], "best": a["best"], "oracle": b["oracle"]}
             for a, b in zip(per_seed, per_mpc, strict=True)])


def _kstep_true(series, coefs, k):
    """k-step prediction of series[i] from series[..i-k] by the true AR model (MMSE)."""
    a = np.asarray(coefs, float)
    p, out = len(a), np.full(len(series), np.nan)
    for i in range(p + k, len(series)):
        hist = list(series[i - k - p + 1: i - k + 1])
        for _ in range(k):
            hist.append(float(a @ np.array(hist[::-1][:p])))
        out[i] = hist[-1]
    return out


def _instant_arm_error_cm(base, used, target):
    """|dx|, |dy| (cm) of an arm with no servo lag put at eq. 1 of the base `used` (travel
    clipped): ee = base + (nearest reachable point to target from used) - used."""
    return np.abs(base - used + reach_floor(used, target)).mean(0) * 100


def bound(args):
    """Evidence for the y limit: (1) the reach floor (target out of the 12 cm travel) and the
    error split into ticks with the target out of reach vs within reach, for none / best /
    ar --mpc / oracle; (2) an arm without servo lag, put at the true-model (MMSE) k-step
    prediction, k = 2, 3 frames (the information delay): what prediction alone allows."""
    from predict.motion import ar_motion
    from predict.paper import PAPER_RATE_HZ, TABLE3

    spec = best_spec()
    c = {n: i for i, n in enumerate(LOG_COLUMNS)}
    configs = {"none": NONE_SPEC, "best": spec, "ar --mpc": MPC,
               "oracle preview": RunSpec("oracle", Horizon(4, 6), True), "oracle --mpc": ORACLE_MPC}
    print(f"bound: {args.camera} camera, {args.duration:g} s, seeds "
          f"{args.seed}..{args.seed + args.seeds - 1}; |dy| split (cm, contributions to the "
          f"mean over all ticks): out of reach + within reach")
    acc = {n: [] for n in configs}
    for seed in range(args.seed, args.seed + args.seeds):
        options = BackendOptions(camera=args.camera, seed=seed, duration_s=args.duration)
        training, rate, options, _ = training_series(options, 30.0)
        line = []
        for name, sp in configs.items():
            a = quiet_run(sp, options, training, rate)["_log"]
            base, err = a[:, [c["base_x"], c["base_y"]]], a[:, [c["err_dx"], c["err_dy"]]]
            target = a[:, [c["ee_x"], c["ee_y"]]] - err
            floor = np.abs(reach_floor(base, target)) * 100
            out = floor[:, 1] > 0
            ady = np.abs(err[:, 1]) * 100
            n = len(ady)
            row = (np.abs(err[:, 0]).mean() * 100, ady.mean(), ady[out].sum() / n,
                   ady[~out].sum() / n, floor[:, 1].mean(), out.mean() * 100)
            acc[name].append(row)
            line.append(f"{name} {row[1]:.2f}={row[2]:.2f}+{row[3]:.2f}")
        print(f"  seed {seed}: out of reach {row[5]:.0f} % of ticks, floor |dy| {row[4]:.3f}"
              f" cm;  " + "  ".join(line))
        m = ar_motion(args.duration, seed)
        t = np.arange(0, args.duration, 1 / PAPER_RATE_HZ)
        b = np.array([m.position(ti) for ti in t])
        tgt = np.array([0.0, 0.57]) + b[0]
        keep = slice(40, None)
        inst = []
        for k in (2, 3):
            pred = np.c_[_kstep_true(b[:, 0], TABLE3["x"]["coefs"], k),
                         _kstep_true(b[:, 1], TABLE3["y"]["coefs"], k)]
            inst.append(_instant_arm_error_cm(b[keep], pred[keep], tgt))
        acc.setdefault("instant", []).append(np.r_[inst[0], inst[1]])
        print(f"  seed {seed}: lag-free arm at the MMSE prediction: k=2 |dx| {inst[0][0]:.3f} "
              f"|dy| {inst[0][1]:.3f}; k=3 |dx| {inst[1][0]:.3f} |dy| {inst[1][1]:.3f} cm")
    none = np.mean(acc["none"], 0)
    print("mean over seeds (reductions vs none):")
    for name in configs:
        r = np.mean(acc[name], 0)
        print(f"  {name:<15} |dx| {r[0]:.3f} ({reduction_pct(none[0], r[0]):5.1f} %)  |dy| "
              f"{r[1]:.3f} ({reduction_pct(none[1], r[1]):5.1f} %) = out of reach {r[2]:.3f} "
              f"+ within {r[3]:.3f}")
    print(f"  reach floor |dy| {none[4]:.3f} cm ({100 * none[4] / none[1]:.0f} % of none's "
          f"|dy|, no controller removes it); ticks out of reach {none[5]:.0f} %")
    inst = np.mean(acc["instant"], 0)
    print(f"  lag-free arm, MMSE prediction k=2: |dy| {inst[1]:.3f} "
          f"({reduction_pct(none[1], inst[1]):.1f} %), k=3: {inst[3]:.3f} "
          f"({reduction_pct(none[1], inst[3]):.1f} %)")


def recordings_26hz():
    """Every real elbow/wrist recording as (name, t, xy deviation, scaled into the FOV)."""
    from predict.motion import recorded_motion
    from predict.paper import PAPER_RATE_HZ
    out = []
    for path in sorted(glob.glob(str(SHARED / "motion" / "vicon_arm" / "*.trc"))):
        m = recorded_motion(path, "centelbow")
        t = np.arange(0, m.end_s, 1 / PAPER_RATE_HZ)
        xy = np.array([m.position(ti) for ti in t])
        xy = xy - xy[0]
        scale = min(1.0, FOV_HALF_M / np.abs(xy).max())
        out.append((Path(path).stem, t, xy * scale, scale))
    return out, PAPER_RATE_HZ


def real(args):
    recs, rate = recordings_26hz()
    spec = best_spec()
    print(f"real recordings (vicon_arm centelbow, scaled into +/-{FOV_HALF_M * 100:.1f} cm), "
          f"leave-one-recording-out fits, {args.camera} camera; best {spec}")
    per = []
    pooled = {n: [] for n in ("none", "best", "oracle")}
    for seed in range(args.seeds):
        for i, (name, t, xy, scale) in enumerate(recs):
            others = [r[2] for j, r in enumerate(recs) if j != i]
            training = np.vstack([np.vstack([o, np.full((1, 2), np.nan)]) for o in others])
            options = BackendOptions(camera=args.camera, seed=seed, motion_t_s=t,
                                     motion_xy_m=xy, duration_s=float(t[-1]) - 0.05)
            runs = dict(zip(("none", "best", "oracle"),
                            (quiet_run(s, options, training, rate) for s in _triple(spec)),
                            strict=True))
            per.append(runs)
            for n, r in runs.items():
                pooled[n].append(r)
            if seed == 0:
                print(f"  {name} (x{scale:.2f}): " + "  ".join(
                    f"{n} |dx| {r['mean_abs_dx_cm']:.3f} |dy| {r['mean_abs_dy_cm']:.3f}"
                    for n, r in runs.items()))
    # pooled over recordings and seeds, weighted by samples
    means = {}
    for n, rs in pooled.items():
        w = np.array([r["samples"] for r in rs])
        means[n] = {a: float(np.sum(w * [r[f"mean_abs_d{a}_cm"] for r in rs]) / w.sum())
                    for a in ("x", "y")}
    for a in ("x", "y"):
        print(f"  pooled {a}: none {means['none'][a]:.3f} cm, best {means['best'][a]:.3f} cm, "
              f"oracle {means['oracle'][a]:.3f} cm -> reduction "
              f"{reduction_pct(means['none'][a], means['best'][a]):.1f} %, oracle "
              f"{reduction_pct(means['none'][a], means['oracle'][a]):.1f} %, gap closed "
              f"{gap_closed_pct(means['none'][a], means['best'][a], means['oracle'][a]):.0f} %")
    _report("real (per recording x seed, unweighted)", per)


GATE_CONFIGS = {"paper k=2": RunSpec("ar", Horizon(2, 2), False), "best": best_spec(),
                "mpc": MPC}
"""The closed-loop configurations the online gate is accepted on: the paper's (AR, k = 2, the
default of `stabilize`), the best one (BEST) and --mpc."""
GATE_MODES = {"before (--paper)": PredictionOptions.paper(), "after (default)": PredictionOptions(),
              "after, mean removed": PredictionOptions(gate=True, demean=True)}
SHRUG_MAX_RATIO = 1.05
"""Gate acceptance: on shrugs the default and the best configuration are within 5 % of none."""
RAISE_MIN_KEPT = 0.90
"""Gate acceptance: on arm raises the gated configurations keep 90 % of the ungated
reductions (--paper)."""


def _pooled_cm(runs: list[dict]) -> dict:
    """Sample-weighted mean |dx|, |dy| (cm) over runs."""
    w = np.array([r["samples"] for r in runs], float)
    return {a: float(np.sum(w * [r[f"mean_abs_d{a}_cm"] for r in runs]) / w.sum()) for a in "xy"}


def gate(args):
    """The online gate's acceptance in the closed loop: every real recording fitted on the
    other five (the `real` protocol, FOV scale), per configuration, before (the paper's: no
    gate, no mean) and after (the default: gated); shrugs as ratios to none per recording,
    arm raises as pooled reductions; pass/fail of the acceptance ratios."""
    recs, rate = recordings_26hz()
    modes = {k: v for k, v in GATE_MODES.items() if args.demean or "mean removed" not in k}
    print(f"gate: real recordings (centelbow, FOV scale), each fitted on the other five, "
          f"{args.camera} camera, seeds 0..{args.seeds - 1}; configurations "
          + ", ".join(f"{n} = {s}" for n, s in GATE_CONFIGS.items()))
    runs: dict = {}   # (mode, config, recording) -> [run per seed]; ("none", rec) -> [...]
    t0 = time.process_time()
    for seed in range(args.seeds):
        for i, (name, t, xy, _) in enumerate(recs):
            training = np.vstack([np.vstack([r[2], np.full((1, 2), np.nan)])
                                  for j, r in enumerate(recs) if j != i])
            options = BackendOptions(camera=args.camera, seed=seed, motion_t_s=t,
                                     motion_xy_m=xy, duration_s=float(t[-1]) - 0.05)
            runs.setdefault(("none", name), []).append(quiet_run(NONE_SPEC, options, None, rate))
            for mode, pred in modes.items():
                for cname, spec in GATE_CONFIGS.items():
                    runs.setdefault((mode, cname, name), []).append(
                        quiet_run(spec, options, training, rate, prediction=pred))
    shrugs = [r[0] for r in recs if r[0].startswith("SHRUG")]
    raises = [r[0] for r in recs if not r[0].startswith("SHRUG")]
    none = {n: _pooled_cm(runs[("none", n)]) for n, *_ in recs}
    none_raise = _pooled_cm([r for n in raises for r in runs[("none", n)]])
    red: dict = {}
    print(f"\nshrugs: mean |d| / none's (<= {SHRUG_MAX_RATIO} passes); arm raises "
          f"{'+'.join(raises)}: pooled reduction vs none (%)")
    header = f"{'mode':<22}{'configuration':<12}" + "".join(
        f"{s + ' x':>12}{s + ' y':>12}" for s in shrugs) + f"{'raises x':>10}{'raises y':>10}"
    print(header)
    for mode in modes:
        for cname in GATE_CONFIGS:
            cells = []
            for s in shrugs:
                m = _pooled_cm(runs[(mode, cname, s)])
                cells += [m["x"] / none[s]["x"], m["y"] / none[s]["y"]]
            m = _pooled_cm([r for n in raises for r in runs[(mode, cname, n)]])
            red[(mode, cname)] = {a: reduction_pct(none_raise[a], m[a]) for a in "xy"}
            print(f"{mode:<22}{cname:<12}" + "".join(f"{c:>12.3f}" for c in cells)
                  + f"{red[(mode, cname)]['x']:>10.1f}{red[(mode, cname)]['y']:>10.1f}")
    before, after = "before (--paper)", "after (default)"
    print("\nacceptance (after = default flags):")
    ok_all = True
    for cname in ("paper k=2", "best"):
        worst = max(_pooled_cm(runs[(after, cname, s)])[a] / none[s][a]
                    for s in shrugs for a in "xy")
        ok = worst <= SHRUG_MAX_RATIO
        ok_all &= ok
        print(f"  shrugs, {cname}: worst ratio to none {worst:.3f} "
              f"(<= {SHRUG_MAX_RATIO}) {'PASS' if ok else 'FAIL'}")
    for cname in ("paper k=2", "best"):
        kept = {a: red[(after, cname)][a] / red[(before, cname)][a] for a in "xy"}
        ok = min(kept.values()) >= RAISE_MIN_KEPT
        ok_all &= ok
        print(f"  arm raises, {cname}: reduction kept x {kept['x']:.3f} y {kept['y']:.3f} "
              f"(>= {RAISE_MIN_KEPT}) {'PASS' if ok else 'FAIL'}")
    print(f"  overall {'PASS' if ok_all else 'FAIL'}; {len(runs)} cells, "
          f"{time.process_time() - t0:.0f} s CPU")
    if args.sim:
        gate_sim(args, modes)


def gate_sim(args, modes):
    """The same configurations on the simulator's AR(11) disturbance (Table 3: the model is
    right, so the gate should cost nothing): mean reduction vs none over the seeds."""
    print(f"\nAR(11) simulator, {args.camera} camera, {args.duration:g} s, seeds "
          f"0..{args.seeds - 1}: mean reduction vs none x / y (%)")
    red = {(m, c): [] for m in modes for c in GATE_CONFIGS}
    for seed in range(args.seeds):
        options = BackendOptions(camera=args.camera, seed=seed, duration_s=args.duration)
        training, rate, options, _ = training_series(options, 30.0)
        none = quiet_run(NONE_SPEC, options, training, rate)
        for mode, pred in modes.items():
            for cname, spec in GATE_CONFIGS.items():
                r = quiet_run(spec, options, training, rate, prediction=pred)
                red[(mode, cname)].append([reduction_pct(none[f"mean_abs_d{a}_cm"],
                                                         r[f"mean_abs_d{a}_cm"]) for a in "xy"])
    for (mode, cname), v in red.items():
        m = np.mean(v, axis=0)
        print(f"  {mode:<22}{cname:<12}{m[0]:6.1f} {m[1]:6.1f}")


def replay(args):
    sessions = ([Path(p) for p in args.sessions] if args.sessions else
                sorted(p.parent for p in (ROOT / "recordings").glob("*/session.json")))
    if not sessions:
        print("no sessions in recordings/")
    # the documented workflow: fit once on the motion-only session (like `predict --save`),
    # then replay with --predictor; the fit is not part of any replay's time
    import tempfile

    from predict.base import make_predictor
    from stabilizer.app.recorded import track
    from stabilizer.session.tag_track import fill_gaps
    tracked, rate_hz = track(Path(args.fit_on))          # fitted at the session's camera rate
    base = fill_gaps(tracked.t_s, tracked.base_xy_m)
    pfile = Path(tempfile.mkdtemp()) / "ar.json"
    pfile.write_text(json.dumps(make_predictor("ar").fit(base - base[0], rate_hz).to_dict()))
    for s in sessions:
        t0 = time.perf_counter()
        fit = [] if s.resolve() == Path(args.fit_on).resolve() else ["--predictor", str(pfile)]
        got = cli_json(["--replay", str(s), "--compare", "--camera", "ideal", *fit])
        wall = time.perf_counter() - t0
        dur = got["runs"][0]["duration_s"]
        print(f"{s.name}: end to end {wall:.1f} s for {dur:.1f} s of video -> "
              f"{dur / wall:.1f}x real time (3 configurations); reduction x "
              f"{got['reduction_x_pct']:.1f} % y {got['reduction_y_pct']:.1f} %")
        t0 = time.perf_counter()
        ev = cli_json(["--replay", str(s), "--evaluate"])
        wall = time.perf_counter() - t0
        print(f"{s.name}: --evaluate {ev['frames']} frames in {wall:.1f} s -> "
              f"{ev['duration_s'] / wall:.1f}x real time; recorded |dx| {ev['mean_abs_dx_cm']:.3f}"
              f" |dy| {ev['mean_abs_dy_cm']:.3f} cm")


def tracker(args):
    from dataclasses import replace

    import cv2

    from stabilizer.vision.tracker import (
        FULL_RESOLUTION,
        LIBRARY_TO_OPENCV_PX,
        detect_tags,
        make_detector,
    )
    sys.path.insert(0, str(ROOT / "tests"))
    from test_stabilizer_tracker import read_reference
    for refine in (False, True):
        det = make_detector(settings=replace(FULL_RESOLUTION, refine_edges=refine))
        errs, found, total, times = [], 0, 0, []
        for img_path in sorted((SHARED / "apriltag" / "aprilrobotics").glob("*.jpg")):
            img = cv2.imread(str(img_path), cv2.IMREAD_GRAYSCALE)
            for _ in range(5):
                t0 = time.perf_counter()
                tags = detect_tags(det, img)
                times.append(time.perf_counter() - t0)
            for tag_id, ref in read_reference(img_path.with_suffix(".txt")):
                total += 1
                c = [d.corners_px - LIBRARY_TO_OPENCV_PX for d in tags if d.tag_id == tag_id]
                b = min(c, key=lambda x: np.abs(x - ref).max(), default=None)
                if b is not None and np.abs(b - ref).max() < 1.0:
                    found += 1
                    errs.extend(np.linalg.norm(b - ref, axis=1))
        print(f"refine_edges={int(refine)}: {found}/{total} reference tags, median corner error "
              f"{np.median(errs):.5f} px, max {np.max(errs):.3f} px, "
              f"{1000 * np.median(times):.1f} ms per 799x533 photo")


def main_(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("paper", "search", "best", "real", "gate", "replay",
                                       "tracker", "bound"))
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--camera", default="render")
    ap.add_argument("--predictors", default="ar,ar-ols,ar-burg,ar-diff,kalman-cv")
    ap.add_argument("--demean", action="store_true",
                    help="gate: also the gated fits with the mean removed (the convention choice)")
    ap.add_argument("--sim", action="store_true",
                    help="gate: also the AR(11) simulator (--duration s, --seeds seeds)")
    ap.add_argument("--workers", type=int, default=None,
                    help="search: Dask worker processes (default: the cores)")
    ap.add_argument("--sessions", nargs="*", help="replay: these sessions, not recordings/")
    ap.add_argument("--fit-on", default=str(ROOT / "recordings" / "sim_motion_held"),
                    help="replay: motion-only session to fit on (itself: its first third)")
    ap.add_argument("--best", help="override the best configuration: "
                                   "PREDICTOR:KPAN,KEXT[:preview|:mpc]")
    args = ap.parse_args(argv)
    if args.best:
        name, h, *pv = args.best.split(":")
        kp, ke = (int(v) for v in h.split(","))
        BEST.update(predict=name, horizon_pan=kp, horizon_ext=ke, preview=pv == ["preview"],
                    mpc=pv == ["mpc"])
    globals()[args.what](args)


if __name__ == "__main__":
    main_()
