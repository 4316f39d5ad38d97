"""Wearable-arm calibration benchmark: five simulated as-built arms, each
calibrated from a 40-pose sweep (`sim sweep` + `stabilize-calibrate --arm`), scored on a
held-out sweep against the simulator's true end-effector, then the closed loop with the
nominal and with the calibrated kinematics (errors on the true end-effector), beside the
seeded build's own parameters as a reference (what perfect kinematics give the same loop),
with the paired per-seed differences; the AR(11) loop also with the lag-aware controllers
(`--preview`, `--mpc`), which take the same kinematics. Why the AR(11) loop barely moves with
the kinematics: benchmarks/arm_loop_attribution.py.

Run from the project root:  python benchmarks/arm_calibration_bench.py [--seeds 5]
About 120 CPU-seconds per seed (rendered sweeps, AprilTag tracking, fifteen closed-loop runs).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import click
import numpy as np
from scipy.stats import t as student_t

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim.as_built import as_built  # noqa: E402
from sim.backend import SimConfig  # noqa: E402
from sim.runs import record_pose_sweep  # noqa: E402
from stabilizer.app.arm_calibrate_cli import track_still  # noqa: E402
from stabilizer.arm.calibration import (  # noqa: E402
    calibrate_arm,
    ee_errors_m,
    monte_carlo,
    report,
    still_poses,
)
from stabilizer.arm.model import NOMINAL_PARAMS, PARAM_NAMES, end_effector_m  # noqa: E402
from stabilizer.arm.pose_sweep import SweepDriver, sweep_poses  # noqa: E402
from stabilizer.session.reader import read_session  # noqa: E402

TARGET_CALIBRATED_MM = 0.3
TRAIN_POSES = 40
HELD_OUT_POSES = 20
HELD_OUT_SEED_OFFSET = 1000
"""Held-out sweeps use other poses (seed + this) on the same build."""
LOOPS = {"still": ["--motion", "none", "--predict", "none", "--duration", "10"],
         "shift": ["--motion", "{shift}", "--predict", "none", "--duration", "13"],
         "ar11": ["--duration", "20"],
         "ar11_preview": ["--duration", "20", "--preview"],
         "ar11_mpc": ["--duration", "20", "--mpc"]}
"""Closed loops: the wearer still (the start pose is held with either kinematics), the wearer
shifting slowly by (4, -3) cm and holding (the lag is small: the pose-dependent kinematic
error shows), and the paper's AR(11) wearer (the lag dominates) with the default controller,
with --preview and with --mpc (the lag-aware shapers over the same kinematics)."""
HOLD_FROM_S = 8.0
"""The shift loop's hold, 1 s after the shift ends: the lag has settled, what is left is the
kinematic error (and the camera's)."""
KINEMATICS = ("nominal", "calibrated", "true")
"""Each loop runs with the drawing's kinematics, the calibration, and the seeded build's own
parameters (through the same --arm-calibration file format)."""
NONINFERIORITY_MARGIN_MM = TARGET_CALIBRATED_MM
"""The paired non-inferiority check's margin: a loop difference below the kinematic accuracy
the calibration is asked to reach is not a kinematic degradation (printed in addition to the
plain "not worse" comparison, never in its place)."""
LEVEL = 0.95


def shift_motion(path: Path) -> Path:
    """t,x,y of a smooth 6 s shift of the base by (4, -3) cm after 1 s, then a hold."""
    t = np.arange(0.0, 14.0, 0.01)
    s = np.clip((t - 1.0) / 6.0, 0.0, 1.0)
    s = s * s * (3 - 2 * s)
    np.savetxt(path, np.c_[t, 0.04 * s, -0.03 * s], delimiter=",", header="t,x,y",
               comments="", fmt="%.6f")
    return path


def sweep(path: Path, build_seed: int, seed: int, n: int):
    """Record a sweep of the as-built arm and return its still poses."""
    cfg = SimConfig(motion="none", seed=seed, camera="render", blur=False,
                    as_built=as_built(build_seed))
    record_pose_sweep(path, cfg, SweepDriver(sweep_poses(n, seed), 1.0 / cfg.camera_rate_hz),
                 force=True)
    session = read_session(path)
    return still_poses(session.motors, track_still(session), session.truth, str(path))


def true_params(build_seed: int) -> np.ndarray:
    """The seeded build in the arm model's parameter order (independent truth)."""
    d = as_built(build_seed).as_dict()
    return np.array([d["base_tag_x_m"], d["base_tag_y_m"], d["pan_offset_rad"], d["ext_zero_m"],
                     d["pinion_radius_m"], 0.0, d["ee_tag_lateral_m"]])


def print_cost(t0: float, c0: float) -> None:
    """Wall and CPU time since (perf_counter t0, process_time c0), the loops' subprocesses'
    CPU counted apart (they run as `stabilize` children)."""
    children = os.times()
    print(f"time: {time.perf_counter() - t0:.0f} s wall, {time.process_time() - c0:.0f} s CPU "
          f"in this process + {children.children_user + children.children_system:.0f} s in "
          "the closed loops' subprocesses")


def loop(args: list[str], log: Path | None = None) -> dict:
    """One `stabilize --json` run; with log, its per-tick errors from HOLD_FROM_S on (the true
    end-effector relative to its true start) as `hold_mean_abs_d{x,y}_mm`."""
    extra = [] if log is None else ["--log", str(log), "--force"]
    out = subprocess.run([sys.executable, "-m", "stabilizer.app.stabilize_cli", *args, *extra,
                          "--json"], capture_output=True, text=True, cwd=ROOT, check=True)
    run = json.loads(out.stdout)
    if log is not None:
        ticks = np.genfromtxt(log, delimiter=",", names=True)
        hold = ticks[ticks["t"] >= HOLD_FROM_S]
        for a in "xy":
            run[f"hold_mean_abs_d{a}_mm"] = float(np.mean(np.abs(hold[f"err_d{a}"])) * 1e3)
    return run


def true_build_file(path: Path, calibration: dict, build_seed: int) -> Path:
    """A calibration file holding the seeded build's own parameters (the loop's reference)."""
    path.write_text(json.dumps({**calibration, "params": true_params(build_seed).tolist()}))
    return path


def paired(calibrated: list[float], nominal: list[float]) -> dict:
    """Paired per-seed differences calibrated - nominal: mean, standard error, the one-sided
    LEVEL upper bound of the mean (Student t), and how many seeds each side wins."""
    d = np.asarray(calibrated) - np.asarray(nominal)
    se = float(d.std(ddof=1) / np.sqrt(len(d))) if len(d) > 1 else float("nan")
    upper = float(d.mean() + student_t.ppf(LEVEL, len(d) - 1) * se) if len(d) > 1 \
        else float("nan")
    return {"diff": d.tolist(), "mean": float(d.mean()), "se": se, "upper": upper,
            "better": int(np.sum(d < 0)), "worse": int(np.sum(d > 0))}


@click.command()
@click.option("--seeds", default=5, show_default=True)
def main(seeds: int) -> None:
    t0, c0 = time.perf_counter(), time.process_time()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        shift = shift_motion(Path(tmp) / "shift.csv")
        for s in range(seeds):
            train = sweep(Path(tmp) / f"train{s}", s, s, TRAIN_POSES)
            held = sweep(Path(tmp) / f"held{s}", s, s + HELD_OUT_SEED_OFFSET, HELD_OUT_POSES)
            cal = calibrate_arm(train)
            arm = Path(tmp) / f"arm{s}.json"
            arm.write_text(json.dumps(report(cal, train, "bench", None)))
            mc = monte_carlo(cal, held.pan_rad, held.ext_motor_rad, seed=s)
            e = end_effector_m(cal.params, held.base_tag_xy_m, held.pan_rad,
                               held.ext_motor_rad) - held.true_ee_xy_m
            inside = np.abs(e) <= mc["k_normal"] * np.array(mc["u_total_m"])
            truth = true_params(s)
            idx = [PARAM_NAMES.index(n) for n in cal.identifiable]
            z = (cal.params[idx] - truth[idx]) / cal.std[idx]
            row = {"seed": s, "poses": len(train), "held_out": len(held),
                   "nominal_mm": float(ee_errors_m(NOMINAL_PARAMS, held).mean() * 1e3),
                   "calibrated_mm": float(ee_errors_m(cal.params, held).mean() * 1e3),
                   "true_params_mm": float(ee_errors_m(truth, held).mean() * 1e3),
                   "max_abs_z": float(np.max(np.abs(z))), "condition": cal.condition_number,
                   "u_param_mm": [v * 1e3 for v in mc["u_m"]],
                   "u_total_mm": [v * 1e3 for v in mc["u_total_m"]],
                   "held_out_rms_mm": np.sqrt(np.mean(e ** 2, axis=0) * 1e6).tolist(),
                   "inside_95": int(inside.sum()), "axis_cases": int(inside.size)}
            files = {"nominal": [], "calibrated": ["--arm-calibration", str(arm)],
                     "true": ["--arm-calibration", str(true_build_file(
                         Path(tmp) / f"true{s}.json", json.loads(arm.read_text()), s))]}
            for name, extra in LOOPS.items():
                base = ["--as-built", str(s), "--seed", str(s),
                        *(a.format(shift=shift) for a in extra)]
                for kind in KINEMATICS:
                    r = loop([*base, *files[kind]],
                             Path(tmp) / "log.csv" if name == "shift" else None)
                    assert r["error_source"] == "truth"
                    for a in "xy":
                        row[f"{name}_{kind}_d{a}_mm"] = r[f"mean_abs_d{a}_cm"] * 10
                        if name == "shift":
                            row[f"hold_{kind}_d{a}_mm"] = r[f"hold_mean_abs_d{a}_mm"]
                    row[f"{name}_{kind}_target_mm"] = r["target_error_mm"]
            rows.append(row)
            print(json.dumps(row), flush=True)
    mean = lambda k: float(np.mean([r[k] for r in rows]))  # noqa: E731
    print(f"\nas-built arms, seeds 0..{seeds - 1}: end-effector error on held-out poses "
          "(base tag + encoders through the model, against truth.csv)")
    print(f"  nominal kinematics     {mean('nominal_mm'):.3f} mm mean")
    print(f"  calibrated (40 poses)  {mean('calibrated_mm'):.3f} mm mean  target <= "
          f"{TARGET_CALIBRATED_MM} mm  "
          f"{'PASS' if mean('calibrated_mm') <= TARGET_CALIBRATED_MM else 'FAIL'}")
    print(f"  the seeded build's own parameters {mean('true_params_mm'):.3f} mm mean (they do "
          "not absorb the lens distortion at the base tag as the fitted ones do)")
    cover = sum(r["inside_95"] for r in rows) / sum(r["axis_cases"] for r in rows)
    print(f"  95 % coverage of the held-out true end-effector per axis by u_total (parameters "
          f"+ fit residual): {100 * cover:.1f} % (u_param alone "
          f"{np.mean([r['u_param_mm'] for r in rows]):.3f} mm, u_total "
          f"{np.mean([r['u_total_mm'] for r in rows]):.3f} mm, held-out RMS "
          f"{np.mean([r['held_out_rms_mm'] for r in rows]):.3f} mm)")
    print(f"  worst |z| of the identified parameters against the seeded truth: "
          f"{max(r['max_abs_z'] for r in rows):.2f}")
    print("closed loop (true end-effector; Table 4: relative to its true start position); "
          "paired: calibrated - nominal per seed, mean +/- standard error, one-sided "
          f"{100 * LEVEL:.0f} % upper bound against a {NONINFERIORITY_MARGIN_MM} mm margin")
    for name in (n for loop_name in LOOPS
                 for n in ((loop_name, "hold") if loop_name == "shift" else (loop_name,))):
        label = f"shift from {HOLD_FROM_S:g} s (hold)" if name == "hold" else name
        for a in "xy":
            k = {kind: f"{name}_{kind}_d{a}_mm" for kind in KINEMATICS}
            n, c, t = (mean(k[kind]) for kind in KINEMATICS)
            print(f"  {label:<5} mean |d{a}|: nominal {n:.3f} mm, --arm-calibration "
                  f"{c:.3f} mm  not worse: {'PASS' if c <= n else 'FAIL'}  (the seeded "
                  f"build's own parameters {t:.3f} mm)")
            p = paired([r[k["calibrated"]] for r in rows], [r[k["nominal"]] for r in rows])
            q = paired([r[k["calibrated"]] for r in rows], [r[k["true"]] for r in rows])
            verdict = ("n/a" if not np.isfinite(p["upper"]) else "PASS"
                       if p["upper"] <= NONINFERIORITY_MARGIN_MM else "FAIL")
            print(f"        paired {' '.join(f'{v:+.3f}' for v in p['diff'])}: mean "
                  f"{p['mean']:+.3f} +/- {p['se']:.3f} mm, calibrated better in "
                  f"{p['better']}/{len(rows)}, worse in {p['worse']}/{len(rows)}; upper "
                  f"bound {p['upper']:+.3f} mm  non-inferior: {verdict}; calibrated - "
                  f"true build {q['mean']:+.3f} +/- {q['se']:.3f} mm")
        if name != "hold":
            n, c, t = (mean(f"{name}_{kind}_target_mm") for kind in KINEMATICS)
            print(f"  {label:<5} mean distance from the loop's target: nominal {n:.3f} mm, "
                  f"--arm-calibration {c:.3f} mm, true build {t:.3f} mm")
    print_cost(t0, c0)


if __name__ == "__main__":
    main()
