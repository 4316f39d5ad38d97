"""`stabilize`: the closed loop on the simulator (default), on recorded camera sessions
(`--replay`, `--evaluate`), compared against no prediction and the oracle (`--compare`).
The options only: one run is stabilizer.app.runs', the comparison stabilizer.app.compare's,
the training data stabilizer.app.training's, the text stabilizer.app.report's; they are imported
once the options are parsed, so `--help` loads none of the loop.

Exit codes (clikit, docs/design.md): 0 ok, 2 bad input or usage (one line on stderr), 3 the
run finished but failed its own checks (no end-effector measurement, a NaN in the metrics)
or the bus faulted (torque off), 130 interrupted (Ctrl-C or SIGTERM; torque off).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

import clikit
from clikit import BadInput
from stabilizer.app.backend_options import FOV_HALF_M, BackendOptions
from stabilizer.control.predictor_choice import LOOP_PREDICTORS
from stabilizer.devices.dynamixel_bus import BusFault

MAX_DURATION_S = 86_400.0
"""Longest run accepted (a day); --duration 1e9 would only allocate until memory runs out."""
MAX_HORIZON = 50
"""Frames: far beyond any useful prediction at a camera rate (2 s at 26 Hz)."""


class HorizonType(click.ParamType):
    """`K`, `K_PAN,K_EXT` (frames, 0..MAX_HORIZON) or `auto` (None)."""

    name = "horizon"

    def convert(self, value, param, ctx):
        from stabilizer.control.loop import Horizon

        if value is None or isinstance(value, Horizon) or value == "auto":
            return None if value == "auto" else value
        try:
            parts = [int(p) for p in str(value).split(",")]
        except ValueError:
            self.fail(f"must be K, K_PAN,K_EXT or auto, got {value!r}", param, ctx)
        if len(parts) not in (1, 2) or min(parts) < 0 or max(parts) > MAX_HORIZON:
            self.fail(f"must be 0..{MAX_HORIZON} frames (K or K_PAN,K_EXT), got {value!r}",
                      param, ctx)
        return Horizon(parts[0], parts[-1])


class ScaleType(click.ParamType):
    """A factor in (0, 100) or `fov`."""

    name = "scale"

    def convert(self, value, param, ctx):
        if value == "fov" or isinstance(value, float):
            return value
        try:
            scale = float(value)
        except ValueError:
            self.fail(f"must be a number or fov, got {value!r}", param, ctx)
        if not 0 < scale < 100:
            self.fail(f"must be positive (below 100), got {scale:g}", param, ctx)
        return scale


def check_combinations(o: dict) -> None:
    """The output paths, and the option combinations click cannot check one at a time."""
    from stabilizer.arm.calibration import load_arm_calibration
    from stabilizer.session.writer import check_session_output

    clikit.check_output(o["log_path"], o["force"], "--log")
    clikit.check_output(o["plot_path"], o["force"], "--plot")
    check_session_output(o["record_dir"], o["force"], "--record")
    if len(o["ids"]) != 2:
        raise BadInput(f"--ids must be two integers PAN,EXT, got {o['ids']}")
    if o["mpc"] and o["preview"]:
        raise BadInput("--mpc and --preview are two controllers; choose one")
    if o["evaluate"] and o["replay_path"] is None:
        raise BadInput("--evaluate needs --replay SESSION")
    if o["horizon"] is None and o["model_path"] is None:
        raise BadInput("--horizon auto needs --model MODEL.json (its delay_s)")
    if o["as_built"] is not None and o["backend"] != "sim":
        raise BadInput("--as-built is a simulator option (--backend sim)")
    if o["arm_calibration"] is not None:
        load_arm_calibration(o["arm_calibration"])      # refuse a file that does not fit now


def backend_options(o: dict) -> BackendOptions:
    """BackendOptions of the command's options."""
    return BackendOptions(kind=o["backend"], motion=o["motion"], seed=o["seed"],
                          camera=o["camera"], duration_s=o["duration_s"], scale=o["scale"],
                          port=o["port"], baud=o["baud"], ids=tuple(o["ids"]),
                          camera_device=o["camera_device"], calibration=o["calibration"],
                          as_built=o["as_built"], arm_calibration=o["arm_calibration"])


def evaluate(path: Path, tracked, as_json: bool, plot_path: Path | None) -> int:
    """--evaluate: the session's own Table-4 errors from its video."""
    from stabilizer.app.recorded import evaluate_log, evaluate_session
    from stabilizer.app.report import evaluate_text

    out, err = evaluate_session(path, tracked)
    if plot_path is not None:
        from stabilizer.app.plots import plot_runs
        plot_runs({"recorded": evaluate_log(tracked, err)}, plot_path,
                  title=f"evaluate {path}")
    click.echo(json.dumps(out) if as_json else evaluate_text(path, out))
    return 0


def run(o: dict) -> int:
    """The command's body over its validated options."""
    check_combinations(o)
    if o["arm_sweep"] is not None:
        from stabilizer.app.arm_calibrate_cli import arm_sweep_command
        return arm_sweep_command(backend_options(o), o["arm_sweep"], o["seed"], o["record_dir"],
                                 o["force"], o["as_json"])
    from stabilizer.app.compare import chosen_run, run_all, run_specs
    from stabilizer.app.recorded import Replay, track
    from stabilizer.app.report import fitted_text, gate_text, source_text
    from stabilizer.app.runs import Setup, load_error_models, load_models
    from stabilizer.app.training import prepare
    from stabilizer.control.predictor_choice import PredictionOptions

    models = load_models(o["model_path"], o["pan_model_path"])
    error_models = load_error_models(o["error_model_paths"])
    options = backend_options(o)
    replay = None
    if o["replay_path"] is not None:
        tracked, rate_hz = track(o["replay_path"])
        if o["evaluate"]:
            return evaluate(o["replay_path"], tracked, o["as_json"], o["plot_path"])
        replay = Replay(tracked, rate_hz, str(o["replay_path"]))
    fit_on = o["fit_on"] if o["predictor_path"] is None else None
    needs_fit = (o["predict_name"] not in ("none", "oracle") and o["predictor_path"] is None
                 and fit_on is None)
    training, rate_hz, options, score_from_s, note = prepare(
        options, needs_fit, o["fit_s"], fit_on, replay)
    prediction = (PredictionOptions.paper() if o["paper"]
                  else PredictionOptions(gate=o["gate"]))
    setup = Setup(options, training, rate_hz, models, o["hold_timeout_s"],
                  (o["drop_rate"], o["burst"]), o["predictor_path"], score_from_s,
                  prediction=prediction, error_models=error_models)
    user, specs = run_specs(o["predict_name"], o["horizon"], o["preview"], o["mpc"],
                            o["compare"], bool(o["error_model_paths"]))
    runs = run_all(user, specs, setup, o["record_dir"], o["force"])
    for warning in note.warnings:
        click.echo(f"stabilize: {warning}", err=True)
    source = source_text(options, o["replay_path"],
                         0 if replay is None else len(replay.tracked.t_s))
    write_outputs(runs, o["log_path"], o["plot_path"], source)
    fitted = fitted_text(o["predictor_path"], len(training), note.fitted_on,
                         needs_fit or fit_on is not None)
    fitted += gate_text(chosen_run(runs))
    echo_runs(runs, f"stabilize: {options.duration_s:g} s, {source}, {fitted}", o["compare"],
              o["as_json"])
    return 0


def write_outputs(runs: list[dict], log_path: Path | None, plot_path: Path | None,
                  title: str) -> None:
    """--log (the chosen run's ticks) and --plot (every run); drops the logs from the runs."""
    from stabilizer.app.compare import chosen_run, run_label
    from stabilizer.control.loop import LOG_COLUMNS
    from stabilizer.session.csv_table import format_csv

    chosen = chosen_run(runs)
    if log_path is not None:
        clikit.write_atomic(log_path, format_csv(LOG_COLUMNS, chosen["_log"]))
    if plot_path is not None:
        from stabilizer.app.plots import plot_runs
        plot_runs({run_label(r): r["_log"] for r in runs}, plot_path, title=title)
    for r in runs:
        r.pop("_log")


def echo_runs(runs: list[dict], header: str, compare: bool, as_json: bool) -> None:
    """The runs on stdout: one JSON object, or the table (and comparison, bus figures)."""
    from stabilizer.app.compare import comparison
    from stabilizer.app.report import bus_text, comparison_text, table

    if compare:
        c = comparison(runs)
        click.echo(json.dumps({"runs": runs, **c}) if as_json
                   else table(runs, header) + comparison_text(runs, c))
    elif as_json:
        click.echo(json.dumps(runs[0]))
    else:
        click.echo(table(runs, header))
        if "bus" in runs[0]:
            click.echo(bus_text(runs[0]["bus"]))


@click.command(context_settings=clikit.CONTEXT_SETTINGS, epilog=clikit.epilog("stabilize"))
@click.option("--predict", "predict_name", type=click.Choice(LOOP_PREDICTORS), default="ar",
              show_default=True, help="base predictor")
@click.option("--horizon", type=HorizonType(), default="2", show_default=True,
              help="frames ahead: K, K_PAN,K_EXT (per joint) or auto (ceil(tau_d/period) "
                   "from --model, at the camera's period)")
@click.option("--model", "model_path", type=click.Path(path_type=Path),
              help="sysid model file of the extension (tau_d for --horizon auto, --preview "
                   "and the --mpc lead)")
@click.option("--pan-model", "pan_model_path", type=click.Path(path_type=Path),
              help="sysid model file of the pan servo (--preview); default the Table-2 fit")
@click.option("--preview", is_flag=True,
              help="lag-aware goals: invert the servo models over the predicted trajectory")
@click.option("--mpc", is_flag=True,
              help="model-predictive goals: bounded least squares over the servo models and "
                   "the predicted trajectory (stabilizer.control.mpc; --horizon is not used)")
@click.option("--predictor", "predictor_path",
              type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="fitted predictor file (predict --save) at the camera's rate; default: "
                   "fitted on a separate motion-only realisation (ar11) or the first --fit-s "
                   "seconds")
@click.option("--error-model", "error_model_paths", multiple=True,
              type=click.Path(dir_okay=False, path_type=Path),
              help="learned error feedforward (`errmodel train --error loop --save`): aim at "
                   "the target minus the predicted residual; on top of --predict and "
                   "--preview/--mpc, so the file must be trained on sessions of this same "
                   "configuration (refused otherwise). Repeat for stages, each trained with "
                   "the ones before it in the loop")
@click.option("--gate/--no-gate", default=True, show_default=True,
              help="online skill gate: per axis, shrink the prediction toward hold when its "
                   "recent k-step skill does not pay (predict.gate); --preview and --mpc "
                   "then fall back to hold's goals. Not for none or oracle")
@click.option("--paper", is_flag=True,
              help="the paper's configuration exactly (like predict --paper): no gate, "
                   "deviations from the first sample, no mean removed")
@click.option("--motion", default=BackendOptions.motion, show_default=True,
              help="disturbance: ar11 (paper Table 3) or a motion CSV (t,x,y) / .trc file")
@click.option("--scale", "scale", type=ScaleType(), default=f"{BackendOptions.scale:g}",
              show_default=True,
              help="scale a recorded --motion or --replay disturbance: a factor, or fov "
                   f"(largest deviation fitted into the camera's +/-{FOV_HALF_M * 100:g} cm)")
@clikit.duration_option(BackendOptions.duration_s, max_s=MAX_DURATION_S)
@clikit.seed_option(BackendOptions.seed)
@click.option("--camera", type=click.Choice(["render", "ideal"]), default=BackendOptions.camera,
              show_default=True, help="rendered AprilTag frames + tracker, or exact positions")
@click.option("--backend", type=click.Choice(["sim", "dynamixel"]), default=BackendOptions.kind,
              show_default=True,
              help="where the loop runs: the simulator, or Dynamixel servos + a camera")
@click.option("--port", default=None, help="dynamixel: serial port of the U2D2 (/dev/ttyUSB0) "
              "or an emulator link (sim emulate --link)")
@click.option("--baud", type=clikit.POSITIVE_INT, default=BackendOptions.baud, show_default=True,
              help="dynamixel: bus baud rate (the servos' baud rate register)")
@click.option("--ids", type=clikit.IntList(min=0, max=252),
              default=",".join(map(str, BackendOptions.ids)), show_default=True,
              help="dynamixel: ids of the pan (MX-64) and extension (MX-28) servos")
@click.option("--camera-device", default=None,
              help="dynamixel: camera index (0), device (/dev/video2), video file, or "
                   "stream:SOCK (sim emulate --camera-link)")
@click.option("--calibration", type=click.Path(path_type=Path), default=None,
              help="dynamixel: plane calibration JSON (stabilize-calibrate) or a "
                   "session.json, for --camera-device INDEX|PATH")
@click.option("--as-built", "as_built", type=clikit.NON_NEGATIVE_INT, default=None,
              metavar="SEED", help="sim: a seeded as-built arm (sim.as_built); errors are then "
              "measured on the true end-effector")
@click.option("--arm-calibration", "arm_calibration", type=click.Path(path_type=Path),
              default=None, help="arm calibration (stabilize-calibrate --arm --save) for the IK "
              "(also of --preview and --mpc), target and measured end-effector; sim: errors "
              "on the true end-effector")
@click.option("--arm-sweep", "arm_sweep", type=click.IntRange(1, 2000), default=None,
              metavar="N", help="instead: a pose sweep: drive the servos through N calibration "
              "poses and --record it (for stabilize-calibrate --arm; sim: add --motion none)")
@click.option("--compare", is_flag=True,
              help="run none, the chosen predictor and oracle on the identical disturbance "
                   "(oracle: the same controller fed the true future base; not a bound)")
@click.option("--replay", "replay_path", type=click.Path(path_type=Path),
              help="recorded session (directory or stabilize-export .mcap): drive the simulated "
                   "arm with its tracked base motion, "
                   "at the session's camera rate")
@click.option("--evaluate", is_flag=True,
              help="with --replay: measure the session's own recorded end-effector error")
@click.option("--fit-on", "fit_on", type=click.Path(path_type=Path),
              help="fit the predictor on this motion-only session or motion file instead")
@click.option("--fit-s", type=clikit.NON_NEGATIVE_FLOAT, default=None,
              help="seconds at the start of a recorded disturbance used to fit the predictor "
                   "and not scored (default: a third of it, at most 30 s)")
@click.option("--hold-timeout", "hold_timeout_s", type=clikit.POSITIVE_FLOAT, default=0.5,
              show_default=True, help="seconds without the base tag before holding position")
@click.option("--drop", "drop_rate", type=clikit.FiniteFloat(0, 1, max_open=True), default=0.0,
              show_default=True, help="fault injection: fraction of frames with tags lost")
@click.option("--burst", type=clikit.POSITIVE_INT, default=1, show_default=True,
              help="fault injection: frames per loss")
@click.option("--record", "record_dir", type=click.Path(path_type=Path),
              help="record the run (chosen predictor) as a camera session directory")
@click.option("--log", "log_path", type=click.Path(path_type=Path),
              help="per-tick CSV of the chosen predictor's run")
@click.option("--plot", "plot_path", type=click.Path(path_type=Path),
              help="PNG: Fig. 16 scatter/KDE/ellipses and time series")
@clikit.force_option
@clikit.json_option
def command(**o):
    """Hold the arm's end-effector still while the wearer moves; report Table-4 errors."""
    return run(o)


def main(argv=None) -> int:
    """Console entry point under the CLI contract (clikit.run); a bus fault exits 3."""
    return clikit.run(command, argv, "stabilize",
                      known=((BusFault, "stopped, torque off", clikit.EXIT_FAILED_CHECK),))


if __name__ == "__main__":
    sys.exit(main())
