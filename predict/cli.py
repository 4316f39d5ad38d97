"""`predict`: fit and validate predictors of the wearer's motion (the paper's AR(p) by
Yule-Walker + BIC, and stronger methods), print Table-3-style results, save a predictor file.

Exit codes: 0 ok, 2 bad input or usage (one line on stderr), 3 a computation ran but failed
its own checks (no usable AR model, non-finite predictions).
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import warnings
from pathlib import Path

import click
import numpy as np

from predict.analysis import (
    acf_pacf,
    adf,
    choose_method,
    concat_recordings,
    validate_jobs,
)
from predict.ar import ARFitError
from predict.base import LEARNED, PREDICTORS, available_predictors, make_predictor
from predict.io import InputError, Motion, gap_report, read_motion, resample
from predict.window import EXTRA_HINT

MIN_TRAIN = 20  # samples
PER_ORDER = 5  # training samples per AR order at least


class Failed(Exception):
    """The computation ran but failed its own checks (exit 3)."""


def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent or ".", prefix=f".{path.name}.")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def method_entry(name: str, train: np.ndarray, rate: float, k: int, jobs, opts: dict):
    """Fit one method, check it, validate it: (JSON entry, predictor, predictions)."""
    try:
        p = make_predictor(name, horizon=k, **opts).fit(train, rate)
    except ARFitError as e:
        raise Failed(f"{name}: {e}") from None
    d = p.describe()
    for ax, reason in (d.get("fallback") or {}).items():
        if reason:
            click.echo(f"warning: {name} {ax}: {reason}; used {d['estimator'][ax]} instead",
                       err=True)
    for key in ("stationary", "filter_stable"):
        if d.get(key) and not all(d[key].values()):
            raise Failed(f"{name}: unstable model ({key} {d[key]})")
    v, preds = validate_jobs(p, jobs, k)
    if not v["finite"]:
        raise Failed(f"{name}: non-finite prediction")
    entry = {"method": name, "horizon": k, **d,
             "bic": None if d.get("bic") is None else
             {"orders": list(range(1, len(d["bic"]["x"]) + 1)), **d["bic"]},
             "validation": v}
    return entry, p, preds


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
        est = (entry.get("estimator") or {}).get(ax, "")
        root = f", largest root {entry['max_root'][ax]:.4f}" if "max_root" in entry else ""
        lines.append(f"  {ax}: p = {entry['order'][ax]}  ({est}{root})"
                     f"  sigma^2 = {entry['sigma2'][ax]:.4e}")
        for i in range(0, len(a), 6):
            lines.append("     " + "  ".join(f"A{j + 1:<2d} {a[j]:+.4f}"
                                             for j in range(i, min(i + 6, len(a)))))
        if fb:
            lines.append(f"     fallback: {fb}")
    return lines


def _human(out: dict) -> str:
    L = [f"inputs: {', '.join(out['inputs'])}",
         f"rate {out['rate_hz']:g} Hz, horizon k = {out['horizon']} "
         f"({out['horizon'] / out['rate_hz'] * 1e3:.1f} ms), "
         f"train {out['n_train']} samples, validation {out['n_validation']} samples"]
    g = out["gaps"]
    if g["missing"]:
        L.append(f"gaps: {g['missing']} missing samples in {g['gaps']} gap(s), "
                 f"longest {g['longest_frames']} frames ({g['longest_s']:.2f} s)")
    for ax in "xy":
        a = out["adf"][ax]
        verdict = "stationary" if a["stationary_5pct"] else "unit root not rejected"
        L.append(f"ADF {ax}: statistic {a['statistic']:.3f} (5% critical "
                 f"{a['critical_5pct']:.3f}), p = {a['pvalue']:.4f} -> {verdict}")
    entries = out["methods"] if "methods" in out else {out["method"]: out}
    for name, e in entries.items():
        L.append(f"\n[{name}]")
        L += _fmt_table3(e)
    L.append(f"\n{out['horizon']}-step validation (cm)     MAE x  MAE y  std x  std y   "
             "hold x hold y   reduction x/y")
    for name, e in entries.items():
        v = e["validation"]
        L.append(f"  {name:<24s} {v['mae_x_cm']:6.3f} {v['mae_y_cm']:6.3f} {v['std_x_cm']:6.3f} "
                 f"{v['std_y_cm']:6.3f}   {v['hold_mae_x_cm']:6.3f} {v['hold_mae_y_cm']:6.3f}   "
                 f"{v['reduction_x_pct']:+5.1f}% {v['reduction_y_pct']:+5.1f}%")
    if "chosen" in out:
        L.append(f"\nchosen by inner validation on the training data: {out['chosen']}")
    return "\n".join(L)


def _clean(o):
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, (np.floating, float)):
        return None if not np.isfinite(o) else float(o)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def run(files, marker, horizon, method, max_order, order, rate, validate_files, split,
        demean, adjusted, as_json, plot, acf_plot, save, force) -> int:
    if horizon < 1:
        raise InputError(f"--horizon must be >= 1 (got {horizon})")
    if not 0 < split < 1:
        raise InputError(f"--split must be between 0 and 1 (got {split})")
    if rate <= 0:
        raise InputError(f"--rate must be positive (got {rate})")
    if max_order < 1:
        raise InputError(f"--max-order must be >= 1 (got {max_order})")
    if method not in (*PREDICTORS, *LEARNED, "all", "best"):
        raise InputError(f"unknown --method {method!r}; choose from "
                         f"{', '.join(PREDICTORS + LEARNED)}, best, all")
    methods = available_predictors()
    if method in LEARNED and method not in methods:
        raise InputError(EXTRA_HINT)
    if method in ("all", "best") and len(methods) < len(PREDICTORS) + len(LEARNED):
        click.echo(f"warning: {', '.join(LEARNED)} skipped: {EXTRA_HINT}", err=True)
    if save and Path(save).exists() and not force:
        raise InputError(f"{save} exists; use --force to overwrite")
    if demean and len(files) > 1:
        raise InputError("--demean needs a single training recording")

    def load(f) -> Motion:
        m = resample(read_motion(f, marker), rate)
        for w in m.warnings:
            click.echo(f"warning: {f}: {w}", err=True)
        return m

    train_m = [load(f) for f in files]
    val_m = [load(f) for f in validate_files]
    gaps = [gap_report(m) for m in train_m + val_m]
    gsum = {"missing": sum(g["missing"] for g in gaps), "gaps": sum(g["gaps"] for g in gaps),
            "longest_frames": max(g["longest_frames"] for g in gaps),
            "longest_s": max(g["longest_s"] for g in gaps)}
    if gsum["missing"]:
        click.echo(f"warning: {gsum['missing']} missing samples in {gsum['gaps']} gap(s) "
                   f"(longest {gsum['longest_s']:.2f} s): coasted by the model", err=True)
    if val_m:
        train = concat_recordings([m.xy_m for m in train_m])
        jobs = [(m.t_s, m.xy_m, 0) for m in val_m]
    else:
        cuts = [int(round(split * len(m.t_s))) for m in train_m]
        train = concat_recordings([m.xy_m[:c] for m, c in zip(train_m, cuts, strict=True)])
        jobs = [(m.t_s, m.xy_m, c) for m, c in zip(train_m, cuts, strict=True)]
    n_train = int((~np.isnan(train).any(axis=1)).sum())
    n_val = sum(int((~np.isnan(xy[s:]).any(axis=1)).sum()) for _, xy, s in jobs)
    if n_train < MIN_TRAIN:
        raise InputError(f"{n_train} training samples; need at least {MIN_TRAIN}")
    if n_val <= horizon:
        raise InputError(f"{n_val} validation samples; need more than the horizon ({horizon})")
    usable = min(max_order, n_train // PER_ORDER)
    if order is not None and order > n_train // PER_ORDER:
        raise InputError(f"--order {order} needs at least {order * PER_ORDER} training samples "
                         f"(have {n_train})")
    if usable < max_order:
        click.echo(f"warning: max order reduced to {usable} ({n_train} training samples)",
                   err=True)
    for j, ax in enumerate("xy"):
        v = train[:, j][~np.isnan(train[:, j])]
        if np.ptp(v) == 0:
            raise InputError(f"training part of coordinate {ax} is constant; nothing to model")
    opts = {"max_order": usable, "order": order, "demean": demean, "adjusted": adjusted}

    dev = train - train[int(np.argmax(~np.isnan(train).any(axis=1)))]
    out: dict = {"inputs": [str(f) for f in files], "validate": [str(f) for f in validate_files],
                 "horizon": horizon, "rate_hz": rate, "n_train": n_train, "n_validation": n_val,
                 "gaps": gsum,
                 "adf": {ax: adf(dev[:, j]) for j, ax in enumerate("xy")}}
    failures = []
    chosen = None
    if method in ("all", "best"):
        chosen, scores = choose_method(train, rate, horizon, list(methods), **opts)
        out["selection_mae_cm"] = scores
    names = list(methods) if method == "all" else [chosen if method == "best" else method]
    entries, fitted = {}, {}
    for name in names:
        try:
            entries[name], p, preds = method_entry(name, train, rate, horizon, jobs, opts)
            fitted[name] = (p, preds)
        except Failed as e:
            failures.append(str(e))
            entries[name] = {"method": name, "error": str(e)}
    if method == "all":
        out.update({"method": "all", "methods": entries, "chosen": chosen})
    else:
        out.update(entries[names[0]])
        if method == "best":
            out["chosen"] = chosen
    primary = chosen if method in ("all", "best") else method
    if plot and primary in fitted:
        from predict.plots import plot_prediction

        t, xy, pr, ho, start = fitted[primary][1][0]
        sl = slice(max(start, horizon), len(t))
        # a prediction made at i is drawn at its target time i + k
        plot_prediction(t[sl], xy[sl], pr[sl.start - horizon: len(t) - horizon],
                        ho[sl.start - horizon: len(t) - horizon], horizon, primary, Path(plot))
    if acf_plot:
        from predict.plots import plot_acf_pacf

        plot_acf_pacf({ax: acf_pacf(dev[:, j], usable + 10) for j, ax in enumerate("xy")},
                      Path(acf_plot))
    if save and primary in fitted:
        _atomic_write(Path(save), json.dumps(_clean(fitted[primary][0].to_dict()), indent=1))
    out = _clean(out)
    if as_json:
        click.echo(json.dumps(out))
    elif not (failures and len(entries) == 1):
        click.echo(_human(out))
    for f in failures:
        click.echo(f"error: {f}", err=True)
    return 3 if failures else 0


@click.command(context_settings={"help_option_names": ["-h", "--help"]},
               epilog="Exit codes: 0 ok, 2 bad input or usage, 3 a computation failed its own "
                      "checks (no usable AR model, non-finite predictions).")
@click.argument("files", nargs=-1, required=True, type=click.Path())
@click.option("--marker", default=None, help="Marker name in a .trc file (e.g. centelbow).")
@click.option("--horizon", "-k", default=2, show_default=True, help="Prediction horizon (frames).")
@click.option("--method", default="ar", show_default=True,
              help=f"One of {', '.join(PREDICTORS + LEARNED)}; 'best' (chosen by inner "
                   "validation on the training data) or 'all' (compare every method; the "
                   "learned ones when torch is installed).")
@click.option("--max-order", default=20, show_default=True, help="Largest AR order for BIC.")
@click.option("--order", type=int, default=None, help="Fix the AR order instead of BIC.")
@click.option("--rate", default=26.0, show_default=True, help="Resample to this rate (Hz).")
@click.option("--validate", "validate_files", multiple=True, type=click.Path(),
              help="Validation recording(s); otherwise a chronological --split of FILES.")
@click.option("--split", default=0.77, show_default=True,
              help="Training fraction of each FILE (chronological) without --validate.")
@click.option("--demean", is_flag=True, help="Deviations from the mean, not the first sample.")
@click.option("--adjusted", is_flag=True,
              help="Yule-Walker with the unbiased (N-k) autocovariance (may go unstable).")
@click.option("--json", "as_json", is_flag=True, help="One JSON object on stdout.")
@click.option("--plot", type=click.Path(), help="Fig. 14: prediction vs truth (PNG).")
@click.option("--acf-plot", type=click.Path(), help="Fig. 13: ACF and PACF (PNG).")
@click.option("--save", type=click.Path(), help="Write the fitted predictor (JSON).")
@click.option("--force", is_flag=True, help="Overwrite an existing --save file.")
def cli(**kw):
    """Fit and validate predictors of the base motion in FILES (motion CSV t,x,y in metres,
    OpenSim .trc with --marker, or a session directory with truth.csv). Several FILES are
    pooled for training, each as deviations from its own first sample."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # statsmodels optimiser chatter; our checks decide
        try:
            code = run(**kw)
        except InputError as e:
            click.echo(f"error: {e}", err=True)
            code = 2
        except Failed as e:
            click.echo(f"error: {e}", err=True)
            code = 3
    return code


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point; usage errors become one line on stderr and exit 2."""
    try:
        code = cli.main(args=argv, standalone_mode=False)
    except click.exceptions.Abort:
        code = 130
    except click.exceptions.ClickException as e:
        click.echo(f"error: {e.format_message()}", err=True)
        code = 2
    sys.exit(code or 0)


if __name__ == "__main__":
    main()
