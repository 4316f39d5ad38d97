"""``kincal``: kinematic calibration of a robot arm from measured tool positions (MDH
calibration with error propagation and Monte Carlo uncertainty; configuration-to-error forests
with feedforward compensation; docs/reference.md §9): ``fit``, ``mc``, ``compensate``,
``report``."""

from __future__ import annotations

import json
import sys
import time

import click
import numpy as np

from clikit import (
    CONTEXT_SETTINGS,
    POSITIVE_FLOAT,
    POSITIVE_INT,
    BadInput,
    check_output,
    epilog,
    force_option,
    json_option,
    run,
    seed_option,
    write_atomic,
)
from sysid.kincal import model_file, propagate, uncertainty
from sysid.kincal.chain import fk
from sysid.kincal.chain_fit import registered_chain
from sysid.kincal.compensation import compensate
from sysid.kincal.data import (
    DataError,
    PoseSet,
    check_units,
    concat,
    leak_fraction,
    load_csv,
    load_ipa,
    split,
)
from sysid.kincal.fit_pipeline import (
    MODELS,
    FitRequest,
    calibrated,
    fit_report,
    kept_train_q,
    predictions,
)
from sysid.kincal.robots import load_robot


def _load(paths, fmt: str, n_joints: int) -> PoseSet:
    """Measured poses from one or more files of one format."""
    sets = []
    for path in paths:
        if fmt == "ipa":
            sets.append(load_ipa(path))
        else:
            sets.append(load_csv(path, n_joints))
    return concat(sets)


def _auto_format(path: str) -> str:
    """ipa when the file's header has the ipa measurement columns, else csv."""
    try:
        with open(path, encoding="utf-8-sig") as fh:
            head = fh.readline()
    except OSError as exc:
        raise BadInput(f"{path}: cannot read ({exc.strerror or exc})") from None
    return "ipa" if "measurement_x" in head and ";" in head else "csv"


def _checked(poses: PoseSet, table, label: str) -> None:
    """Unit checks of one pose set against the nominal model."""
    chain = registered_chain(table, poses) if len(poses) >= 3 else None
    revolute = np.array([lk.joint == "R" for lk in table.links if lk.joint in "RP"])
    nominal = fk(chain, chain.nominal, poses.q) if chain is not None else poses.xyz_mm
    try:
        check_units(poses, nominal, revolute)
    except DataError as exc:
        raise DataError(f"{label}: {exc}") from None


def _warn(message: str) -> None:
    click.echo(f"kincal: warning: {message}", err=True)


def _dump(obj) -> str:
    return json.dumps(obj, indent=2, default=float)


@click.group(context_settings=CONTEXT_SETTINGS, epilog=epilog("kincal"))
def cli():
    """Kinematic calibration from measured tool positions: fit, Monte Carlo uncertainty,
    compensation, report."""


def _train_test(poses, test_files, split_spec, fmt, table, seed, warnings):
    """(train, test or None) from --test files or a --split of DATA; notes go to ``warnings``."""
    if test_files:
        test_set = _load(test_files, fmt, table.n_joints)
        _checked(test_set, table, "--test")
        return poses, test_set
    if split_spec:
        tr, te = split(poses, split_spec, seed)
        if len(te) == 0 or len(tr) == 0:
            raise BadInput(f"--split {split_spec}: leaves an empty train or test set")
        leak = leak_fraction(poses, tr, te)
        if leak > 0:
            warnings.append(f"{100 * leak:.0f} % of the test poses share their commanded point "
                            "with a training pose: the test leaks; use --split grouped:F")
        return poses.take(tr), poses.take(te)
    warnings.append("no --split or --test: the scores are on the training poses")
    return poses, None


@cli.command(epilog=epilog("kincal"))
@click.argument("data", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("--format", "fmt", type=click.Choice(["ipa", "csv"]), default="ipa",
              show_default=True, help="ipa laser-tracker file or q1..qn,x,y,z CSV (rad, mm).")
@click.option("--robot", default="ur10", show_default=True,
              help="ur10, ur5, kr4, wearable, wearable-pan-ext or a robot JSON file.")
@click.option("--model", type=click.Choice([*MODELS, "auto"]), default="geometric",
              show_default=True,
              help="Gravity-deflection terms, joint-angle harmonics (orders 1-2), neither, or "
                   "auto: the one with the least cross-validated error inside the training set.")
@click.option("--residual",
              type=click.Choice(["none", "forest", "gp", "forest-cv", "smooth+forest"]),
              default="none", show_default=True,
              help="Random forest on the calibration residual (hybrid: the configuration-to-"
                   "error forest); "
                   "gp: a Gaussian process on the joints' sin/cos (up to 2,000 training "
                   "poses); forest-cv: forest, extra trees, boosted trees or (up to 2,000 "
                   "poses) the Gaussian process by cross-validation inside the training set; "
                   "smooth+forest: a Fourier field in the joints backfitted with the geometry, "
                   "then the forest.")
@click.option("--split", "split_spec", default=None,
              help="random:F, grouped:F (by pose) or chrono:F: train share F of DATA.")
@click.option("--test", "test_files", multiple=True, type=click.Path(dir_okay=False),
              help="Score every pose of these files; everything in DATA trains.")
@click.option("--prior", "prior_sigma", type=POSITIVE_FLOAT, default=None,
              help="Ridge prior: parameter deviations ~ N(0, SIGMA^2), mm / mrad.")
@click.option("--harmonics", type=click.IntRange(0, 12), default=None,
              help="Joint-angle harmonic orders 1..N on every revolute joint (overrides the "
                   "--model's; not with --model auto).")
@click.option("--harmonic-prior", "harmonic_prior", type=POSITIVE_FLOAT, default=None,
              help="Ridge prior on the harmonic amplitudes only, mrad (high orders need one).")
@click.option("--orientation-weight", "orientation_weight", type=POSITIVE_FLOAT, default=None,
              help="Fit the measured probe orientation too (ipa files), its rows at W times "
                   "their maximum-likelihood weight (1: each kind by its own residual RMS).")
@seed_option()
@click.option("--save", type=click.Path(dir_okay=False), default=None,
              help="Write the calibration (cal.json).")
@force_option
@json_option
def fit(data, fmt, robot, model, residual, split_spec, test_files, prior_sigma, harmonics,
        harmonic_prior, orientation_weight, seed, save, force, as_json):
    """Calibrate the robot's kinematic parameters from DATA."""
    save_path = check_output(save, force, "--save")
    if split_spec and test_files:
        raise BadInput("give --split or --test, not both")
    if harmonics is not None and model == "auto":
        raise BadInput("--harmonics fixes the model: give it with --model, not --model auto")
    table = load_robot(robot)
    warnings = []  # printed once the fit has succeeded: a failure stays one line
    poses = _load(data, fmt, table.n_joints)
    _checked(poses, table, "DATA")
    train_set, test_set = _train_test(poses, test_files, split_spec, fmt, table, seed, warnings)
    if residual == "gp":
        from sysid.kincal.residual_models import GP_MAX_TRAIN  # scikit-learn only when asked for
        if len(train_set) > GP_MAX_TRAIN:
            raise BadInput(f"--residual gp: {len(train_set)} training poses; the Gaussian "
                           f"process is offered up to {GP_MAX_TRAIN} (use forest)")
    # cross-validation folds inside the training set follow the split (never leak), else
    # grouped by commanded point (equal to random folds when no point repeats)
    request = FitRequest(model, residual, prior_sigma, harmonics, harmonic_prior,
                          orientation_weight, seed,
                          split_spec.partition(":")[0] if split_spec else "grouped")
    t0 = time.perf_counter()
    out, request, chosen = calibrated(table, train_set, request)
    scored = test_set if test_set is not None else train_set
    preds = predictions(table, train_set, scored, out)
    out.report = fit_report(out.cal, request, chosen, test_set, scored, preds,
                             time.perf_counter() - t0)
    out.train_q = kept_train_q(train_set.q, seed)
    out.coverage_radius2 = propagate.conformal_radius2(out.cal, train_set.q, train_set.xyz_mm)
    if save_path is not None:
        write_atomic(save_path, model_file.dumps(out))
    for message in warnings:
        _warn(message)
    if as_json:
        click.echo(_dump({k: v for k, v in out.report.items() if k != "per_pose_mm"}))
    else:
        click.echo(_human_fit(out.report))
    return 0


def _human_fit(r: dict) -> str:
    """The fit report as text."""
    lines = [f"{r['robot']} {r['model']}: {r['n_train']} training poses, {r['n_test']} test "
             f"poses (scored on {r['scored_on']})",
             f"identifiable {len(r['identifiable'])} of {len(r['parameters'])}; fixed: "
             f"{', '.join(r['unidentifiable']) or 'none'}; condition number "
             f"{r['condition_number']:.0f}; outliers {r['outliers']['count']}"]
    for key in ("nominal", "calibrated", "compensated"):
        if key in r:
            e = r[key]
            lines.append(f"{key:<11} mean {e['mean_mm']:.3f}  rms {e['rms_mm']:.3f}  "
                         f"p95 {e['p95_mm']:.3f}  max {e['max_mm']:.3f} mm")
    for c in r["correlations"]:
        lines.append(f"strong correlation {c['a']} ~ {c['b']}: r = {c['r']:+.3f}")
    return "\n".join(lines)


@cli.command(epilog=epilog("kincal"))
@click.argument("cal_file", type=click.Path(dir_okay=False))
@click.option("--poses", "poses_file", type=click.Path(dir_okay=False), default=None,
              help="Poses to propagate to (ipa or CSV); measured ones are checked for coverage.")
@click.option("--draws", type=POSITIVE_INT, default=uncertainty.MC_DRAWS, show_default=True,
              help="Monte Carlo parameter draws.")
@seed_option()
@json_option
def mc(cal_file, poses_file, draws, seed, as_json):
    """Monte Carlo and linearised uncertainty of the calibrated tool position (the MDH
    study's propagation)."""
    if draws < 2:
        raise BadInput("--draws must be at least 2")
    f = model_file.load(cal_file)
    measured = None
    if poses_file is not None:
        fmt = _auto_format(poses_file)
        poses = _load([poses_file], fmt, f.cal.table.n_joints)
        _checked(poses, f.cal.table, "--poses")
        q, measured = poses.q, poses.xyz_mm
    elif f.train_q is not None:
        q = f.train_q
    else:
        raise BadInput(f"{cal_file}: holds no poses; give --poses FILE")
    out = _mc_report(f, q, measured, draws, seed)
    click.echo(_dump(out) if as_json else _human_mc(out))
    return 0


def _mc_report(f: model_file.CalFile, q: np.ndarray, measured: np.ndarray | None, draws: int,
               seed: int) -> dict:
    """The Monte Carlo's report in the robot base frame: per-axis u, U, k, the linearised u,
    the residual's, the first pose's Table 3, the sensitivity and, for measured poses, the
    coverage."""
    cal = f.cal
    frame = propagate.robot_frame(cal)
    mean, cov_mc, interval = propagate.monte_carlo(cal, q, draws, seed, frame)
    cov_lin = propagate.linearised_cov(cal, q, frame)
    # C_res in the robot frame: R^T C_res R
    res_cov = frame[:3, :3].T @ cal.residual_cov_mm2 @ frame[:3, :3]
    summary = uncertainty.summarise(cov_mc, interval, cov_lin, res_cov)
    out = {
        "n_poses": len(q), "draws": draws, "seed": seed, **summary.as_dict("mm"),
        "table3": propagate.table3(mean[0], summary.u_per_point[0], interval[0]),
        "sensitivity": propagate.sensitivity(cal, q),
    }
    out["ranking"] = propagate.ranking_per_axis(out["sensitivity"])
    if measured is not None:
        # the covariance is the calibrated model's: score its prediction, not the hybrid's
        pred = cal.predict(q)
        out["coverage"] = propagate.coverage(cov_mc, res_cov, propagate.to_frame(frame, pred),
                                             propagate.to_frame(frame, measured), dof=cal.dof,
                                             radius2=f.coverage_radius2)
    return out


def _human_mc(out: dict) -> str:
    """The Monte Carlo's report as text."""
    lines = [f"{out['n_poses']} poses, {out['draws']} draws (seed {out['seed']}); robot base "
             "frame, per axis x / y / z (RMS over poses):",
             "u Monte Carlo  " + " / ".join(f"{v:.4f}" for v in out["u_mm"]) + " mm",
             "u linearised   " + " / ".join(f"{v:.4f}" for v in out["u_linearised_mm"]) + " mm",
             "U = k u        " + " / ".join(f"{v:.4f}" for v in out["U_mm"]) + " mm, k "
             + " / ".join(f"{v:.3f}" for v in out["k"]),
             "u residual     " + " / ".join(f"{v:.4f}" for v in out["u_residual_mm"]) + " mm",
             "Table 3 (the MDH study's layout), first pose:",
             propagate.format_table3(out["table3"]),
             "Sensitivity by parameter group (ranked):",
             propagate.format_sensitivity(out["sensitivity"])]
    if "coverage" in out:
        c = out["coverage"]
        lines.append(f"coverage at 95 %: {100 * c['with_residual']['ellipsoid']:.1f} % with "
                     f"the residual variance, {100 * c['parameters']['ellipsoid']:.1f} % with "
                     "the parameter covariance alone")
    return "\n".join(lines)


@cli.command(name="compensate", epilog=epilog("kincal"))
@click.argument("cal_file", type=click.Path(dir_okay=False))
@click.argument("targets", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Corrected joints CSV (q1..qn, miss_mm).")
@click.option("--frame", type=click.Choice(["robot", "measurement"]), default="robot",
              show_default=True,
              help="Frame of the target points: the nominal robot frame or the measurement "
                   "frame of the calibration.")
@force_option
@json_option
def compensate_cmd(cal_file, targets, output, frame, force, as_json):
    """Corrected joint targets: the calibrated model (plus the learned residual) lands on each
    commanded point. TARGETS is q1..qn,x,y,z: nominal joints and the commanded point (mm)."""
    out_path = check_output(output, force, "-o")
    f = model_file.load(cal_file)
    cal = f.cal
    n = cal.table.n_joints
    poses = load_csv(targets, n)
    goal = poses.xyz_mm
    if frame == "robot":
        base = cal.chain.base0
        goal = goal @ base[:3, :3].T + base[:3, 3]
    residual = f.residual_function()
    from sysid.kincal.compiled_chain import compile_chain

    fast = compile_chain(cal.chain, cal.params)
    t0 = time.perf_counter()
    result = compensate(fast, poses.q, goal, residual)
    us = 1e6 * (time.perf_counter() - t0) / len(poses)
    t1 = time.perf_counter()
    compensate(fast, poses.q[:1], goal[:1], residual)
    single_us = 1e6 * (time.perf_counter() - t1)
    header = ",".join([f"q{i}" for i in range(1, n + 1)] + ["miss_mm"])
    body = "\n".join(",".join(f"{v:.9g}" for v in row)
                     for row in np.column_stack([result.q, result.miss_mm]))
    write_atomic(out_path, header + "\n" + body + "\n")
    summary = {"n_targets": len(poses), "iterations": result.iterations,
               "max_miss_mm": float(result.miss_mm.max()), "us_per_target": us,
               "us_single_target": single_us,
               "max_joint_change": float(np.abs(result.q - poses.q).max()),
               "residual_model": f.residual is not None}
    if as_json:
        click.echo(_dump(summary))
    else:
        click.echo(f"{len(poses)} targets -> {output}: {result.iterations} iterations, model "
                   f"miss max {summary['max_miss_mm']:.2e} mm, {us:.0f} us per target "
                   f"(batch), {single_us:.0f} us for one target")
    return 0


@cli.command(epilog=epilog("kincal"))
@click.argument("cal_file", type=click.Path(dir_okay=False))
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False), default=None,
              help="PNG: error before/after per pose, parameter table, sensitivity bars.")
@force_option
@json_option
def report(cal_file, plot_path, force, as_json):
    """The calibration's report: parameters with std, identifiability, errors, sensitivity."""
    png = check_output(plot_path, force, "--plot")
    f = model_file.load(cal_file)
    cal = f.cal
    sens = propagate.sensitivity(cal, f.train_q) if f.train_q is not None else []
    r = dict(f.report)
    if as_json:
        click.echo(_dump({**{k: v for k, v in r.items() if k != "per_pose_mm"},
                          "sensitivity": sens}))
    else:
        lines = [_human_fit(r), "name            nominal        value      std  unit"]
        for p in r["parameters"]:
            s = "fixed" if p["name"] in cal.unidentifiable else f"{p['std']:.3g}"
            lines.append(f"{p['name']:<12} {p['nominal']:10.4f} {p['value']:12.5f} {s:>8}  "
                         f"{p['unit']}")
        if sens:
            lines.append(propagate.format_sensitivity(sens))
        click.echo("\n".join(lines))
    if png is not None:
        from sysid.kincal.plot import plot_report
        plot_report(png, f, sens)
    return 0


def main(argv=None) -> int:
    """Console entry point: exit 0 ok, 2 bad input, 3 failed checks, 130 interrupted."""
    return run(cli, argv, prog="kincal")


if __name__ == "__main__":
    sys.exit(main())

