"""kincal benchmark: every acceptance figure of kinematic calibration (MDH calibration with
Monte Carlo uncertainty; the configuration-to-error forest protocol) on the ipa UR10
laser-tracker data (docs/reference.md §9) and on synthetic as-built robots.

Run from the project root:  python benchmarks/kincal_bench.py [--seeds 5] [--n-jobs 1]
Needs ../shared/data/robot_accuracy/ipa. CPU heavy (a few minutes on one core).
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

from sysid.kincal import propagate, robots  # noqa: E402
from sysid.kincal.chain import fk  # noqa: E402
from sysid.kincal.chain_fit import (  # noqa: E402
    FitOptions,
    calibrate,
    errors_mm,
    registered_chain,
)
from sysid.kincal.compensation import compensate  # noqa: E402
from sysid.kincal.compiled_chain import compile_chain  # noqa: E402
from sysid.kincal.data import load_ipa, load_ipa_handeye, split  # noqa: E402
from sysid.kincal.dh import build_chain  # noqa: E402
from sysid.kincal.handeye import solve as solve_handeye  # noqa: E402
from sysid.kincal.lm_fit import CalibrationFailed  # noqa: E402
from sysid.kincal.residual_models import (  # noqa: E402
    FOREST_TEST_SHARE,
    GP_MAX_TRAIN,
    GP_SPEC,
    R2_CONVENTIONS,
    FlatForest,
    ForestSpec,
    cv_forest,
    cv_tree_settings,
    fit_forest,
    forest_mlp_table,
    format_forest_mlp_table,
    gce_forest,
    r2,
    scores,
)
from sysid.kincal.select import N_FOLDS, cv_folds, select_options  # noqa: E402
from sysid.kincal.smooth import backfit  # noqa: E402
from sysid.kincal.synth import as_built, measure, random_joints  # noqa: E402

IPA = ROOT.parent / "shared" / "data" / "robot_accuracy" / "ipa"
FILES = {"A": "Series_A/measurements_grid.csv",
         "B": "Series_B/measurements_joint_configurations.csv",
         "D": "Series_D/measurements_iso_cubes.csv"}
HANDEYE_FILE = "calibration_handeye.csv"
"""The series' registration measurements (flange pose and measured probe pose, B and D)."""
PRIOR_SIGMA = 1.0
"""The benchmark's ridge prior (mm / mrad), declared before any run: the order of a robot's
manufacturing tolerances and the 1 mm ~ 1 mrad scale of the identifiability analysis."""
FIELD_MM = 0.2
"""Amplitude of the synthetic as-built UR10's smooth unmodelled field (declared a priori)."""
GRAVITY = FitOptions(gravity=True)
HYBRID = FitOptions(gravity=True, harmonics=2)
"""The hybrid of the seed-001 comparison, declared a priori (no selection on that split)."""
HYBRID_FOREST = ForestSpec("et", 1.0)
"""Its forest: extremely randomised trees (smooth error fields, docstring of ForestSpec)."""
HARMONIC_CHOICES = (0, 1, 2)
"""Joint-angle harmonic orders the cross-validation inside each training set chooses from
(with the gravity terms always on: the arm carries its own weight)."""
HIGH_HARMONIC_ORDER = 6
"""A high harmonic order the cross-validation also chooses, always with a prior on the
harmonic amplitudes (HARMONIC_PRIOR_CHOICES): unshrunk, high orders swing on held-out grid
points. Under the prior the order is a ceiling, not the complexity (orders 1..6 nest the lower
ones and the prior shrinks what the data do not carry), so the CV chooses the prior's sigma,
not intermediate orders: fewer candidates, less selection noise in the few-fold CV."""
HARMONIC_PRIOR_CHOICES = (0.1, 0.3, 1.0)
"""Prior sigmas (mrad) of the harmonic amplitudes: they span the transmission error of a
harmonic drive, of the order of one arc-minute (0.29 mrad)."""
ORIENTATION_WEIGHT = 0.3
"""Weight of the measured probe orientation's rows (times their maximum-likelihood weight)
where the CV chooses whether to use them: 0.3 beat both positions alone and the ML weight 1 on
the CV inside the training halves of D and A (every seed). The ML weight overcounts them: their
residual (about 0.4 mrad) is the T-Mac's own systematic, correlated over poses (it follows the
probe's roll, wrist 3), not independent noise."""
PRIOR_FACTORS = (0.1, 0.3, 1.0, 3.0)
"""Where a case has a prior, the cross-validation also chooses its sigma among these multiples
of PRIOR_SIGMA."""


def _hdr(text: str) -> None:
    click.echo(f"\n== {text}")


def _mark(ok: bool) -> str:
    return "reached" if ok else "NOT reached"


def fk_vs_commanded(data) -> None:
    _hdr("FK of the logged joints (ur_kin.cpp UR10 + 109 mm probe) vs commanded positions")
    chain = build_chain(robots.UR10)
    for name, poses in data.items():
        e = np.linalg.norm(fk(chain, chain.nominal, poses.q) - poses.goal_mm, axis=1)
        extra = f"   target <= 0.1 mm: {_mark(np.median(e) <= 0.1)}" if name == "B" else ""
        click.echo(f"series {name}: {len(poses)} poses, median {np.median(e):.4f} mm, "
                   f"max {e.max():.3f} mm{extra}")


def synthetic_recovery(seeds: int) -> None:
    _hdr("Synthetic recovery: UR10 +/-0.5 mm / 0.5 mrad, 200 poses, 0.02 mm noise")
    z, held = [], []
    for seed in range(seeds):
        robot = as_built(robots.UR10, seed)
        cal = calibrate(robots.UR10, measure(robot, random_joints(200, 6, 100 + seed), 0.02,
                                             7 + seed))
        q_test = random_joints(1000, 6, 50 + seed)
        held.append(errors_mm(cal.predict(q_test), robot.position(q_test))["mean_mm"])
        big = measure(robot, random_joints(3000, 6, 60 + seed), 0.0, 0)
        ref = calibrate(robots.UR10, big, FitOptions(reject_outliers=False,
                                                     fixed=cal.unidentifiable), cal.chain.base0)
        idx = [cal.chain.names.index(n) for n in cal.identifiable]
        z.extend((cal.params[idx] - ref.params[idx]) / cal.std[idx])
    z = np.array(z)
    click.echo(f"held-out mean error per seed: {', '.join(f'{h:.4f}' for h in held)} mm; "
               f"worst {max(held):.4f} (target < 0.05: {_mark(max(held) < 0.05)})")
    click.echo(f"standardised errors of {len(z)} identified parameters ({seeds} seeds): mean "
               f"{z.mean():+.3f} (target |.| <= 0.2: {_mark(abs(z.mean()) <= 0.2)}), std "
               f"{z.std():.3f} (target 0.7-1.3: {_mark(0.7 <= z.std() <= 1.3)})")


def _one(poses, spec, seed, prior, forest=True, n_jobs=1):
    """Nominal / calibrated / forest test means (mm) of one split, the error model and the
    forest chosen by cross-validation inside the training half; None where the fit fails."""
    tr, te = split(poses, spec, seed)
    train = poses.take(tr)
    nom = registered_chain(robots.UR10, train)
    e_nom = errors_mm(fk(nom, nom.nominal, poses.q[te]), poses.xyz_mm[te])["mean_mm"]
    kind = spec.partition(":")[0]
    priors = [prior] if prior is None else [prior * f for f in PRIOR_FACTORS]
    candidates = [FitOptions(gravity=True, harmonics=h, prior_sigma=p)
                  for h in HARMONIC_CHOICES for p in priors]
    candidates += [FitOptions(gravity=True, harmonics=HIGH_HARMONIC_ORDER, prior_sigma=p,
                              harmonic_prior_sigma=hp, orientation_weight=w)
                   for w in (None, ORIENTATION_WEIGHT) for hp in HARMONIC_PRIOR_CHOICES
                   for p in priors]
    try:
        options, _ = select_options(robots.UR10, train, candidates, kind, seed=seed)
        cal = calibrate(robots.UR10, train, options)
    except CalibrationFailed as exc:
        return e_nom, None, None, str(exc), None, None
    pred = cal.predict(poses.q[te])
    e_cal = errors_mm(pred, poses.xyz_mm[te])
    e_f, choice = None, f"h{options.harmonics}"
    if options.harmonic_prior_sigma is not None:
        choice += f"/{options.harmonic_prior_sigma:g}"
    if options.orientation_weight is not None:
        choice += f" rot{options.orientation_weight:g}"
    if prior is not None:
        choice += f" prior {options.prior_sigma:g}"
    if forest:
        keep = np.setdiff1d(np.arange(len(train)), cal.outliers)
        kept = train.take(keep)
        resid = kept.xyz_mm - cal.predict(kept.q)
        fspec, _ = cv_forest(kept.q, resid, cv_folds(kept, kind, seed=seed), seed, n_jobs)
        f = fit_forest(kept.q, resid, seed, n_jobs, fspec)
        e_f = errors_mm(pred + f.predict(poses.q[te]), poses.xyz_mm[te])["mean_mm"]
        choice += f" {fspec.kind}" + ("" if fspec.kind == "gp" else f"{fspec.max_features:g}")
    return e_nom, e_cal, e_f, "", cal, choice


def real_data(data, seeds: int, n_jobs: int) -> None:
    _hdr(f"Real data (geometric + gravity + harmonics of order h; a residual model: forest, "
         f"extra trees, boosting or, up to {GP_MAX_TRAIN} poses, a Gaussian process; h and the "
         f"residual model chosen by {N_FOLDS}-fold CV inside each training set), test means "
         f"over {seeds} seeds")
    cases = [("B", "random:0.5", None, 0.36, 0.21), ("D", "random:0.5", None, 0.30, 0.23),
             ("D", "random:0.5", PRIOR_SIGMA, 0.30, 0.23),
             ("A", "grouped:0.5", None, 0.37, 0.19),
             ("D", "chrono:0.5", None, None, None),
             ("D", "chrono:0.5", PRIOR_SIGMA, 0.75, None)]
    for name, spec, prior, t_cal, t_f in cases:
        rows = [_one(data[name], spec, s, prior, forest=t_f is not None, n_jobs=n_jobs)
                for s in range(seeds if not spec.startswith("chrono") else 1)]
        label = f"{name} {spec:<12} prior {'CV' if prior else '-':<4}"
        nominal = np.mean([r[0] for r in rows])
        failed = [r for r in rows if r[1] is None]
        if failed:
            click.echo(f"{label}: nominal {nominal:.3f} mm; fit FAILED (exit 3) in "
                       f"{len(failed)}/{len(rows)}: {failed[0][3]}")
            continue
        cal_mean = np.mean([r[1]["mean_mm"] for r in rows])
        cal_max = max(r[1]["max_mm"] for r in rows)
        cond = np.mean([r[4].condition_number for r in rows])
        text = (f"{label}: nominal {nominal:.3f} -> calibrated {cal_mean:.3f} mm "
                f"(max {cal_max:.2f}, cond {cond:.0f}, {len(rows[0][4].identifiable)} of "
                f"{len(rows[0][4].chain.params)} identifiable; CV chose "
                f"{', '.join(r[5] for r in rows)})")
        if t_cal is not None:
            text += f" target <= {t_cal}: {_mark(cal_mean <= t_cal)}"
        click.echo(text)
        if t_f is not None:
            f_mean = np.mean([r[2] for r in rows])
            click.echo(f"{'':<{len(label)}}  with the residual model {f_mean:.3f} mm target <= "
                       f"{t_f}: {_mark(f_mean <= t_f)}")
    click.echo("(the D chronological split scores one split: the halves are fixed)")


def _forest_protocol_errors(poses, handeye, tr) -> dict:
    """The nominal-error variants measured for the forest study's protocol: {label: (N,3)
    mm}."""
    base = build_chain(robots.UR10)
    meas_base = handeye.to_base(poses.xyz_mm)
    nom = registered_chain(robots.UR10, poses.take(tr))
    return {
        "hand-eye registration, measured - nominal FK (adopted)":
            meas_base - fk(base, base.nominal, poses.q),
        "hand-eye registration, measured - commanded (Goal)": meas_base - poses.goal_mm,
        "Kabsch fit on the training poses, measured - nominal FK":
            poses.xyz_mm - fk(nom, nom.nominal, poses.q),
    }


def forest_protocol(data, seeds: int, n_jobs: int) -> None:
    """The configuration-to-error forest study's §4.3 on B and D. Its nominal error is
    P_actual - P_nominal with the tracker registered to the robot base in the measurement
    software before any sample is taken (§4.1), P_nominal the controller's theoretical DH
    position: here the series' own hand-eye registration file (calibration_handeye.csv,
    solved by handeye.solve) and the nominal FK of the logged joints. The former
    registration, a rigid fit of the nominal model onto the training poses, is not the
    study's: it takes the rigid part of the robot's error out of the nominal error. Inputs
    and targets z-scored (§4.3.1), R^2 scikit-learn's uniform average; the other variants are
    printed beside it, none is chosen by its score."""
    _hdr("The forest study's protocol: RF100 vs MLP 6-150-75-3 on the nominal error, 80/20 "
         "random, "
         "z-scored; tracker registered to the base by the series' hand-eye file; beside them "
         "the hybrid (gravity + harmonics calibration plus extra trees on its residual, "
         "predicting the same nominal error)")
    for name in ("B", "D"):
        poses = data[name]
        h = load_ipa_handeye((IPA / FILES[name]).parent / HANDEYE_FILE)
        handeye = solve_handeye(h.flange_mm, h.probe_mm)
        t = handeye.flange_from_probe[:3, 3]
        nominal = build_chain(robots.UR10)
        click.echo(f"series {name}: hand-eye registration from {len(h.flange_mm)} poses: "
                   f"RMS {handeye.rms_mm:.3f} mm / {handeye.rms_mrad:.3f} mrad; probe "
                   f"{np.linalg.norm(t):.2f} mm from the flange (Trafo_TM_F_init: "
                   f"{robots.UR10_PROBE_MM:.1f})")
        r2v: dict = {}
        r2_h, r2_cv, chosen = [], [], []
        for seed in range(seeds):
            tr, te = split(poses, f"random:{1 - FOREST_TEST_SHARE}", seed)
            train = poses.take(tr)
            errs = _forest_protocol_errors(poses, handeye, tr)
            for label, err in errs.items():
                f = gce_forest(seed, n_jobs).fit(poses.q[tr], err[tr])
                pred = f.predict(poses.q[te])
                r2v.setdefault(label, []).append([r2(err[te], pred, c) for c in R2_CONVENTIONS])
            err = next(iter(errs.values()))
            # the stopping rule the forest study leaves open, by 3-fold CV inside the training set
            setting, _ = cv_tree_settings(poses.q[tr], err[tr], cv_folds(train, "random",
                                                                         seed=seed), seed,
                                          n_jobs)
            f = gce_forest(seed, n_jobs, *setting).fit(poses.q[tr], err[tr])
            r2_cv.append(r2(err[te], f.predict(poses.q[te])))
            chosen.append(setting)
            # the hybrid: its prediction of the nominal error is calibrated + forest - nominal
            # D needs the prior as in the real-data figures (its cubes excite too little)
            cal = calibrate(robots.UR10, train, replace(
                HYBRID, prior_sigma=None if name == "B" else PRIOR_SIGMA))
            keep = np.setdiff1d(np.arange(len(tr)), cal.outliers)
            resid = train.xyz_mm[keep] - cal.predict(train.q[keep])
            f = fit_forest(train.q[keep], resid, seed, n_jobs, HYBRID_FOREST)
            hyb = handeye.to_base(cal.predict(poses.q) + f.predict(poses.q)) - fk(
                nominal, nominal.nominal, poses.q)
            hybrid = {"train": scores(err[tr], hyb[tr]), "test": scores(err[te], hyb[te])}
            r2_h.append(hybrid["test"]["r2"])
            if seed == 0:
                table = forest_mlp_table(poses.q[tr], err[tr], poses.q[te], err[te], seed, n_jobs)
                table["Hybrid"] = hybrid
                click.echo(f"series {name}, seed 0 (Table-2 layout, adopted nominal error):")
                click.echo(format_forest_mlp_table(table))
        for label, v in r2v.items():
            v = np.array(v)
            click.echo(f"  {label}: test R^2 over {seeds} seeds " + ", ".join(
                f"{c.replace('_', ' ')} {v[:, i].mean():.4f}" for i, c in
                enumerate(R2_CONVENTIONS)) + f" (uniform per seed "
                f"{', '.join(f'{x:.3f}' for x in v[:, 0])})")
        click.echo(f"  adopted, tree stopping rule by CV inside the training set (chose "
                   f"{', '.join(f'depth {d} leaf {m}' for d, m in chosen)}): test R^2 "
                   f"{np.mean(r2_cv):.4f}")
        first = next(iter(_forest_protocol_errors(poses, handeye, tr).values()))
        offset = float(np.linalg.norm(first.mean(axis=0)))
        click.echo(f"  (flattened R^2 counts the {offset:.1f} mm mean offset the hand-eye "
                   "registration leaves between the axes as explained variance: printed, not "
                   "used)")
        mean = np.array(next(iter(r2v.values())))[:, 0].mean()
        click.echo(f"series {name}: GCE-Forest test R^2 (adopted protocol, uniform average) "
                   f"mean {mean:.4f}; hybrid mean {np.mean(r2_h):.4f} (min {min(r2_h):.4f}); "
                   f"target >= 0.92: GCE-Forest {_mark(mean >= 0.92)}, hybrid "
                   f"{_mark(np.mean(r2_h) >= 0.92)}")


def monte_carlo(data, seeds: int, options: FitOptions = GRAVITY, detail: bool = True) -> None:
    model = "geometric+gravity" if options.gravity else "geometric"
    _hdr(f"Monte Carlo (the MDH calibration study's): B, 50 calibration poses, the rest held "
         f"out ({model})")
    cover, cover_g, cover_p, ratios = [], [], [], []
    for seed in range(seeds):
        poses = data["B"]
        tr, te = split(poses, f"random:{50 / len(poses)}", seed)
        cal = calibrate(robots.UR10, poses.take(tr), options)
        frame = propagate.robot_frame(cal)
        q_cal = poses.q[tr]
        t0 = time.perf_counter()
        mean, cov_mc, interval = propagate.monte_carlo(cal, q_cal, 10_000, seed, frame)
        mc_s = time.perf_counter() - t0
        cov_lin = propagate.linearised_cov(cal, q_cal, frame)
        u_mc = np.sqrt(np.diagonal(cov_mc, axis1=1, axis2=2))
        u_lin = np.sqrt(np.diagonal(cov_lin, axis1=1, axis2=2))
        ratios.append(np.abs(u_mc / u_lin - 1).max())
        # held-out coverage: the linearised covariance (equal to the sampled one within the
        # ratio above) plus the residual covariance, in the robot frame
        cov_te = propagate.linearised_cov(cal, poses.q[te], frame)
        res = frame[:3, :3].T @ cal.residual_cov_mm2 @ frame[:3, :3]
        # the ellipsoid's radius from the 50 calibration poses' leave-one-out distances
        r2 = propagate.conformal_radius2(cal, q_cal, poses.xyz_mm[tr])
        c = propagate.coverage(cov_te, res, propagate.to_frame(frame, cal.predict(poses.q[te])),
                               propagate.to_frame(frame, poses.xyz_mm[te]), dof=cal.dof,
                               radius2=r2)
        cover.append(c["with_residual"]["ellipsoid"])
        cover_g.append(c["with_residual"]["ellipsoid_gaussian"])
        cover_p.append(c["parameters"]["ellipsoid"])
        if seed == 0 and detail:
            click.echo(f"seed 0: 10,000 draws over {len(q_cal)} poses in {mc_s:.2f} s "
                       "(library call, wall clock)")
            click.echo("u per axis, RMS over the 50 poses (MC / linearised): " + ", ".join(
                f"{a} {np.sqrt(np.mean(u_mc[:, i] ** 2)):.4f} / "
                f"{np.sqrt(np.mean(u_lin[:, i] ** 2)):.4f}" for i, a in enumerate("xyz"))
                + " mm")
            click.echo("Table 3 layout (first calibration pose, robot base frame):")
            click.echo(propagate.format_table3(propagate.table3(mean[0], u_mc[0], interval[0])))
            click.echo("Sensitivity ranking (RMS over the 50 calibration poses):")
            click.echo(propagate.format_sensitivity(propagate.sensitivity(cal, q_cal)))
            click.echo("per-axis coverage with residual: " + ", ".join(
                f"{a} {100 * v:.1f} %" for a, v in zip("xyz", c["with_residual"]["per_axis"])))
    worst = max(ratios)
    click.echo(f"max |u_MC / u_lin - 1| over poses, axes and {seeds} seeds: {100 * worst:.2f} % "
               f"(target within 5 %: {_mark(worst <= 0.05)})")
    click.echo(f"95 % coverage of held-out poses, parameter covariance alone: "
               f"{100 * np.mean(cover_p):.1f} % (per seed "
               f"{', '.join(f'{100 * v:.1f}' for v in cover_p)})")
    click.echo(f"95 % coverage with the residual variance, Gaussian radius 3 F(3, dof): "
               f"{100 * np.mean(cover_g):.1f} % (per seed "
               f"{', '.join(f'{100 * v:.1f}' for v in cover_g)})")
    m = 100 * np.mean(cover)
    click.echo(f"95 % coverage with the residual variance, radius from the calibration poses' "
               f"leave-one-out distances (jackknife conformal): {m:.1f} % (per seed "
               f"{', '.join(f'{100 * v:.1f}' for v in cover)}) target 93-97 %: "
               f"{_mark(93 <= m <= 97)}")


def compensation(n_jobs: int) -> None:
    _hdr(f"Compensation: synthetic as-built UR10 (+/-0.5 mm / mrad, smooth field "
         f"{FIELD_MM} mm, 0.02 mm noise, 2000 calibration poses)")
    robot = as_built(robots.UR10, 11, field_amplitude_mm=FIELD_MM)
    train = measure(robot, random_joints(2000, 6, 12, span_rad=2.5), 0.02, 13)
    cal = calibrate(robots.UR10, train)
    keep = np.setdiff1d(np.arange(len(train)), cal.outliers)
    forest = fit_forest(train.q[keep], train.xyz_mm[keep] - cal.predict(train.q[keep]), 0,
                        n_jobs)
    flat = FlatForest.from_sklearn(forest)
    # the smooth field backfitted with the geometry, a forest on what both leave
    cal_s, field = backfit(robots.UR10, train)
    keep_s = np.setdiff1d(np.arange(len(train)), cal_s.outliers)
    rest = train.xyz_mm[keep_s] - cal_s.predict(train.q[keep_s]) - field.predict(
        train.q[keep_s])
    flat_s = FlatForest.from_sklearn(fit_forest(train.q[keep_s], rest, 0, n_jobs))

    def smooth_residual(q):
        return field.predict(q) + flat_s.predict(q)

    q_cmd = random_joints(200, 6, 14, span_rad=2.5)
    nominal = registered_chain(robots.UR10, train)
    target = fk(nominal, nominal.nominal, q_cmd)  # where the nominal model says q_cmd goes
    before = np.linalg.norm(robot.position(q_cmd) - target, axis=1)
    fast = compile_chain(cal.chain, cal.params)  # once per calibration, not per target
    fast_s = compile_chain(cal_s.chain, cal_s.params)
    geo = compensate(fast, q_cmd, target)
    hyb = compensate(fast, q_cmd, target, flat.predict)
    # the Gaussian process on the same residual (the CV's choice for small sets)
    gp = fit_forest(train.q[keep], train.xyz_mm[keep] - cal.predict(train.q[keep]), 0, n_jobs,
                    GP_SPEC)
    gpc = compensate(fast, q_cmd, target, gp.predict)
    gp_us, gp_cpu_us = [], []
    for i in range(50):
        t1, c1 = time.perf_counter(), time.process_time()
        compensate(fast, q_cmd[i:i + 1], target[i:i + 1], gp.predict)
        gp_us.append(1e6 * (time.perf_counter() - t1))
        gp_cpu_us.append(1e6 * (time.process_time() - c1))
    t0, c0 = time.perf_counter(), time.process_time()
    smo = compensate(fast_s, q_cmd, target, smooth_residual)
    batch_us = 1e6 * (time.perf_counter() - t0) / len(q_cmd)
    batch_cpu_us = 1e6 * (time.process_time() - c0) / len(q_cmd)
    singles, singles_cpu = [], []
    for i in range(50):
        t1, c1 = time.perf_counter(), time.process_time()
        compensate(fast_s, q_cmd[i:i + 1], target[i:i + 1], smooth_residual)
        singles.append(time.perf_counter() - t1)
        singles_cpu.append(time.process_time() - c1)
    for label, res in (("calibrated model only", geo), ("calibrated + forest", hyb),
                       (f"calibrated + GP ({np.median(gp_us):.0f} us [{np.median(gp_cpu_us):.0f}"
                        " CPU]/target)", gpc),
                       ("backfitted + smooth field + forest", smo)):
        e = np.linalg.norm(robot.position(res.q) - target, axis=1)
        click.echo(f"{label:<35}: landed on the truth mean {e.mean():.4f}, p95 "
                   f"{np.percentile(e, 95):.4f}, max {e.max():.4f} mm "
                   f"({res.iterations} iterations, model miss max {res.miss_mm.max():.1e} mm)")
    e = np.linalg.norm(robot.position(smo.q) - target, axis=1)
    click.echo(f"uncompensated: mean {before.mean():.3f} mm; target: within 0.05 mm "
               f"(max {e.max():.4f}: {_mark(e.max() <= 0.05)}; mean {e.mean():.4f})")
    med = 1e6 * float(np.median(singles))
    med_cpu = 1e6 * float(np.median(singles_cpu))
    click.echo(f"time per target: {batch_us:.0f} us [{batch_cpu_us:.0f} us CPU] in a batch of "
               f"200, {med:.0f} us [{med_cpu:.0f} us CPU] for one target alone (median of 50; "
               f"target < 1000 us: {_mark(med < 1000)})")


def cli_timings() -> None:
    _hdr("CLI timings (wall clock on a shared machine; CPU time of the child in brackets)")
    exe = str(Path(sys.executable).with_name("kincal"))
    with tempfile.TemporaryDirectory() as tmp:
        cal = str(Path(tmp) / "cal.json")
        steps = [
            ("kincal fit A (6,000 training poses, gravity, forest)",
             [exe, "fit", str(IPA / FILES["A"]), "--split", "grouped:0.504", "--model",
              "geometric+gravity", "--residual", "forest", "--save", cal, "--json"], 10.0),
            ("kincal mc cal.json --draws 10000 (50 poses)",
             [exe, "mc", cal, "--draws", "10000", "--json"], 5.0),
        ]
        for label, cmd, limit in steps:
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            p = subprocess.run(cmd, capture_output=True, text=True)
            wall = time.perf_counter() - t0
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
            extra = ""
            if p.returncode == 0 and '"n_train"' in p.stdout:
                r = json.loads(p.stdout)
                extra = (f"; n_train {r['n_train']}, test calibrated "
                         f"{r['calibrated']['mean_mm']:.3f}, forest "
                         f"{r['compensated']['mean_mm']:.3f} mm")
            click.echo(f"{label}: exit {p.returncode}, {wall:.2f} s [{cpu:.2f} s CPU] "
                       f"(target < {limit:.0f} s: {_mark(wall < limit)}){extra}")
        bad = Path(tmp) / "m.csv"
        poses = load_ipa(IPA / FILES["D"])
        rows = np.column_stack([poses.q[:100], poses.xyz_mm[:100] / 1000])
        bad.write_text("q1,q2,q3,q4,q5,q6,x,y,z\n" + "\n".join(
            ",".join(f"{v:.8g}" for v in r) for r in rows) + "\n")
        for label, cmd in (("metres for mm", [exe, "fit", str(bad), "--format", "csv"]),
                           ("ipa file read as csv",
                            [exe, "fit", str(IPA / FILES["D"]), "--format", "csv"]),
                           ("D chronological, no prior",
                            [exe, "fit", str(IPA / FILES["D"]), "--split", "chrono:0.5"])):
            p = subprocess.run(cmd, capture_output=True, text=True)
            click.echo(f"{label}: exit {p.returncode}: {p.stderr.strip()}")


@click.command()
@click.option("--seeds", default=5, show_default=True, help="Seeds (splits) per figure.")
@click.option("--n-jobs", default=1, show_default=True, help="Forest threads.")
@click.option("--only", "only", multiple=True,
              type=click.Choice(["fk", "synthetic", "real", "forest-protocol", "mc", "compensation",
                                 "cli"]), help="Run only these sections (default: all).")
def main(seeds: int, n_jobs: int, only) -> None:
    """Print every acceptance figure of the kinematic calibration."""
    if not IPA.is_dir():
        raise click.ClickException(f"data set not found at {IPA}")
    t0, c0 = time.perf_counter(), time.process_time()
    data = {k: load_ipa(IPA / v) for k, v in FILES.items()}
    sections = {
        "fk": lambda: fk_vs_commanded(data),
        "synthetic": lambda: synthetic_recovery(seeds),
        "real": lambda: real_data(data, seeds, n_jobs),
        "forest-protocol": lambda: forest_protocol(data, seeds, n_jobs),
        "mc": lambda: (monte_carlo(data, seeds),
                       monte_carlo(data, seeds, FitOptions(), detail=False)),
        "compensation": lambda: compensation(n_jobs),
        "cli": cli_timings,
    }
    for name, run in sections.items():
        if not only or name in only:
            run()
    click.echo(f"\n(total {time.perf_counter() - t0:.0f} s wall, "
               f"{time.process_time() - c0:.0f} s CPU of this process)")


if __name__ == "__main__":
    main()
