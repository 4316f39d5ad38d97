"""The sweep driver (stabilizer.arm.pose_sweep) against a scripted arm: poses in order, each held
until the encoders reach it plus the settle and frame time, and nothing after the last."""

from __future__ import annotations

import numpy as np

from stabilizer.arm.pose_sweep import MOVE_TIMEOUT_S, SweepDriver
from stabilizer.interfaces import Frame, JointState


class LaggingArm:
    """Reaches each goal `lag_s` after it is sent; one pose never (a stall)."""

    def __init__(self, lag_s: float, stall: int | None = None):
        self.lag_s, self.stall = lag_s, stall
        self.t_s, self.goals, self.sent = 0.0, [], []

    def send(self, goal):
        self.goals.append(goal)
        self.sent.append(self.t_s)

    def read(self):
        if not self.goals or (self.stall is not None and len(self.goals) - 1 == self.stall):
            return JointState(self.t_s, -9.0, -9.0)
        g = self.goals[-1]
        ok = self.t_s >= self.sent[-1] + self.lag_s
        return JointState(self.t_s, g.pan_rad if ok else -9.0, g.ext_motor_rad if ok else -9.0)

    def close(self):
        pass


def frames(arm, period_s, n):
    for k in range(n):
        arm.t_s = k * period_s
        yield Frame(k, arm.t_s, None)


def test_poses_in_order_each_held_after_arrival():
    poses = np.array([[1.0, 0.2], [1.5, 0.9], [2.0, 1.4]])
    arm = LaggingArm(0.4)
    d = SweepDriver(poses, 0.04, settle_s=0.5, frames_per_pose=5)
    seen = list(d.drive(frames(arm, 0.04, 10_000), arm))
    assert [(g.pan_rad, g.ext_motor_rad) for g in arm.goals] == [tuple(p) for p in poses]
    gaps = np.diff(arm.sent)
    hold = 0.4 + 0.5 + 5.5 * 0.04
    assert np.all(gaps >= hold - 1e-9) and np.all(gaps < hold + 0.1)
    assert seen[-1].t_s < arm.sent[-1] + hold + 0.1      # stops after the last pose
    assert d.max_duration_s() > 3 * hold


def test_a_stalled_pose_is_held_after_the_timeout():
    poses = np.array([[1.0, 0.2], [1.5, 0.9]])
    arm = LaggingArm(0.1, stall=0)
    list(SweepDriver(poses, 0.04).drive(frames(arm, 0.04, 10_000), arm))
    assert len(arm.goals) == 2 and arm.sent[1] - arm.sent[0] > MOVE_TIMEOUT_S
