"""No goal outside the joint limits reaches an emulated servo: 10^5 ticks of IK goals under
extreme base disturbances, sent by the real backend through the real dynamixel-sdk into the
emulator's control tables (via LoopbackPort: same bytes as the pty, no wire time)."""

import numpy as np
import pytest

from sim.emulator import LoopbackPort, make_bus
from stabilizer.arm.joint_maps import EXT_MAP, PAN_MAP
from stabilizer.arm.kinematics import (
    EXT_MOTOR_RANGE_RAD,
    PAN_RANGE_RAD,
    START_EXT_MOTOR_RAD,
    START_PAN_RAD,
    goal_for,
    start_end_effector,
)
from stabilizer.devices.dynamixel_bus import DynamixelActuators, encode_goal
from stabilizer.interfaces import JointGoal

TICKS = 100_000


def _disturbances(rng, n):
    """Base deviations (m): wearer-like sway, random walks, and impulses up to 50 m."""
    t = np.arange(n) * 0.02
    sway = 0.15 * np.c_[np.sin(2 * np.pi * 0.7 * t), np.cos(2 * np.pi * 0.4 * t)]
    walk = np.cumsum(rng.normal(0, 0.05, (n, 2)), axis=0)
    impulse = np.where(rng.random((n, 1)) < 0.02, rng.normal(0, 20.0, (n, 2)), 0.0)
    return sway + walk + impulse


@pytest.mark.slow
def test_no_out_of_limit_goal_reaches_the_servos():
    rng = np.random.default_rng(20261214)
    bus = make_bus([1, 2], ["mx64", "mx28"], baud=1_000_000, start_ticks=[
        PAN_MAP.to_tick(START_PAN_RAD), EXT_MAP.to_tick(START_EXT_MOTOR_RAD)])
    base0 = np.zeros(2)
    target = start_end_effector(base0)
    sent_pan, sent_ext = [], []
    pan = START_PAN_RAD
    with DynamixelActuators("loopback", baud=1_000_000, port_handler=LoopbackPort(bus),
                            error_poll_every=50) as act:
        for d in _disturbances(rng, TICKS):
            goal = goal_for(base0 + d, target, pan)
            if rng.random() < 0.01:  # and raw goals far outside any range
                goal = JointGoal(*rng.normal(0, 1e4, 2))
            sent_pan.append(goal.pan_rad)
            sent_ext.append(goal.ext_motor_rad)
            act.send(goal)
            bus.step(0.02)
            state = act.read()
            pan = state.pan_rad
    pan_goals = np.asarray(bus.devices[1].goal_writes[1:])  # [0] is the setup hold
    ext_goals = np.asarray(bus.devices[2].goal_writes[1:])
    assert len(pan_goals) == len(ext_goals) == TICKS
    # The disturbances really asked for out-of-limit goals, often and on both joints ...
    sent_pan, sent_ext = np.asarray(sent_pan), np.asarray(sent_ext)
    assert np.mean((sent_pan < PAN_RANGE_RAD[0]) | (sent_pan > PAN_RANGE_RAD[1])) > 0.005
    assert np.mean((sent_ext < EXT_MOTOR_RANGE_RAD[0]) | (sent_ext > EXT_MOTOR_RANGE_RAD[1])) > 0.2
    # ... and none reached a servo: every written goal is inside the limits in ticks,
    # computed here independently from the kinematic ranges, and no write was refused.
    ext_lo = 1024 + EXT_MOTOR_RANGE_RAD[0] * 4096 / (2 * np.pi)
    ext_hi = 1024 + EXT_MOTOR_RANGE_RAD[1] * 4096 / (2 * np.pi)
    assert pan_goals.min() >= 0 and pan_goals.max() <= 4095
    assert ext_goals.min() >= np.ceil(ext_lo) and ext_goals.max() <= np.floor(ext_hi)
    assert bus.devices[1].rejected_goals == bus.devices[2].rejected_goals == 0
    # Inside the limits the goal is passed through exactly (to a tick), not mangled.
    inside = (sent_ext > EXT_MOTOR_RANGE_RAD[0]) & (sent_ext < EXT_MOTOR_RANGE_RAD[1])
    expected = np.round(1024 + sent_ext[inside] * 4096 / (2 * np.pi))
    assert np.array_equal(ext_goals[inside], expected)


def test_non_finite_goals_never_encode():
    for bad in (JointGoal(np.nan, 0.5), JointGoal(1.0, np.inf), JointGoal(-np.inf, np.nan)):
        with pytest.raises(ValueError, match="non-finite"):
            encode_goal(bad)
