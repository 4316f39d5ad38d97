"""`stabilize`: the closed loop on the simulator (default), on recorded camera sessions
(`--replay`, `--evaluate`), compared against no prediction and the oracle (`--compare`).

Exit codes (DESIGN.md): 0 ok, 2 bad input or usage (one line on stderr), 3 the run finished
but failed its own checks (no end-effector measurement, a NaN in the metrics).
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import click
import numpy as np
from tqdm import tqdm

from stabilizer.backends import (
    BackendError,
    BackendOptions,
    make_backend,
    motion_scale,
    recorded_split,
    training_series,
)
from stabilizer.csv_table import format_csv
from stabilizer.dynamixel_backend import BusFault
from stabilizer.entry import run_command
from stabilizer.faults import DroppingTracker
from stabilizer.loop import LOG_COLUMNS, LoopConfig, LoopLog, run_loop
from stabilizer.metrics import (
    extension_saturated,
    gap_closed_pct,
    reduction_pct,
    table4,
)
from stabilizer.mpc import MPCShaper
from stabilizer.predictors import LOOP_PREDICTORS, PredictorChoiceError, build_predictor
from stabilizer.preview import EXT_MODEL, PAN_MODEL, LagAwareShaper, ModelFileError, read_model_file
from stabilizer.replay import ReplayError, fill_gaps, recorded_errors, track_session
from stabilizer.session_meta import SessionError
from stabilizer.session_reader import read_session
from stabilizer.tracker import TrackerConfigError

PAPER = {"reduction_x_pct": 19.4, "reduction_y_pct": 20.1}
METRIC_KEYS = ("mean_abs_dx_cm", "std_abs_dx_cm", "mean_abs_dy_cm", "std_abs_dy_cm")


class BadInput(Exception):
    """Bad input or usage: one line on stderr, exit 2."""


class FailedCheck(Exception):
    """The computation ran but its result failed a check: one line on stderr, exit 3."""


@dataclass(frozen=True)
class RunSpec:
    """One configuration of the loop."""

    predict: str
    horizon_pan: int
    horizon_ext: int
    preview: bool
    mpc: bool = False


def parse_horizon(text: str) -> tuple[int, int] | str:
    """`K`, `K_PAN,K_EXT` or `auto`."""
    if text == "auto":
        return "auto"
    try:
        parts = [int(p) for p in text.split(",")]
    except ValueError:
        raise BadInput(f"--horizon must be K, K_PAN,K_EXT or auto, got {text!r}") from None
    if len(parts) not in (1, 2) or min(parts) < 0 or max(parts) > 50:
        raise BadInput(f"--horizon must be 0..50 frames (K or K_PAN,K_EXT), got {text!r}")
    return (parts[0], parts[-1])


def auto_horizon(delay_s: float, frame_period_s: float) -> int:
    """k = ceil(tau_d / frame period) (DESIGN.md); 76.5 ms at 26 Hz gives 2."""
    return max(1, math.ceil(delay_s / frame_period_s - 1e-9))


def refuse_overwrite(path: Path | None, force: bool, what: str) -> None:
    """Nothing the user recorded is overwritten without --force."""
    if path is not None and Path(path).exists() and not force:
        raise BadInput(f"{what} {path} exists (use --force to overwrite)")


def write_atomic(path: Path, text: str) -> None:
    """Write a text file through a temporary name and a rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent or ".")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def progress_bar(total: int, label: str):
    """tqdm on stderr, silent when stderr is not a terminal."""
    return tqdm(total=total, desc=label, unit="frame", file=sys.stderr, leave=False,
                disable=not sys.stderr.isatty())


def run_spec(spec: RunSpec, options: BackendOptions, training_xy_m, rate_hz: float,
             models, hold_timeout_s: float, drop: tuple[float, int], predictor_file,
             record: Path | None = None, force: bool = False,
             score_from_s: float = 0.0) -> dict:
    """Build a fresh backend (same seed: identical disturbance), run the loop, measure it."""
    backend = make_backend(options)
    arm = backend.arm
    tracker = backend.tracker
    if drop[0] > 0:
        tracker = DroppingTracker(tracker, drop[0], drop[1], seed=options.seed + 7)
    try:
        predictor = build_predictor(spec.predict, (spec.horizon_pan, spec.horizon_ext),
                                    training_xy_m, rate_hz, backend.frame_period_s,
                                    base_true_m=backend.base_true_m,
                                    predictor_file=predictor_file)
    except PredictorChoiceError as exc:
        raise BadInput(str(exc)) from None
    if predictor_file is not None and spec.predict not in ("none", "oracle") \
            and predictor.name != spec.predict:
        raise BadInput(f"--predict {spec.predict} but {predictor_file} holds a "
                       f"{predictor.name} predictor")
    shaper = (MPCShaper(models[0], models[1], backend.frame_period_s) if spec.mpc
              else LagAwareShaper(models[0], models[1], spec.horizon_pan, spec.horizon_ext,
                                  backend.frame_period_s) if spec.preview else None)
    config = LoopConfig(spec.horizon_pan, spec.horizon_ext, hold_timeout_s, shaper=shaper,
                        ee_target_xy_m=backend.ee_target_xy_m)
    frames = backend.frames()
    if record is not None:
        frames = backend.recording(frames, record, force)
    bar = progress_bar(backend.n_frames, spec.predict)
    start = time.perf_counter()
    try:
        log = run_loop(_counted(frames, bar), tracker, predictor, backend.arm, config)
    finally:
        bar.close()
        backend.arm.close()
    wall_s = time.perf_counter() - start
    out = summarise(spec, log, wall_s, score_from_s)
    bus_stats = getattr(arm, "round_trip_stats_ms", None)
    if bus_stats is not None:
        out["bus"] = bus_stats()
    return out


def _counted(frames, bar):
    for f in frames:
        yield f
        bar.update()


def summarise(spec: RunSpec, log: LoopLog, wall_s: float, score_from_s: float = 0.0) -> dict:
    """The --json object of one run (the README's keys, then extras); errors scored from
    score_from_s on (the part of a recorded disturbance the predictor was not fitted on)."""
    a = log.array()
    scored = a[:, 0] >= score_from_s
    err = np.c_[log.column("err_dx"), log.column("err_dy")]
    lost = ~np.isfinite(a[:, LOG_COLUMNS.index("base_x")]) | ~np.isfinite(err[:, 0])
    duration = float(a[-1, 0] - a[0, 0]) if len(a) > 1 else 0.0
    m = table4(err[scored])
    horizon = spec.horizon_pan if spec.horizon_pan == spec.horizon_ext else \
        [spec.horizon_pan, spec.horizon_ext]
    out = {"predict": spec.predict, "horizon": horizon, "duration_s": round(duration, 6),
           "frames": len(a), **{k: m[k] for k in METRIC_KEYS},
           "dropped_frames": int(lost.sum()),
           "clamped_setpoints": int(log.column("clamped").sum()),
           "realtime_factor": duration / wall_s if wall_s > 0 else float("inf"),
           "horizon_pan": spec.horizon_pan, "horizon_ext": spec.horizon_ext,
           "preview": spec.preview, "mpc": spec.mpc, "samples": m["samples"],
           "extension_saturated": extension_saturated(log.column("goal_ext")),
           "holding_ticks": int(log.column("holding").sum()), "scored_from_s": score_from_s,
           "events": log.events}
    out["_log"] = a[scored]
    return out


def chosen_run(runs: list[dict]) -> dict:
    """The user's configuration among the runs (--compare adds none and oracle)."""
    return next(r for r in runs if r["chosen"])


def comparison(runs: list[dict]) -> dict:
    """Reductions of the chosen configuration against none, and the gap closed to oracle."""
    by = {r["predict"]: r for r in runs}
    none, chosen = by["none"], chosen_run(runs)
    out = {"reduction_x_pct": reduction_pct(none["mean_abs_dx_cm"], chosen["mean_abs_dx_cm"]),
           "reduction_y_pct": reduction_pct(none["mean_abs_dy_cm"], chosen["mean_abs_dy_cm"])}
    if "oracle" in by:
        o = by["oracle"]
        out["oracle_reduction_x_pct"] = reduction_pct(none["mean_abs_dx_cm"],
                                                      o["mean_abs_dx_cm"])
        out["oracle_reduction_y_pct"] = reduction_pct(none["mean_abs_dy_cm"],
                                                      o["mean_abs_dy_cm"])
        out["gap_closed_x_pct"] = gap_closed_pct(none["mean_abs_dx_cm"],
                                                 chosen["mean_abs_dx_cm"], o["mean_abs_dx_cm"])
        out["gap_closed_y_pct"] = gap_closed_pct(none["mean_abs_dy_cm"],
                                                 chosen["mean_abs_dy_cm"], o["mean_abs_dy_cm"])
    out["paper_reduction_x_pct"] = PAPER["reduction_x_pct"]
    out["paper_reduction_y_pct"] = PAPER["reduction_y_pct"]
    return out


def label(run: dict) -> str:
    h = run["horizon"]
    h = f"{h[0]},{h[1]}" if isinstance(h, list) else str(h)
    name = run["predict"] + ("" if run["predict"] == "none" else f" k={h}")
    if run.get("mpc"):
        return run["predict"] + " mpc"
    return name + (" preview" if run.get("preview") else "")


def table(runs: list[dict], header: str) -> str:
    """Human Table-4 style text."""
    lines = [header, "",
             f"{'configuration':<24}{'|dx| mean':>10}{'std':>8}{'|dy| mean':>11}{'std':>8}"
             f"{'frames':>8}{'lost':>6}{'clamped':>9}{'ext sat':>8}{'x RT':>7}",
             f"{'':<24}{'(cm)':>10}{'(cm)':>8}{'(cm)':>11}{'(cm)':>8}"]
    for r in runs:
        lines.append(f"{label(r):<24}{r['mean_abs_dx_cm']:>10.3f}{r['std_abs_dx_cm']:>8.3f}"
                     f"{r['mean_abs_dy_cm']:>11.3f}{r['std_abs_dy_cm']:>8.3f}{r['frames']:>8d}"
                     f"{r['dropped_frames']:>6d}{r['clamped_setpoints']:>9d}"
                     f"{r['extension_saturated']:>8d}{r['realtime_factor']:>7.1f}")
    return "\n".join(lines)


def comparison_text(runs: list[dict], c: dict) -> str:
    chosen = chosen_run(runs)
    lines = ["", f"reduction vs none ({label(chosen)}): x {c['reduction_x_pct']:.1f} %, "
                 f"y {c['reduction_y_pct']:.1f} %   (paper Table 4, AR k=2: "
                 f"{PAPER['reduction_x_pct']} % / {PAPER['reduction_y_pct']} %)"]
    if "gap_closed_x_pct" in c:
        lines.append(f"oracle reduction: x {c['oracle_reduction_x_pct']:.1f} %, "
                     f"y {c['oracle_reduction_y_pct']:.1f} %;  none-to-oracle gap closed: "
                     f"x {c['gap_closed_x_pct']:.0f} %, y {c['gap_closed_y_pct']:.0f} %")
    return "\n".join(lines)


def check_metrics(runs: list[dict]) -> None:
    for r in runs:
        if not all(np.isfinite(r[k]) for k in METRIC_KEYS):
            raise FailedCheck(f"{label(r)}: the end-effector was never measured; no metrics")


def load_models(model_path, pan_model_path):
    """(pan, ext) servo models for --preview and --horizon auto; by default the Table-2 fits
    (docs/reference.md §2)."""
    ext, ext_dict = EXT_MODEL, None
    pan = PAN_MODEL
    try:
        if model_path is not None:
            ext, ext_dict = read_model_file(model_path)
        if pan_model_path is not None:
            pan, _ = read_model_file(pan_model_path)
    except ModelFileError as exc:
        raise BadInput(str(exc)) from None
    return (pan, ext), ext_dict


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--predict", "predict_name", default="ar", show_default=True,
              help=f"base predictor: {', '.join(LOOP_PREDICTORS)}")
@click.option("--horizon", default="2", show_default=True,
              help="frames ahead: K, K_PAN,K_EXT (per joint) or auto (ceil(tau_d/period) "
                   "from --model)")
@click.option("--model", "model_path", type=click.Path(path_type=Path),
              help="sysid model file of the extension (tau_d for --horizon auto; --preview)")
@click.option("--pan-model", "pan_model_path", type=click.Path(path_type=Path),
              help="sysid model file of the pan servo (--preview); default the Table-2 fit")
@click.option("--preview", is_flag=True,
              help="lag-aware goals: invert the servo models over the predicted trajectory")
@click.option("--mpc", is_flag=True,
              help="model-predictive goals: bounded least squares over the servo models and "
                   "the predicted trajectory (stabilizer.mpc; --horizon is not used)")
@click.option("--predictor", "predictor_path", type=click.Path(path_type=Path),
              help="fitted predictor file (predict --save); default: fitted on a separate "
                   "motion-only realisation (ar11) or the first --fit-s seconds")
@click.option("--motion", default="ar11", show_default=True,
              help="disturbance: ar11 (paper Table 3) or a motion CSV (t,x,y) / .trc file")
@click.option("--scale", "scale", default="1", show_default=True,
              help="scale a recorded --motion or --replay disturbance: a factor, or fov "
                   "(largest deviation fitted into the camera's +/-7.5 cm)")
@click.option("--duration", "duration_s", type=float, default=60.0, show_default=True,
              help="simulated seconds")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--camera", type=click.Choice(["render", "ideal"]), default="render",
              show_default=True, help="rendered AprilTag frames + tracker, or exact positions")
@click.option("--backend", type=click.Choice(["sim", "dynamixel"]), default="sim",
              show_default=True,
              help="where the loop runs: the simulator, or Dynamixel servos + a camera")
@click.option("--port", default=None, help="dynamixel: serial port of the U2D2 (/dev/ttyUSB0) "
              "or an emulator link (sim emulate --link)")
@click.option("--baud", type=int, default=57600, show_default=True,
              help="dynamixel: bus baud rate (the servos' baud rate register)")
@click.option("--ids", default="1,2", show_default=True,
              help="dynamixel: ids of the pan (MX-64) and extension (MX-28) servos")
@click.option("--camera-device", default=None,
              help="dynamixel: camera index (0), device (/dev/video2), video file, or "
                   "stream:SOCK (sim emulate --camera-link)")
@click.option("--calibration", type=click.Path(path_type=Path), default=None,
              help="dynamixel: plane calibration JSON (python -m stabilizer.calibrate) or a "
                   "session.json, for --camera-device INDEX|PATH")
@click.option("--compare", is_flag=True,
              help="run none, the chosen predictor and oracle on the identical disturbance")
@click.option("--replay", "replay_path", type=click.Path(path_type=Path),
              help="recorded session: drive the simulated arm with its tracked base motion")
@click.option("--evaluate", is_flag=True,
              help="with --replay: measure the session's own recorded end-effector error")
@click.option("--fit-on", "fit_on", type=click.Path(path_type=Path),
              help="fit the predictor on this motion-only session or motion file instead")
@click.option("--fit-s", type=float, default=None,
              help="seconds at the start of a recorded disturbance used to fit the predictor "
                   "and not scored (default: a third of it, at most 30 s)")
@click.option("--hold-timeout", "hold_timeout_s", type=float, default=0.5, show_default=True,
              help="seconds without the base tag before holding position")
@click.option("--drop", "drop_rate", type=float, default=0.0, show_default=True,
              help="fault injection: fraction of frames with tags lost")
@click.option("--burst", type=int, default=1, show_default=True,
              help="fault injection: frames per loss")
@click.option("--record", "record_dir", type=click.Path(path_type=Path),
              help="record the run (chosen predictor) as a camera session directory")
@click.option("--log", "log_path", type=click.Path(path_type=Path),
              help="per-tick CSV of the chosen predictor's run")
@click.option("--plot", "plot_path", type=click.Path(path_type=Path),
              help="PNG: Fig. 16 scatter/KDE/ellipses and time series")
@click.option("--force", is_flag=True, help="overwrite --log/--plot/--record outputs")
@click.option("--json", "as_json", is_flag=True, help="one JSON object on stdout")
def command(predict_name, horizon, model_path, pan_model_path, preview, mpc, predictor_path,
            motion, scale, duration_s, seed, camera, backend, port, baud, ids, camera_device,
            calibration, compare, replay_path, evaluate, fit_on, fit_s, hold_timeout_s,
            drop_rate, burst, record_dir, log_path, plot_path, force, as_json):
    """Hold the arm's end-effector still while the wearer moves; report Table-4 errors."""
    for path, what in ((log_path, "log"), (plot_path, "plot"), (record_dir, "record")):
        refuse_overwrite(path, force, what)
    if predict_name not in LOOP_PREDICTORS:
        raise BadInput(f"unknown predictor {predict_name!r}; choose from "
                       f"{', '.join(LOOP_PREDICTORS)}")
    if duration_s <= 0 or not math.isfinite(duration_s):
        raise BadInput(f"--duration must be positive, got {duration_s}")
    if not 0 <= drop_rate < 1 or burst < 1:
        raise BadInput("--drop must be in [0, 1) and --burst >= 1")
    if hold_timeout_s <= 0:
        raise BadInput("--hold-timeout must be positive")
    if mpc and preview:
        raise BadInput("--mpc and --preview are two controllers; choose one")
    if evaluate and replay_path is None:
        raise BadInput("--evaluate needs --replay SESSION")
    if predictor_path is not None and not Path(predictor_path).is_file():
        raise BadInput(f"{predictor_path}: predictor file not found")
    if scale != "fov":
        try:
            scale = float(scale)
        except ValueError:
            raise BadInput(f"--scale must be a number or fov, got {scale!r}") from None
        if not 0 < scale < 100:
            raise BadInput(f"--scale must be positive, got {scale}")
    models, ext_dict = load_models(model_path, pan_model_path)
    h = parse_horizon(horizon)
    if h == "auto" and ext_dict is None:
        raise BadInput("--horizon auto needs --model MODEL.json (its delay_s)")

    try:
        id_pair = tuple(int(i) for i in ids.split(","))
    except ValueError:
        id_pair = ()
    if len(id_pair) != 2:
        raise BadInput(f"--ids must be two integers PAN,EXT, got {ids!r}")
    options = BackendOptions(kind=backend, motion=motion, seed=seed, camera=camera,
                             duration_s=duration_s, scale=scale, port=port, baud=baud,
                             ids=id_pair, camera_device=camera_device, calibration=calibration)
    training, rate_hz, score_from_s = None, None, 0.0
    external_fit = None
    if fit_on is not None and predictor_path is None:
        external_fit = fit_series(fit_on, scale)
    needs_fit = predict_name not in ("none", "oracle") and predictor_path is None \
        and external_fit is None
    if not needs_fit:
        fit_s = 0.0
    header_source = f"simulator, {motion} disturbance, {camera} camera, seed {seed}"
    if backend == "dynamixel":
        header_source = f"Dynamixel bus {port} at {baud} baud, camera {camera_device}"
    if replay_path is not None:
        try:
            session = read_session(replay_path)
            bar = progress_bar(len(session.frame_t_s), "tracking")
            try:
                tracked = track_session(session, progress=bar.update)
            finally:
                bar.close()
        except (SessionError, ReplayError, TrackerConfigError) as exc:
            raise BadInput(str(exc)) from None
        if evaluate:
            return evaluate_output(replay_path, tracked, as_json, plot_path)
        try:
            training, rate_hz, options, score_from_s = recorded_split(
                options, tracked.t_s, fill_gaps(tracked.t_s, tracked.base_xy_m),
                fit_s, str(replay_path))
        except BackendError as exc:
            raise BadInput(str(exc)) from None
        header_source = (f"replay of {replay_path} ({len(tracked.t_s)} frames tracked), "
                         f"simulated arm, {camera} camera")
    try:
        if training is None:
            training, rate_hz, options, score_from_s = training_series(options, fit_s)
        if external_fit is not None:
            training, rate_hz = external_fit
        frame_period = 1.0 / rate_hz
        if h == "auto":
            k = auto_horizon(models[1].delay_s, frame_period)
            h = (k, k)
        none = RunSpec("none", 0, 0, False)
        user = none if predict_name == "none" else RunSpec(predict_name, h[0], h[1], preview,
                                                             mpc)
        specs = [user]
        if compare:
            specs = [none, user, RunSpec("oracle", *h, preview, mpc)]
            specs = [s for i, s in enumerate(specs) if s not in specs[:i]]
        runs = []
        for spec in specs:
            rec = record_dir if spec == user else None
            runs.append(run_spec(spec, options, training, rate_hz, models, hold_timeout_s,
                                 (drop_rate, burst), predictor_path, rec, force,
                                 score_from_s))
            runs[-1]["chosen"] = spec == user
    except (BackendError, SessionError) as exc:
        raise BadInput(str(exc)) from None

    check_metrics(runs)
    chosen = chosen_run(runs)
    if log_path is not None:
        write_atomic(log_path, format_csv(LOG_COLUMNS, chosen["_log"]))
    if plot_path is not None:
        from stabilizer.plots import plot_runs
        plot_runs({label(r): r["_log"] for r in runs}, plot_path, title=header_source)
    for r in runs:
        r.pop("_log")
    fitted = (f"predictor read from {predictor_path}" if predictor_path is not None
              else f"predictor fitted on {len(training)} samples"
              + (f" of {fit_on}" if external_fit is not None else "")
              if needs_fit or external_fit is not None else "no predictor to fit")
    header = f"stabilize: {options.duration_s:g} s, {header_source}, {fitted}"
    if compare:
        c = comparison(runs)
        if as_json:
            click.echo(json.dumps({"runs": runs, **c}))
        else:
            click.echo(table(runs, header) + comparison_text(runs, c))
    else:
        if as_json:
            click.echo(json.dumps(runs[0]))
        else:
            click.echo(table(runs, header))
            if "bus" in runs[0]:
                b = runs[0]["bus"]
                click.echo(f"bus round trip per tick: median {b.get('median_ms', 0):.2f} ms, "
                           f"p95 {b.get('p95_ms', 0):.2f} ms, max {b.get('max_ms', 0):.2f} ms, "
                           f"{b.get('retries', 0)} retries")
    return 0


def fit_series(path: Path, scale) -> tuple[np.ndarray, float]:
    """Training data from a motion-only session (tracked from its video) or a motion file."""
    try:
        if Path(path).is_dir():
            tracked = track_session(read_session(path))
            t, xy = tracked.t_s, fill_gaps(tracked.t_s, tracked.base_xy_m)
        else:
            from sim.motion import AR_RATE_HZ, MotionError, motion_from_spec
            try:
                m = motion_from_spec(str(path), 0.0, 0)
            except MotionError as exc:
                raise BadInput(str(exc)) from None
            t = np.arange(0, m.end_s, 1 / AR_RATE_HZ)
            xy = np.array([m.position(ti) for ti in t])
    except (SessionError, ReplayError, TrackerConfigError) as exc:
        raise BadInput(str(exc)) from None
    _, rate, _, _ = recorded_split(BackendOptions(scale=scale), t, xy, 0.0, str(path))
    dev = (xy - xy[0]) * motion_scale(xy - xy[0], scale)
    return dev, rate


def evaluate_output(path, tracked, as_json, plot_path) -> int:
    """--evaluate: the session's own Table-4 errors from its video."""
    err = recorded_errors(tracked)
    m = table4(err)
    if not np.isfinite(m["mean_abs_dx_cm"]):
        raise FailedCheck(f"{path}: too few end-effector sightings to evaluate")
    lost = int(np.sum(~np.all(np.isfinite(tracked.base_xy_m), axis=1)
                      | ~np.all(np.isfinite(tracked.ee_xy_m), axis=1)))
    out = {"session": str(path), "frames": len(tracked.t_s),
           "duration_s": float(tracked.t_s[-1] - tracked.t_s[0]),
           **{k: m[k] for k in METRIC_KEYS}, "dropped_frames": lost, "samples": m["samples"]}
    if plot_path is not None:
        from stabilizer.plots import plot_runs
        log = np.full((len(tracked.t_s), len(LOG_COLUMNS)), np.nan)
        for name, col in (("t", tracked.t_s), ("base_x", tracked.base_xy_m[:, 0]),
                          ("base_y", tracked.base_xy_m[:, 1]), ("err_dx", err[:, 0]),
                          ("err_dy", err[:, 1])):
            log[:, LOG_COLUMNS.index(name)] = col
        plot_runs({"recorded": log}, plot_path, title=f"evaluate {path}")
    if as_json:
        click.echo(json.dumps(out))
    else:
        click.echo(f"stabilize --evaluate {path}: {out['frames']} frames, "
                   f"{out['duration_s']:.1f} s, {lost} with a tag missing\n"
                   f"mean |dx| {m['mean_abs_dx_cm']:.3f} cm (std {m['std_abs_dx_cm']:.3f}), "
                   f"mean |dy| {m['mean_abs_dy_cm']:.3f} cm (std {m['std_abs_dy_cm']:.3f})")
    return 0


def main(argv=None) -> int:
    """Console entry point: one-line errors with exit codes 2 (bad input) and 3 (failed check)."""
    return run_command(command, argv, "stabilize", "stabilize",
                       ((BadInput, "error", 2), (FailedCheck, "check failed", 3),
                        (BusFault, "stopped, torque off", 3)))


if __name__ == "__main__":
    sys.exit(main())
