"""The closed loop of docs/design.md, as one function over the interfaces:
frame -> tracker -> predictor (k frames ahead, per joint) -> eq. 1 IK -> clamp (counted)
-> actuators -> log of every tick. With a feedforward (--error-model) the IK aims at the
target plus the correction it returned from the previous tick's goal, joint state and base.

Faults: a frame without the base tag makes the predictor coast (it is told the frame was
dropped); after `hold_timeout_s` without the base the loop holds the last goal and says so;
every goal is clamped into the joint limits and a goal that is not finite is never sent.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol, TextIO

import numpy as np

from stabilizer.arm.kinematics import START_PAN_RAD, clamp_goal
from stabilizer.arm.model import NOMINAL_ARM, ArmModel
from stabilizer.interfaces import Actuators, Frame, JointGoal, JointState, Observation, Tracker

if TYPE_CHECKING:
    from predict.base import StreamingPredictor

LOG_COLUMNS = (
    "t", "base_x", "base_y", "ee_x", "ee_y",
    "pred_pan_x", "pred_pan_y", "pred_ext_x", "pred_ext_y",
    "goal_pan", "goal_ext", "clamped", "holding", "pan", "ext_motor", "err_dx", "err_dy",
)
"""One row per tick: s, plane m (measured base/ee, predictions used by each joint), rad
(goals sent, joint states read), flags (0/1), end-effector error from the target (m)."""


@dataclass(frozen=True)
class Horizon:
    """Frames ahead the loop predicts the base, per joint (pan, extension): camera frames of
    the backend's timebase, k = ceil(tau_d / T) by default (sysid.stepinfo.horizon_steps)."""

    pan: int
    ext: int

    def __post_init__(self):
        if min(self.pan, self.ext) < 0:
            raise ValueError(f"horizons must be >= 0 frames, got {self.pan}, {self.ext}")


class GoalShaper(Protocol):
    """Lag-aware goals (--preview, --mpc): joint goals from the predicted base trajectory."""

    def shape(self, predicted_base_xy_m: Callable[[int], np.ndarray], target_xy_m: np.ndarray,
              previous_pan_rad: float, horizon: Horizon) -> JointGoal: ...


class Feedforward(Protocol):
    """Learned error feedforward (--error-model, stabilizer.errmodel.model.ErrorFeedforward):
    one tick's goal sent, joint state read (rad) and measured base (m; NaN when not seen)
    -> the offset (m) to add to the end-effector target from the next tick on."""

    def update(self, t_s: float, goal: tuple[float, float], present: tuple[float, float],
               base_xy_m) -> np.ndarray: ...


@dataclass(frozen=True)
class LoopConfig:
    """Horizon in frames per joint, hold timeout (s), optional fixed end-effector target."""

    horizon: Horizon = Horizon(2, 2)
    hold_timeout_s: float = 0.5
    arm: ArmModel = NOMINAL_ARM
    """Kinematics of IK, target and measured end-effector (--arm-calibration)."""
    ee_target_xy_m: tuple[float, float] | None = None
    shaper: GoalShaper | None = None
    feedforward: Feedforward | None = None


@dataclass
class LoopLog:
    """Every tick of a run (rows of LOG_COLUMNS) and the events said to the user."""

    rows: list[tuple] = field(default_factory=list)
    events: list[str] = field(default_factory=list)
    target_xy_m: np.ndarray | None = None

    def array(self) -> np.ndarray:
        """The log as an (n, len(LOG_COLUMNS)) float array."""
        return np.array(self.rows, float).reshape(-1, len(LOG_COLUMNS))

    def column(self, name: str) -> np.ndarray:
        """One column of the log by name."""
        return self.array()[:, LOG_COLUMNS.index(name)]


def _finite(xy) -> bool:
    return xy is not None and bool(np.all(np.isfinite(np.asarray(xy, float))))


def _or_nan(xy) -> tuple[float, float]:
    return (float(xy[0]), float(xy[1])) if _finite(xy) else (np.nan, np.nan)


class _Predicted:
    """Base position k frames ahead; a predictor that cannot answer yet (RuntimeError before
    its first measurement, or NaN) falls back to the last measured base (feedback only), so
    no NaN ever becomes a goal."""

    def __init__(self, predictor: StreamingPredictor, last_base_xy_m: np.ndarray):
        self.predictor, self.last = predictor, last_base_xy_m

    def __call__(self, k: int) -> np.ndarray:
        if k <= 0:
            return self.last
        try:
            p = np.asarray(self.predictor.predict(k), float)
        except RuntimeError:
            return self.last
        return p if _finite(p) and p.shape == (2,) else self.last


class _FaultWatch:
    """The faults the loop says once when they start: the base tag unseen for longer than the
    hold timeout (the loop holds the last goal until it is back) and an actuator fault."""

    def __init__(self, hold_timeout_s: float, log: LoopLog, say: TextIO | None):
        self.hold_timeout_s, self.log, self.say = hold_timeout_s, log, say
        self.last_base_t: float | None = None
        self.holding = False
        self.fault: str | None = None

    def event(self, text: str) -> None:
        self.log.events.append(text)
        if self.say is not None:
            print(f"stabilize: {text}", file=self.say)

    def holds(self, t: float, base_seen: bool) -> bool:
        """Whether the loop holds at tick t: no base seen yet, or none for hold_timeout_s."""
        if base_seen:
            self.last_base_t = t
        lost = self.last_base_t is None or t - self.last_base_t > self.hold_timeout_s
        if lost and not self.holding and self.last_base_t is not None:
            self.event(f"no base tag for {t - self.last_base_t:.2f} s at t={t:.2f} s: "
                       "holding position")
        elif not lost and self.holding:
            self.event(f"base tag back at t={t:.2f} s: stabilizing again")
        self.holding = lost
        return lost

    def actuator(self, t: float, fault: str | None) -> None:
        if fault != self.fault and fault:
            self.event(f"actuator fault at t={t:.2f} s: {fault}")
        self.fault = fault


def _correction(feedforward: Feedforward, t: float, goal: JointGoal, state: JointState,
                obs: Observation) -> np.ndarray:
    """The feedforward's next target offset (m); zeros when it returns no finite one."""
    c = feedforward.update(t, (goal.pan_rad, goal.ext_motor_rad),
                           (state.pan_rad, state.ext_motor_rad), _or_nan(obs.base_xy_m))
    return np.asarray(c, float) if _finite(c) else np.zeros(2)


def _ee_error(arm: ArmModel, obs: Observation, base_xy_m, target: np.ndarray | None
              ) -> np.ndarray:
    """Measured end-effector minus the target (m); NaN when either is unknown."""
    ee = arm.end_effector_from_tags(obs.ee_xy_m, base_xy_m)
    return (np.asarray(ee, float) - target
            if _finite(ee) and target is not None else np.full(2, np.nan))


def run_loop(frames: Iterable[Frame], tracker: Tracker, predictor: StreamingPredictor,
             actuators: Actuators, config: LoopConfig = LoopConfig(),
             say: TextIO | None = sys.stderr) -> LoopLog:
    """Run the stabilizer over `frames` until they end; return the per-tick log."""
    arm = config.arm  # the drawing's kinematics, or a calibrated build (--arm-calibration)
    log = LoopLog()
    target = None if config.ee_target_xy_m is None else np.asarray(config.ee_target_xy_m, float)
    watch = _FaultWatch(config.hold_timeout_s, log, say)
    last_goal: JointGoal | None = None
    last_base = None
    correction = np.zeros(2)
    predictor.reset()
    for frame in frames:
        # frame -> tracker -> predictor (told the frame was dropped when the base is not seen)
        obs = tracker.observe(frame)
        t = obs.t_s
        base_seen = _finite(obs.base_xy_m)
        predictor.update(t, np.asarray(obs.base_xy_m, float) if base_seen else None)
        if base_seen:
            last_base = np.asarray(obs.base_xy_m, float)
            if target is None:
                target = arm.start_end_effector(last_base)
        holding = watch.holds(t, base_seen)

        pred_pan = pred_ext = (np.nan, np.nan)
        clamped = False
        if not holding:
            # -> the base k frames ahead per joint -> goal shaper, or eq. 1 IK per joint
            predicted = _Predicted(predictor, last_base)
            previous_pan = START_PAN_RAD if last_goal is None else last_goal.pan_rad
            p_pan, p_ext = predicted(config.horizon.pan), predicted(config.horizon.ext)
            pred_pan, pred_ext = _or_nan(p_pan), _or_nan(p_ext)
            aim = target + correction
            if config.shaper is not None:
                raw = config.shaper.shape(predicted, aim, previous_pan, config.horizon)
            else:
                raw = JointGoal(arm.goal_for(p_pan, aim, previous_pan).pan_rad,
                                arm.goal_for(p_ext, aim, previous_pan).ext_motor_rad)
            # -> clamp into the joint limits -> actuators (a goal not finite is never sent)
            goal, clamped = clamp_goal(raw)
            if np.isfinite(goal.pan_rad) and np.isfinite(goal.ext_motor_rad):
                actuators.send(goal)
                last_goal = goal
        state = actuators.read()
        watch.actuator(t, state.fault)
        if config.feedforward is not None and last_goal is not None:
            correction = _correction(config.feedforward, t, last_goal, state, obs)

        # -> log
        err = _ee_error(arm, obs, obs.base_xy_m if base_seen else last_base, target)
        sent = last_goal if last_goal is not None else JointGoal(np.nan, np.nan)
        log.rows.append((t, *_or_nan(obs.base_xy_m), *_or_nan(obs.ee_xy_m), *pred_pan, *pred_ext,
                         sent.pan_rad, sent.ext_motor_rad, float(clamped), float(holding),
                         state.pan_rad, state.ext_motor_rad, err[0], err[1]))
    log.target_xy_m = target
    return log
