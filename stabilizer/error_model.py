"""Error compensation (seed 000's idea, docs/reference.md §9, on this arm): a window of motor
features predicts the end-effector's error k camera frames ahead, to be fed forward.

Error at frame i: e_i = ee_i - FK(base_i, goal_i), plane metres: where the end-effector is
(truth.csv in simulated sessions) minus where the goals in force say it should be. It holds
the servo lag, the speed limits, the load-dependent deflection and every geometry the
kinematics does not model (target-vs-actual like the seed's label, measured on the tool).

Features per frame (FEATURES), all available live: per joint the goal, its velocity and
acceleration, the present position and velocity, and goal - present (the joint's own
tracking error) - from the bus samples at or before the frame (zero-order hold, causal) -
plus the base's velocity from the camera. LiveFeatures builds them one frame at a time; the
training windows are built by the same code, so training and the closed loop agree.

`ErrorModel.predict_error(window)` is the pure per-tick call: a (width, F) window of feature
rows -> the predicted error (dx, dy) at frame i + horizon; the goal correction is its
negative (aim the end-effector target at target - predicted error).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from predict.window import FeatureMismatch, WindowModel, windows
from stabilizer.kinematics import fk_planar, motor_to_reach

JOINT_FEATURES = ("goal", "goal_vel", "goal_acc", "present", "present_vel", "lag")
FEATURES = (*(f"{j}_{f}" for j in ("pan", "ext") for f in JOINT_FEATURES),
            "base_vx", "base_vy")
TARGETS = ("dx", "dy")
WIDTH = 21
"""Frames of history: 0.8 s at 26 Hz, the span of the seed's 100 steps at 125 Hz."""
PURPOSE = "session-error"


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


def session_arrays(session) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(frame times, (N, F) features, (N, 2) errors) of a read session with motors and truth."""
    if session.motors is None:
        raise SessionDataError(f"{session.path}: no motors.csv (the error model needs it)")
    if session.truth is None:
        raise SessionDataError(f"{session.path}: no truth.csv (the end-effector positions)")
    m, tr = session.motors, session.truth
    t = tr["t"]
    idx = np.searchsorted(m["t"], t, side="right") - 1
    ok = idx >= 0
    live = LiveFeatures()
    feats = np.full((len(t), len(FEATURES)), np.nan)
    err = np.full((len(t), 2), np.nan)
    for i in np.flatnonzero(ok):
        k = idx[i]
        goal = (m["goal_pan"][k], m["goal_ext"][k])
        present = (m["present_pan"][k], m["present_ext"][k])
        base = (tr["base_x"][i], tr["base_y"][i])
        feats[i] = live.row(float(t[i]), goal, present, base)
        fk = fk_planar(base, goal[0], motor_to_reach(goal[1]))
        err[i] = (tr["ee_x"][i] - fk[0], tr["ee_y"][i] - fk[1])
    return t, feats, err


def session_windows(sessions, width: int, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Windows and errors `horizon` frames ahead, sessions concatenated in the given order."""
    Xs, Ys = [], []
    for s in sessions:
        _, f, e = session_arrays(s)
        X, Y, _ = windows(f, e, width, horizon)
        Xs.append(X)
        Ys.append(Y)
    return np.concatenate(Xs), np.concatenate(Ys)


@dataclass
class ErrorModel:
    """A fitted window model of the session error, with the per-tick API."""

    model: WindowModel

    def __post_init__(self) -> None:
        if self.model.meta.get("purpose") != PURPOSE:
            raise FeatureMismatch(f"not a session error model (purpose "
                                  f"{self.model.meta.get('purpose')!r}, expected {PURPOSE!r})")
        self.model.check_features(FEATURES)

    @property
    def width(self) -> int:
        return self.model.width

    @property
    def horizon(self) -> int:
        return self.model.horizon

    def predict_error(self, window: np.ndarray) -> np.ndarray:
        """(width, F) feature rows, newest last -> predicted error (dx, dy) m, horizon frames
        after the newest row. Pure: no state."""
        return self.model.predict_one(window)

    def correction(self, window: np.ndarray) -> np.ndarray:
        """The offset (m) to add to the end-effector target: minus the predicted error."""
        return -self.predict_error(window)

    @classmethod
    def read(cls, path: Path) -> ErrorModel:
        return cls(WindowModel.loads(Path(path).read_text()))


class ErrorFeedforward:
    """Streaming helper for the loop: push one frame's motor and base state, get the
    correction once a full window is in (zeros before)."""

    def __init__(self, model: ErrorModel):
        self.model = model
        self.features = LiveFeatures()
        self.rows: deque[np.ndarray] = deque(maxlen=model.width)

    def update(self, t_s: float, goal, present, base_xy_m) -> np.ndarray:
        row = self.features.row(t_s, goal, present, base_xy_m)
        if np.isfinite(row).all():
            self.rows.append(row)
        if len(self.rows) < self.model.width:
            return np.zeros(2)
        return self.model.correction(np.asarray(self.rows))
