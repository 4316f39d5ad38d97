"""The loop against a small exact world: a known base trajectory, servos that reach their goal
by the next frame (or follow a first-order lag), and ideal frames. With a perfect k = 1
prediction the end-effector does not move; faults never put a NaN or an out-of-limit goal
on the actuators."""

from __future__ import annotations

import io

import numpy as np
import pytest

from predict.paper import PAPER_RATE_HZ
from stabilizer.arm import kinematics as kin
from stabilizer.control.loop import LOG_COLUMNS, Horizon, LoopConfig, run_loop
from stabilizer.control.metrics import table4
from stabilizer.interfaces import Frame, JointGoal, JointState, Observation

DT = 1 / PAPER_RATE_HZ


def base_motion(t):
    """A smooth 2-D base motion, 4 cm amplitude, below 1 Hz (m)."""
    return np.array([0.04 * np.sin(2 * np.pi * 0.4 * t), 0.03 * np.sin(2 * np.pi * 0.23 * t + 1)])


class World:
    """Ideal camera + two servos; a goal sent at frame i is reached (fraction `gain`) at i + 1."""

    def __init__(self, n, gain=1.0, drop=None, base=base_motion):
        self.n, self.gain, self.drop, self.base = n, gain, drop or (lambda i: False), base
        self.pan, self.ext = kin.START_PAN_RAD, kin.START_EXT_MOTOR_RAD
        self.goal = JointGoal(self.pan, self.ext)
        self.sent = []

    def frames(self):
        for i in range(self.n):
            t = i * DT
            self.pan += self.gain * (self.goal.pan_rad - self.pan)
            self.ext += self.gain * (self.goal.ext_motor_rad - self.ext)
            b = self.base(t)
            ee = kin.fk_planar(b, self.pan, kin.motor_to_reach(self.ext))
            seen = not self.drop(i)
            yield Frame(i, t, None, Observation(t, b if seen else None, ee if seen else None))

    def send(self, goal):
        self.sent.append((goal.pan_rad, goal.ext_motor_rad))
        self.goal = goal

    def read(self):
        return JointState(0.0, self.pan, self.ext)

    def close(self):
        pass


class PassThrough:
    def observe(self, frame):
        return frame.observation


class Oracle:
    """Knows the base trajectory: predict(k) = base(t + k DT)."""

    def __init__(self, base=base_motion):
        self.base, self.t = base, 0.0

    def reset(self):
        self.t = 0.0

    def update(self, t_s, xy_m):
        self.t = t_s

    def predict(self, k):
        return self.base(self.t + k * DT)


class Hold:
    """Last value seen (no prediction); coasts through drops."""

    def reset(self):
        self.last = None

    def update(self, t_s, xy_m):
        if xy_m is not None:
            self.last = np.asarray(xy_m)

    def predict(self, k):
        return self.last if self.last is not None else np.full(2, np.nan)


class NaNPredictor(Hold):
    def predict(self, k):
        return np.full(2, np.nan)


def run(world, predictor, horizon_pan=2, horizon_ext=2, **cfg):
    return run_loop(world.frames(), PassThrough(), predictor, world,
                    LoopConfig(Horizon(horizon_pan, horizon_ext), **cfg), say=io.StringIO())


def test_perfect_one_frame_prediction_holds_the_end_effector_exactly():
    world = World(300)
    log = run(world, Oracle(), horizon_pan=1, horizon_ext=1)
    err = np.c_[log.column("err_dx"), log.column("err_dy")]
    assert np.abs(err[1:]).max() < 1e-12          # frame 0 is before the first goal
    assert log.array().shape == (300, len(LOG_COLUMNS))


def test_no_prediction_trails_by_one_frame_of_motion():
    world = World(300)
    log = run(world, Hold(), horizon_pan=0, horizon_ext=0)
    t = log.column("t")[1:]
    lag = np.array([base_motion(ti) - base_motion(ti - DT) for ti in t])
    # feedback only: the end-effector moves with the base motion of one frame, sign opposite
    # in the plane target frame; rotation of the arm makes it equal only to first order
    err = np.c_[log.column("err_dx"), log.column("err_dy")][1:]
    np.testing.assert_allclose(np.abs(err), np.abs(lag), atol=2e-4)
    m = table4(err)
    assert m["mean_abs_dx_cm"] > 0.2 and m["samples"] == 299


def in_limits(sent):
    sent = np.array(sent)
    lo, hi = kin.EXT_MOTOR_RANGE_RAD
    return (np.all(np.isfinite(sent)) and np.all(sent[:, 1] >= lo) and np.all(sent[:, 1] <= hi)
            and np.all(np.abs(sent[:, 0]) <= np.pi))


RANDOM_DROPS = np.random.default_rng(3).random(600) < 0.2


@pytest.mark.parametrize("drop", [
    lambda i: RANDOM_DROPS[i],                                       # 20 % random
    lambda i: (i % 40) >= 30,                                        # bursts of 10
])
def test_dropped_frames_coast_within_limits_without_nan(drop):
    world = World(600, gain=0.6, drop=drop)
    log = run(world, Hold(), horizon_pan=2, horizon_ext=2, hold_timeout_s=0.5)
    assert len(log.rows) == 600
    assert in_limits(world.sent)
    assert not np.any(log.column("holding")[1:])           # bursts of 10 frames = 0.38 s < 0.5
    assert np.isnan(log.column("err_dx")).sum() == sum(drop(i) for i in range(600))


def test_long_loss_holds_position_and_says_so():
    drop = lambda i: 100 <= i < 160                                    # noqa: E731
    world = World(300, drop=drop)
    log = run_loop(world.frames(), PassThrough(), Hold(), world,
                   LoopConfig(hold_timeout_s=0.5), say=(said := io.StringIO()))
    holding = log.column("holding").astype(bool)
    last_seen = 99                                  # holds once 0.5 s = 13 frames have passed
    assert not holding[:last_seen + 12].any() and holding[last_seen + 14:160].all()
    assert not holding[160:].any()
    sent_during_hold = len(world.sent)
    assert sent_during_hold == 300 - holding.sum()
    goals = log.column("goal_pan")[holding]
    assert np.all(goals == goals[0])                                    # held, not moved
    assert "holding position" in said.getvalue() and "stabilizing again" in said.getvalue()


def test_a_nan_prediction_never_reaches_the_actuators():
    world = World(100)
    run(world, NaNPredictor(), horizon_pan=2, horizon_ext=3)
    assert len(world.sent) == 100 and in_limits(world.sent)


def test_out_of_range_targets_are_clamped_and_counted():
    big = lambda t: np.array([0.0, 0.10 * np.sin(2 * np.pi * 0.5 * t)])     # noqa: E731
    world = World(200, base=big)
    log = run(world, Oracle(big), horizon_pan=1, horizon_ext=1)
    clamped = log.column("clamped")
    assert 0 < clamped.sum() < 200
    assert in_limits(world.sent)
    # 10 cm base motion against +/- 6 cm of travel: clamped exactly when |dy| > 6 cm
    t_next = log.column("t") + DT
    expected = np.abs(0.10 * np.sin(2 * np.pi * 0.5 * t_next)) > 0.06
    assert np.array_equal(clamped.astype(bool), expected)
