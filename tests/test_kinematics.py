"""Planar kinematics: eq. 1 against its forward map, rack and pinion, limits."""

import numpy as np
import pytest

from stabilizer.arm import kinematics as kin
from stabilizer.interfaces import JointGoal


def test_ik_inverts_fk_over_the_workspace():
    rng = np.random.default_rng(0)
    base = rng.uniform(-0.2, 0.2, size=(200, 2))
    theta = rng.uniform(-np.pi, np.pi, size=200)
    reach = rng.uniform(0.51, 0.63, size=200)
    for b, th, r in zip(base, theta, reach):
        ee = kin.fk_planar(b, th, r)
        th2, r2 = kin.ik_planar(b, ee)
        assert th2 == pytest.approx(th, abs=1e-12)
        assert r2 == pytest.approx(r, abs=1e-12)


def test_start_pose_is_along_plus_y_at_mid_extension():
    ee = kin.start_end_effector([0.0, 0.0])
    assert ee[0] == pytest.approx(0.0, abs=1e-15)
    assert ee[1] == pytest.approx(0.39 + 0.18)
    goal = kin.goal_for([0.0, 0.0], ee)
    assert goal.pan_rad == pytest.approx(np.pi / 2)
    assert goal.ext_motor_rad == pytest.approx(kin.START_EXT_MOTOR_RAD)


def test_rack_and_pinion_is_seven_cm_per_rad_and_spans_twelve_cm():
    assert kin.motor_to_reach(1.0) - kin.motor_to_reach(0.0) == pytest.approx(0.07)
    lo, hi = kin.EXT_MOTOR_RANGE_RAD
    assert kin.motor_to_reach(hi) - kin.motor_to_reach(lo) == pytest.approx(0.12)
    assert kin.reach_to_motor(kin.motor_to_reach(0.83)) == pytest.approx(0.83)


def test_clamp_reports_out_of_range_goals():
    inside, clamped = kin.clamp_goal(JointGoal(1.0, 1.0))
    assert not clamped and inside == JointGoal(1.0, 1.0)
    out, clamped = kin.clamp_goal(JointGoal(4.0, -0.5))
    assert clamped and out == JointGoal(np.pi, 0.0)


def test_wrap_angle_picks_the_branch_nearest_the_reference():
    assert kin.wrap_angle(-np.pi + 0.1, np.pi - 0.1) == pytest.approx(np.pi + 0.1)
    assert kin.wrap_angle(0.3, 0.0) == pytest.approx(0.3)
