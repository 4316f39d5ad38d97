"""One run of the `stabilize` loop: its specification (predictor, horizon, controller), what
every run of an experiment shares (Setup), the run on a fresh backend, and its --json object
with the Table-4 metrics. The comparison of runs is stabilizer.app.compare's, the disturbance
and training data stabilizer.app.training's, the text stabilizer.app.report's.

One timebase: every period here is the backend's `frame_period_s` (the simulator's camera
rate, a replayed session's nominal rate, the live camera's). The predictor's training data
is sampled at that rate, and a predictor fitted at another rate is refused
(stabilizer.control.predictor_choice.build_predictor), never silently run at the wrong rate.
The predictor runs inside the online skill gate unless Setup.prediction says otherwise
(stabilizer.control.predictor_choice.PredictionOptions; `--no-gate`, `--paper`).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from clikit import BadInput, progress_bar
from predict.learned.window_data import FeatureMismatch, LearnedUnavailable, require_torch
from stabilizer.app.backends import BackendError, BackendOptions, make_backend
from stabilizer.arm.model import ArmModel
from stabilizer.control.faults import DroppingTracker
from stabilizer.control.loop import LOG_COLUMNS, Horizon, LoopConfig, LoopLog, run_loop
from stabilizer.control.metrics import extension_saturated, table4
from stabilizer.control.mpc import MPCShaper
from stabilizer.control.predictor_choice import (
    PredictionOptions,
    PredictorChoiceError,
    build_predictor,
    prediction_entry,
)
from stabilizer.control.preview import (
    EXT_MODEL,
    PAN_MODEL,
    ClosedLoopModel,
    LagAwareShaper,
    servo_model,
)
from stabilizer.errmodel.model import (
    ErrorModel,
    ErrorModelMismatch,
    controller_note,
    loop_feedforward,
)
from stabilizer.session.meta import SessionError
from stabilizer.session.tag_track import ReplayError
from stabilizer.vision.tracker import TrackerConfigError
from sysid.model_file import ModelFile, ModelFileError, read_model_file
from sysid.stepinfo import horizon_steps

METRIC_KEYS = ("mean_abs_dx_cm", "std_abs_dx_cm", "mean_abs_dy_cm", "std_abs_dy_cm")
"""The Table-4 metrics of a run's --json object (stabilizer.control.metrics.table4)."""


@contextmanager
def setup_errors() -> Iterator[None]:
    """The input errors of the layers below as clikit.BadInput (exit 2), their one-line text."""
    try:
        yield
    except (BackendError, SessionError, ReplayError, TrackerConfigError, PredictorChoiceError,
            ModelFileError, ErrorModelMismatch, LearnedUnavailable) as exc:
        raise BadInput(str(exc)) from None


@dataclass(frozen=True)
class RunSpec:
    """One configuration of the loop; horizon None: k = ceil(tau_d / T) of the extension
    model at the backend's frame period (resolve_horizon)."""

    predict: str
    horizon: Horizon | None
    preview: bool
    mpc: bool = False
    feedforward: bool = False
    """Setup.error_models in the loop (--error-model)."""


NONE_SPEC = RunSpec("none", Horizon(0, 0), False)


@dataclass(frozen=True)
class ServoModels:
    """The (pan, extension) servo models of --preview, --mpc and the auto horizon, and the
    extension's model file when one was given (its horizon_steps)."""

    pan: ClosedLoopModel = PAN_MODEL
    ext: ClosedLoopModel = EXT_MODEL
    ext_file: ModelFile | None = None


def load_models(model_path: Path | None, pan_model_path: Path | None) -> ServoModels:
    """Servo models from sysid model files; by default the Table-2 fits (docs/reference.md §2)."""
    with setup_errors():
        ext_file = None if model_path is None else read_model_file(model_path)
        pan = PAN_MODEL if pan_model_path is None else servo_model(read_model_file(pan_model_path))
    return ServoModels(pan, EXT_MODEL if ext_file is None else servo_model(ext_file), ext_file)


def resolve_horizon(spec: RunSpec, models: ServoModels, frame_period_s: float) -> Horizon:
    """The spec's horizon, or k = ceil(tau_d / T) at the backend's frame period."""
    if spec.horizon is not None:
        return spec.horizon
    rate_hz = 1.0 / frame_period_s
    k = (models.ext_file.horizon_at(rate_hz) if models.ext_file is not None
         else horizon_steps(models.ext.delay_s, rate_hz))
    return Horizon(k, k)


@dataclass(frozen=True)
class Setup:
    """What every run of one experiment shares: the backend options (same seed: identical
    disturbance), the predictor's training data and its rate, the servo models, the hold
    timeout (s), fault injection (loss fraction, frames per loss), a fitted predictor file,
    the time from which runs are scored (s), and how the predictor is fitted and gated."""

    options: BackendOptions
    training_xy_m: np.ndarray | None = None
    training_rate_hz: float | None = None
    models: ServoModels = field(default_factory=ServoModels)
    hold_timeout_s: float = LoopConfig.hold_timeout_s
    drop: tuple[float, int] = (0.0, 1)
    predictor_file: Path | None = None
    score_from_s: float = 0.0
    prediction: PredictionOptions = field(default_factory=PredictionOptions)
    error_models: tuple[ErrorModel, ...] = ()


def load_error_models(paths) -> tuple[ErrorModel, ...]:
    """--error-model files (stabilizer.errmodel.model), in stage order; unreadable: BadInput."""
    models = []
    for path in paths:
        try:
            m = ErrorModel.read(path)
            if m.model.kind != "linear":
                require_torch()
        except OSError as exc:
            raise BadInput(f"--error-model {path}: cannot read ({exc.strerror or exc})") from None
        except (FeatureMismatch, LearnedUnavailable, ValueError) as exc:
            raise BadInput(f"--error-model {path}: {exc}") from None
        models.append(m)
    return tuple(models)


def _shaper(spec: RunSpec, models: ServoModels, frame_period_s: float, arm: ArmModel):
    """The GoalShaper of --mpc / --preview over the loop's kinematics `arm`; None: eq.-1 IK."""
    if spec.mpc:
        return MPCShaper(models.pan, models.ext, frame_period_s, arm=arm)
    return LagAwareShaper(models.pan, models.ext, frame_period_s, arm=arm) if spec.preview \
        else None


def _predictor(spec: RunSpec, setup: Setup, horizon: Horizon, backend):
    with setup_errors():
        predictor = build_predictor(spec.predict, (horizon.pan, horizon.ext),
                                    setup.training_xy_m, setup.training_rate_hz,
                                    backend.frame_period_s, base_true_m=backend.base_tag_true_m,
                                    predictor_file=setup.predictor_file,
                                    options=setup.prediction)
    if setup.predictor_file is not None and spec.predict not in ("none", "oracle") \
            and predictor.name != spec.predict:
        raise BadInput(f"--predict {spec.predict} but {setup.predictor_file} holds a "
                         f"{predictor.name} predictor")
    return predictor


def run_spec(spec: RunSpec, setup: Setup, record: Path | None = None,
             force: bool = False) -> dict:
    """Build a fresh backend (same seed: identical disturbance), run the loop, measure it."""
    with setup_errors():
        backend = make_backend(setup.options)
    arm = backend.arm
    kinematics = setup.options.arm_kinematics()
    tracker = backend.tracker
    if setup.drop[0] > 0:
        tracker = DroppingTracker(tracker, setup.drop[0], setup.drop[1],
                                  seed=setup.options.seed + 7)
    horizon = resolve_horizon(spec, setup.models, backend.frame_period_s)
    predictor = _predictor(spec, setup, horizon, backend)
    with setup_errors():
        ff, controller, warnings = loop_feedforward(
            setup.error_models if spec.feedforward else (), 1.0 / backend.frame_period_s,
            predict=spec.predict, horizon_pan=horizon.pan, horizon_ext=horizon.ext,
            shaper="mpc" if spec.mpc else "preview" if spec.preview else "none",
            gate=setup.prediction.gate, demean=setup.prediction.demean,
            calibrated=setup.options.arm_calibration is not None)
    for w in warnings:
        print(f"stabilize: warning: {w}", file=sys.stderr)
    config = LoopConfig(horizon, setup.hold_timeout_s,
                        shaper=_shaper(spec, setup.models, backend.frame_period_s, kinematics),
                        ee_target_xy_m=backend.ee_target_xy_m, feedforward=ff)
    frames = backend.frames()
    if record is not None:
        if backend.metadata is not None:  # the controller a loop error model is trained for
            notes = " ".join(filter(None, (backend.metadata.notes, controller_note(controller))))
            backend.metadata = replace(backend.metadata, notes=notes)
        frames = backend.recording(frames, record, force)
    bar = progress_bar(backend.n_frames, spec.predict, "frame")
    start = time.perf_counter()
    try:
        with setup_errors():
            log = run_loop(_counted(frames, bar), tracker, predictor, backend.arm,
                           replace(config, arm=kinematics))
    finally:
        bar.close()
        backend.arm.close()
    wall_s = time.perf_counter() - start
    off_target = None
    if setup.options.true_error and backend.ee_true_at is not None:
        off_target = true_errors(log, backend.ee_true_at)
    out = summarise(spec, horizon, log, wall_s, setup.score_from_s)
    out["prediction"] = prediction_entry(predictor)
    bus_stats = getattr(arm, "round_trip_stats_ms", None)
    if bus_stats is not None:
        out["bus"] = bus_stats()
    if setup.options.true_error:
        out["error_source"] = "truth" if off_target is not None else "camera"
        out["arm_kinematics"] = kinematics.source
    if off_target is not None:
        scored = log.array()[:, 0] >= setup.score_from_s
        out["target_error_mm"] = float(np.nanmean(np.hypot(*off_target[scored].T)) * 1e3)
    return out


def true_errors(log: LoopLog, ee_true_at) -> np.ndarray | None:
    """Replace the log's end-effector errors by the simulator's true end-effector relative to
    its true position at the first tick (the start pose; docs/design.md conventions), at every
    tick's capture time: the camera sees tags, not the end-effector, and a loop with wrong
    kinematics holds the end-effector still somewhere else than where it started. Returns the
    true end-effector minus the loop's target (N,2, m): how far it is from where it is held."""
    if not log.rows or log.target_xy_m is None:
        return None
    ee = ee_true_at(log.array()[:, 0])
    err = ee - ee[0]
    i = LOG_COLUMNS.index("err_dx")
    assert LOG_COLUMNS[i:] == ("err_dx", "err_dy")
    log.rows = [row[:i] + (float(e[0]), float(e[1])) for row, e in zip(log.rows, err)]
    return ee - log.target_xy_m


def _counted(frames, bar):
    for f in frames:
        yield f
        bar.update()


def summarise(spec: RunSpec, horizon: Horizon, log: LoopLog, wall_s: float,
              score_from_s: float = 0.0) -> dict:
    """The --json object of one run (the README's keys, then extras); errors scored from
    score_from_s on (the part of a recorded disturbance the predictor was not fitted on)."""
    a = log.array()
    scored = a[:, 0] >= score_from_s
    err = np.c_[log.column("err_dx"), log.column("err_dy")]
    lost = ~np.isfinite(a[:, LOG_COLUMNS.index("base_x")]) | ~np.isfinite(err[:, 0])
    duration = float(a[-1, 0] - a[0, 0]) if len(a) > 1 else 0.0
    m = table4(err[scored])
    same = horizon.pan == horizon.ext
    # --mpc chooses its own horizons (stabilizer.control.mpc): the loop's is not used, so null
    used = (None, None) if spec.mpc else (horizon.pan, horizon.ext)
    out = {"predict": spec.predict,
           "horizon": None if spec.mpc else horizon.pan if same else [horizon.pan, horizon.ext],
           "duration_s": round(duration, 6), "frames": len(a), **{k: m[k] for k in METRIC_KEYS},
           "dropped_frames": int(lost.sum()),
           "clamped_setpoints": int(log.column("clamped").sum()),
           "realtime_factor": duration / wall_s if wall_s > 0 else float("inf"),
           "horizon_pan": used[0], "horizon_ext": used[1],
           "preview": spec.preview, "mpc": spec.mpc, "error_model": spec.feedforward,
           "samples": m["samples"],
           "extension_saturated": extension_saturated(log.column("goal_ext")),
           "holding_ticks": int(log.column("holding").sum()), "scored_from_s": score_from_s,
           "events": log.events}
    out["_log"] = a[scored]
    return out
