"""`predict`: fit and validate predictors of the wearer's motion (the paper's AR(p) by
Yule-Walker + BIC, and stronger methods), print Table-3-style results, save a predictor file.

Exit codes (`clikit.errors`): 0 ok, 2 bad input or usage (one line on stderr), 3 a
computation ran but failed its own checks (no usable AR model, non-finite predictions),
130 interrupted.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import click
import numpy as np

import clikit
from clikit import POSITIVE_FLOAT, POSITIVE_INT, BadInput, FailedCheck, FiniteFloat
from predict.analysis import (
    INNER_SPLIT,
    acf_pacf,
    adf,
    choose_method,
    concat_recordings,
    validate_jobs,
)
from predict.ar import ARFitError, TooLittleData
from predict.base import LEARNED, PREDICTORS, available_predictors, make_predictor
from predict.io import (
    MAX_GAP_FRAMES,
    MAX_SAMPLES,
    Motion,
    check_resample,
    gap_report,
    read_motion,
    resample,
)
from predict.learned.window_data import EXTRA_HINT
from predict.paper import PAPER_RATE_HZ, TRAIN_FRACTION

MIN_TRAIN = 20  # samples
PER_ORDER = 5  # training samples per AR order at least


PROG = "predict"


def method_entry(name: str, train: np.ndarray, rate: float, k: int, jobs, opts: dict):
    """Fit one method, check it, validate it: (JSON entry, predictor, predictions)."""
    p = fit_method(name, train, rate, k, opts)
    d = p.describe()
    for ax, reason in (d.get("fallback") or {}).items():
        if reason:
            click.echo(f"{PROG}: warning: {name} {ax}: {reason}; used {d['estimator'][ax]} "
                       "instead", err=True)
    for key in ("stationary", "filter_stable"):
        if d.get(key) and not all(d[key].values()):
            raise FailedCheck(f"{name}: unstable model ({key} {d[key]})")
    v, preds = validate_jobs(p, jobs, k)
    if not v["finite"]:
        raise FailedCheck(f"{name}: non-finite prediction")
    entry = {"method": name, "horizon": k, **d,
             "bic": None if d.get("bic") is None else
             {"orders": list(range(1, len(d["bic"]["x"]) + 1)), **d["bic"]},
             "validation": v}
    return entry, p, preds


def fit_method(name: str, train: np.ndarray, rate: float, k: int, opts: dict):
    """make_predictor(name).fit(train): BadInput when the data are too short for any model,
    FailedCheck when the estimator fails its checks (never a traceback)."""
    try:
        return make_predictor(name, horizon=k, **opts).fit(train, rate)
    except TooLittleData as e:
        raise BadInput(f"{name}: no usable training data: {e}") from None
    except (ARFitError, ValueError, np.linalg.LinAlgError) as e:
        raise FailedCheck(f"{name}: {e}") from None


def _fmt_table3(entry: dict) -> list[str]:
    lines = []
    coefs = entry.get("coefficients")
    if entry.get("method") == "hold":
        return ["  no model: the last measured position"]
    if not coefs:
        extra = {k: entry[k] for k in ("q", "r", "forgetting") if k in entry}
        return [f"  parameters: {json.dumps(extra)}"] if extra else []
    for ax in "xy":
        a = coefs[ax]
        fb = (entry.get("fallback") or {}).get(ax)
        notes = [(entry.get("estimator") or {}).get(ax)]
        if entry.get("max_root"):
            notes.append(f"largest root {entry['max_root'][ax]:.4f}")
        if entry.get("model_of"):
            notes.append(entry["model_of"])
        note = "; ".join(n for n in notes if n)
        lines.append(f"  {ax}: p = {entry['order'][ax]}" + (f"  ({note})" if note else "") +
                     f"  sigma^2 = {entry['sigma2'][ax]:.4e}")
        for i in range(0, len(a), 6):
            lines.append("     " + "  ".join(f"A{j + 1:<2d} {a[j]:+.4f}"
                                             for j in range(i, min(i + 6, len(a)))))
        if fb:
            lines.append(f"     fallback: {fb}")
    if entry.get("forgetting") is not None:
        lines.append(f"  RLS forgetting factor lambda = {entry['forgetting']:g}")
    if entry.get("mean"):
        lines.append(f"  mean: {entry['mean']}")
    return lines


def _fmt_gate(entry: dict) -> list[str]:
    g = entry.get("gate")
    if not g:
        return []
    return [f"  online gate: {g['mode']} per axis (skill against hold over tau = "
            f"{g['tau_s']:g} s; --no-gate for the bare model)"]


def _human(out: dict) -> str:
    L = [f"inputs: {', '.join(out['inputs'])}",
         f"rate {out['rate_hz']:g} Hz, horizon k = {out['horizon']} "
         f"({out['horizon'] / out['rate_hz'] * 1e3:.1f} ms), "
         f"train {out['n_train']} samples, validation {out['n_validation']} samples"]
    g = out["gaps"]
    if g["missing"]:
        L.append(f"gaps: {g['missing']} missing samples in {g['gaps']} gap(s), "
                 f"longest {g['longest_frames']} frames ({g['longest_s']:.2f} s); "
                 f"{g['segments']} segment(s) between pauses")
    for ax in "xy":
        a = out["adf"][ax]
        verdict = "stationary" if a["stationary_5pct"] else "unit root not rejected"
        L.append(f"ADF {ax}: statistic {a['statistic']:.3f} (5% critical "
                 f"{a['critical_5pct']:.3f}), p = {a['pvalue']:.4f} -> {verdict}")
    entries = out["methods"] if "methods" in out else {out["method"]: out}
    for name, e in entries.items():
        L.append(f"\n[{name}]")
        L += _fmt_table3(e) + _fmt_gate(e)
    L.append(f"\n{out['horizon']}-step validation (cm)     MAE x  MAE y  std x  std y   "
             "hold x hold y   reduction x/y")
    for name, e in entries.items():
        v = e["validation"]
        L.append(f"  {name:<24s} {v['mae_x_cm']:6.3f} {v['mae_y_cm']:6.3f} {v['std_x_cm']:6.3f} "
                 f"{v['std_y_cm']:6.3f}   {v['hold_mae_x_cm']:6.3f} {v['hold_mae_y_cm']:6.3f}   "
                 f"{v['reduction_x_pct']:+5.1f}% {v['reduction_y_pct']:+5.1f}%")
    if "chosen" in out:
        L.append(f"\nchosen on the training data alone ({out['selection']}): {out['chosen']}")
    if "saved" in out:
        L.append(f"saved {out['saved']['path']}: {out['saved']['fitted_on']}")
    return "\n".join(L)


def _load(f, marker, rate, max_gap, max_rows) -> Motion:
    """Read and resample one recording, its resampling warnings on stderr."""
    raw = read_motion(f, marker, max_rows)
    check_resample(raw, rate, max_rows)
    m = resample(raw, rate, max_gap)
    for w in m.warnings:
        click.echo(f"{PROG}: warning: {f}: {w}", err=True)
    return m


def _gap_summary(motions) -> dict:
    """Dropouts and pauses over all recordings, with one warning on stderr when any."""
    gaps = [gap_report(m) for m in motions]
    gsum = {"missing": sum(g["missing"] for g in gaps), "gaps": sum(g["gaps"] for g in gaps),
            "longest_frames": max(g["longest_frames"] for g in gaps),
            "longest_s": max(g["longest_s"] for g in gaps)}
    gsum["pauses"] = sum(g["pauses"] for g in gaps)
    gsum["segments"] = sum(g["segments"] for g in gaps)
    if gsum["missing"]:
        pauses = (f"; {gsum['pauses']} pause(s) split the data into {gsum['segments']} "
                  "segments, fitted together, never bridged") if gsum["pauses"] else ""
        click.echo(f"{PROG}: warning: {gsum['missing']} missing samples in {gsum['gaps']} gap(s) "
                   f"(longest {gsum['longest_s']:.2f} s): dropouts coasted by the model{pauses}",
                   err=True)
    return gsum


def _train_and_jobs(train_m, val_m, split):
    """Training records and validation jobs (t, xy, first scored index): the validation
    files whole, else the last ``1 - split`` of each training file."""
    if val_m:
        return [m.xy_m for m in train_m], [(m.t_s, m.xy_m, 0) for m in val_m]
    cuts = [int(round(split * len(m.t_s))) for m in train_m]
    train_recs = [m.xy_m[:c] for m, c in zip(train_m, cuts, strict=True)]
    jobs = [(m.t_s, m.xy_m, c) for m, c in zip(train_m, cuts, strict=True)]
    return train_recs, jobs


def _check_sizes(train, jobs, horizon, max_order, order) -> tuple[int, int, int]:
    """(n_train, n_validation, usable max order); BadInput when the data cannot support a fit."""
    n_train = int((~np.isnan(train).any(axis=1)).sum())
    n_val = sum(int((~np.isnan(xy[s:]).any(axis=1)).sum()) for _, xy, s in jobs)
    if n_train < MIN_TRAIN:
        raise BadInput(f"{n_train} training samples; need at least {MIN_TRAIN}")
    if n_val <= horizon:
        raise BadInput(f"{n_val} validation samples; need more than the horizon ({horizon})")
    usable = min(max_order, n_train // PER_ORDER)
    if order is not None and order > n_train // PER_ORDER:
        raise BadInput(f"--order {order} needs at least {order * PER_ORDER} training samples "
                         f"(have {n_train})")
    if usable < max_order:
        click.echo(f"{PROG}: warning: max order reduced to {usable} ({n_train} training samples)",
                   err=True)
    for j, ax in enumerate("xy"):
        v = train[:, j][~np.isnan(train[:, j])]
        if np.ptp(v) == 0:
            raise BadInput(f"training part of coordinate {ax} is constant; nothing to model")
    return n_train, n_val, usable


def _plot_prediction(job, horizon, name, path) -> None:
    """PNG of the first validation job's prediction against the recording."""
    from predict.plots import plot_prediction

    t, xy, pr, ho, start = job
    sl = slice(max(start, horizon), len(t))
    # a prediction made at i is drawn at its target time i + k
    plot_prediction(t[sl], xy[sl], pr[sl.start - horizon: len(t) - horizon],
                    ho[sl.start - horizon: len(t) - horizon], horizon, name, path)


@dataclass(frozen=True)
class RunOptions:
    """One `predict` invocation: the command's options (their defaults and help are the
    click options below), what to read, fit and write."""

    files: tuple[str, ...]
    marker: str | None
    horizon_frames: int
    method: str
    max_order: int
    order: int | None
    rate_hz: float
    validate_files: tuple[str, ...]
    split_fraction: float
    demean: bool
    gate: bool
    paper: bool
    max_gap_frames: float
    adjusted: bool
    as_json: bool
    plot: Path | None
    acf_plot: Path | None
    save: Path | None
    force: bool
    max_rows: int


@dataclass(frozen=True)
class Prepared:
    """The recordings read and cut: training series, validation jobs and their sizes."""

    train_m: list[Motion]
    val_m: list[Motion]
    train_recs: list[np.ndarray]
    jobs: list[tuple[np.ndarray, np.ndarray, int]]
    train: np.ndarray
    n_train: int
    n_val: int
    usable_order: int
    gaps: dict


def _checked(o: RunOptions) -> tuple[RunOptions, tuple[str, ...]]:
    """The options with output paths checked before any work and the paper's convention
    applied, and the methods this installation can run."""
    o = replace(o, save=clikit.check_output(o.save, o.force, "--save"),
                plot=clikit.check_output(o.plot, o.force, "--plot"),
                acf_plot=clikit.check_output(o.acf_plot, o.force, "--acf-plot"))
    if o.paper:  # the paper's literal convention: deviations from the first sample, no gate
        o = replace(o, demean=False, gate=False)
    methods = available_predictors()
    if o.method in LEARNED and o.method not in methods:
        raise BadInput(EXTRA_HINT)
    if o.method in ("all", "best") and len(methods) < len(PREDICTORS) + len(LEARNED):
        click.echo(f"{PROG}: warning: {', '.join(LEARNED)} skipped: {EXTRA_HINT}", err=True)
    return o, methods


def _prepare(o: RunOptions) -> Prepared:
    """Read, resample and cut the recordings; BadInput when they cannot support a fit."""
    train_m = [_load(f, o.marker, o.rate_hz, o.max_gap_frames, o.max_rows) for f in o.files]
    val_m = [_load(f, o.marker, o.rate_hz, o.max_gap_frames, o.max_rows)
             for f in o.validate_files]
    gsum = _gap_summary(train_m + val_m)
    train_recs, jobs = _train_and_jobs(train_m, val_m, o.split_fraction)
    train = concat_recordings(train_recs, o.rate_hz)
    n_train, n_val, usable = _check_sizes(train, jobs, o.horizon_frames, o.max_order, o.order)
    return Prepared(train_m, val_m, train_recs, jobs, train, n_train, n_val, usable, gsum)


def _fit_entries(names, data: Prepared, o: RunOptions, opts: dict):
    """Fit and validate each method: (entries by name, (predictor, predictions) by name of
    those that passed their checks, the failures' messages)."""
    entries, fitted, failures = {}, {}, []
    for name in names:
        try:
            entries[name], p, preds = method_entry(name, data.train, o.rate_hz,
                                                   o.horizon_frames, data.jobs, opts)
            fitted[name] = (p, preds)
        except FailedCheck as e:
            failures.append(str(e))
            entries[name] = {"method": name, "error": str(e)}
    return entries, fitted, failures


def _save(o: RunOptions, data: Prepared, name: str, p, opts: dict) -> dict:
    """Write the predictor file (fitted on all the data given) and say what it was fitted on."""
    files = ", ".join(map(str, o.files))
    if data.val_m:
        what = f"fitted on all of {files} ({data.n_train} samples)"
    else:  # validated on the split; the file is fitted on all the data given
        whole = concat_recordings([m.xy_m for m in data.train_m], o.rate_hz)
        p = fit_method(name, whole, o.rate_hz, o.horizon_frames, opts)
        n_all = int((~np.isnan(whole).any(axis=1)).sum())
        what = (f"fitted on all of {files} ({n_all} samples; the validation above used the "
                f"first {o.split_fraction:g} of each)")
    clikit.write_atomic(o.save, json.dumps(clikit.json_ready(p.to_dict()), indent=1))
    return {"path": str(o.save), "fitted_on": what}


def run(o: RunOptions) -> None:
    """Fit, validate and report; BadInput for unusable input, FailedCheck after the report
    when a method failed its checks."""
    o, methods = _checked(o)
    data = _prepare(o)
    opts = {"max_order": data.usable_order, "order": o.order, "demean": o.demean,
            "adjusted": o.adjusted, "gate": o.gate}
    train = data.train
    dev = train - train[int(np.argmax(~np.isnan(train).any(axis=1)))]
    out: dict = {"inputs": [str(f) for f in o.files],
                 "validate": [str(f) for f in o.validate_files],
                 "horizon": o.horizon_frames, "rate_hz": o.rate_hz, "n_train": data.n_train,
                 "n_validation": data.n_val, "gaps": data.gaps,
                 "adf": {ax: adf(dev[:, j]) for j, ax in enumerate("xy")}}
    chosen = None
    if o.method in ("all", "best"):
        chosen, scores = choose_method(train, o.rate_hz, o.horizon_frames, list(methods),
                                       recordings=data.train_recs, **opts)
        n_recs = len(data.train_recs)
        out["selection"] = (f"leave one of {n_recs} training recordings out" if n_recs > 1
                            else f"inner chronological split {100 * INNER_SPLIT:.0f}/"
                                 f"{100 * (1 - INNER_SPLIT):.0f}")
        out["selection_mae_cm"] = scores
    names = list(methods) if o.method == "all" else [chosen if o.method == "best" else o.method]
    entries, fitted, failures = _fit_entries(names, data, o, opts)
    if o.method == "all":
        out.update({"method": "all", "methods": entries, "chosen": chosen})
    else:
        out.update(entries[names[0]])
        if o.method == "best":
            out["chosen"] = chosen
    primary = chosen if o.method in ("all", "best") else o.method
    if o.plot and primary in fitted:
        _plot_prediction(fitted[primary][1][0], o.horizon_frames, primary, o.plot)
    if o.acf_plot:
        from predict.plots import plot_acf_pacf

        plot_acf_pacf({ax: acf_pacf(dev[:, j], data.usable_order + 10)
                       for j, ax in enumerate("xy")}, o.acf_plot)
    if o.save and primary in fitted:
        out["saved"] = _save(o, data, primary, fitted[primary][0], opts)
    out = clikit.json_ready(out)
    if o.as_json:
        click.echo(json.dumps(out))
    elif not (failures and len(entries) == 1):
        click.echo(_human(out))
    if failures:
        raise FailedCheck("; ".join(failures))


@click.command(PROG, context_settings=clikit.CONTEXT_SETTINGS, epilog=clikit.epilog(PROG))
@click.argument("files", nargs=-1, required=True, type=click.Path())
@click.option("--marker", default=None, help="Marker name in a .trc file (e.g. centelbow).")
@click.option("--horizon", "-k", "horizon_frames", type=POSITIVE_INT, default=2, show_default=True,
              help="Prediction horizon (frames).")
@click.option("--method", type=click.Choice([*PREDICTORS, *LEARNED, "best", "all"]),
              default="ar", show_default=True,
              help="A predictor; 'best' (chosen by inner validation on the training data) or "
                   "'all' (compare every method; transformer and mlp need torch).")
@click.option("--max-order", type=POSITIVE_INT, default=20, show_default=True,
              help="Largest AR order for BIC.")
@click.option("--order", type=POSITIVE_INT, default=None, help="Fix the AR order instead of BIC.")
@click.option("--rate", "rate_hz", type=POSITIVE_FLOAT, default=PAPER_RATE_HZ, show_default=True,
              help="Resample to this rate (Hz).")
@click.option("--validate", "validate_files", multiple=True, type=click.Path(),
              help="Validation recording(s); otherwise a chronological --split of FILES.")
@click.option("--split", "split_fraction", type=FiniteFloat(0.0, 1.0, min_open=True, max_open=True),
              default=TRAIN_FRACTION, show_default=True,
              help="Training fraction of each FILE (chronological) without --validate.")
@click.option("--demean/--no-demean", default=True, show_default=True,
              help="Estimate and remove the mean (per segment; streamed as a running mean); "
                   "--no-demean: the paper's deviations from the first sample, constant 0.")
@click.option("--gate/--no-gate", default=True, show_default=True,
              help="Online skill gate: per axis, shrink the prediction toward hold when its "
                   "recent k-step skill against hold does not pay (predict.gate).")
@click.option("--paper", is_flag=True,
              help="The paper's literal convention (Table 3): --no-demean --no-gate.")
@click.option("--max-gap", "max_gap_frames", type=POSITIVE_FLOAT, default=MAX_GAP_FRAMES,
              show_default=True,
              help="A time step longer than this many frame periods (at --rate) is a dropout "
                   "(missing samples), not jitter to interpolate.")
@click.option("--adjusted", is_flag=True,
              help="Yule-Walker with the unbiased (N-k) autocovariance (may go unstable).")
@clikit.json_option
@click.option("--plot", type=click.Path(path_type=Path), help="Fig. 14: prediction vs truth (PNG).")
@click.option("--acf-plot", type=click.Path(path_type=Path), help="Fig. 13: ACF and PACF (PNG).")
@click.option("--save", type=click.Path(path_type=Path), help="Write the fitted predictor (JSON).")
@click.option("--max-rows", type=POSITIVE_INT, default=MAX_SAMPLES, show_default=True,
              help="Refuse recordings with more rows, or more samples after resampling "
                   "(time and memory grow faster than the length).")
@clikit.force_option
def cli(**kw):
    """Fit and validate predictors of the base motion in FILES (motion CSV t,x,y in metres,
    OpenSim .trc with --marker, or a session directory with truth.csv). Several FILES are
    pooled for training, each as deviations from its own first sample."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # statsmodels optimiser chatter; our checks decide
        run(RunOptions(**kw))


def main(argv: list[str] | None = None) -> int:
    """Console entry point (`predict`): the exit code under the CLI contract (clikit)."""
    return clikit.run(cli, argv, PROG)


if __name__ == "__main__":
    raise SystemExit(main())
