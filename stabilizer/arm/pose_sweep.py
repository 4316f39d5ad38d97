"""Driving an arm-calibration pose sweep over any actuators and frame source (the simulator's,
or real servos and a camera): each pose's goal goes out, the pose sweep waits until the
encoders reach it, lets the servos settle, keeps a few frames, then moves on. The recorded session
(video + motors.csv) is what `stabilize-calibrate --arm` reads (stabilizer.arm.calibration).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from stabilizer.arm.kinematics import EXT_MOTOR_RANGE_RAD, START_PAN_RAD
from stabilizer.dynamixel.control_table import RAD_PER_TICK
from stabilizer.interfaces import Actuators, Frame, JointGoal

SWEEP_PAN_HALF_RAD = 0.6
"""The pose sweep turns the pan +/-0.6 rad about the start pose: the end-effector stays in the
overhead camera's view (docs/design.md) and the pan offset separates from the tag offsets."""
SWEEP_EXT_MARGIN_RAD = 0.05
"""Keep the pose sweep this far from the DoF-3 hard stops."""
SETTLE_S = 0.5
"""Hold after the encoders reach a goal before frames count: the servos overshoot and creep
for ~0.3 s more (stabilizer.arm.calibration then keeps frames with at most one tick of motion
in their last 0.2 s)."""
FRAMES_PER_POSE = 5
ARRIVED_TICKS = 3
"""The encoders are at a goal when both read within 3 ticks of it."""
MOVE_TIMEOUT_S = 3.0
"""A pose whose goal is not reached in this time (a limit, a stall) is held anyway."""


@dataclass(frozen=True)
class SweepDriver:
    """The poses (pan rad, DoF-3 motor rad) and the timing of a pose sweep."""

    poses: np.ndarray
    frame_period_s: float
    settle_s: float = SETTLE_S
    frames_per_pose: int = FRAMES_PER_POSE

    def max_duration_s(self) -> float:
        """Longest the pose sweep can take (every move timing out)."""
        return len(self.poses) * (MOVE_TIMEOUT_S + self.settle_s
                                  + (self.frames_per_pose + 1) * self.frame_period_s) + 1.0

    def drive(self, frames: Iterable[Frame], arm: Actuators, visited: list | None = None
              ) -> Iterator[Frame]:
        """Pass the frames through while visiting the poses in order; stop after the last
        pose's frames. `visited` (if given) receives each pose index as its goal goes out."""
        hold_s = self.settle_s + (self.frames_per_pose + 0.5) * self.frame_period_s
        tol = ARRIVED_TICKS * RAD_PER_TICK
        k, sent_s, arrived_s = -1, 0.0, None
        for frame in frames:
            t = frame.t_s
            if k >= 0 and arrived_s is None:
                s = arm.read()
                pan, ext = self.poses[k]
                if (abs(s.pan_rad - pan) <= tol and abs(s.ext_motor_rad - ext) <= tol) \
                        or t - sent_s > MOVE_TIMEOUT_S:
                    arrived_s = t
            if k < 0 or (arrived_s is not None and t >= arrived_s + hold_s):
                k += 1
                if k == len(self.poses):
                    return
                arm.send(JointGoal(float(self.poses[k, 0]), float(self.poses[k, 1])))
                sent_s, arrived_s = t, None
                if visited is not None:
                    visited.append(k)
            yield frame


def sweep_poses(n: int, seed: int) -> np.ndarray:
    """n (pan rad, DoF-3 motor rad) goals of a pose sweep: a seeded Latin hypercube over the pan
    span and the extension travel, in random order (each pose approached from a random
    direction, so backlash shows as scatter, not as a bias)."""
    if n < 1:
        raise ValueError(f"a sweep needs at least one pose, got {n}")
    rng = np.random.default_rng(seed)
    margin = SWEEP_EXT_MARGIN_RAD
    lo = np.array([START_PAN_RAD - SWEEP_PAN_HALF_RAD, EXT_MOTOR_RANGE_RAD[0] + margin])
    hi = np.array([START_PAN_RAD + SWEEP_PAN_HALF_RAD, EXT_MOTOR_RANGE_RAD[1] - margin])
    strata = np.stack([rng.permutation(n) for _ in range(2)], 1)
    return lo + (strata + rng.uniform(size=(n, 2))) / n * (hi - lo)
