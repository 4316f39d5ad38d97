"""`errmodel`: train and evaluate window models of the end-effector error: windowed
Transformer error compensation (stabilizer.errmodel, docs/reference.md §9), on this arm's
sessions and, as published, on the NIST UR5 logs.

    errmodel train SESSION... [--model linear|mlp|transformer|all] [--horizon 2] [--save F]
    errmodel eval MODEL SESSION...        (Tables 1-2 on held-out sessions)
    errmodel nist LOG... [--model ...]    (the method's own set-up on NIST UR5 logs)
    errmodel nist-eval MODEL LOG...

`train` and `nist` split the windows chronologically 70/15/15 and report the Tables 1-2
layout (per-axis MAE before = the error's own MAE, after compensation, % improvement) on
the test part. torch is needed for mlp and transformer only (the `learned` extra).
Exit codes: 0 ok, 2 bad input, 3 a fit that failed its checks (diverged, non-finite).
The models and the session and log readers are imported once the options are parsed.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import click
import numpy as np

import clikit
from clikit import BadInput, FailedCheck
from predict.learned.model_file import WindowData
from predict.learned.window_data import KINDS
from stabilizer.errmodel.model import ERRORS, WIDTH
from stabilizer.errmodel.nist_log import TRANSFORMER_WINDOW_STEPS

PROG = "errmodel"
NIST_PURPOSE = "nist-pose-error"


class HorizonsType(click.ParamType):
    """`K`, `K_DX,K_DY` (frames >= 0; a pair per axis) or `servo`."""

    name = "horizon"

    def convert(self, value, param, ctx):
        if isinstance(value, tuple) or value == "servo":
            return value
        try:
            parts = tuple(int(p) for p in str(value).split(","))
        except ValueError:
            self.fail(f"must be K, K_DX,K_DY or servo, got {value!r}", param, ctx)
        if len(parts) not in (1, 2) or min(parts) < 0:
            self.fail(f"must be frames >= 0 (K or K_DX,K_DY), got {value!r}", param, ctx)
        return (parts[0], parts[-1])


def _progress_bar(kind: str):
    """A tqdm bar over epochs on stderr when it is a terminal; (callback, close)."""
    bar = clikit.progress_bar(None, f"{kind} epochs", "epoch")

    def cb(epoch: int, total: int, val: float) -> None:
        bar.total = total
        bar.update(1)
        bar.set_postfix(val_mse=f"{val:.4g}")

    return cb, bar.close


@dataclass(frozen=True)
class Training:
    """How to fit: the model kinds (one when saving), the seed, the fit's settings (epochs,
    threads) and the model file's metadata."""

    kinds: list[str]
    seed: int
    config: dict
    meta: dict


@dataclass(frozen=True)
class Outputs:
    """Where results go: the model file (--save), the PNG (--plot), JSON or text on stdout,
    and the units of the MAE table's text."""

    save: Path | None
    plot: Path | None
    as_json: bool
    mae_units: str


def _fit(kind: str, data: WindowData, training: Training):
    """A fitted WindowModel (predict.learned.model_file); a diverged fit fails its check."""
    from predict.learned.model_file import fit_window_model
    from predict.learned.window_data import LearnedUnavailable

    cb, close = _progress_bar(kind)
    try:
        m = fit_window_model(kind, data, training.seed, training.config, cb, training.meta)
    except LearnedUnavailable as exc:
        raise BadInput(str(exc)) from None
    except ValueError as exc:
        if "diverged" in str(exc):
            raise FailedCheck(str(exc)) from None
        raise BadInput(str(exc)) from None
    finally:
        close()
    return m


def _report(name: str, table: dict, units: str) -> list[str]:
    L = [f"[{name}]   MAE ({units})        before        after   improvement"]
    for ax, r in table.items():
        L.append(f"  {ax:6s}              {r['before']:12.4e} {r['after']:12.4e}   "
                 f"{r['improvement_pct']:+7.2f} %")
    return L


def _check_finite(pred: np.ndarray, kind: str) -> None:
    if not np.isfinite(pred).all():
        raise FailedCheck(f"{kind}: non-finite predictions")


def _plot(path: Path, y: np.ndarray, preds: dict, targets) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(targets), 1, figsize=(9, 2.2 * len(targets)), sharex=True)
    axes = np.atleast_1d(axes)
    for j, ax in enumerate(axes):
        ax.plot(y[:, j], "k", lw=1, label="error (before)")
        for name, p in preds.items():
            ax.plot(y[:, j] - p[:, j], lw=0.8, label=f"after {name}")
        ax.set_ylabel(targets[j])
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("test window")
    fig.tight_layout()
    clikit.save_png(fig, path, 110)
    plt.close(fig)


def _sessions(paths) -> list:
    from stabilizer.session.meta import SessionError
    from stabilizer.session.reader import read_session

    try:
        return [read_session(Path(p)) for p in paths]
    except SessionError as exc:
        raise BadInput(str(exc)) from None


def _loop_meta(sessions) -> dict:
    """The camera rate (Hz) and recorded controller the sessions share (BadInput otherwise)."""
    from stabilizer.errmodel.model import recorded_controller

    rates = sorted({float(s.meta.nominal_rate_hz) for s in sessions})
    if len(rates) > 1:
        raise BadInput(f"sessions at different camera rates {rates} Hz; the horizon is in frames")
    ctrl = {recorded_controller(s.meta.notes) for s in sessions}
    if len(ctrl) > 1:
        raise BadInput("sessions recorded under different controllers: "
                       + "; ".join(sorted(str(c) for c in ctrl)))
    return {"rate_hz": rates[0], "controller": ctrl.pop()}


def _train_and_report(data: WindowData, training: Training, outputs: Outputs,
                      extra: dict) -> None:
    """Fit each kind on the training part, score it on the test part, save and plot."""
    from predict.learned.window_data import chrono_split, mae_table
    from stabilizer.errmodel.model import PURPOSE, validation_shrink

    X, Y, config = data.X, data.Y, training.config
    if len(X) < 20:
        raise BadInput(f"{len(X)} complete windows; need at least 20")
    _, _, te = chrono_split(len(X), tuple(config.get("split", (0.7, 0.15, 0.15))))
    out = {**extra, "n_windows": len(X), "n_test": te.stop - te.start,
           "horizon": data.horizon_steps, "width": X.shape[1],
           "features": list(data.features), "seed": training.seed, "models": {}}
    preds, fitted = {}, {}
    for kind in training.kinds:
        m = _fit(kind, data, training)
        p = m.predict(X[te])
        _check_finite(p, kind)
        preds[kind], fitted[kind] = p, m
        out["models"][kind] = {"table": mae_table(Y[te], p, data.targets),
                               "training": m.training}
        if training.meta.get("purpose") == PURPOSE:  # the feedforward's shrink: validation only
            _, va, _ = chrono_split(len(X), tuple(config.get("split", (0.7, 0.15, 0.15))))
            m.meta["shrink"] = [float(g) for g in validation_shrink(Y[va], m.predict(X[va]))]
            out["models"][kind]["shrink"] = m.meta["shrink"]
    if outputs.save:
        clikit.write_atomic(outputs.save, fitted[training.kinds[0]].dumps())
        out["saved"] = str(outputs.save)
    if outputs.plot:
        _plot(outputs.plot, Y[te], preds, data.targets)
    _emit(out, outputs.as_json, outputs.mae_units)


def _emit(out: dict, as_json: bool, units: str) -> None:
    if as_json:
        click.echo(json.dumps(clikit.json_ready(out)))
        return
    L = [f"{out['n_windows']} windows of {out['width']} steps x {len(out['features'])} "
         f"features, horizon {out['horizon']}; scored on {out['n_test']} test windows"]
    for kind, r in out["models"].items():
        L += _report(kind, r["table"], units)
        t = r.get("training") or {}
        if "epochs_run" in t:
            L.append(f"  epochs {t['epochs_run']} (best {t['best_epoch']})")
    if "saved" in out:
        L.append(f"saved {out['saved']}")
    click.echo("\n".join(L))


def _outputs_and_kinds(save, plot, force, model: str) -> tuple[Path | None, Path | None,
                                                              list[str]]:
    """Checked --save and --plot paths and the model kinds to fit (one when saving)."""
    save = clikit.check_output(save, force, "--save")
    plot = clikit.check_output(plot, force, "--plot")
    kinds = list(KINDS) if model == "all" else [model]
    if save and len(kinds) > 1:
        raise BadInput("--save needs one --model (linear, mlp or transformer), not all")
    return save, plot, kinds


def _config(epochs, threads) -> dict:
    return {"epochs": epochs, "threads": threads}


def _load_model(path: Path, purpose: str):
    """A saved WindowModel of this purpose (session error or NIST pose error)."""
    from predict.learned.model_file import WindowModel

    try:
        m = WindowModel.loads(Path(path).read_text())
    except OSError as exc:
        raise BadInput(f"cannot read {path}: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise BadInput(f"{path}: {exc}") from None
    if m.meta.get("purpose") != purpose:
        raise BadInput(f"{path}: a {m.meta.get('purpose')!r} model, not {purpose!r}")
    return m


def _eval(m, data: WindowData, outputs: Outputs, extra: dict) -> None:
    """Score a saved model on every window of data (Tables 1-2), and plot."""
    from predict.learned.window_data import FeatureMismatch, LearnedUnavailable, mae_table

    try:
        m.check_features(data.features, data.X.shape[1])
        p = m.predict(data.X)
    except (FeatureMismatch, LearnedUnavailable) as exc:
        raise BadInput(str(exc)) from None
    _check_finite(p, m.kind)
    if outputs.plot:
        _plot(outputs.plot, data.Y, {m.kind: p}, data.targets)
    _emit({**extra, "n_windows": len(data.X), "n_test": len(data.X),
           "horizon": m.horizon, "width": m.width, "features": list(data.features),
           "models": {m.kind: {"table": mae_table(data.Y, p, data.targets)}}},
          outputs.as_json, outputs.mae_units)


_common = [
    click.option("--model", "model", type=click.Choice([*KINDS, "all"]), default="all",
                 show_default=True, help="Window model; 'all' compares linear, mlp, transformer."),
    click.option("--epochs", type=clikit.POSITIVE_INT, default=100, show_default=True,
                 help="Largest number of epochs (mlp, transformer; the method's own set-up: 100)."),
    click.option("--threads", type=clikit.POSITIVE_INT, default=1, show_default=True,
                 help="torch threads (results are reproducible for a fixed count)."),
    clikit.seed_option(0),
    click.option("--save", type=click.Path(path_type=Path), help="Write the model file."),
    click.option("--plot", type=click.Path(path_type=Path),
                 help="PNG: test error before and after compensation."),
    clikit.json_option,
    clikit.force_option,
]
_eval_options = [
    click.option("--plot", type=click.Path(path_type=Path), help="PNG: before and after."),
    clikit.json_option,
    clikit.force_option,
]


def _with(options):
    def deco(f):
        for o in reversed(options):
            f = o(f)
        return f
    return deco


@click.group(PROG, context_settings=clikit.CONTEXT_SETTINGS, epilog=clikit.epilog(PROG))
def cli():
    """Train and evaluate window models of the arm's end-effector error (windowed Transformer
    error compensation)."""


@cli.command("train", epilog=clikit.epilog(PROG))
@click.argument("sessions", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--horizon", "-k", type=HorizonsType(), default="2", show_default=True,
              help="Frames ahead: K, K_DX,K_DY per axis, or servo (the loop error's "
                   "principled lead, stabilizer.errmodel.model.servo_horizons, at the sessions' "
                   "camera rate)")
@click.option("--width", type=clikit.POSITIVE_INT, default=WIDTH, show_default=True,
              help="Window length (frames).")
@click.option("--error", type=click.Choice(ERRORS), default="tracking", show_default=True,
              help="tracking: ee - FK(base, goal) (the method's target-vs-actual label); loop: "
                   "ee - target, the residual `stabilize --error-model` cancels (sessions of "
                   "one controller)")
@_with(_common)
def train_cmd(sessions, horizon, width, error, model, epochs, threads, seed, save, plot,
              as_json, force):
    """Fit on recorded SESSIONS (motors.csv + truth.csv), in the given order, split 70/15/15."""
    from stabilizer.errmodel.model import (
        PURPOSE,
        TARGETS,
        SessionDataError,
        features_for,
        servo_horizons,
        session_windows,
    )

    save, plot, kinds = _outputs_and_kinds(save, plot, force, model)
    read = _sessions(sessions)
    if horizon == "servo":
        horizon = servo_horizons(_loop_meta(read)["rate_hz"])
    try:
        X, Y = session_windows(read, width, horizon, error)
    except SessionDataError as exc:
        raise BadInput(str(exc)) from None
    meta = {"purpose": PURPOSE, "error": error, **_loop_meta(read), "horizons": list(horizon),
            "sessions": [str(s) for s in sessions]}
    _train_and_report(WindowData(X, Y, features_for(error), TARGETS, max(horizon)),
                      Training(kinds, seed, _config(epochs, threads), meta),
                      Outputs(save, plot, as_json, "m"),
                      {"inputs": [str(s) for s in sessions], "error": error,
                       "horizons": list(horizon), "controller": meta["controller"]})


@cli.command("eval", epilog=clikit.epilog(PROG))
@click.argument("model_file", type=click.Path(path_type=Path))
@click.argument("sessions", nargs=-1, required=True, type=click.Path(path_type=Path))
@_with(_eval_options)
def eval_cmd(model_file, sessions, plot, as_json, force):
    """Tables 1-2 of a saved session error model on held-out SESSIONS (all windows)."""
    from predict.learned.window_data import FeatureMismatch
    from stabilizer.errmodel.model import (
        PURPOSE,
        TARGETS,
        ErrorModel,
        SessionDataError,
        features_for,
        session_windows,
    )

    plot = clikit.check_output(plot, force, "--plot")
    m = _load_model(model_file, PURPOSE)
    try:
        em = ErrorModel(m)
        error = em.error
        X, Y = session_windows(_sessions(sessions), m.width, em.horizons, error)
    except (SessionDataError, FeatureMismatch) as exc:
        raise BadInput(str(exc)) from None
    _eval(m, WindowData(X, Y, features_for(error), TARGETS, m.horizon),
          Outputs(None, plot, as_json, "m"),
          {"model": str(model_file), "inputs": [str(s) for s in sessions]})


def _nist_windows(logs, width: int) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """The windows of every NIST log (features and pose errors) and notes on their units."""
    from predict.learned.window_data import windows
    from stabilizer.errmodel.nist_log import NistFormatError, read_nist, transformer_dataset

    Xs, Ys, notes = [], [], []
    for f in logs:
        try:
            log = read_nist(Path(f))
        except NistFormatError as exc:
            raise BadInput(str(exc)) from None
        notes += [f"{f}: joint angles in {log.angle_unit}"] + [f"{f}: {w}" for w in log.warnings]
        feats, err = transformer_dataset(log)
        X, Y, _ = windows(feats, err, width, 0)
        Xs.append(X)
        Ys.append(Y)
    return np.concatenate(Xs), np.concatenate(Ys), notes


def _nist_data(X: np.ndarray, Y: np.ndarray, horizon_steps: int) -> WindowData:
    """NIST windows and pose errors as a window regression problem."""
    from stabilizer.errmodel.nist_log import POSE_ERROR, TRANSFORMER_FEATURES

    return WindowData(X, Y, TRANSFORMER_FEATURES, POSE_ERROR, horizon_steps)


@cli.command("nist", epilog=clikit.epilog(PROG))
@click.argument("logs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--width", type=clikit.POSITIVE_INT, default=TRANSFORMER_WINDOW_STEPS,
              show_default=True, help="Window length (time steps; the method's own set-up).")
@_with(_common)
def nist_cmd(logs, width, model, epochs, threads, seed, save, plot, as_json, force):
    """NIST UR5 LOGs in the method's own set-up: 36 features, window 100, 6-D pose error."""
    save, plot, kinds = _outputs_and_kinds(save, plot, force, model)
    X, Y, notes = _nist_windows(logs, width)
    for n in notes:
        click.echo(f"{PROG}: note: {n}", err=True)
    _train_and_report(_nist_data(X, Y, 0),
                      Training(kinds, seed, _config(epochs, threads), {"purpose": NIST_PURPOSE}),
                      Outputs(save, plot, as_json, "m, rad"), {"inputs": [str(f) for f in logs]})


@cli.command("nist-eval", epilog=clikit.epilog(PROG))
@click.argument("model_file", type=click.Path(path_type=Path))
@click.argument("logs", nargs=-1, required=True, type=click.Path(path_type=Path))
@_with(_eval_options)
def nist_eval_cmd(model_file, logs, plot, as_json, force):
    """Tables 1-2 of a saved NIST model on other LOGs."""
    plot = clikit.check_output(plot, force, "--plot")
    m = _load_model(model_file, NIST_PURPOSE)
    X, Y, _ = _nist_windows(logs, m.width)
    _eval(m, _nist_data(X, Y, m.horizon), Outputs(None, plot, as_json, "m, rad"),
          {"model": str(model_file), "inputs": [str(f) for f in logs]})


def main(argv: list[str] | None = None) -> int:
    """Console entry point (`errmodel`)."""
    return clikit.run(cli, argv, PROG)


if __name__ == "__main__":
    raise SystemExit(main())
