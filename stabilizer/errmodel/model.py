"""Windowed error compensation (a learned error feedforward) on this arm: a window of motor
features predicts the end-effector's error k camera frames ahead, to be fed forward. The
method is that of "Design of A Robotic Arm Error Compensation System Based on the Transformer
Model" (a UR5 on the NIST logs, docs/reference.md §9), with this arm's features and errors.

Error at frame i: e_i = ee_i - FK(base_i, goal_i), plane metres: where the end-effector is
(truth.csv in simulated sessions) minus where the goals in force say it should be. It holds
the servo lag, the speed limits, the load-dependent deflection and every geometry the
kinematics does not model (target minus actual, the source's label, measured on the tool).

Features per frame (FEATURES), all available live: per joint the goal, its velocity and
acceleration, the present position and velocity, and goal - present (the joint's own
tracking error) - from the bus samples at or before the frame (zero-order hold, causal) -
plus the base's velocity from the camera. LiveFeatures builds them one frame at a time; the
training windows are built by the same code, so training and the closed loop agree.

Two errors (ERRORS), both plane metres at the frame times:
- `tracking`: e_i = ee_i - FK(base_i, goal_i) above, the source's target-vs-actual label
  (evaluated offline). It is NOT what the loop can feed forward: under --predict the goal
  is aimed at the base k frames ahead, so e_i holds the servo lag the predictor (and
  --preview / --mpc) already lead by, and cancelling it would count that lag twice.
- `loop`: r_i = ee_i - target, the residual of the controller that recorded the session
  (target: the loop's default, the start pose over the first frame's base; the camera's
  measurement of that base differs by the tracker's sub-mm error). This is what
  `stabilize --error-model` cancels, so a loop model belongs to one controller
  configuration: the recording notes it (controller_note) and the model file keeps it.
  Its features (LOOP_FEATURES) are the base's displacement from the first frame, velocity
  and acceleration only: motor features would carry the correction itself back into the
  model (the goals and joints follow it), a feedback loop that can run away. From the base
  history the controller's residual is a fixed function (the controller is fixed), and the
  feedforward stays open loop. Its horizon, per axis, is the servo's lead (servo_horizons):
  a correction is aimed from the next tick and the servo follows it late, so the predictor's
  k = 2 is too short (benchmarks/error_model_bench.py measures both).

`ErrorModel.predict_error(window)` is the pure per-tick call: a (width, F) window of feature
rows -> the predicted error (dx, dy) at frame i + horizon; the goal correction is its
negative times the shrink validated at training (aim the end-effector target at
target + correction).
"""

from __future__ import annotations

import hashlib
import re
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from predict.learned.model_file import WindowModel
from predict.learned.window_data import FeatureMismatch, windows
from stabilizer.arm.kinematics import fk_planar, motor_to_reach, start_end_effector
from stabilizer.control.preview import EXT_MODEL, PAN_MODEL, ClosedLoopModel
from sysid.model_file import same_rate

JOINT_FEATURES = ("goal", "goal_vel", "goal_acc", "present", "present_vel", "lag")
FEATURES = (*(f"{j}_{f}" for j in ("pan", "ext") for f in JOINT_FEATURES),
            "base_vx", "base_vy")
LOOP_FEATURES = ("base_dx", "base_dy", "base_vx", "base_vy", "base_ax", "base_ay")
"""Loop-error features: base - first base (m), its velocity and acceleration."""
TARGETS = ("dx", "dy")
WIDTH = 21
"""Frames of history: 0.8 s at the paper's camera rate (predict.paper.PAPER_RATE_HZ), the
span of the source's windows of 100 steps at 125 Hz."""
PURPOSE = "session-error"
ERRORS = ("tracking", "loop")
"""The two session errors of the module docstring; a model file without `error` is tracking."""
_NOTE = re.compile(r"stabilize loop \[([^\]]*)\]")


class SessionDataError(ValueError):
    """A session without the motor log or the ground truth the error model needs."""


class LiveFeatures:
    """Feature rows one camera frame at a time (finite differences over frame times)."""

    def __init__(self) -> None:
        self._prev: tuple | None = None

    def row(self, t_s: float, goal: tuple[float, float], present: tuple[float, float],
            base_xy_m) -> np.ndarray:
        """FEATURES for one frame: goal and present (pan rad, ext motor rad), base (m)."""
        g = np.asarray(goal, float)
        p = np.asarray(present, float)
        b = np.asarray(base_xy_m, float)
        if self._prev is None:
            gv = np.zeros(2)
            ga = np.zeros(2)
            pv = np.zeros(2)
            bv = np.zeros(2)
        else:
            t0, g0, gv0, p0, b0 = self._prev
            dt = t_s - t0
            if not dt > 0:
                raise ValueError(f"frame times must increase (t {t_s} after {t0})")
            gv = (g - g0) / dt
            ga = (gv - gv0) / dt
            pv = (p - p0) / dt
            bv = (b - b0) / dt
        self._prev = (t_s, g, gv, p, b)
        per = [np.array([g[j], gv[j], ga[j], p[j], pv[j], g[j] - p[j]]) for j in (0, 1)]
        return np.concatenate([*per, bv])


class ErrorModelMismatch(ValueError):
    """An error model used with a loop it was not trained for (error, rate, controller)."""


def controller_label(predict: str, horizon_pan: int, horizon_ext: int, shaper: str,
                     feedforward: tuple[str, ...] = (), gate: bool = True,
                     demean: bool = True, calibrated: bool = False) -> str:
    """The controller configuration a loop error model belongs to: predictor, its online
    gate and mean convention (stabilizer.control.predictor_choice.PredictionOptions), horizon
    (frames), goal shaper (none, preview, mpc), the error models already in the loop and, when
    the IK uses a calibrated build (`--arm-calibration`), that fact (the drawing's kinematics
    add nothing, so the labels of models trained on them stay valid)."""
    ff = "+".join(feedforward) or "none"
    return (f"predict={predict} gate={'on' if gate else 'off'} "
            f"demean={'yes' if demean else 'no'} horizon={horizon_pan},{horizon_ext} "
            f"shaper={shaper} ff={ff}" + (" kinematics=calibrated" if calibrated else ""))


def controller_note(label: str) -> str:
    """The text a recording adds to its session notes (recorded_controller reads it)."""
    return f"stabilize loop [{label}]"


def recorded_controller(notes: str) -> str | None:
    """The controller label a session's notes record, or None (not recorded by the loop)."""
    found = _NOTE.findall(notes or "")
    return found[-1] if found else None


class BaseFeatures:
    """LOOP_FEATURES one camera frame at a time (displacement from the first base seen)."""

    def __init__(self) -> None:
        self._first: np.ndarray | None = None
        self._prev: tuple | None = None

    def row(self, t_s: float, base_xy_m) -> np.ndarray:
        b = np.asarray(base_xy_m, float)
        if self._first is None and np.isfinite(b).all():
            self._first = b
        d = b - (self._first if self._first is not None else np.nan)
        if self._prev is None:
            v = a = np.zeros(2)
        else:
            t0, d0, v0 = self._prev
            if not t_s > t0:
                raise ValueError(f"frame times must increase (t {t_s} after {t0})")
            v = (d - d0) / (t_s - t0)
            a = (v - v0) / (t_s - t0)
        self._prev = (t_s, d, v)
        return np.concatenate([d, v, a])


def features_for(error: str) -> tuple[str, ...]:
    """The feature names of an error's models."""
    return LOOP_FEATURES if error == "loop" else FEATURES


def session_arrays(session, error: str = "tracking"
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(frame times, (N, F) features, (N, 2) errors) of a read session with motors and truth;
    error: tracking or loop (module docstring)."""
    if error not in ERRORS:
        raise ValueError(f"unknown error {error!r}; choose from {', '.join(ERRORS)}")
    if session.motors is None:
        raise SessionDataError(f"{session.path}: no motors.csv (the error model needs it)")
    if session.truth is None:
        raise SessionDataError(f"{session.path}: no truth.csv (the end-effector positions)")
    m, tr = session.motors, session.truth
    t = tr["t"]
    idx = np.searchsorted(m["t"], t, side="right") - 1
    ok = idx >= 0
    target = start_end_effector((tr["base_x"][0], tr["base_y"][0]))
    live, base_live = LiveFeatures(), BaseFeatures()
    feats = np.full((len(t), len(features_for(error))), np.nan)
    err = np.full((len(t), 2), np.nan)
    for i in np.flatnonzero(ok):
        k = idx[i]
        goal = (m["goal_pan"][k], m["goal_ext"][k])
        present = (m["present_pan"][k], m["present_ext"][k])
        base = (tr["base_x"][i], tr["base_y"][i])
        feats[i] = (base_live.row(float(t[i]), base) if error == "loop"
                    else live.row(float(t[i]), goal, present, base))
        ref = fk_planar(base, goal[0], motor_to_reach(goal[1])) if error == "tracking" \
            else target
        err[i] = (tr["ee_x"][i] - ref[0], tr["ee_y"][i] - ref[1])
    return t, feats, err


def session_windows(sessions, width: int, horizon, error: str = "tracking"
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Windows and errors `horizon` frames ahead (K, or (K_dx, K_dy) per axis), sessions
    concatenated in the given order."""
    h = np.broadcast_to(np.asarray(horizon, int), (len(TARGETS),))
    Xs, Ys = [], []
    for s in sessions:
        _, f, e = session_arrays(s, error)
        X, _, ends = windows(f, e, width, int(h.max()))
        Y = np.column_stack([e[ends + h[j], j] for j in range(len(TARGETS))])
        ok = np.isfinite(Y).all(axis=1)
        Xs.append(X[ok])
        Ys.append(Y[ok])
    return np.concatenate(Xs), np.concatenate(Ys)


def servo_horizons(rate_hz: float, pan: ClosedLoopModel = PAN_MODEL,
                   ext: ClosedLoopModel = EXT_MODEL) -> tuple[int, int]:
    """Loop-error horizons (dx: pan, dy: extension; the arm points along +y) in frames: a
    correction returned at a tick is aimed from the next one, and the servo follows a slow
    aim change after its delay plus its low-frequency group delay A1 / A0 (docs/reference.md
    §2): 1 + round((tau_d + A1 / A0) * rate)."""
    return tuple(1 + int(round((m.delay_s + m.group_delay_s) * rate_hz)) for m in (pan, ext))


@dataclass
class ErrorModel:
    """A fitted window model of the session error, with the per-tick API."""

    model: WindowModel
    source: str = ""
    """Where it was read from (named in messages)."""

    def __post_init__(self) -> None:
        if self.model.meta.get("purpose") != PURPOSE:
            raise FeatureMismatch(f"not a session error model (purpose "
                                  f"{self.model.meta.get('purpose')!r}, expected {PURPOSE!r})")
        self.model.check_features(features_for(self.error))

    @property
    def width(self) -> int:
        return self.model.width

    @property
    def horizon(self) -> int:
        return self.model.horizon

    @property
    def horizons(self) -> tuple[int, ...]:
        """Frames ahead per target (dx, dy); one horizon for both unless trained per axis."""
        return tuple(self.model.meta.get("horizons", [self.model.horizon] * len(TARGETS)))

    @property
    def error(self) -> str:
        return self.model.meta.get("error", "tracking")

    @property
    def shrink(self) -> np.ndarray:
        """Per-axis factor on the correction (validation_shrink at training; 1 if absent)."""
        return np.asarray(self.model.meta.get("shrink", [1.0] * len(TARGETS)), float)

    @property
    def fingerprint(self) -> str:
        """12 hex digits of the model file's SHA-256 (the same model: the same bytes)."""
        return hashlib.sha256(self.model.dumps().encode()).hexdigest()[:12]

    def predict_error(self, window: np.ndarray) -> np.ndarray:
        """(width, F) feature rows, newest last -> predicted error (dx, dy) m, horizon frames
        after the newest row. Pure: no state."""
        return self.model.predict_one(window)

    def correction(self, window: np.ndarray) -> np.ndarray:
        """The offset (m) to add to the end-effector target: minus the predicted error,
        shrunk by its validated skill."""
        return -self.shrink * self.predict_error(window)

    def check_loop(self, rate_hz: float, controller: str) -> str | None:
        """Raise ErrorModelMismatch unless this model may feed forward in a loop at rate_hz
        under `controller` (controller_label); a warning when it does not say its controller."""
        if self.error != "loop":
            raise ErrorModelMismatch(
                f"a {self.error!r} error model: it holds the lag the predictor already leads "
                "by; the loop needs one trained with `errmodel train --error loop`")
        trained_hz = self.model.meta.get("rate_hz")
        if trained_hz is None or not same_rate(float(trained_hz), rate_hz):
            raise ErrorModelMismatch(f"trained on {trained_hz} Hz camera frames; this loop runs "
                                     f"at {rate_hz:g} Hz (its horizon is in frames)")
        trained = self.model.meta.get("controller")
        if trained is None:
            return ("its sessions do not record their controller; it may have been trained "
                    "on another configuration")
        if trained != controller:
            raise ErrorModelMismatch(f"trained on sessions of the loop [{trained}], not of "
                                     f"this one [{controller}]")
        return None

    @classmethod
    def read(cls, path: Path) -> ErrorModel:
        return cls(WindowModel.loads(Path(path).read_text()), str(path))


def loop_feedforward(models: tuple[ErrorModel, ...], rate_hz: float, **controller
                     ) -> tuple[ErrorFeedforward | None, str, list[str]]:
    """(the feedforward of the stages, or None without models; the loop's controller label
    (controller_label of `controller`) with them, for its recording; warnings). Stage j must
    have been trained under this controller with stages 0..j-1 in the loop
    (ErrorModelMismatch otherwise)."""
    warnings = []
    fps = tuple(m.fingerprint for m in models)
    for j, m in enumerate(models):
        try:
            w = m.check_loop(rate_hz, controller_label(**controller, feedforward=fps[:j]))
        except ErrorModelMismatch as exc:
            raise ErrorModelMismatch(f"--error-model {m.source}: {exc}") from None
        if w:
            warnings.append(f"--error-model {m.source}: {w}")
    label = controller_label(**controller, feedforward=fps)
    return (ErrorFeedforward(*models) if models else None), label, warnings


def validation_shrink(y: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """Per-axis least-squares factor g in [0, 1] minimising |y - g pred|^2 on held-out windows:
    a model without skill on an axis feeds nothing forward there."""
    y, pred = np.asarray(y, float), np.asarray(pred, float)
    den = np.sum(pred * pred, axis=0)
    g = np.divide(np.sum(y * pred, axis=0), den, out=np.zeros(y.shape[1]), where=den > 0)
    return np.clip(g, 0.0, 1.0)


class ErrorFeedforward:
    """Streaming helper for the loop: push one frame's motor and base state, get the summed
    correction of the models (stages, each trained with the ones before it in the loop) once
    their windows are full (zeros before). A frame without a finite row (base not seen)
    restarts the window: training windows are contiguous too."""

    def __init__(self, *models: ErrorModel):
        self.models = models
        self.features = {"tracking": LiveFeatures(), "loop": BaseFeatures()}
        n = max(m.width for m in models)
        self.rows: dict[str, deque[np.ndarray]] = {e: deque(maxlen=n) for e in ERRORS}

    def update(self, t_s: float, goal, present, base_xy_m) -> np.ndarray:
        for error, rows in self.rows.items():
            f = self.features[error]
            row = f.row(t_s, base_xy_m) if error == "loop" else \
                f.row(t_s, goal, present, base_xy_m)
            if np.isfinite(row).all():
                rows.append(row)
            else:
                rows.clear()
        c = np.zeros(2)
        for m in self.models:
            rows = self.rows[m.error]
            if len(rows) >= m.width:
                c += m.correction(np.asarray(rows)[-m.width:])
        return c
