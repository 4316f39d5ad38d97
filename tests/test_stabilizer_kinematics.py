"""Kinematics: eq. 1 against its inverse, the rack and pinion, limits and clamping, and the
planar model against the full 5-DoF DH forward kinematics of paper Table 1 (kincal's chain)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from stabilizer.arm import kinematics as kin
from stabilizer.interfaces import JointGoal
from sysid.kincal import robots
from sysid.kincal.chain import fk_frames
from sysid.kincal.dh import build_chain

coord = st.floats(-0.5, 0.5, allow_nan=False)


@given(coord, coord, st.floats(-np.pi, np.pi), st.floats(0.05, 1.0))
def test_eq1_round_trip_with_fk(bx, by, theta1, l3):
    base = np.array([bx, by])
    ee = kin.fk_planar(base, theta1, l3)
    t, l = kin.ik_planar(base, ee)
    assert l == pytest.approx(l3, abs=1e-12)
    assert np.cos(t - theta1) == pytest.approx(1.0, abs=1e-12)


def test_eq1_paper_form_with_base_deviation():
    # x'B = xB + dxB, Theta1 = atan2(yE - y'B, xE - x'B), L3 = hypot(...)
    base, dev, ee = np.array([0.1, -0.2]), np.array([0.03, -0.04]), np.array([0.1, 0.37])
    theta1, l3 = kin.ik_planar(base + dev, ee)
    assert theta1 == pytest.approx(np.arctan2(0.37 + 0.24, 0.1 - 0.13))
    assert l3 == pytest.approx(np.hypot(-0.03, 0.61))


def test_rack_and_pinion_7_cm_per_rad_and_range():
    assert kin.motor_to_reach(1.0) - kin.motor_to_reach(0.0) == pytest.approx(0.07)
    assert kin.reach_to_motor(kin.motor_to_reach(0.8)) == pytest.approx(0.8)
    lo, hi = kin.EXT_MOTOR_RANGE_RAD
    assert kin.motor_to_reach(hi) - kin.motor_to_reach(lo) == pytest.approx(0.12)
    assert kin.motor_to_reach(lo) == pytest.approx(0.33 + 0.18)


def test_start_pose_and_goal_for_start_is_centred():
    base = np.array([0.02, -0.01])
    ee = kin.start_end_effector(base)
    np.testing.assert_allclose(ee, base + [0, 0.39 + 0.18], atol=1e-12)
    goal = kin.goal_for(base, ee)
    assert goal.pan_rad == pytest.approx(np.pi / 2)
    assert goal.ext_motor_rad == pytest.approx(kin.START_EXT_MOTOR_RAD)
    assert kin.clamp_goal(goal) == (goal, False)


def test_clamping_counts_only_out_of_range_goals():
    lo, hi = kin.EXT_MOTOR_RANGE_RAD
    goals = [JointGoal(1.0, hi + 0.3), JointGoal(1.0, lo - 0.1),
             JointGoal(4.0, 1.0), JointGoal(1.0, 1.0)]
    results = [kin.clamp_goal(g) for g in goals]
    assert [c for _, c in results] == [True, True, True, False]
    assert results[0][0].ext_motor_rad == hi and results[1][0].ext_motor_rad == lo
    assert results[2][0].pan_rad == np.pi


def test_pan_unwraps_near_previous():
    base, ee = np.zeros(2), np.array([-0.5, -0.001])     # atan2 just below -pi
    goal = kin.goal_for(base, ee, previous_pan_rad=3.0)
    assert goal.pan_rad == pytest.approx(np.arctan2(-0.001, -0.5) + 2 * np.pi)


def _table1_pose(theta1, theta2, d3_m, theta4, theta5) -> np.ndarray:
    """The 5-DoF arm's tool frame (metres) by kincal's DH chain of paper Table 1."""
    chain = build_chain(robots.WEARABLE, base=False)
    frame = fk_frames(chain, chain.nominal, [[theta1, theta2, d3_m * 1e3, theta4, theta5]])[0]
    frame[:3, 3] *= 1e-3
    return frame


PLANAR = {i: np.radians(v) for i, v in robots.WEARABLE_PLANAR_FIXED_DEG.items()}
"""DoF-2, DoF-4 and DoF-5 of the planar task (rad)."""


@given(st.floats(-np.pi, np.pi), st.floats(0.33, 0.45))
def test_planar_model_is_the_dh_chain_with_level_arm_and_straight_wrist(theta1, d3):
    pose = _table1_pose(theta1, PLANAR[2], d3, PLANAR[4], PLANAR[5])
    planar = kin.fk_planar(np.zeros(2), theta1, d3 + kin.EE_OFFSET_M)
    np.testing.assert_allclose(pose[:2, 3], planar, atol=1e-12)
    assert pose[2, 3] == pytest.approx(-0.08)             # DoF-1 offset d1, height constant
    np.testing.assert_allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-12)


def test_dh_pitch_lifts_the_arm_out_of_the_plane():
    level = _table1_pose(0.3, np.pi / 2, 0.39, 0.0, np.pi / 2)[:3, 3]
    pitched = _table1_pose(0.3, np.pi / 2 - 0.2, 0.39, 0.0, np.pi / 2)[:3, 3]
    assert np.hypot(*pitched[:2]) < np.hypot(*level[:2])
    assert np.linalg.norm(pitched - [0, 0, -0.08]) == pytest.approx(0.57, abs=1e-9)


def test_planar_constants_are_paper_table1():
    # the start pose: base at the origin, Theta1 = pi/2, d3 = 0.39 m, reach 0.57 m
    assert kin.EXTENSION_RANGE_M == (0.33, 0.45)
    assert kin.EE_OFFSET_M == pytest.approx(0.045 + 0.135, abs=1e-15)
    assert kin.START_D3_M == pytest.approx(0.39)
    np.testing.assert_allclose(kin.start_end_effector((0.0, 0.0)), [0.0, 0.57], atol=1e-12)
